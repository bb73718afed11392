"""Safety behaviours. They sit in a non-memory sequence above the task, so they run first on
every tick; a FAILURE here invalidates the task (whose behaviours then stop their motions)."""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.safety.separation import SeparationMonitor
from behaviors.safety.zones import Separation
from behaviors.work import fails_on_hardware_error
from hardware.interfaces import CommandRejected, HardwareError, MotionStatus


@dataclass
class SafetyEvent:
    t: float
    kind: str  # estop | force_limit | zone | device_fault | reset
    message: str


@dataclass
class SafetyStatus:
    """What the console shows: the zone, the separation and the speed the arm may have."""

    separation: Separation | None = None
    contact_force_n: float = 0.0  # the larger of the two below
    wrist_force_n: float = 0.0  # the wrist F/T's largest since the previous tick
    external_force_n: float = 0.0  # the arm's external wrench estimate
    stopped: bool = False
    reason: str = ""
    held_s: float = 0.0  # how long the person has held the arm's motion (a protective stop)
    gave_up: str = ""  # why the task gave up waiting for the person to make way
    events: list[SafetyEvent] = field(default_factory=list)


def _board(name: str, keys: dict[str, Access]) -> py_trees.blackboard.Client:
    board = py_trees.blackboard.Client(name=name)
    for key, access in keys.items():
        board.register_key(key=key, access=access)
    return board


def safety_board() -> py_trees.blackboard.Client:
    """The keys the safety layer shares with the task, the console and the runner."""
    board = _board("safety", {k: Access.WRITE for k in (
        "/safety/estop", "/safety/stop_requested", "/safety/status")})
    for key, default in (("/safety/estop", ""), ("/safety/stop_requested", False),
                         ("/safety/status", SafetyStatus())):
        if not board.exists(key):
            board.set(key, default)
    return board


MOVING_MPS = 0.005  # above this TCP speed the arm counts as moving


class EStopLatch:
    """The emergency stop of one set of devices. Pressed, it stays pressed (across runs and
    blackboard resets) until a deliberate ``clear_estop``; while pressed the arm and the
    gripper refuse every motion command (``latch_motion``)."""

    def __init__(self) -> None:
        self.reason = ""

    @property
    def latched(self) -> bool:
        return bool(self.reason)


def estop_latch(hal) -> EStopLatch:
    """``hal``'s emergency-stop latch (made on first use)."""
    latch = getattr(hal, "estop_latch", None)
    if latch is None:
        latch = hal.estop_latch = EStopLatch()
    return latch


def press_estop(hal, reason: str) -> str | None:
    """The emergency stop, from any thread at any moment: latch it, log it as a safety event
    (the run record gets it), then halt the arm. Never raises a HardwareError: returns what
    the arm said when it did not answer the stop (the stop is latched and logged all the
    same)."""
    latch = estop_latch(hal)
    latch.reason = latch.reason or reason
    _latch_board(hal, latch.reason)
    try:
        hal.arm.stop()
    except HardwareError as exc:
        return str(exc)
    return None


def stop_spoken(hal, heard) -> None:
    """The stop spotter heard "stop" (whenever it was said): the e-stop latches, then the
    robot stops talking."""
    press_estop(hal, f'the person said "{heard.text}"')
    speech_out = getattr(hal, "speech_out", None)
    if speech_out is not None:
        with contextlib.suppress(HardwareError):
            speech_out.interrupt()


def clear_estop(hal) -> None:
    """The deliberate reset. Refused (CommandRejected) while the arm still moves."""
    if arm_moving(hal):
        raise CommandRejected("the arm is moving: the emergency stop stays latched until it "
                              "has stopped")
    estop_latch(hal).reason = ""
    board = safety_board()
    board.set("/safety/estop", "")
    board.set("/safety/stop_requested", False)


def apply_latch(hal) -> None:
    """A fresh blackboard (a new run) on devices whose stop is latched: the guard sees it."""
    latch = estop_latch(hal)
    if latch.latched:
        _latch_board(hal, latch.reason)


def _latch_board(hal, reason: str) -> None:
    board = safety_board()
    if not board.get("/safety/estop"):
        board.set("/safety/estop", reason)
    status = board.get("/safety/status")
    if not status.stopped:
        status.stopped, status.reason = True, f"emergency stop: {reason}"
        _log(board, hal, "estop", reason)


def arm_moving(hal) -> bool:
    """The arm runs a motion or its TCP moves (an arm that cannot be read counts as still)."""
    try:
        progress = hal.arm.motion_progress()
        speed = hal.arm.ee_speed()
    except HardwareError:
        return False
    return progress.status == MotionStatus.RUNNING or speed > MOVING_MPS


class _Latched:
    """A device whose motion commands are refused while its emergency stop is latched, so
    that nothing the tree does in the tick under way can start it again."""

    _REFUSED: tuple[str, ...] = ()

    def __init__(self, device, latch: EStopLatch) -> None:
        object.__setattr__(self, "_device", device)
        object.__setattr__(self, "_latch", latch)

    def __getattr__(self, name: str):
        attr = getattr(self._device, name)
        if name in self._REFUSED:
            def refused(*args, **kwargs):
                if self._latch.latched:
                    raise CommandRejected(f"{self._device.name}: emergency stop pressed; "
                                          "reset it first")
                return attr(*args, **kwargs)
            return refused
        return attr

    def __setattr__(self, name: str, value) -> None:
        setattr(self._device, name, value)


class _LatchedArm(_Latched):
    _REFUSED = ("move_to_pose", "move_to_joints")


class _LatchedGripper(_Latched):
    _REFUSED = ("open", "grasp")


def latch_motion(hal) -> None:
    """From now on ``hal``'s arm and gripper refuse motion commands while the stop is
    latched (once per HAL, after it connected)."""
    latch = estop_latch(hal)
    if not isinstance(hal.arm, _Latched):
        hal.arm = _LatchedArm(hal.arm, latch)
    if not isinstance(hal.gripper, _Latched):
        hal.gripper = _LatchedGripper(hal.gripper, latch)


@fails_on_hardware_error
class EmergencyStop(py_trees.behaviour.Behaviour):
    """FAILURE while the emergency stop is pressed (console, scenario event, or a spoken
    "stop"); the arm was halted by whoever pressed it, and is halted again here. Setting it up
    connects the speech input's stop spotter to the stop, so "stop" counts at any moment."""

    def __init__(self, name: str = "Emergency stop clear") -> None:
        super().__init__(name)
        self.board = safety_board()
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = hal = kwargs["hal"]
        speech_in = getattr(hal, "speech_in", None)
        if speech_in is not None:
            with contextlib.suppress(HardwareError):  # a dead input says so when it listens
                speech_in.on_stop(lambda heard: stop_spoken(hal, heard))

    def update(self) -> Status:
        if self.board.get("/safety/stop_requested") and not self.board.get("/safety/estop"):
            press_estop(self.hal, 'the person said "stop"')
        reason = self.board.get("/safety/estop")
        if reason:
            if not self.board.get("/safety/status").stopped:
                status = self.board.get("/safety/status")
                status.stopped, status.reason = True, f"emergency stop: {reason}"
                _log(self.board, self.hal, "estop", reason)
            self.feedback_message = f"EMERGENCY STOP ({reason}): reset to continue"
            return Status.FAILURE
        self.feedback_message = "clear"
        return Status.SUCCESS


@fails_on_hardware_error
class ContactForceLimit(py_trees.behaviour.Behaviour):
    """FAILURE (and the arm stopped) once the wrist F/T sensor or the arm's external wrench
    estimate exceeds the profile's contact force limit. It reads every F/T sample since the
    previous tick (the sensor's history), not only the newest: a spike shorter than a tick
    trips it on the next tick."""

    def __init__(self, name: str = "Contact force within limit") -> None:
        super().__init__(name)
        self.board = safety_board()
        self.hal = None
        self.tripped = ""
        self.seen_s = -math.inf  # the stamp of the newest F/T sample read

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]
        self.limit = self.hal.profile.safety.max_contact_force_n

    def update(self) -> Status:
        if self.tripped:
            self.feedback_message = self.tripped
            return Status.FAILURE
        try:
            ft = self._wrist_force()
            ext = self.hal.arm.external_wrench()
        except HardwareError as exc:
            return self._trip(f"force sensing lost: {exc}", "device_fault")
        ext_n = ext.force_norm if ext is not None else 0.0
        force = max(ft, ext_n)
        status = self.board.get("/safety/status")
        status.contact_force_n, status.wrist_force_n, status.external_force_n = force, ft, ext_n
        if force > self.limit:
            source = "the wrist F/T sensor" if ft >= ext_n else "the arm's external wrench"
            return self._trip(f"contact force {force:.0f} N above the {self.limit:.0f} N limit "
                              f"(read by {source})", "force_limit")
        self.feedback_message = f"{force:.1f} N (limit {self.limit:.0f} N)"
        return Status.SUCCESS

    def _wrist_force(self) -> float:
        """The largest F/T force (N) among the samples since the previous tick."""
        times, forces = self.hal.ft_sensor.history(self.seen_s)
        if not len(times):
            return self.hal.ft_sensor.wrench().force_norm
        self.seen_s = float(times[-1])
        return float(np.max(np.linalg.norm(forces, axis=1)))

    def _trip(self, message: str, kind: str) -> Status:
        try:
            self.hal.arm.stop()
        except HardwareError:
            pass  # the arm is what failed: nothing more to command
        self.tripped = message
        status = self.board.get("/safety/status")
        status.stopped, status.reason = True, message
        _log(self.board, self.hal, kind, message)
        self.feedback_message = message
        return Status.FAILURE


@fails_on_hardware_error
class SpeedAndSeparation(py_trees.behaviour.Behaviour):
    """Caps the arm's TCP speed by ISO/TS 15066 (``SeparationMonitor``): the fastest speed
    that keeps the protective separation distance from the person to every link and the
    held object, or power and force limiting's contact-limited speed where the profile
    allows it. Always SUCCESS: a protective stop pauses the motion, which resumes when the
    person steps back."""

    def __init__(self, name: str = "Speed and separation") -> None:
        super().__init__(name)
        self.board = safety_board()
        self.hal = None
        self.applied: float | None = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]
        self.monitor = SeparationMonitor(self.hal.profile.safety, kwargs["tick_period_s"])

    def update(self) -> Status:
        try:
            human = self.hal.human.human_state()
            q = self.hal.arm.joint_state().position
            holding = self.hal.gripper.is_grasped()
        except HardwareError as exc:  # nobody tracked: treat as close by
            human, q, holding = None, None, True
            self.feedback_message = f"person sensing lost: {exc}"
        sep = self.monitor.measure(human, q, holding)
        status = self.board.get("/safety/status")
        if status.separation is None or status.separation.zone != sep.zone:
            _log(self.board, self.hal, "zone", f"{sep.zone.value} zone "
                 f"({'?' if sep.distance_m is None else f'{sep.distance_m:.2f} m'}): "
                 f"{sep.reason}")
        status.separation = sep
        if self.applied is None or abs(self.applied - sep.allowed_speed_mps) > 1e-6:
            try:
                self.hal.arm.set_speed_limit(sep.allowed_speed_mps)
                self.applied = sep.allowed_speed_mps
            except HardwareError as exc:
                self.feedback_message = f"cannot cap the arm's speed: {exc}"
                return Status.FAILURE
        if human is not None:
            self.feedback_message = sep.reason
        return Status.SUCCESS


CRAWL_MPS = 0.02  # a cap below this holds the motion as surely as a stop: 12 s go 24 cm
ASK_TO_STEP_BACK = "Could you step back a little? You are too close for me to move my arm."
ASK_AGAIN = "I still can't move while you are this close. Could you step back, please?"
GIVE_UP = "You are still too close for me to move, so I have stopped and won't go on."


@fails_on_hardware_error
class MakeWay(py_trees.behaviour.Behaviour):
    """Ask, don't freeze. While the guard holds a motion because the person is too close (the
    speed cap is under ``CRAWL_MPS`` and the arm has a motion under way), time runs on
    ``/safety/status.held_s``
    (timeouts in the tree do not count it: a held motion is paused, not failed). After
    ``ask_after_s`` the robot asks the person to step back, again every ``ask_every_s``; held
    for ``give_up_after_s`` in all, it says so and fails the task (outcome ``failed``, the
    reason in the record). SUCCESS otherwise."""

    def __init__(self, name: str = "Ask, don't freeze", ask_after_s: float = 3.0,
                 ask_every_s: float = 8.0, give_up_after_s: float = 30.0) -> None:
        super().__init__(name)
        self.ask_after_s, self.ask_every_s = ask_after_s, ask_every_s
        self.give_up_after_s = give_up_after_s
        self.board = safety_board()
        self.hal = None
        self.last_t: float | None = None
        self.asked_at: float | None = None
        self.asks = 0

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def update(self) -> Status:
        status = self.board.get("/safety/status")
        if status.gave_up:
            self.feedback_message = status.gave_up
            return Status.FAILURE
        now = self.hal.now()
        dt = 0.0 if self.last_t is None else now - self.last_t
        self.last_t = now
        sep = status.separation
        held = sep is not None and sep.allowed_speed_mps < CRAWL_MPS and \
            self.hal.arm.motion_progress().status == MotionStatus.RUNNING
        if not held:
            status.held_s, self.asked_at, self.asks = 0.0, None, 0
            self.feedback_message = "the way is clear"
            return Status.SUCCESS
        status.held_s += dt
        if status.held_s >= self.give_up_after_s:
            status.gave_up = (f"the person stayed too close for {status.held_s:.0f} s after "
                              f"being asked {self.asks} times to step back")
            self._say(GIVE_UP, "gave_up", status.gave_up)
            self.feedback_message = status.gave_up
            return Status.FAILURE
        due = self.asked_at is None and status.held_s >= self.ask_after_s or \
            self.asked_at is not None and now - self.asked_at >= self.ask_every_s
        if due:
            self.asked_at, self.asks = now, self.asks + 1
            self._say(ASK_TO_STEP_BACK if self.asks == 1 else ASK_AGAIN, "ask",
                      f"held {status.held_s:.1f} s by the person ({sep.reason})")
        self.feedback_message = f"held by the person for {status.held_s:.1f} s"
        return Status.SUCCESS

    def _say(self, text: str, kind: str, why: str) -> None:
        _log(self.board, self.hal, kind, f'{why}: said "{text}"')
        speech = getattr(self.hal, "speech_out", None)
        if speech is not None:
            try:
                speech.say(text)
            except HardwareError as exc:
                _log(self.board, self.hal, "device_fault", f"could not say it: {exc}")


def _log(board, hal, kind: str, message: str) -> None:
    board.get("/safety/status").events.append(SafetyEvent(hal.now(), kind, message))

