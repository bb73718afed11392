"""py_trees behaviours of the grasp stage: ``PlanGrasp`` plans; the execution is the tree
``ExecuteGrasp`` of ``trees/handover.xml``, small steps (``behaviors.grasp.execute``) and the
arm's motions (``behaviors.motion.MoveArm``) under py_trees' decorators for the retries and
the time-outs.

Lifecycle (DESIGN.md): ``__init__`` is cheap (name, blackboard keys); ``setup(hal=...)``
takes the HAL; ``initialise`` starts; ``update`` polls, never blocks and always sets
``feedback_message``; ``terminate(INVALID)`` cancels.

Blackboard (absolute keys):

- ``/task/target`` (read): the ``DetectedObject`` to grasp (points, normals, centroid, kind).
- ``/perception/objects`` (read): every detected object; the others' points are obstacles.
- ``/grasp/plan`` (``GraspPlan``): written by ``PlanGrasp``, read by the execution.
- ``/grasp/attempts`` (list[``GraspAttempt``]): every executed attempt and its failure
  reason, appended to across re-plans so the run record logs each one.
- ``/grasp/needs_reperceive`` (bool): True when the execution gave up after its attempts.
- ``/grasp/active`` (``Grasp`` | None): the grasp that holds the object.
- ``/grasp/candidate`` (``Grasp``), ``/grasp/execution`` (``GraspExecution``),
  ``/grasp/stage`` (``StageReport``): what the execution's steps share: the grasp being
  tried; the attempt under way and what its steps measured; its stage and why it failed.

Planning (tens of milliseconds for the antipodal planner) runs as a background job on the
shared worker thread (``behaviors.work``); in lockstep the tick runner waits for it before sim
time moves on, so a run is the same for a seed. Hardware errors end a behaviour in FAILURE
(``fails_on_hardware_error``), never escaping ``tick()``.
"""

from __future__ import annotations

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.grasp.antipodal import PlannerConfig, completed_points, plan_grasps
from behaviors.grasp.naive import NaiveConfig, plan_grasps_naive
from behaviors.grasp.types import EXPECTED_MASS_KG, GraspPlan
from behaviors.work import BackgroundJob, fails_on_hardware_error
from hardware.interfaces import HardwareError

TARGET_KEY = "/task/target"
OBJECTS_KEY = "/perception/objects"
PLAN_KEY = "/grasp/plan"
ATTEMPTS_KEY = "/grasp/attempts"
REPERCEIVE_KEY = "/grasp/needs_reperceive"
ACTIVE_KEY = "/grasp/active"
CANDIDATE_KEY = "/grasp/candidate"
EXECUTION_KEY = "/grasp/execution"
STAGE_KEY = "/grasp/stage"
GRAVITY = 9.81
PLAN_TIMEOUT_S = 10.0  # a plan that takes longer fails the stage
SLIDE_M = 0.004  # the fingers closing this much further while held: the object is sliding
# how near its goal a motion that the arm reports as not reached may end, per stage (m): the
# tolerance_m of the ExecuteGrasp tree's motions; clearing away goes on wherever the arm ends
TOLERANCE_M = {"rise": 0.03, "transit": 0.03, "pregrasp": 0.01, "approach": 0.006, "lift": 0.02,
               "lower": 1.0, "backoff": 1.0}


def _get(board: py_trees.blackboard.Client, key: str):
    return board.get(key) if board.exists(key) else None


@fails_on_hardware_error
class PlanGrasp(py_trees.behaviour.Behaviour):
    """Plans grasps of ``/task/target`` among the other objects and writes ``/grasp/plan``.
    The planner runs as a background job (``behaviors.work``) that ``update()`` polls: RUNNING
    while it plans, SUCCESS with at least one grasp, FAILURE (the plan's reason as feedback)
    otherwise or when no plan comes within ``timeout_s``."""

    def __init__(self, name: str = "Plan grasp", planner: str = "antipodal",
                 config: PlannerConfig | NaiveConfig | None = None, table_z: float = 0.0,
                 timeout_s: float = PLAN_TIMEOUT_S) -> None:
        super().__init__(name)
        if planner not in ("antipodal", "naive"):
            raise ValueError(f"planner must be 'antipodal' or 'naive', not {planner!r}")
        self.planner, self.config, self.table_z = planner, config, table_z
        self.timeout_s = timeout_s
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key(TARGET_KEY, access=Access.READ)
        self.board.register_key(OBJECTS_KEY, access=Access.READ)
        self.board.register_key(PLAN_KEY, access=Access.WRITE)
        self.hal = None
        self.plan: GraspPlan | None = None
        self._job: BackgroundJob | None = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs.get("hal")

    def initialise(self) -> None:
        self.plan = None
        self._abandon()
        target = _get(self.board, TARGET_KEY)
        if target is None:
            self.feedback_message = "no target object to grasp"
            return
        objects = list(_get(self.board, OBJECTS_KEY) or [])
        viewpoint = self._viewpoint() if self.planner == "naive" else None
        self._job = BackgroundJob(self._plan_among, target, objects, viewpoint,
                                  timeout_s=self.timeout_s)
        self.feedback_message = "planning"

    def update(self) -> Status:
        if self.plan is None:
            job = self._job
            if job is None:
                self.feedback_message = "no target object to grasp"
                return Status.FAILURE
            if not job.done():
                if job.waited_s > self.timeout_s:
                    self._abandon()
                    self.feedback_message = f"no grasp plan within {self.timeout_s:.1f} s"
                    return Status.FAILURE
                self.feedback_message = f"planning ({job.waited_s * 1000:.0f} ms)"
                return Status.RUNNING
            self._job = None
            try:
                self.plan = job.result()
            except Exception as exc:  # noqa: BLE001 - a planner bug fails the stage, not the tree
                self.feedback_message = f"planning failed: {type(exc).__name__}: {exc}"
                return Status.FAILURE
            self.board.set(PLAN_KEY, self.plan)
        self.feedback_message = f"{getattr(self.board.get(TARGET_KEY), 'label', 'object')}: " \
            f"{self.plan.summary()}"
        return Status.SUCCESS if self.plan.ok else Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self._abandon()

    def _abandon(self) -> None:
        if self._job is not None:
            self._job.cancel()
            self._job = None

    def _viewpoint(self) -> np.ndarray | None:
        """The table camera's position (the naive planner orients normals towards it)."""
        if self.hal is None:
            return None
        try:
            return np.asarray(self.hal.camera.pose())[:3, 3]
        except HardwareError:
            return None  # the normals then face away from the centroid

    def _plan_among(self, target, objects: list, viewpoint: np.ndarray | None) -> GraspPlan:
        """The worker's part: the neighbours, their unseen backs completed like the target's,
        are the obstacles."""
        others = [completed_points(o.points, o.normals, o.centroid) for o in objects
                  if o is not target and getattr(o, "id", None) != target.id]
        scene = np.vstack(others) if others else np.zeros((0, 3))
        return self._plan(target, scene, viewpoint)

    def _plan(self, target, scene: np.ndarray, viewpoint: np.ndarray | None) -> GraspPlan:
        if self.planner == "naive":
            cfg = self.config if isinstance(self.config, NaiveConfig) else NaiveConfig()
            return plan_grasps_naive(target.points, scene, self.table_z, viewpoint, cfg)
        cfg = self.config if isinstance(self.config, PlannerConfig) else PlannerConfig()
        return plan_grasps(target.points, target.normals, scene, self.table_z,
                           center=np.asarray(target.centroid, dtype=float), config=cfg)


def expected_weight_n(kind: str | None,
                      masses: dict[str, tuple[float, float]] = EXPECTED_MASS_KG
                      ) -> tuple[float, float]:
    lo, hi = masses.get(kind or "unknown", masses["unknown"])
    return lo * GRAVITY, hi * GRAVITY


__all__ = [
    "ACTIVE_KEY",
    "ATTEMPTS_KEY",
    "CANDIDATE_KEY",
    "EXECUTION_KEY",
    "OBJECTS_KEY",
    "PLAN_KEY",
    "REPERCEIVE_KEY",
    "SLIDE_M",
    "STAGE_KEY",
    "TARGET_KEY",
    "TOLERANCE_M",
    "PlanGrasp",
    "expected_weight_n",
]
