"""The one behaviour that moves the arm: it starts a motion and watches it (py_trees
``demos/action.py`` style). Its target is one of the named targets in ``TARGETS``, evaluated
when the behaviour starts, so one class serves every named move of the task and a tree file
can say which (``<MoveArm target="above_grasp" dz="0.1"/>``)."""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.work import fails_on_hardware_error
from hardware.interfaces import HardwareError, MotionStatus

GRASP_KEY = "/grasp/active"  # the Grasp that holds the object (written by ExecuteGrasp)

TARGETS = {  # name: what the arm moves to
    "above_grasp": "the TCP pose of the grasp that holds the object (/grasp/active), "
                   "raised by dz metres",
    "stored": "the TCP pose stored at a blackboard key (pose_key; port pose in a tree file)",
    "home": "the arm's home posture (joint space)",
}


@fails_on_hardware_error
class MoveArm(py_trees.behaviour.Behaviour):
    """SUCCESS when the TCP reached the target pose, FAILURE when the motion failed, was
    stopped, or there is no target; the motion is stopped if the behaviour is cancelled."""

    def __init__(self, name: str, target: str, speed_mps: float | None = None,
                 tolerance_m: float = 0.0, dz: float = 0.0, pose_key: str | None = None) -> None:
        super().__init__(name)
        if target not in TARGETS:
            raise ValueError(f"target must be one of {', '.join(TARGETS)}, not {target!r}")
        if bool(pose_key) != (target == "stored"):
            raise ValueError("pose_key goes with target 'stored', and only with it")
        if dz and target != "above_grasp":
            raise ValueError("dz goes with target 'above_grasp', and only with it")
        self.target, self.dz, self.pose_key = target, dz, pose_key
        self.speed, self.joints = speed_mps, target == "home"
        # a held load sags an impedance-controlled arm a few millimetres below its target;
        # a motion that stopped that close counts as arrived
        self.tolerance_m = tolerance_m
        self.board = self.attach_blackboard_client(name=name)
        for key in self.reads(target, pose_key):
            self.board.register_key(key=key, access=Access.READ)
        self.hal = None
        self.started = False

    @staticmethod
    def reads(target: str, pose_key: str | None = None) -> tuple[str, ...]:
        """The blackboard keys a target reads."""
        return {"above_grasp": (GRASP_KEY,), "stored": (pose_key,)}.get(target, ())

    def goal(self) -> np.ndarray | None:
        """The target's pose (joint posture for ``home``), None when there is none yet."""
        if self.target == "home":
            return self.hal.arm.home_joints
        key = GRASP_KEY if self.target == "above_grasp" else self.pose_key
        value = self.board.get(key) if self.board.exists(key) else None
        if value is None or self.target == "stored":
            return value
        pose = value.pose.copy()
        pose[2, 3] += self.dz
        return pose

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        self.started = False
        goal = self.goal()
        if goal is None:
            self.feedback_message = "no target"
            return
        try:
            if self.joints:
                self.hal.arm.move_to_joints(goal, self.speed or 0.5)
            else:
                self.hal.arm.move_to_pose(goal, self.speed)
            self.started = True
            self.feedback_message = "moving"
        except HardwareError as exc:
            self.feedback_message = f"cannot start: {exc}"

    def update(self) -> Status:
        if not self.started:
            return Status.FAILURE
        try:
            progress = self.hal.arm.motion_progress()
            speed = self.hal.arm.ee_speed()
        except HardwareError as exc:
            self.feedback_message = f"arm fault: {exc}"
            return Status.FAILURE
        if progress.status == MotionStatus.RUNNING:
            self.feedback_message = f"moving at {speed:.2f} m/s" if speed > 0.002 else "waiting"
            return Status.RUNNING
        self.feedback_message = progress.message
        if progress.status == MotionStatus.REACHED:
            return Status.SUCCESS
        if progress.status == MotionStatus.FAILED and "contact" not in progress.message and \
                progress.position_error_m <= self.tolerance_m:
            self.feedback_message = f"arrived within {progress.position_error_m * 1000:.0f} mm"
            return Status.SUCCESS
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.started and self.hal is not None:
            try:
                if self.hal.arm.motion_progress().status == MotionStatus.RUNNING:
                    self.hal.arm.stop()
            except HardwareError:
                pass  # already unreachable; the safety layer reports it
        self.started = False
