"""Handover behaviours: compute where to present, present and release on the person's pull,
open the gripper (putting an object back)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.grasp.behaviour import ACTIVE_KEY as GRASP_KEY, EXECUTION_KEY
from behaviors.handover.pose import PFL_CLEARANCE_M, choose_handover_position, within_reach
from behaviors.safety.separation import HELD_RADIUS_M, ssm_params
from behaviors.safety.ssm import protective_distance
from behaviors.handover.release import PullDetector, first_sustained
from behaviors.work import fails_on_hardware_error
from hardware.fr3 import LINK_RADIUS_M
from hardware.interfaces import HardwareError

HAND_NEAR_M = 0.30  # the person's hand at the object: within its size of the TCP
MOVED = "moved"  # HandoverResult.reason: out of reach, but a presentation where they are is not
STILL_MPS, STILL_FOR_S = 0.1, 1.0  # a person who moves slower than this for this long stands
RE_PRESENT_M = 0.10  # a presentation where they now are differs from this one by more
TAKE_TIMEOUT_S = 10.0
SETTLE_S = 0.3  # the arm settles before the held load is measured
OPEN_WIDTH_M = 0.07
COME_CLOSER = "Could you come a little closer? I can't reach you from here."
SSM_MARGIN_M = 0.05  # beyond S_p, so that the arm still moves (slowly) as it arrives


@dataclass
class HandoverResult:
    taken: bool
    release_latency_ms: float | None = None
    pull_detected_at_s: float | None = None
    opened_at_s: float | None = None
    reason: str = ""


def _top_down(position: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = position
    return pose


def clearance_m(limits, tick_period_s: float) -> float:
    """How far the held object stays from the person's body when presented: PFL's clearance,
    or under ssm alone S_p of a standing arm plus the object's and the hand's radii."""
    if limits.pfl:
        return PFL_CLEARANCE_M
    standing = protective_distance(0.0, limits.separation.person_speed_mps,
                                   ssm_params(limits, tick_period_s))
    return standing + HELD_RADIUS_M + LINK_RADIUS_M + SSM_MARGIN_M


def middle_below_tcp(board) -> float:
    """How far the held object's middle hangs below the TCP: from the grasp that holds it and
    the object's height as perceived (0 when either is unknown)."""
    grasp = board.get(GRASP_KEY) if board.exists(GRASP_KEY) else None
    target = board.get("/task/target") if board.exists("/task/target") else None
    if grasp is None or target is None:
        return 0.0
    return float(grasp.pose[2, 3] - target.height_m / 2)


def presentation_for(hal, human, board, keep_m: float):
    """Where to present to ``human`` (a HumanState with a body position) now."""
    separation = hal.profile.safety.separation
    return choose_handover_position(human.body_position, human.height_m or
                                    separation.person_height_m, separation.floor_z_m,
                                    middle_below_tcp(board), keep_m)


@fails_on_hardware_error
class ComputeHandoverPose(py_trees.behaviour.Behaviour):
    """Writes ``/handover/pose``: where this person takes the object comfortably (``pose``):
    the object's middle between their waist and chest, within their comfortable reach, the
    arm clear of their body by what the profile's collaboration modes need (under ssm alone,
    the protective separation distance of a standing arm); the hand's current yaw kept so the
    object does not swing."""

    def __init__(self, name: str = "Compute handover pose") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key("/handover/pose", access=Access.WRITE)
        for key in (GRASP_KEY, "/task/target"):
            self.board.register_key(key, access=Access.READ)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]
        self.keep_m = clearance_m(self.hal.profile.safety, kwargs["tick_period_s"])

    def update(self) -> Status:
        try:
            human = self.hal.human.human_state()
            current = self.hal.arm.ee_pose()
        except HardwareError as exc:
            self.feedback_message = f"cannot locate the person: {exc}"
            return Status.FAILURE
        if human.body_position is None:
            self.feedback_message = "the person is not tracked"
            return Status.FAILURE
        shown = presentation_for(self.hal, human, self.board, self.keep_m)
        position = shown.position
        yaw = float(np.arctan2(current[1, 0], current[0, 0]))
        pose = current.copy()
        pose[:3, 3] = position
        self.board.set("/handover/pose", pose)
        self.feedback_message = (f"present at ({position[0]:.2f}, {position[1]:.2f}, "
                                 f"{position[2]:.2f}), yaw {np.degrees(yaw):.0f} deg, "
                                 f"{shown.reach_m:.2f} m from the shoulder"
                                 + ("" if shown.comfortable else ": out of comfortable reach"))
        return Status.SUCCESS


@fails_on_hardware_error
class TakenHold(py_trees.behaviour.Behaviour):
    """SUCCESS once the person has taken hold of the held object: their hand at it and the
    wrist load away from what the object weighed after the lift (``/grasp/execution``) by more
    than a pull, for ``sustain_s``. RUNNING until then. Beside a motion (a parallel that ends on
    the first success), it stops the carry when someone reaches for the object on its way, so
    the arm never drags a person's hand; ``Hand over`` then sees the hold and lets go."""

    def __init__(self, name: str = "Until you take hold", pull_n: float = 3.0,
                 sustain_s: float = 0.1) -> None:
        super().__init__(name)
        self.pull_n, self.sustain_s = pull_n, sustain_s
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key(EXECUTION_KEY, access=Access.READ)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        execution = self.board.get(EXECUTION_KEY) if self.board.exists(EXECUTION_KEY) else None
        self.weight_n = getattr(execution, "weight_n", None)
        self.last_t = self.hal.now()
        self.feedback_message = "carrying"

    def update(self) -> Status:
        times, forces = self.hal.ft_sensor.history(self.last_t - self.sustain_s)
        if len(times):
            self.last_t = float(times[-1])
        if self.weight_n is None:
            self.feedback_message = "the object was not weighed: a hold is left to Hand over"
            return Status.RUNNING
        away = np.abs(np.linalg.norm(forces, axis=1) - self.weight_n) > self.pull_n
        if first_sustained(times, away, self.sustain_s) is None or not _hand_near(self.hal):
            return Status.RUNNING
        self.feedback_message = "you took hold of it: stopping here"
        return Status.SUCCESS


def _hand_near(hal) -> bool:
    """The person's hand within ``HAND_NEAR_M`` of the TCP (true when no hand is tracked)."""
    human = hal.human.human_state()
    tcp = hal.arm.ee_pose()[:3, 3]
    return human.hand_position is None or \
        float(np.linalg.norm(human.hand_position - tcp)) < HAND_NEAR_M


@fails_on_hardware_error
class HandOver(py_trees.behaviour.Behaviour):
    """Present the held object and release it only when the F/T sensor shows the person
    pulling (or taking the load over) while their hand is at the object. The held load is
    measured once the arm has settled; if it differs from what the object weighed after the
    lift (``/grasp/execution``), the person took hold before the arm came to rest, and that is
    their pull. FAILURE with ``/task/outcome = not_taken`` when nobody takes it within the
    timeout: the gripper stays closed, so the tree can put the object back.

    With ``re_present``, a person who has moved out of comfortable reach and stands still
    where a new presentation would reach them ends it at once: FAILURE with
    ``/handover/result.reason = "moved"`` and no outcome, so the tree presents again where they
    are. Without it (or when no presentation reaches them) it asks them to come closer."""

    def __init__(self, name: str = "Hand over", take_timeout_s: float = TAKE_TIMEOUT_S,
                 re_present: bool = False) -> None:
        super().__init__(name)
        self.take_timeout_s = take_timeout_s
        self.re_present = re_present
        self.board = self.attach_blackboard_client(name=name)
        for key in ("/handover/result", "/task/outcome"):
            self.board.register_key(key, access=Access.WRITE)
        for key in (EXECUTION_KEY, GRASP_KEY, "/task/target"):
            self.board.register_key(key, access=Access.READ)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]
        self.keep_m = clearance_m(self.hal.profile.safety, kwargs["tick_period_s"])

    def _weighed_n(self) -> float | None:
        execution = self.board.get(EXECUTION_KEY) if self.board.exists(EXECUTION_KEY) else None
        return getattr(execution, "weight_n", None)

    def initialise(self) -> None:
        self.started = self.hal.now()
        self.phase = "settling"
        self.detector: PullDetector | None = None
        self.times = np.zeros(0)
        self.forces = np.zeros((0, 3))
        self.crossing: float | None = None
        self.asked_closer = False
        self.still_since: tuple[float, np.ndarray] | None = None  # (time, where) they stand
        self.feedback_message = "presenting the object"

    def update(self) -> Status:
        try:
            return self._update()
        except HardwareError as exc:  # hold on to the object: never release on a fault
            self.feedback_message = f"device fault while presenting: {exc}"
            return Status.FAILURE

    def _standing(self, body: np.ndarray, now: float) -> bool:
        """The person has moved less than ``STILL_MPS`` for ``STILL_FOR_S``."""
        if self.still_since is None or np.linalg.norm(body[:2] - self.still_since[1][:2]) > \
                STILL_MPS * STILL_FOR_S:
            self.still_since = (now, body.copy())
        return now - self.still_since[0] >= STILL_FOR_S

    def _reaches_elsewhere(self, human, tcp: np.ndarray) -> bool:
        """A presentation for where the person now stands would be in their comfortable
        reach, somewhere else than here."""
        shown = presentation_for(self.hal, human, self.board, self.keep_m)
        return shown.comfortable and float(np.linalg.norm(shown.position - tcp)) > RE_PRESENT_M

    def _release(self, crossing: float, message: str, early: bool = False) -> Status:
        self.hal.gripper.open()
        self.crossing, self.opened_at, self.early = crossing, self.hal.now(), early
        self.phase = "releasing"
        self.feedback_message = message
        return Status.RUNNING

    def _say(self, text: str) -> None:
        speech = getattr(self.hal, "speech_out", None)
        if speech is not None:
            speech.say(text)

    def _update(self) -> Status:
        now = self.hal.now()
        ft = self.hal.ft_sensor
        if self.phase == "settling":
            if now - self.started < SETTLE_S:
                return Status.RUNNING
            times, forces = ft.history(now - 0.1)
            held = forces.mean(axis=0) if len(forces) else ft.wrench().force
            self.detector = PullDetector(held)
            self.last_t = now
            self.phase = "waiting"
            weighed = self._weighed_n()
            if weighed is not None and abs(float(np.linalg.norm(held)) - weighed) > \
                    self.detector.pull_threshold_n and _hand_near(self.hal):
                return self._release(now, f"you took hold of it already ({np.linalg.norm(held):.1f} N, "
                                          f"it weighs {weighed:.1f} N): letting go", early=True)
        if self.phase == "waiting":
            times, forces = ft.history(self.last_t)
            if len(times):
                self.last_t = float(times[-1])
                self.times = np.concatenate((self.times, times))[-1000:]
                self.forces = np.concatenate((self.forces, forces))[-1000:]
            human = self.hal.human.human_state()
            tcp = self.hal.arm.ee_pose()[:3, 3]
            hand_near = _hand_near(self.hal)
            crossing = self.detector.first_crossing(self.times, self.forces)
            if crossing is not None and hand_near:
                return self._release(crossing, "you are pulling: letting go")
            if now - self.started > self.take_timeout_s:
                self.board.set("/handover/result", HandoverResult(False, reason="not taken"))
                self.board.set("/task/outcome", "not_taken")
                self.feedback_message = f"nobody took it within {self.take_timeout_s:.0f} s"
                return Status.FAILURE
            height = human.height_m or self.hal.profile.safety.separation.person_height_m
            floor = self.hal.profile.safety.separation.floor_z_m
            if human.body_position is not None and not within_reach(
                    human.body_position, tcp, height, floor):
                standing = self._standing(human.body_position, now)
                if self.re_present and standing and self._reaches_elsewhere(human, tcp):
                    self.board.set("/handover/result", HandoverResult(False, reason=MOVED))
                    self.feedback_message = "you moved: presenting it where you are now"
                    return Status.FAILURE
                if not standing:
                    self.feedback_message = "out of comfortable reach: waiting for you to stop"
                    return Status.RUNNING
                if not self.asked_closer:
                    self.asked_closer = True
                    self._say(COME_CLOSER)
                self.feedback_message = "out of comfortable reach: asked you to come closer"
            elif hand_near:
                self.feedback_message = "your hand is here: take it"
            else:
                self.feedback_message = "waiting for your hand"
            return Status.RUNNING
        # releasing: done once the fingers are open
        if self.hal.gripper.width() >= OPEN_WIDTH_M:
            latency = (self.opened_at - self.crossing) * 1000.0
            self.board.set("/handover/result", HandoverResult(
                True, round(latency, 1), self.crossing, self.opened_at, "taken"))
            self.feedback_message = "released: you had taken hold of it before it came to rest" \
                if self.early else f"released {latency:.0f} ms after the pull"
            return Status.SUCCESS
        self.feedback_message = "opening"
        return Status.RUNNING


class PersonMoved(py_trees.behaviour.Behaviour):
    """SUCCESS when the last presentation ended because the person moved to where a new one
    reaches them (``Hand over re_present``); FAILURE otherwise."""

    def __init__(self, name: str = "They moved") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key("/handover/result", access=Access.READ)

    def update(self) -> Status:
        result = self.board.get("/handover/result") if self.board.exists("/handover/result") \
            else None
        if result is not None and result.reason == MOVED:
            self.feedback_message = "you moved: presenting again"
            return Status.SUCCESS
        self.feedback_message = "nobody took it"
        return Status.FAILURE


@fails_on_hardware_error
class OpenGripper(py_trees.behaviour.Behaviour):
    def __init__(self, name: str = "Open gripper") -> None:
        super().__init__(name)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        try:
            self.hal.gripper.open()
            self.feedback_message = "opening"
        except HardwareError as exc:
            self.feedback_message = f"cannot open: {exc}"

    def update(self) -> Status:
        try:
            if self.hal.gripper.is_moving():
                return Status.RUNNING
            width = self.hal.gripper.width()
        except HardwareError as exc:
            self.feedback_message = f"gripper fault: {exc}"
            return Status.FAILURE
        self.feedback_message = f"open ({width * 1000:.0f} mm)"
        return Status.SUCCESS
