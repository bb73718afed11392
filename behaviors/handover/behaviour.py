"""Handover behaviours: compute where to present, present and release on the person's pull,
open the gripper (putting an object back)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.handover.pose import choose_handover_position, within_reach
from behaviors.handover.release import PullDetector
from behaviors.work import fails_on_hardware_error
from hardware.interfaces import HardwareError

HAND_NEAR_M = 0.30  # the person's hand at the object: within its size of the TCP
TAKE_TIMEOUT_S = 10.0
SETTLE_S = 0.3  # the arm settles before the held load is measured
OPEN_WIDTH_M = 0.07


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


@fails_on_hardware_error
class ComputeHandoverPose(py_trees.behaviour.Behaviour):
    """Writes ``/handover/pose``: in front of the person, outside their intimate zone, the
    hand's current yaw kept so the object does not swing."""

    def __init__(self, name: str = "Compute handover pose") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key("/handover/pose", access=Access.WRITE)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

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
        position = choose_handover_position(human.body_position,
                                            self.hal.profile.safety.intimate_m)
        yaw = float(np.arctan2(current[1, 0], current[0, 0]))
        pose = current.copy()
        pose[:3, 3] = position
        self.board.set("/handover/pose", pose)
        self.feedback_message = (f"present at ({position[0]:.2f}, {position[1]:.2f}, "
                                 f"{position[2]:.2f}), yaw {np.degrees(yaw):.0f} deg")
        return Status.SUCCESS


@fails_on_hardware_error
class HandOver(py_trees.behaviour.Behaviour):
    """Present the held object and release it only when the F/T sensor shows the person
    pulling (or taking the load over) while their hand is at the object. FAILURE with
    ``/task/outcome = not_taken`` when nobody takes it within the timeout: the gripper stays
    closed, so the tree can put the object back."""

    def __init__(self, name: str = "Hand over", take_timeout_s: float = TAKE_TIMEOUT_S) -> None:
        super().__init__(name)
        self.take_timeout_s = take_timeout_s
        self.board = self.attach_blackboard_client(name=name)
        for key in ("/handover/result", "/task/outcome", "/safety/presenting"):
            self.board.register_key(key, access=Access.WRITE)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        self.started = self.hal.now()
        self.phase = "settling"
        self.detector: PullDetector | None = None
        self.times = np.zeros(0)
        self.forces = np.zeros((0, 3))
        self.crossing: float | None = None
        self.board.set("/safety/presenting", True)
        self.feedback_message = "presenting the object"

    def update(self) -> Status:
        try:
            return self._update()
        except HardwareError as exc:  # hold on to the object: never release on a fault
            self.feedback_message = f"device fault while presenting: {exc}"
            return Status.FAILURE

    def _update(self) -> Status:
        now = self.hal.now()
        ft = self.hal.ft_sensor
        if self.phase == "settling":
            if now - self.started < SETTLE_S:
                return Status.RUNNING
            times, forces = ft.history(now - 0.1)
            self.detector = PullDetector(forces.mean(axis=0) if len(forces) else ft.wrench().force)
            self.last_t = now
            self.phase = "waiting"
        if self.phase == "waiting":
            times, forces = ft.history(self.last_t)
            if len(times):
                self.last_t = float(times[-1])
                self.times = np.concatenate((self.times, times))[-1000:]
                self.forces = np.concatenate((self.forces, forces))[-1000:]
            human = self.hal.human.human_state()
            tcp = self.hal.arm.ee_pose()[:3, 3]
            hand_near = human.hand_position is None or \
                np.linalg.norm(human.hand_position - tcp) < HAND_NEAR_M
            crossing = self.detector.first_crossing(self.times, self.forces)
            if crossing is not None and hand_near:
                self.hal.gripper.open()
                self.crossing = crossing
                self.opened_at = now
                self.phase = "releasing"
                self.feedback_message = "you are pulling: letting go"
                return Status.RUNNING
            if now - self.started > self.take_timeout_s:
                self.board.set("/handover/result", HandoverResult(False, reason="not taken"))
                self.board.set("/task/outcome", "not_taken")
                self.feedback_message = f"nobody took it within {self.take_timeout_s:.0f} s"
                return Status.FAILURE
            if human.body_position is not None and not within_reach(human.body_position, tcp):
                self.feedback_message = "waiting for you to come closer"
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
            self.feedback_message = f"released {latency:.0f} ms after the pull"
            return Status.SUCCESS
        self.feedback_message = "opening"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        self.board.set("/safety/presenting", False)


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
