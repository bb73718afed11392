"""Grasp stage: plan antipodal grasps on an object's point cloud and execute them with
verification.

``antipodal.plan_grasps`` (the planner), ``naive.plan_grasps_naive`` (the textbook baseline),
``ik.IKSolver`` (FR3 reachability) and ``types`` are plain numpy/scipy/Pinocchio modules;
``behaviour`` holds the py_trees behaviour ``PlanGrasp`` and ``execute`` the steps of the
execution, tree ``ExecuteGrasp`` of ``trees/handover.xml`` (``trees.grasp`` builds it).
"""

from __future__ import annotations

from behaviors.grasp.antipodal import HandGeometry, PlannerConfig, plan_grasps
from behaviors.grasp.ik import IKResult, IKSolver
from behaviors.grasp.naive import NaiveConfig, plan_grasps_naive
from behaviors.grasp.types import (
    EXPECTED_MASS_KG,
    FAMILIES,
    Grasp,
    GraspAttempt,
    GraspExecution,
    GraspPlan,
    StageReport,
)

__all__ = [
           "EXPECTED_MASS_KG",
           "FAMILIES",
           "Grasp",
           "GraspAttempt",
           "GraspExecution",
           "GraspPlan",
           "HandGeometry",
           "IKResult",
           "IKSolver",
           "NaiveConfig",
           "PlannerConfig",
           "StageReport",
           "plan_grasps",
           "plan_grasps_naive",
]
