"""The one behaviour that moves the arm: it starts a motion and watches it (py_trees
``demos/action.py`` style). Targets come from a function of the blackboard, evaluated when
the behaviour starts, so one class serves every named move of the task."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import py_trees
from py_trees.common import Access, Status

from hardware.interfaces import HardwareError, MotionStatus

Target = Callable[[py_trees.blackboard.Client, object], np.ndarray | None]  # (board, hal)


class MoveArm(py_trees.behaviour.Behaviour):
    """SUCCESS when the TCP reached the target pose, FAILURE when the motion failed, was
    stopped, or there is no target; the motion is stopped if the behaviour is cancelled."""

    def __init__(self, name: str, target: Target, speed_mps: float | None = None,
                 keys: tuple[str, ...] = (), joints: bool = False,
                 tolerance_m: float = 0.0) -> None:
        super().__init__(name)
        self.target, self.speed, self.joints = target, speed_mps, joints
        # a held load sags an impedance-controlled arm a few millimetres below its target;
        # a motion that stopped that close counts as arrived
        self.tolerance_m = tolerance_m
        self.board = self.attach_blackboard_client(name=name)
        for key in keys:
            self.board.register_key(key=key, access=Access.READ)
        self.hal = None
        self.started = False

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        self.started = False
        goal = self.target(self.board, self.hal)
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



def home(board, hal) -> np.ndarray:
    """Target of the retreat: the arm's home posture (joint space)."""
    return hal.arm.home_joints
