"""HAL drivers for the Franka FR3 arm and Franka Hand, on franky (libfranka's protocol).

franky (``franky-control``) is imported on ``connect()`` only. Every franky call goes through
one lock with a bounded wait; a monitor thread keeps the newest robot state, so reads never
touch the network and a robot that stops answering is ``DeviceFault("no answer")`` once its
newest state is older than ``timeout_s``. franky's exceptions never leave this module: a
connection problem is ``ConnectionFailed`` or ``DeviceFault``, a motion that libfranka aborts
(a reflex, a limit) ends as FAILED with libfranka's reason after ``recover_from_errors()``; a
robot that cannot recover is a ``DeviceFault`` until it is reconnected.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hardware import fr3
from hardware.interfaces import (
    Arm,
    CommandRejected,
    ConnectionFailed,
    DeviceFault,
    DeviceNotConnected,
    Gripper,
    JointState,
    MotionProgress,
    MotionStatus,
    Wrench,
)
from hardware.netguard import refuse_unless_loopback

ROBOT_PORT, GRIPPER_PORT = 1337, 1338
REACH_MARGIN_M = 0.075  # targets farther than the FR3's reach less this are pulled in
MONITOR_PERIOD_S = 0.004
SETTLED_RAD_S = 0.01  # joint speed norm below which the arm has stopped converging
SETTLE_S = 1.0  # at most this long after the trajectory ends
PAUSE_BELOW_MPS = 1e-3  # a speed cap below this is a protective pause
# a motion is planned for 90 % of the cap, so that the small falls of a cap that follows the
# person's distance need no new plan; a risen cap gets one once it allows 20 % more
CAP_MARGIN, REPLAN_ABOVE = 0.9, 1.2


def _franky():
    try:
        import franky
    except ImportError as exc:
        raise ConnectionFailed(f"franky is not installed (pip install franky-control): {exc}") \
            from None
    return franky


def _franky_errors() -> tuple[type[BaseException], ...]:
    f = _franky()
    names = ("Exception", "NetworkException", "CommandException", "ControlException",
             "ProtocolException", "IncompatibleVersionException", "RealtimeException",
             "InvalidOperationException", "ModelException", "GripperException",
             "InvalidMotionTypeException", "MotionReuseException")
    return tuple(getattr(f, n) for n in names if hasattr(f, n)) + (RuntimeError, ValueError)


def _probe(host: str, port: int, timeout_s: float, what: str) -> None:
    """Fail fast and clearly when no Franka answers: open the TCP connection and ask for a
    libfranka Connect with version 0, which a robot (or franky-sim) answers at once, a robot
    with "incompatible version", and nothing else answers at all; libfranka itself would wait
    a minute on a peer that accepts the connection and stays silent."""
    # header: command (uint32 robot, uint16 hand), command id, size; payload: version, udp port
    head = "<III" if port == ROBOT_PORT else "<HII"
    deadline = time.monotonic() + timeout_s
    connected = False
    try:
        # a peer that takes the Connect streams its state to this UDP port until we hang up
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp, \
                socket.create_connection((host, port), timeout=timeout_s) as conn:
            connected = True
            udp.bind((conn.getsockname()[0], 0))
            request = struct.pack(head, 0, 1, struct.calcsize(head) + 4) + \
                struct.pack("<HH", 0, udp.getsockname()[1])
            conn.sendall(request)
            reply = b""
            while len(reply) < struct.calcsize(head) + 4:
                conn.settimeout(max(deadline - time.monotonic(), 0.001))
                chunk = conn.recv(64)
                if not chunk:
                    break
                reply += chunk
    except TimeoutError:
        if connected:
            raise ConnectionFailed(f"{what}: {host}:{port} accepts connections but gives no "
                                   f"libfranka answer within {timeout_s:g} s (not a Franka "
                                   "with FCI enabled?)") from None
        raise ConnectionFailed(f"{what}: no answer from {host}:{port} within "
                               f"{timeout_s:g} s") from None
    except ConnectionRefusedError:
        raise ConnectionFailed(f"{what}: {host}:{port} refused the connection (FCI not "
                               "enabled, or no robot there)") from None
    except OSError as exc:
        raise ConnectionFailed(f"{what}: cannot reach {host}:{port}: "
                               f"{exc.strerror or exc}") from None
    if len(reply) < struct.calcsize(head) + 4 or struct.unpack_from(head, reply)[0] != 0:
        raise ConnectionFailed(f"{what}: {host}:{port} does not speak libfranka's protocol "
                               f"(answered {reply[:24]!r})")


class _FrankyDevice:
    """Connection, lock, monitor and fault bookkeeping shared by the arm and the hand."""

    name = "device"
    port = ROBOT_PORT

    def __init__(self, host: str, simulator: Any = None, timeout_s: float = 0.5,
                 clock: Any = None) -> None:
        self.host, self.simulator, self.timeout_s = host, simulator, float(timeout_s)
        self._clock = clock or time.monotonic  # what readings are stamped with (the HAL's)
        self._handle: Any = None
        self._lock = threading.Lock()  # every franky call
        self._stop = threading.Event()
        self._monitor: threading.Thread | None = None
        self._fault: str | None = None
        self._state: Any = None
        self._stamp = 0.0  # time.monotonic() of the newest state: its age
        self._clock_stamp = 0.0  # the same instant on the HAL's clock
        self._state_time: float | None = None
        self._acquired = False

    @property
    def is_connected(self) -> bool:
        return self._handle is not None

    def _open(self) -> Any:
        raise NotImplementedError

    def connect(self) -> None:
        if self._handle is not None:
            return
        refuse_unless_loopback(self.host, self.name)
        self._fault = None
        if self.simulator is not None and not self._acquired:
            self.simulator.acquire()
            self._acquired = True
        try:
            _probe(self.host, self.port, max(self.timeout_s, 1.0), self.name)
            handle = self._open()
            self._record(self._read_state(handle))
        except ConnectionFailed:
            self._release_simulator()
            raise
        except _franky_errors() as exc:
            self._release_simulator()
            raise ConnectionFailed(f"{self.name}: {self.host}: {exc}") from None
        self._handle = handle
        self._stop.clear()
        self._monitor = threading.Thread(target=self._watch, name=f"{self.name}-monitor",
                                         daemon=True)
        self._monitor.start()

    def disconnect(self) -> None:
        """Stop the monitor and drop the connection; safe to call twice."""
        self._stop.set()
        if self._monitor is not None and self._monitor is not threading.current_thread():
            self._monitor.join(timeout=2.0)
        self._monitor = None
        handle, self._handle = self._handle, None
        if handle is not None:
            self._close(handle)
        del handle  # franky closes the sockets when the object goes
        self._release_simulator()

    def _close(self, handle: Any) -> None:
        pass

    def _release_simulator(self) -> None:
        if self._acquired and self.simulator is not None:
            self._acquired = False
            self.simulator.release()

    def _read_state(self, handle: Any) -> Any:
        return handle.state

    def _record(self, state: Any) -> None:
        """Keep ``state``; its stamp moves only when the robot's own clock moved."""
        t = state.time.to_sec()
        if t != self._state_time or self._state is None:
            self._state, self._state_time, self._stamp = state, t, time.monotonic()
            self._clock_stamp = self._clock()

    def _watch(self) -> None:
        errors = _franky_errors()
        while not self._stop.is_set():
            if self._lock.acquire(timeout=0.05):
                try:
                    handle = self._handle
                    if handle is None:
                        return
                    self._record(self._read_state(handle))
                    self._idle_work(handle)
                except errors as exc:
                    self._fault = f"no answer from {self.host}: {exc}"
                    return
                finally:
                    self._lock.release()
            time.sleep(MONITOR_PERIOD_S)

    def _idle_work(self, handle: Any) -> None:
        """Called by the monitor, holding the lock."""

    def _fresh(self) -> Any:
        if self._handle is None:
            raise DeviceNotConnected(f"{self.name}: not connected")
        if self._fault is not None:
            raise DeviceFault(f"{self.name}: {self._fault}")
        age = time.monotonic() - self._stamp
        if age > self.timeout_s:
            raise DeviceFault(f"{self.name}: no answer from {self.host} for {age:.2f} s "
                              f"(timeout {self.timeout_s:g} s)")
        return self._state

    @contextlib.contextmanager
    def _call(self) -> Iterator[Any]:
        """The franky handle, under the lock (bounded wait); franky errors become faults."""
        self._fresh()
        if not self._lock.acquire(timeout=self.timeout_s):
            raise DeviceFault(f"{self.name}: no answer from {self.host}: the connection is "
                              f"busy for more than {self.timeout_s:g} s")
        try:
            handle = self._handle
            if handle is None:
                raise DeviceNotConnected(f"{self.name}: not connected")
            yield handle
        except _franky_errors() as exc:
            raise self._as_fault(exc) from None
        finally:
            self._lock.release()

    def _as_fault(self, exc: BaseException) -> DeviceFault:
        f = _franky()
        if isinstance(exc, f.NetworkException) or str(exc) == "Net Exception":
            self._fault = f"no answer from {self.host}: {exc}"
        return DeviceFault(f"{self.name}: {self._fault or exc}")


# ---------------------------------------------------------------- arm


@contextlib.contextmanager
def ordinary_scheduling() -> Iterator[None]:
    """Keep the calling thread's scheduling across a franky call. libfranka raises the thread
    that makes a Robot to SCHED_FIFO 99 (for its control loop; even with RealtimeConfig.Ignore
    when it may), and every thread started from it later inherits that: our tick loop,
    perception and the device monitors then preempted everything else on the machine,
    franky-sim's own 1 kHz loop included. libfranka's control loop raises its own thread."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        yield
    finally:
        if os.sched_getscheduler(0) != policy:
            os.sched_setscheduler(0, policy, param)


@dataclass
class _Motion:
    kind: str  # "pose" or "joints"
    target: np.ndarray
    speed: float  # m/s cap (pose) or speed scale (joints)
    max_tcp_mps: float | None = None  # joints: the TCP's own cap along the way
    status: MotionStatus = MotionStatus.RUNNING
    message: str = ""
    position_error_m: float = 0.0
    orientation_error_rad: float = 0.0
    started_s: float = field(default_factory=time.monotonic)
    ended_s: float | None = None  # when the trajectory ended; the arm may still settle
    stopped: bool = False
    paused: bool = False  # a speed limit of zero: braked to standstill, still RUNNING
    pending: bool = False  # waits for the previous motion to stop before it is sent
    planned_mps: float = 0.0  # the sent trajectory's top TCP speed
    free_mps: float = 0.0  # what it would be without a speed cap


def _within_reach(pose: np.ndarray) -> np.ndarray:
    """``pose``, or the nearest pose with the same orientation that the arm can reach: an
    unreachable target is approached as far as it goes and then reported as not reached."""
    flange = pose[:3, 3] - pose[:3, 2] * fr3.TCP_OFFSET_M
    v = flange - fr3.SHOULDER_M
    dist = float(np.linalg.norm(v))
    reach = fr3.REACH_M - REACH_MARGIN_M
    if dist <= reach:
        return pose
    out = pose.copy()
    out[:3, 3] = fr3.SHOULDER_M + v * (reach / dist) + pose[:3, 2] * fr3.TCP_OFFSET_M
    return out


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(float(np.clip((np.trace(a.T @ b) - 1) / 2, -1.0, 1.0)))


def abort_reason(exception: str, errors: str) -> str:
    """One line on why the robot aborted a motion, from libfranka's exception (its first
    line; the rest is packet statistics) and the motion's error flags."""
    if "communication_constraints_violation" in exception + errors:
        return ("aborted by the robot: the control loop missed its 1 ms deadlines "
                "(communication_constraints_violation); the arm stopped where it was")
    return f"aborted by the robot: {exception.splitlines()[0] if exception else ''} " \
           f"{errors}".strip()


class FrankaArm(_FrankyDevice, Arm):
    """An FR3 through franky. ``controller`` is libfranka's internal controller:
    ``cartesian_impedance`` makes ``set_stiffness`` act (10..3000 N/m, 1..300 N·m/rad)."""

    name = "arm"
    port = ROBOT_PORT

    def __init__(self, host: str, *, simulator: Any = None,
                 controller: str = "cartesian_impedance", stiffness_n_per_m: float = 2000.0,
                 rotational_stiffness_nm_per_rad: float = 120.0, max_tcp_speed_mps: float = 1.0,
                 max_contact_force_n: float = 60.0, max_joint_torque_nm: float = 40.0,
                 dynamics_factor: float = 1.0, realtime: bool = False, timeout_s: float = 0.5,
                 position_tolerance_m: float = 0.005, orientation_tolerance_rad: float = 0.03,
                 home_q: tuple[float, ...] = fr3.HOME_Q, clock: Any = None) -> None:
        super().__init__(host, simulator, timeout_s, clock)
        if controller not in ("cartesian_impedance", "joint_impedance"):
            raise ValueError(f"unknown controller {controller!r}")
        self.controller = controller
        self._stiffness = (float(stiffness_n_per_m), float(rotational_stiffness_nm_per_rad))
        self._stiffness_pending = False
        self.max_tcp_speed_mps = min(float(max_tcp_speed_mps), fr3.MAX_TCP_SPEED_MPS)
        self._speed_cap = self.max_tcp_speed_mps
        self.max_contact_force_n = float(max_contact_force_n)
        self.max_joint_torque_nm = float(max_joint_torque_nm)
        self.dynamics_factor, self.realtime = float(dynamics_factor), realtime
        self.position_tolerance_m = position_tolerance_m
        self.orientation_tolerance_rad = orientation_tolerance_rad
        self._home = np.array(home_q, dtype=float)
        self._motion: _Motion | None = None

    # ------------------------------------------------------------ lifecycle

    def _open(self) -> Any:
        f = _franky()
        mode = (f.ControllerMode.CartesianImpedance if self.controller == "cartesian_impedance"
                else f.ControllerMode.JointImpedance)
        rt = f.RealtimeConfig.Enforce if self.realtime else f.RealtimeConfig.Ignore
        with ordinary_scheduling():
            robot = f.Robot(self.host, relative_dynamics_factor=self.dynamics_factor,
                            realtime_config=rt, controller_mode=mode)
        if robot.has_errors and not robot.recover_from_errors():
            raise ConnectionFailed(f"arm: {self.host} reports errors that automatic recovery "
                                   f"cannot clear: {robot.state.current_errors}")
        # collision thresholds from the profile's safety limits: above the lower threshold
        # libfranka flags contact, above the upper one the robot stops with a reflex
        t, force = self.max_joint_torque_nm, self.max_contact_force_n
        robot.set_collision_behavior([t / 2] * 7, [t] * 7, [force / 2] * 6, [force] * 6)
        if self.controller == "cartesian_impedance":
            k, kr = self._stiffness
            robot.set_cartesian_impedance([k, k, k, kr, kr, kr])
        self._motion = None
        self._model = robot.model  # kinematics without the network
        return robot

    def _close(self, handle: Any) -> None:
        with contextlib.suppress(*_franky_errors()):
            if handle.is_in_control:
                handle.stop()

    def _idle_work(self, robot: Any) -> None:
        if self._motion is not None and self._motion.pending:
            self._launch(robot, self._motion)
        if self._stiffness_pending and not robot.is_in_control:
            k, kr = self._stiffness
            robot.set_cartesian_impedance([k, k, k, kr, kr, kr])
            self._stiffness_pending = False

    @property
    def home_joints(self) -> np.ndarray:
        return self._home.copy()

    # ------------------------------------------------------------ state

    def joint_state(self) -> JointState:
        s = self._fresh()
        return JointState(np.array(s.q), np.array(s.dq), np.array(s.tau_J), self._clock_stamp)

    def ee_pose(self) -> np.ndarray:
        return np.array(self._fresh().O_T_EE.matrix, dtype=float)

    def ee_speed(self) -> float:
        s = self._fresh()
        jacobian = self._model.zero_jacobian(_franky().Frame.EndEffector, s)
        return float(np.linalg.norm((jacobian @ np.asarray(s.dq))[:3]))

    def robot_time(self) -> float:
        """Seconds on the robot's own clock (its state's timestamp): the time the robot's
        control loop has run, which on franky-sim is simulated time."""
        self._fresh()
        return float(self._state_time or 0.0)

    def wait_robot_time(self, seconds: float) -> None:
        """Block until the robot's clock has advanced ``seconds``; ``DeviceFault`` if it stops
        (no answer for ``timeout_s``)."""
        end = self.robot_time() + seconds
        while self.robot_time() < end:
            time.sleep(0.0005)

    def commanded_joints(self) -> np.ndarray:
        """The joint positions (rad) the robot is commanded to, ``q_d``, from its newest
        state: the command as the robot received it."""
        return np.array(self._fresh().q_d, dtype=float)

    def commanded_tcp_speed(self) -> float:
        """The speed (m/s) of the TCP trajectory the robot is told to follow, ``O_dP_EE_d``;
        the measured ``ee_speed()`` follows it with the robot's tracking lag."""
        twist = self._fresh().O_dP_EE_d
        return float(np.linalg.norm(twist.linear))

    def external_wrench(self) -> Wrench:
        """libfranka's estimate (``O_F_ext_hat_K``), as the environment pushes on the robot
        (libfranka's sign is the opposite: what the robot applies), base frame."""
        w = -np.array(self._fresh().O_F_ext_hat_K, dtype=float)
        return Wrench(w[:3], w[3:], "base", self._clock_stamp)

    # ------------------------------------------------------------ motions

    def move_to_pose(self, pose: np.ndarray, speed_mps: float | None = None) -> None:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise CommandRejected("arm: a target pose must be a finite 4x4 transform")
        r = pose[:3, :3]
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise CommandRejected("arm: the target's rotation is not a rotation matrix")
        if speed_mps is not None and not speed_mps > 0:
            raise CommandRejected(f"arm: speed must be positive, got {speed_mps}")
        speed = self.max_tcp_speed_mps if speed_mps is None else float(speed_mps)
        self._start(_Motion("pose", pose.copy(), speed))

    def move_to_joints(self, q: np.ndarray, speed_scale: float = 0.5,
                       max_tcp_mps: float | None = None) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)) or np.any(q < fr3.Q_MIN) \
                or np.any(q > fr3.Q_MAX):
            raise CommandRejected("arm: joint target outside the FR3's joint limits")
        if not 0 < speed_scale <= 1:
            raise CommandRejected(f"arm: speed_scale must be in (0, 1], got {speed_scale}")
        if max_tcp_mps is not None and not max_tcp_mps > 0:
            raise CommandRejected(f"arm: max_tcp_mps must be positive, got {max_tcp_mps}")
        self._start(_Motion("joints", q.copy(), float(speed_scale), max_tcp_mps=max_tcp_mps))

    def _franky_motion(self, m: _Motion, state: Any) -> Any:
        f = _franky()
        cap = self._speed_cap * (CAP_MARGIN if self._speed_cap < self.max_tcp_speed_mps else 1)
        if m.kind == "joints":
            # franky scales every joint's limits by the factor and moves them in step, so the
            # path's parameter runs at most at the slowest joint's limit over its travel
            start = np.array(state.q, dtype=float)
            travel = np.abs(m.target - start)
            rate = float(np.min(fr3.DQ_MAX[travel > 1e-9] / travel[travel > 1e-9])) \
                if np.any(travel > 1e-9) else 0.0
            peak_tcp = fr3.joint_path_tcp_speed(start, m.target) * rate
            own = m.max_tcp_mps or np.inf
            m.free_mps = min(peak_tcp * m.speed, own)
            limit = min(cap, own)
            factor = float(np.clip(limit / peak_tcp if peak_tcp * m.speed > limit else m.speed,
                                   1e-3, 1.0))
            m.planned_mps = min(peak_tcp * m.speed, limit)
            return f.JointMotion(m.target.tolist(), f.ReferenceType.Absolute,
                                 relative_dynamics_factor=f.RelativeDynamicsFactor(
                                     factor, factor, factor))
        # franky limits each Cartesian axis; its phase-synchronised profile moves along the
        # straight line, so the TCP speed is the axis limit times |d| / max|d_i|
        target = _within_reach(m.target)
        d = target[:3, 3] - np.array(state.O_T_EE.matrix)[:3, 3]
        ratio = float(np.max(np.abs(d)) / np.linalg.norm(d)) if np.linalg.norm(d) > 1e-9 else 1
        speed = min(m.speed, cap)
        m.free_mps, m.planned_mps = m.speed, speed
        factor = float(np.clip(speed * ratio / fr3.MAX_TCP_SPEED_MPS, 1e-3, 1.0))
        accel = float(np.clip(max(factor * 2, 0.5), 1e-3, 1.0))  # brakes fast to a new cap
        return f.CartesianMotion(f.Affine(target), f.ReferenceType.Absolute,
                                 relative_dynamics_factor=f.RelativeDynamicsFactor(
                                     factor, accel, accel))

    def _start(self, m: _Motion) -> None:
        """Send ``m`` and return at once. When franky must stop the running motion first
        (another kind of motion, or one that was stopped), ``m`` waits as ``pending`` and
        ``_launch`` sends it once the robot is out of control: polled by ``motion_progress``
        and by the monitor thread, never waited for here."""
        with self._call() as robot:
            prev = self._motion
            if robot.is_in_control and prev is not None and (prev.kind != m.kind
                                                              or prev.stopped):
                # franky cannot change the control signal type mid-motion: stop first
                robot.stop()
                m.pending = True
            elif not robot.is_in_control:
                self._settle(robot)  # out of control already: only consumes the outcome
            if self._speed_cap < PAUSE_BELOW_MPS:
                m.paused = True  # starts once the protective pause ends
            elif not m.pending:
                robot.move(self._franky_motion(m, robot.state), asynchronous=True)
            if prev is not None and prev.status == MotionStatus.RUNNING:
                prev.status, prev.message = MotionStatus.STOPPED, "replaced by a new motion"
            self._motion = m

    def _launch(self, robot: Any, m: _Motion) -> None:
        """Send a pending motion once the one before it has stopped (holding the lock)."""
        if not m.pending or m.paused or m.status != MotionStatus.RUNNING:
            return
        if robot.is_in_control:
            if time.monotonic() - m.started_s > self.timeout_s:
                m.pending = False
                m.status = MotionStatus.FAILED
                m.message = f"the previous motion did not end within {self.timeout_s:g} s"
            return
        with contextlib.suppress(_franky().ControlException):
            robot.join_motion(0.0)
        robot.move(self._franky_motion(m, robot.state), asynchronous=True)
        m.pending = False

    def _settle(self, robot: Any) -> None:
        """Wait (bounded) for a finished or preempted motion and consume its outcome."""
        deadline = time.monotonic() + self.timeout_s
        while robot.is_in_control and time.monotonic() < deadline:
            time.sleep(0.002)
        with contextlib.suppress(_franky().ControlException):
            robot.join_motion(0.0)
        if robot.is_in_control:
            raise DeviceFault(f"arm: the previous motion did not end within {self.timeout_s:g} s")

    def motion_progress(self) -> MotionProgress:
        self._fresh()  # a robot that stopped answering is a fault, whatever the motion did
        m = self._motion
        if m is None:
            return MotionProgress(MotionStatus.IDLE)
        if m.status == MotionStatus.RUNNING and not m.paused:
            with self._call() as robot:
                if m.pending:
                    self._launch(robot, m)
                elif not robot.is_in_control and self._motion is m:
                    self._finish(robot, m)
        return MotionProgress(m.status, m.message, m.position_error_m, m.orientation_error_rad)

    def _finish(self, robot: Any, m: _Motion) -> None:
        f = _franky()
        try:
            robot.join_motion(0.0)
        except f.NetworkException:
            raise
        except _franky_errors() as exc:  # a reflex, a limit, a planner error
            if m.stopped:
                m.status = MotionStatus.STOPPED
                return
            errors = str(robot.state.last_motion_errors)
            recovered = robot.recover_from_errors()
            m.status = MotionStatus.FAILED
            m.message = abort_reason(str(exc), errors)
            if not recovered:
                self._fault = f"reported an error: {exc}; automatic error recovery failed"
            return
        state = robot.state
        self._record(state)
        if m.ended_s is None:
            m.ended_s = time.monotonic()
        if m.kind == "pose":
            pose = np.array(state.O_T_EE.matrix)
            m.position_error_m = float(np.linalg.norm(pose[:3, 3] - m.target[:3, 3]))
            m.orientation_error_rad = _rotation_angle(pose[:3, :3], m.target[:3, :3])
            ok = m.position_error_m <= self.position_tolerance_m and \
                m.orientation_error_rad <= self.orientation_tolerance_rad
            miss = f"{m.position_error_m * 1000:.0f} mm, {m.orientation_error_rad:.3f} rad"
        else:
            err = float(np.max(np.abs(np.array(state.q) - m.target)))
            m.position_error_m = err
            ok = err <= 0.01
            miss = f"{err:.3f} rad"
        settling = float(np.linalg.norm(state.dq)) > SETTLED_RAD_S and \
            time.monotonic() - m.ended_s < SETTLE_S
        if settling:
            return  # the trajectory ended, the arm still converges: keep RUNNING
        m.status = MotionStatus.REACHED if ok else MotionStatus.FAILED
        m.message = "" if ok else f"target not reached: off by {miss}"

    def stop(self) -> None:
        """Preempt the motion; libfranka holds the commanded position."""
        with self._call() as robot:
            m = self._motion
            if m is not None and m.status == MotionStatus.RUNNING:
                m.status, m.stopped, m.message = MotionStatus.STOPPED, True, "stopped"
                m.paused = False
            if robot.is_in_control:
                robot.stop()

    def set_stiffness(self, translational_n_per_m: float, rotational_nm_per_rad: float) -> None:
        if self.controller != "cartesian_impedance":
            raise CommandRejected("arm: Cartesian stiffness needs controller: "
                                  "cartesian_impedance in the profile")
        if not (10 <= translational_n_per_m <= 3000 and 1 <= rotational_nm_per_rad <= 300):
            raise CommandRejected("arm: the FR3 takes 10..3000 N/m and 1..300 N·m/rad")
        with self._call() as robot:
            self._stiffness = (float(translational_n_per_m), float(rotational_nm_per_rad))
            if robot.is_in_control:
                self._stiffness_pending = True  # libfranka takes it between motions
            else:
                k, kr = self._stiffness
                robot.set_cartesian_impedance([k, k, k, kr, kr, kr])

    def set_speed_limit(self, max_tcp_speed_mps: float) -> None:
        """A cap on the TCP speed, applied to the running motion too; zero is a protective
        pause: the arm brakes to standstill and the motion resumes when the cap rises."""
        if not max_tcp_speed_mps >= 0:
            raise CommandRejected(f"arm: speed limit must be >= 0, got {max_tcp_speed_mps}")
        self._speed_cap = min(float(max_tcp_speed_mps), self.max_tcp_speed_mps)
        m = self._motion
        if m is None or m.status != MotionStatus.RUNNING or m.stopped:
            return
        f = _franky()
        with self._call() as robot:
            if self._speed_cap < PAUSE_BELOW_MPS:
                if not m.paused and robot.is_in_control:
                    stop = f.CartesianStopMotion() if m.kind == "pose" else f.JointStopMotion()
                    robot.move(stop, asynchronous=True)  # takes over, brakes smoothly
                m.paused = True
            elif m.paused:
                self._settle(robot)
                robot.move(self._franky_motion(m, robot.state), asynchronous=True)
                m.paused = m.pending = False
            elif not m.pending and robot.is_in_control and (
                    self._speed_cap < m.planned_mps or m.planned_mps < m.free_mps and
                    self._speed_cap * CAP_MARGIN > m.planned_mps * REPLAN_ABOVE):
                # the running motion hands over to one planned for the new cap: at once when
                # the cap falls below what it keeps to, and when a risen cap is worth it; not
                # on every small change (the cap follows the person's distance on each tick,
                # and a re-plan per tick made the motion stutter). A pending motion is sent
                # with the cap of its time.
                robot.move(self._franky_motion(m, robot.state), asynchronous=True)

    def read(self) -> dict:
        js, pose = self.joint_state(), self.ee_pose()
        s = self._fresh()
        return {"joint_positions_rad": [round(float(x), 4) for x in js.position],
                "tcp_position_m": [round(float(x), 4) for x in pose[:3, 3]],
                "motion": self.motion_progress().status.value,
                "robot_mode": str(s.robot_mode).rsplit(".", 1)[-1],
                "controller": self.controller,
                "external_force_n": round(float(np.linalg.norm(s.O_F_ext_hat_K[:3])), 2)}


# ---------------------------------------------------------------- hand


class FrankaGripper(_FrankyDevice, Gripper):
    """The Franka Hand through franky; widths in metres between the fingers."""

    name = "gripper"
    port = GRIPPER_PORT
    max_speed_mps = 0.1

    def __init__(self, host: str, *, simulator: Any = None, timeout_s: float = 0.5,
                 clock: Any = None) -> None:
        super().__init__(host, simulator, timeout_s, clock)
        self._op: tuple[str, Any] | None = None  # ("move" | "grasp", BoolFuture)

    def _open(self) -> Any:
        with ordinary_scheduling():
            gripper = _franky().Gripper(self.host)
        max_width = float(gripper.state.max_width)
        if max_width > 0:
            self.max_width_m = max_width
        self._op = None
        return gripper

    def _close(self, handle: Any) -> None:
        op = self._op
        if op is not None and not op[1].wait(0):
            with contextlib.suppress(*_franky_errors()):
                handle.stop()

    def open(self, width_m: float | None = None, speed_mps: float = 0.1) -> None:
        width = self.max_width_m if width_m is None else float(width_m)
        if not 0 <= width <= self.max_width_m or not 0 < speed_mps <= 0.2:
            raise CommandRejected(f"gripper: width must be 0..{self.max_width_m} m and speed "
                                  "0..0.2 m/s")
        with self._call() as g:
            self._op = ("move", g.move_async(width, min(speed_mps, self.max_speed_mps)))

    def grasp(self, width_m: float, speed_mps: float = 0.05, force_n: float = 40.0) -> None:
        """Close until the fingers stall (past ``width_m``, as the MuJoCo backend does) and
        squeeze with ``force_n``; grasped means stalled between closed and open."""
        if not 0 <= width_m <= self.max_width_m or not 0 < force_n <= 140 \
                or not 0 < speed_mps <= 0.2:
            raise CommandRejected(f"gripper: width 0..{self.max_width_m} m, force 0..140 N, "
                                  "speed 0..0.2 m/s")
        with self._call() as g:
            self._op = ("grasp", g.grasp_async(0.0, min(speed_mps, self.max_speed_mps), force_n,
                                               0.005, self.max_width_m))

    def width(self) -> float:
        return float(self._fresh().width)

    def is_moving(self) -> bool:
        self._fresh()
        op = self._op
        return op is not None and not op[1].wait(0)

    def is_grasped(self) -> bool:
        s = self._fresh()
        op = self._op
        if op is None or op[0] != "grasp" or not op[1].wait(0):
            return False
        return bool(s.is_grasped) and 0.002 < float(s.width) < self.max_width_m - 0.002

    def read(self) -> dict:
        return {"width_m": round(self.width(), 4), "grasped": self.is_grasped()}
