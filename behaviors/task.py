"""Behaviours of the task itself, between the stages: the confirmed object becomes the target,
the target is found again after a fresh look, and whether the hand holds something."""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.work import fails_on_hardware_error

CONFIRMED_KEY = "/dialogue/target"
TARGET_KEY = "/task/target"
OBJECTS_KEY = "/perception/objects"


class CommitTarget(py_trees.behaviour.Behaviour):
    """The confirmed object becomes the task's target (``/task/target``, a DetectedObject)."""

    def __init__(self, name: str = "Commit target") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key(CONFIRMED_KEY, access=Access.READ)
        self.board.register_key(TARGET_KEY, access=Access.WRITE)

    def update(self) -> Status:
        target = self.board.get(CONFIRMED_KEY) if self.board.exists(CONFIRMED_KEY) else None
        if target is None or target.obj is None:
            self.feedback_message = "nothing was confirmed"
            return Status.FAILURE
        self.board.set(TARGET_KEY, target.obj)
        self.feedback_message = f"target: {target.obj.label}"
        return Status.SUCCESS


class RelocateTarget(py_trees.behaviour.Behaviour):
    """After looking again: the target is the fresh detection of the same kind and colour
    nearest to where it was (a failed grasp may have pushed it)."""

    def __init__(self, name: str = "Find the target again") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key(OBJECTS_KEY, access=Access.READ)
        self.board.register_key(TARGET_KEY, access=Access.WRITE)

    def update(self) -> Status:
        old = self.board.get(TARGET_KEY) if self.board.exists(TARGET_KEY) else None
        if old is None:
            self.feedback_message = "no target to find again"
            return Status.FAILURE
        objects = self.board.get(OBJECTS_KEY) if self.board.exists(OBJECTS_KEY) else None
        same = [o for o in objects or [] if o.kind == old.kind and o.color == old.color]
        if not same:
            self.feedback_message = f"the {old.label} is gone"
            return Status.FAILURE
        new = min(same, key=lambda o: float(np.linalg.norm(o.centroid - old.centroid)))
        self.board.set(TARGET_KEY, new)
        self.feedback_message = f"the {new.label} is at ({new.centroid[0]:.2f}, " \
                                f"{new.centroid[1]:.2f})"
        return Status.SUCCESS


@fails_on_hardware_error
class HoldingSomething(py_trees.behaviour.Behaviour):
    """SUCCESS when the gripper holds an object (so recovery must put it down)."""

    def __init__(self, name: str = "Holding something?") -> None:
        super().__init__(name)
        self.hal = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def update(self) -> Status:
        held = self.hal.gripper.is_grasped()
        self.feedback_message = "yes" if held else "no"
        return Status.SUCCESS if held else Status.FAILURE
