"""The product's tree: perceive → listen → resolve (clarify) → confirm → grasp → carry →
hand over (or put back) → retreat home → report, under an eternal safety guard.

    Pick and hand over            Sequence, memory=False: the guard runs first on every tick
    ├── Safety                    emergency stop, contact force, speed and separation
    └── Task or explain           Selector, memory=True
        ├── Task                  Sequence, memory=True
        │   ├── Perceive
        │   ├── Dialogue          listen, understand, clarify, confirm
        │   ├── Grasp             plan, execute; on failure re-perceive and plan again
        │   ├── Carry             compute the handover pose, move there
        │   ├── Hand over or put back
        │   ├── Retreat home
        │   └── Report
        └── Explain and recover   say why, put down anything still held, go home, FAILURE
"""

from __future__ import annotations

import py_trees
from py_trees.common import Access, Status

from behaviors.dialogue.behaviours import Say
from behaviors.grasp.behaviour import ExecuteGrasp, PlanGrasp
from behaviors.handover.behaviour import ComputeHandoverPose, HandOver, OpenGripper
from behaviors.motion import MoveArm, home
from behaviors.perception.behaviour import Perceive
from behaviors.safety.behaviour import create_safety_guard
from trees.dialogue import create_dialogue_subtree

GRASP_KEY = "/grasp/active"  # the Grasp that holds the object
CARRY_SPEED_MPS = 0.5  # the safety guard lowers it near the person
PLACE_SPEED_MPS = 0.15
LIFT_M = 0.10
HOLDING_TOLERANCE_M = 0.015  # how close a move with the object in hand must end

REPORTS = {
    "delivered": "There you are. Enjoy!",
    "not_taken": "You didn't take it, so I put it back on the table.",
}


class CommitTarget(py_trees.behaviour.Behaviour):
    """The confirmed object becomes the task's target (``/task/target``, a DetectedObject)."""

    def __init__(self, name: str = "Commit target") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key("/dialogue/target", access=Access.READ)
        self.board.register_key("/task/target", access=Access.WRITE)

    def update(self) -> Status:
        target = self.board.get("/dialogue/target") if self.board.exists(
            "/dialogue/target") else None
        if target is None or target.obj is None:
            self.feedback_message = "nothing was confirmed"
            return Status.FAILURE
        self.board.set("/task/target", target.obj)
        self.feedback_message = f"target: {target.obj.label}"
        return Status.SUCCESS


def _above_grasp(dz: float):
    """A target: the TCP pose of the grasp that holds the object, raised by ``dz`` metres."""
    def target(board, hal):
        grasp = board.get(GRASP_KEY) if board.exists(GRASP_KEY) else None
        if grasp is None:
            return None
        pose = grasp.pose.copy()
        pose[2, 3] += dz
        return pose
    return target


def _stored(key: str):
    def target(board, hal):
        return board.get(key) if board.exists(key) else None
    return target


def create_put_back(name: str = "Put back") -> py_trees.composites.Sequence:
    """Set the held object down where it was grasped, let go, lift away."""
    seq = py_trees.composites.Sequence(name, memory=True)
    keys = (GRASP_KEY,)
    seq.add_children([
        MoveArm("Above the spot", _above_grasp(LIFT_M), keys=keys,
                tolerance_m=HOLDING_TOLERANCE_M),
        MoveArm("Set down", _above_grasp(0.005), PLACE_SPEED_MPS, keys=keys,
                tolerance_m=HOLDING_TOLERANCE_M),
        OpenGripper("Let go"),
        MoveArm("Lift away", _above_grasp(LIFT_M), keys=keys, tolerance_m=HOLDING_TOLERANCE_M),
    ])
    return seq


def create_grasp_subtree() -> py_trees.behaviour.Behaviour:
    """Plan and execute; if every grasp of the plan failed, look again and re-plan once."""
    first = py_trees.composites.Sequence("Plan and grasp", memory=True)
    first.add_children([PlanGrasp("Plan grasp"), ExecuteGrasp("Execute grasp")])
    again = py_trees.composites.Sequence("Re-perceive and grasp", memory=True)
    again.add_children([Perceive("Look again"), RelocateTarget(), PlanGrasp("Re-plan grasp"),
                        ExecuteGrasp("Execute grasp again")])
    grasp = py_trees.composites.Selector("Grasp", memory=True)
    grasp.add_children([first, again])
    return grasp


class RelocateTarget(py_trees.behaviour.Behaviour):
    """After looking again: the target is the fresh detection of the same kind and colour
    nearest to where it was (a failed grasp may have pushed it)."""

    def __init__(self, name: str = "Find the target again") -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key("/perception/objects", access=Access.READ)
        self.board.register_key("/task/target", access=Access.WRITE)

    def update(self) -> Status:
        import numpy as np

        old = self.board.get("/task/target")
        same = [o for o in self.board.get("/perception/objects")
                if o.kind == old.kind and o.color == old.color]
        if not same:
            self.feedback_message = f"the {old.label} is gone"
            return Status.FAILURE
        new = min(same, key=lambda o: float(np.linalg.norm(o.centroid - old.centroid)))
        self.board.set("/task/target", new)
        self.feedback_message = f"the {new.label} is at ({new.centroid[0]:.2f}, " \
                                f"{new.centroid[1]:.2f})"
        return Status.SUCCESS


def _explanation(board) -> str:
    """What went wrong, in a sentence (the dialogue already spoke for declined/not found)."""
    outcome = board.get("/task/outcome") if board.exists("/task/outcome") else None
    if outcome in ("declined", "not_found"):
        return ""
    if outcome == "not_taken":
        return "You didn't take it, so I am putting it back on the table."
    attempts = board.get("/grasp/attempts") if board.exists("/grasp/attempts") else None
    if attempts and attempts[-1].outcome == "failed":
        return f"Sorry, I could not pick it up: {attempts[-1].reason}."
    return "Sorry, something went wrong and I had to give up."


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


def create_recovery() -> py_trees.behaviour.Behaviour:
    """Explain aloud, put down what is held, go home, and still report FAILURE."""
    put_down = py_trees.composites.Sequence("Put down what is held", memory=True)
    put_down.add_children([HoldingSomething(), create_put_back("Put it back")])
    optional = py_trees.composites.Selector("Put down if holding", memory=True)
    optional.add_children([put_down, py_trees.behaviours.Success("Hands empty")])
    seq = py_trees.composites.Sequence("Explain and recover", memory=True)
    explain = Say("Explain", make_text=_explanation)
    explain.bb.register_key("/grasp/attempts", access=Access.READ)
    seq.add_children([explain, optional, MoveArm("Home", home, joints=True),
                      py_trees.behaviours.Failure("Task failed")])
    return seq


def create_pick_and_handover_tree() -> py_trees.behaviour.Behaviour:
    task = py_trees.composites.Sequence("Task", memory=True)
    carry = py_trees.composites.Sequence("Carry", memory=True)
    carry.add_children([
        MoveArm("Lift", _above_grasp(LIFT_M), keys=(GRASP_KEY,),
                tolerance_m=HOLDING_TOLERANCE_M),
        ComputeHandoverPose(),
        MoveArm("Carry to the person", _stored("/handover/pose"), CARRY_SPEED_MPS,
                keys=("/handover/pose",), tolerance_m=HOLDING_TOLERANCE_M),
    ])
    give = py_trees.composites.Selector("Hand over or put back", memory=True)
    give.add_children([HandOver(), create_put_back()])
    report = Say("Report", make_text=lambda bb: REPORTS.get(
        bb.get("/task/outcome") if bb.exists("/task/outcome") else None, REPORTS["delivered"]))
    task.add_children([
        Perceive("Perceive the table"),
        create_dialogue_subtree(),
        CommitTarget(),
        create_grasp_subtree(),
        carry,
        give,
        MoveArm("Retreat home", home, joints=True),
        report,
    ])
    body = py_trees.composites.Selector("Task or explain", memory=True)
    body.add_children([task, create_recovery()])
    root = py_trees.composites.Sequence("Pick and hand over", memory=False)
    root.add_children([create_safety_guard(), body])
    return root
