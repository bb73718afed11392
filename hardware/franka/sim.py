"""``FrankySim``: franky-sim (the libfranka-protocol simulator, MuJoCo backend) in a child
process, shared by the devices it serves and stopped when the last of them lets go.

libfranka always talks to port 1337 (robot) and 1338 (hand), so each simulated robot needs a
loopback address of its own (127.x.y.z); the wrist F/T is served on that address too, by the
Net F/T emulator, fed by a MuJoCo force/torque sensor at the hand.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from hardware.interfaces import ConnectionFailed

REPO = Path(__file__).resolve().parents[2]
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)  # as the MuJoCo backend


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
    objects: tuple[tuple[str, str, float, float, float], ...] = ()  # kind, colour, x, y, yaw
    table: bool = True
    initial_q: tuple[float, ...] = HOME_Q
    hand_width_m: float = 0.08
    ft: SimFT | None = field(default_factory=SimFT)
    realtime: float = 1.0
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
        payload = {
            "host": c.host, "initial_q": list(c.initial_q),
            "hand_width": c.hand_width_m, "table": c.table,
            "objects": [list(o) for o in c.objects], "realtime": c.realtime,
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
                cwd=str(REPO), env=env, text=True)
        except OSError as exc:
            raise ConnectionFailed(f"franky-sim: cannot start: {exc}") from None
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
