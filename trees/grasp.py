"""The grasp's subtrees of the product's tree: ``ExecuteGrasp`` of ``trees/handover.xml`` (the
plan's grasps tried in rank order, each step of an attempt timed out in sim time), and plan
then execute as one sequence for the grasp bench and the tests."""

from __future__ import annotations

import py_trees

from behaviors.grasp.antipodal import PlannerConfig
from behaviors.grasp.behaviour import PlanGrasp
from behaviors.grasp.naive import NaiveConfig
from trees import PRODUCT_TREE
from trees.document import build, expand, read


def create_execute_grasp_subtree(name: str = "Execute grasp", max_attempts: int | None = None,
                                 state_timeout_s: float | None = None
                                 ) -> py_trees.behaviour.Behaviour:
    """The file's ``ExecuteGrasp`` tree: SUCCESS holding the target (``/grasp/active``),
    FAILURE after the attempts (``/grasp/needs_reperceive``). ``max_attempts`` replaces the
    retry's ``num_attempts``, ``state_timeout_s`` every step's ``Timeout``."""
    tree = expand(read(PRODUCT_TREE), "ExecuteGrasp")
    tree.name = name
    for node, _ in tree.walk():
        if node.tag == "RetryUntilSuccessful" and max_attempts is not None:
            node.ports = {**node.ports, "num_attempts": int(max_attempts)}
        if node.tag == "Timeout" and state_timeout_s is not None:
            node.ports = {**node.ports, "msec": round(state_timeout_s * 1000)}
    return build(tree)


def grasp_subtree(name: str = "Grasp", planner: str = "antipodal",
                  planner_config: PlannerConfig | NaiveConfig | None = None,
                  max_attempts: int | None = None,
                  state_timeout_s: float | None = None) -> py_trees.composites.Sequence:
    """Plan (``PlanGrasp``), then execute (``ExecuteGrasp``), as one sequence (memory: a
    running execution is not re-planned): what the product's tree does before its
    re-perception round."""
    root = py_trees.composites.Sequence(name, memory=True)
    root.add_children([PlanGrasp("Plan grasp", planner, planner_config),
                       create_execute_grasp_subtree(max_attempts=max_attempts,
                                                    state_timeout_s=state_timeout_s)])
    return root


__all__ = ["create_execute_grasp_subtree", "grasp_subtree"]
