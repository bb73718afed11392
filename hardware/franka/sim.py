"""``FrankySim``: franky-sim (the libfranka-protocol simulator) in a child process, driving the
FR3 and hand of our own MuJoCo world there, with its table, objects, person, cameras and wrist
F/T; ``SimWorld`` is that world seen from here (cameras, person, ground truth, clock).

libfranka always talks to port 1337 (robot) and 1338 (hand), so each simulated robot needs a
loopback address of its own (127.x.y.z); the wrist F/T is served on that address too, by the
Net F/T emulator, fed by the world's force/torque sensor at the flange.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import json
import mmap
import os
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import IO, Any

from hardware.interfaces import ConnectionFailed, DeviceFault
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.scene import SceneSpec
from hardware.mujoco.world import WorldConfig

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class SimFT:
    """The simulated Net F/T: RDT port, HTTP port for netftapi2.xml (0: any free one)."""

    port: int = 49152
    http_port: int | None = 0
    rate_hz: float = 500.0
    counts_per_force: float = 1_000_000.0
    counts_per_torque: float = 1_000_000.0


@dataclass(frozen=True)
class FrankySimConfig:
    host: str  # a loopback address, 127.x.y.z
    world: WorldConfig = field(default_factory=WorldConfig)
    scene: SceneSpec = field(default_factory=SceneSpec)
    human: HumanConfig = field(default_factory=HumanConfig)
    ft: SimFT | None = field(default_factory=SimFT)
    # wall seconds per simulated second; below 1 runs faster than real time when the CPU can
    wall_per_sim_s: float = 1.0
    startup_timeout_s: float = 30.0


class FrankySim:
    """Reference-counted handle on one simulator process."""

    def __init__(self, config: FrankySimConfig) -> None:
        if not config.host.startswith("127."):
            raise ValueError(f"franky-sim serves a loopback address, not {config.host!r}")
        self.config = config
        self._proc: subprocess.Popen | None = None
        self._users = 0
        self._lock = threading.Lock()
        self.ready: dict = {}
        self._stderr: IO[str] | None = None
        self._link: Connection | None = None
        self._link_lock = threading.Lock()
        self._request_id = 0
        # the child writes its sim time here after every step: a clock read without a round trip
        self._clock_file = tempfile.TemporaryFile()  # noqa: SIM115 - lives with the handle
        self._clock_file.write(b"\0" * 8)
        self._clock_file.flush()
        self._clock = mmap.mmap(self._clock_file.fileno(), 8)

    @property
    def host(self) -> str:
        return self.config.host

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def acquire(self) -> None:
        """Start the simulator unless it runs; ``ConnectionFailed`` with its reason."""
        with self._lock:
            if not self.running:
                self._stop_locked()
                self._start_locked()
            self._users += 1

    def release(self) -> None:
        with self._lock:
            self._users = max(0, self._users - 1)
            if self._users == 0:
                self._stop_locked()

    def stop(self) -> None:
        """Stop whatever the users say (tests, teardown)."""
        with self._lock:
            self._users = 0
            self._stop_locked()

    @property
    def sim_time(self) -> float:
        """Seconds of simulated time (the world's, which the robot's control loop steps)."""
        return struct.unpack_from("<d", self._clock)[0]

    def call(self, *request: Any, timeout_s: float) -> Any:
        """Ask the simulated world (answered between two physics steps); ``DeviceFault`` when
        the simulator is gone or gives no answer within ``timeout_s``."""
        if not self._link_lock.acquire(timeout=timeout_s):
            raise DeviceFault(f"franky-sim on {self.host}: busy for {timeout_s:g} s")
        try:
            link = self._link
            if link is None or not self.running:
                raise DeviceFault(f"franky-sim on {self.host} is not running")
            self._request_id += 1
            rid = self._request_id
            deadline = time.monotonic() + timeout_s
            try:
                link.send((rid, *request))
                while True:  # answers to requests that timed out earlier arrive late: skip them
                    if not link.poll(max(0.0, deadline - time.monotonic())):
                        raise DeviceFault(f"franky-sim on {self.host}: no answer within "
                                          f"{timeout_s:g} s")
                    answer_id, status, result = link.recv()
                    if answer_id == rid:
                        break
            except (EOFError, OSError) as exc:
                raise DeviceFault(f"franky-sim on {self.host} stopped answering: {exc}") \
                    from None
        finally:
            self._link_lock.release()
        if status != "ok":
            raise DeviceFault(f"franky-sim on {self.host}: {result}")
        return result

    # ------------------------------------------------------------ fault injection (tests)

    def pause(self) -> None:
        """Freeze the simulator (SIGSTOP): the robot stops answering."""
        if self.running:
            os.kill(self._proc.pid, signal.SIGSTOP)

    def resume(self) -> None:
        if self.running:
            os.kill(self._proc.pid, signal.SIGCONT)

    # ------------------------------------------------------------ process

    def _start_locked(self) -> None:
        c = self.config
        struct.pack_into("<d", self._clock, 0, 0.0)
        world = dataclasses.replace(c.world, external_arm=True)
        ours, theirs = socket.socketpair()
        payload = {
            "host": c.host, "realtime": c.wall_per_sim_s, "link_fd": theirs.fileno(),
            "clock_fd": self._clock_file.fileno(),
            "world": base64.b64encode(pickle.dumps((world, c.scene, c.human))).decode(),
            "ft": None if c.ft is None else {
                "port": c.ft.port, "http_port": c.ft.http_port, "rate_hz": c.ft.rate_hz,
                "counts_per_force": c.ft.counts_per_force,
                "counts_per_torque": c.ft.counts_per_torque},
        }
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - lives with the child
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p))
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "hardware.franka.sim_server", json.dumps(payload)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                cwd=str(REPO), env=env, text=True,
                pass_fds=(theirs.fileno(), self._clock_file.fileno()))
        except OSError as exc:
            ours.close()
            raise ConnectionFailed(f"franky-sim: cannot start: {exc}") from None
        finally:
            theirs.close()
        self._link = Connection(ours.detach())
        deadline = time.monotonic() + c.startup_timeout_s
        line = ""
        assert self._proc.stdout is not None
        while time.monotonic() < deadline:
            readable, _, _ = select.select([self._proc.stdout], [], [], 0.1)
            if readable:
                line = self._proc.stdout.readline()
                if line.startswith(("READY ", "FAILED")) or not line:
                    break
            elif self._proc.poll() is not None:
                break
        if line.startswith("READY "):
            self.ready = json.loads(line[len("READY "):])
            threading.Thread(target=self._drain, args=(self._proc.stdout,), daemon=True).start()
            return
        reason = line.strip() or self._stderr_tail() or "no READY line"
        if not line and self._proc.poll() is None:
            reason = f"not ready within {c.startup_timeout_s:g} s"
        self._stop_locked()
        raise ConnectionFailed(f"franky-sim on {c.host}: {reason}")

    @staticmethod
    def _drain(stream) -> None:
        try:
            for _ in stream:
                pass
        except (OSError, ValueError):
            pass

    def _stderr_tail(self) -> str:
        if self._stderr is None:
            return ""
        try:
            self._stderr.seek(0)
            lines = [ln for ln in self._stderr.read().splitlines() if ln.strip()]
        except (OSError, ValueError):
            return ""
        return lines[-1] if lines else ""

    def _stop_locked(self) -> None:
        proc, self._proc = self._proc, None
        link, self._link = self._link, None
        if link is not None:
            link.close()
        if proc is not None and proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGCONT)  # a paused child cannot handle SIGTERM
                proc.terminate()
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
            except ProcessLookupError:
                pass
        if proc is not None:
            for stream in (proc.stdin, proc.stdout):
                if stream is not None:
                    with contextlib.suppress(OSError):
                        stream.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None


def free_loopback_host(seed: int | None = None) -> str:
    """A 127.x.y.z whose ports 1337 and 1338 are free now (for tests and benchmarks)."""
    import random
    import socket

    rng = random.Random(seed)
    for _ in range(200):
        host = f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(2, 254)}"
        socks = []
        try:
            for port in (1337, 1338, 49152):
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                socks.append(s)
                s.bind((host, port))
            return host
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise ConnectionFailed("no free loopback address for franky-sim")


class SimWorld:
    """The MuJoCo world inside a ``FrankySim``, with the calls the MuJoCo camera and person
    drivers, the scripted runner and the console make of a ``MujocoWorld``. It runs on the
    robot's clock: franky-sim paces itself, so ``advance`` waits for sim time to pass."""

    def __init__(self, simulator: FrankySim) -> None:
        self.simulator = simulator
        self.config = simulator.config.world
        self._acquired = False
        self._fovy: dict[str, float] = {}

    def open(self) -> None:
        """Start the simulator unless this world holds it already (the first device call
        does this; a caller that connects devices one after another opens it first, so they
        share one simulator instead of each starting its own)."""
        if not self._acquired:
            self.simulator.acquire()
            self._acquired = True

    def _call(self, *request: Any, timeout_s: float | None = None) -> Any:
        self.open()
        return self.simulator.call(*request, timeout_s=timeout_s or self.config.access_timeout_s)

    @contextlib.contextmanager
    def access(self, device: str):
        """One device call; the simulator's faults are named after the device. (To make it
        stop answering, freeze the simulator: ``FrankySim.pause``.)"""
        try:
            yield
        except DeviceFault as exc:
            raise DeviceFault(f"{device}: {exc}") from None

    def close(self) -> None:
        if self._acquired:
            self._acquired = False
            self.simulator.release()

    @property
    def time(self) -> float:
        return self.simulator.sim_time

    def advance(self, seconds: float) -> None:
        """Wait until ``seconds`` of sim time have passed; ``DeviceFault`` when the clock
        stands still for ``access_timeout_s`` (the simulator stopped or froze)."""
        sim = self.simulator
        if not sim.running:
            raise DeviceFault(f"franky-sim on {sim.host} is not running")
        end = sim.sim_time + seconds
        last, moved = sim.sim_time, time.monotonic()
        while (now := sim.sim_time) < end:
            if now != last:
                last, moved = now, time.monotonic()
            elif time.monotonic() - moved > self.config.access_timeout_s:
                raise DeviceFault(f"franky-sim on {sim.host}: sim time stands still at "
                                  f"{now:.3f} s (no step for {self.config.access_timeout_s:g} s)")
            time.sleep(0.0005)

    # lockstep pacing has no meaning here: franky-sim keeps its own pace
    def start_realtime(self, rate: float = 1.0) -> None:
        pass

    def stop_realtime(self) -> None:
        pass

    def capture(self, camera: str, width: int, height: int):
        return self._call("capture", camera, width, height)

    def camera_pose_cv(self, camera: str):
        return self._call("camera_pose_cv", camera)

    def camera_fovy_deg(self, camera: str) -> float:
        if camera not in self._fovy:
            self._fovy[camera] = float(self._call("camera_fovy_deg", camera))
        return self._fovy[camera]

    def human_snapshot(self):
        return self._call("human")

    def walk_human_to(self, xy: tuple[float, float]) -> None:
        self._call("walk_human_to", tuple(xy))

    def human_hears(self, text: str) -> None:
        self._call("human_hears", text)

    def object_truth(self) -> list[dict]:
        return self._call("object_truth")
