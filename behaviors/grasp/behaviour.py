"""py_trees behaviours of the grasp stage: plan a grasp, then execute it with verification.

Lifecycle (DESIGN.md): ``__init__`` is cheap (name, blackboard keys); ``setup(hal=...)``
takes the HAL; ``initialise`` starts; ``update`` polls, never blocks and always sets
``feedback_message``; ``terminate(INVALID)`` stops the arm's motion.

Blackboard (absolute keys):

- ``/task/target`` (read): the ``DetectedObject`` to grasp (points, normals, centroid, kind).
- ``/perception/objects`` (read): every detected object; the others' points are obstacles.
- ``/grasp/plan`` (``GraspPlan``): written by ``PlanGrasp``, read by ``ExecuteGrasp``.
- ``/grasp/attempts`` (list[``GraspAttempt``]): every executed attempt and its failure
  reason, appended to across re-plans so the run record logs each one.
- ``/grasp/needs_reperceive`` (bool): True when ``ExecuteGrasp`` gave up after its attempts.
- ``/grasp/active`` (``Grasp`` | None): the grasp that holds the object.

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
from behaviors.grasp.types import EXPECTED_MASS_KG, Grasp, GraspAttempt, GraspPlan
from behaviors.work import BackgroundJob, fails_on_hardware_error, hardware_feedback
from hardware.interfaces import HardwareError, MotionStatus

TARGET_KEY = "/task/target"
OBJECTS_KEY = "/perception/objects"
PLAN_KEY = "/grasp/plan"
ATTEMPTS_KEY = "/grasp/attempts"
REPERCEIVE_KEY = "/grasp/needs_reperceive"
ACTIVE_KEY = "/grasp/active"
GRAVITY = 9.81
PLAN_TIMEOUT_S = 10.0  # a plan that takes longer fails the stage
SLIDE_M = 0.004  # the fingers closing this much further while held: the object is sliding
# how near its goal a motion that the arm reports as not reached may end, per stage (m)
TOLERANCE_M = {"rise": 0.03, "transit": 0.03, "pregrasp": 0.01, "approach": 0.006, "lift": 0.02,
               "lower": 0.02, "backoff": float("inf")}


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


@fails_on_hardware_error
class ExecuteGrasp(py_trees.behaviour.Behaviour):
    """Executes the grasps of ``/grasp/plan`` in rank order until one holds.

    Each attempt: up and over to above the pre-grasp at ``transit_height_m`` (clear of the
    other objects), down to the pre-grasp with the hand opened, settle and tare the F/T sensor, approach along the grasp axis, close
    with ``force_n``, verify the finger width (above zero, below the opening), lift
    ``lift_m`` and verify that the F/T sensor feels the object's weight (the range expected
    for its kind). A failed attempt lowers the object if lifted, opens, backs off along the
    approach and tries the next grasp; after ``max_attempts`` failures (or when the plan runs
    out) FAILURE with ``/grasp/needs_reperceive`` set. SUCCESS leaves the object held at the
    lift pose."""

    def __init__(self, name: str = "Execute grasp", force_n: float = 40.0,
                 max_attempts: int = 3, lift_m: float = 0.10, move_speed_mps: float = 0.4,
                 approach_speed_mps: float = 0.1, lift_speed_mps: float = 0.15,
                 transit_height_m: float = 0.30, settle_s: float = 0.5,
                 weigh_settle_s: float = 0.3, weigh_s: float = 0.3,
                 state_timeout_s: float = 12.0,
                 expected_mass_kg: dict[str, tuple[float, float]] | None = None) -> None:
        super().__init__(name)
        self.force_n, self.max_attempts, self.lift_m = force_n, max_attempts, lift_m
        self.move_speed, self.approach_speed = move_speed_mps, approach_speed_mps
        self.lift_speed, self.transit_height = lift_speed_mps, transit_height_m
        self.settle_s, self.weigh_settle_s, self.weigh_s = settle_s, weigh_settle_s, weigh_s
        self.state_timeout_s = state_timeout_s
        self.masses = {**EXPECTED_MASS_KG, **(expected_mass_kg or {})}
        self.board = self.attach_blackboard_client(name=name)
        self.board.register_key(PLAN_KEY, access=Access.READ)
        self.board.register_key(TARGET_KEY, access=Access.READ)
        for key in (ATTEMPTS_KEY, REPERCEIVE_KEY, ACTIVE_KEY):
            self.board.register_key(key, access=Access.WRITE)
        self.hal = None
        self._reset()

    def _reset(self) -> None:
        self.plan: GraspPlan | None = None
        self.grasp: Grasp | None = None
        self.rank = -1
        self.failures = 0
        self.state = "idle"
        self.state_since = 0.0
        self.attempt_started = 0.0
        self.samples: list[np.ndarray] = []
        self.width: float | None = None
        self.closed_width = 0.0
        self.goal = np.eye(4)
        self.weight: float | None = None
        self.pending_reason = ""
        self.kind: str | None = None
        self.label = "object"
        self.expected = expected_weight_n(None, self.masses)
        self.done: Status | None = None

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    # ------------------------------------------------------------ lifecycle

    def initialise(self) -> None:
        self._reset()
        self.board.set(REPERCEIVE_KEY, False)
        self.board.set(ACTIVE_KEY, None)
        if not self.board.exists(ATTEMPTS_KEY) or self.board.get(ATTEMPTS_KEY) is None:
            self.board.set(ATTEMPTS_KEY, [])
        self.plan = _get(self.board, PLAN_KEY)
        target = _get(self.board, TARGET_KEY)
        self.kind = getattr(target, "kind", None)
        self.label = getattr(target, "label", "object")
        self.expected = expected_weight_n(self.kind, self.masses)
        if self.plan is None or not self.plan.ok:
            why = "no grasp plan" if self.plan is None else self.plan.summary()
            self.feedback_message = f"nothing to execute: {why}"
            self.done = Status.FAILURE
            return
        try:
            self._next_attempt()
        except HardwareError as exc:
            self._fault(exc)

    def update(self) -> Status:
        if self.done is not None:
            return self.done
        try:
            self._step(self.hal.now())
        except HardwareError as exc:
            self._fault(exc)
        return self.done if self.done is not None else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.hal is not None and self.state != "idle":
            try:
                if self.hal.arm.motion_progress().status == MotionStatus.RUNNING:
                    self.hal.arm.stop()
            except HardwareError:
                pass  # the arm is gone; the safety layer reports it
            if self.grasp is not None and self.done is None:
                self._record("interrupted", "cancelled", self.state)
        self.state = "idle"

    # ------------------------------------------------------------ the attempt

    def _enter(self, state: str, message: str) -> None:
        self.state, self.state_since = state, self.hal.now()
        self.feedback_message = f"attempt {self.failures + 1}: {message}"

    def _next_attempt(self) -> None:
        self.rank += 1
        self.grasp = self.plan.grasps[self.rank]
        self.attempt_started = self.hal.now()
        self.width = self.weight = None
        g = self.grasp
        self.hal.gripper.open(g.opening_m, 0.1)
        current = self.hal.arm.ee_pose()
        pre = g.pregrasp
        near = np.linalg.norm(current[:3, 3] - pre[:3, 3]) < 0.02 and \
            np.trace(current[:3, :3].T @ pre[:3, :3]) > 2.99  # within about 6 degrees
        if near or pre[2, 3] >= self.transit_height:
            self._move(pre, self.move_speed)
            self._enter("pregrasp", f"moving to the pre-grasp ({g.describe()})")
        elif current[2, 3] < self.transit_height - 0.02:
            # low among the objects (after a failed attempt): straight up first
            rise = current.copy()
            rise[2, 3] = self.transit_height
            self._move(rise, self.move_speed)
            self._enter("rise", f"rising clear of the objects ({g.describe()})")
        else:
            self._transit()

    def _transit(self) -> None:
        """Above the pre-grasp at the transit height, in the grasp's orientation."""
        transit = self.grasp.pregrasp.copy()
        transit[2, 3] = self.transit_height
        self._move(transit, self.move_speed)
        self._enter("transit", f"moving above the {self.label} ({self.grasp.describe()})")

    def _move(self, pose: np.ndarray, speed: float) -> None:
        self.goal = pose.copy()
        self.hal.arm.move_to_pose(pose, speed)

    def _close_enough(self, progress, tolerance_m: float) -> bool:
        """A motion that ended near its goal (the arm's own tolerance is 4 mm): a waypoint
        missed by a few millimetres is no reason to give up an attempt."""
        if progress.status == MotionStatus.REACHED:
            return True
        if progress.status != MotionStatus.FAILED:
            return False
        err = float(np.linalg.norm(self.hal.arm.ee_pose()[:3, 3] - self.goal[:3, 3]))
        return err < tolerance_m

    def _step(self, now: float) -> None:
        arm, gripper, g = self.hal.arm, self.hal.gripper, self.grasp
        elapsed = now - self.state_since
        if elapsed > self.state_timeout_s:
            self._fail(f"timed out after {elapsed:.0f} s", self.state)
            return
        st = self.state
        if st in ("rise", "transit", "pregrasp", "approach", "lift", "lower", "backoff"):
            progress = arm.motion_progress()
            if st == "lift" and gripper.width() < 0.002:
                self._fail("the object slipped out during the lift", st)
                return
            if progress.status == MotionStatus.RUNNING:
                return
            reached = self._close_enough(progress, TOLERANCE_M[st])
            if st == "rise":
                if not reached:
                    self._fail(f"rise: {progress.message}", st, retreat=False)
                    return
                self._transit()
            elif st == "transit":
                if not reached:
                    self._fail(f"transit: {progress.message}", st, retreat=False)
                    return
                self._move(g.pregrasp, self.move_speed)
                self._enter("pregrasp", f"moving to the pre-grasp ({g.describe()})")
            elif st == "pregrasp":
                if not reached:
                    self._fail(f"pre-grasp: {progress.message}", st, retreat=False)
                elif not gripper.is_moving():
                    self._enter("settle", "settling before taring the F/T sensor")
            elif st == "approach":
                if not reached:
                    self._fail(f"approach: {progress.message}", st)
                    return
                gripper.grasp(g.width_m, 0.05, g.force_n or self.force_n)
                self._enter("close", f"closing with {g.force_n or self.force_n:.0f} N")
            elif st == "lift":
                if not reached:
                    self._fail(f"lift: {progress.message}", st)
                    return
                self.samples = []
                self._enter("weigh", "weighing the load")
            elif st == "lower":
                gripper.open(g.opening_m, 0.1)
                self._enter("release", "opening")
            elif st == "backoff":
                self._after_failure()
        elif st == "settle":
            if elapsed >= self.settle_s:
                self.hal.ft_sensor.tare()
                self._move(g.pose, self.approach_speed)
                self._enter("approach", "approaching along the grasp axis")
            else:
                self.feedback_message = f"attempt {self.failures + 1}: settling"
        elif st == "close":
            if elapsed < 0.1 or (gripper.is_moving() and elapsed < 3.0):
                self.feedback_message = f"attempt {self.failures + 1}: closing, " \
                    f"width {gripper.width() * 1000:.0f} mm"
                return
            self.width = self.closed_width = w = gripper.width()
            if w < 0.002:
                self._fail("the fingers closed on nothing (width 0 mm)", st)
            elif w > g.opening_m - 0.003 or not gripper.is_grasped():
                self._fail(f"no grip: the fingers stopped at {w * 1000:.0f} mm", st)
            else:
                lift = g.pose.copy()
                lift[2, 3] += self.lift_m
                self._move(lift, self.lift_speed)
                self._enter("lift", f"holding at {w * 1000:.0f} mm, lifting "
                            f"{self.lift_m * 100:.0f} cm")
        elif st == "weigh":
            if elapsed < self.weigh_settle_s:
                return
            self.samples.append(np.asarray(self.hal.ft_sensor.wrench().force, dtype=float))
            if elapsed < self.weigh_settle_s + self.weigh_s:
                self.feedback_message = f"attempt {self.failures + 1}: weighing"
                return
            self.weight = float(np.linalg.norm(np.mean(self.samples, axis=0)))
            self.width = gripper.width()
            lo, hi = self.expected
            if self.width < 0.002 or not gripper.is_grasped():
                self._fail("the object slipped out after the lift", st)
            elif self.closed_width - self.width > SLIDE_M:
                self._fail(f"the grip is sliding: the width fell from "
                           f"{self.closed_width * 1000:.0f} to {self.width * 1000:.0f} mm", st)
            elif self.weight < lo:
                self._fail(f"the F/T sensor feels {self.weight:.2f} N, expected "
                           f"{lo:.1f}..{hi:.1f} N: nothing lifted", st)
            elif self.weight > hi:
                self._fail(f"the F/T sensor feels {self.weight:.2f} N, expected "
                           f"{lo:.1f}..{hi:.1f} N: more than the {self.label}", st)
            else:
                self._record("held", "", st)
                self.board.set(ACTIVE_KEY, g)
                self.feedback_message = (f"holding the {self.label}: {self.width * 1000:.0f} mm, "
                                         f"{self.weight:.2f} N (attempt {self.failures + 1})")
                self.state = "held"
                self.done = Status.SUCCESS
        elif st == "release":
            if gripper.is_moving() and elapsed < 2.0:
                return
            back = arm.ee_pose()
            back[:3, 3] -= self.grasp.approach * self.plan_approach_m()
            self._move(back, self.move_speed)
            self._enter("backoff", "backing off")

    def plan_approach_m(self) -> float:
        g = self.grasp
        return float(np.linalg.norm(g.pose[:3, 3] - g.pregrasp[:3, 3])) or 0.10

    # ------------------------------------------------------------ failures

    def _fail(self, reason: str, stage: str, retreat: bool = True) -> None:
        """Record the failed attempt and clear the object before the next one."""
        self._record("failed", reason, stage)
        self.pending_reason = reason
        arm = self.hal.arm
        if arm.motion_progress().status == MotionStatus.RUNNING:
            arm.stop()
        if not retreat:
            self._after_failure()
        elif stage in ("lift", "weigh") and self._still_holding():
            self._move(self.grasp.pose, self.approach_speed)
            self._enter("lower", f"{reason}; putting it back down")
        else:
            self.hal.gripper.open(self.grasp.opening_m, 0.1)
            self._enter("release", f"{reason}; opening")

    def _still_holding(self) -> bool:
        """After a failed lift: does the hand still carry a load worth putting back down (an
        object that already fell must not be pressed on)?"""
        load = float(np.linalg.norm(self.hal.ft_sensor.wrench().force))
        return load > 0.5 * self.expected[0]

    def _after_failure(self) -> None:
        self.failures += 1
        left = len(self.plan.grasps) - self.rank - 1
        if self.failures >= self.max_attempts or left <= 0:
            why = "attempts" if self.failures >= self.max_attempts else "planned grasps"
            self.board.set(REPERCEIVE_KEY, True)
            self.feedback_message = (f"gave up after {self.failures} failed attempts (out of "
                                     f"{why}); last: {self.pending_reason}")
            self.state = "idle"
            self.done = Status.FAILURE
            return
        self._next_attempt()
        self.feedback_message = f"attempt {self.failures + 1} after: {self.pending_reason}"

    def _fault(self, exc: HardwareError) -> None:
        if self.grasp is not None:
            self._record("failed", hardware_feedback(exc), self.state)
        self.feedback_message = hardware_feedback(exc)
        self.state = "idle"
        self.done = Status.FAILURE

    def _record(self, outcome: str, reason: str, stage: str) -> None:
        g = self.grasp
        attempts = list(_get(self.board, ATTEMPTS_KEY) or [])
        attempts.append(GraspAttempt(
            number=len(attempts) + 1, rank=self.rank, target=self.label, family=g.family,
            score=round(g.score, 4), outcome=outcome, reason=reason, stage=stage,
            width_m=None if self.width is None else round(self.width, 5),
            planned_width_m=round(g.width_m, 5),
            weight_n=None if self.weight is None else round(self.weight, 4),
            expected_weight_n=(round(self.expected[0], 3), round(self.expected[1], 3)),
            started_s=round(self.attempt_started, 4), ended_s=round(self.hal.now(), 4)))
        self.board.set(ATTEMPTS_KEY, attempts)


def grasp_subtree(name: str = "Grasp", planner: str = "antipodal",
                  planner_config: PlannerConfig | NaiveConfig | None = None,
                  **execute: object) -> py_trees.composites.Sequence:
    """Plan then execute, as one sequence (memory: a running execution is not re-planned)."""
    root = py_trees.composites.Sequence(name, memory=True)
    root.add_children([PlanGrasp(f"{name}: plan", planner, planner_config),
                       ExecuteGrasp(f"{name}: execute", **execute)])
    return root


__all__ = [
    "ACTIVE_KEY",
    "ATTEMPTS_KEY",
    "OBJECTS_KEY",
    "PLAN_KEY",
    "REPERCEIVE_KEY",
    "TARGET_KEY",
    "ExecuteGrasp",
    "PlanGrasp",
    "expected_weight_n",
    "grasp_subtree",
]
