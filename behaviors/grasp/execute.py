"""The leaves of a grasp's execution: the steps of tree ``ExecuteGrasp`` in
``trees/handover.xml`` other than the arm's motions (``MoveArm``, with targets of the grasp
being tried). The tree tries the plan's grasps in rank order (``RetryUntilSuccessful``), each
motion and wait of an attempt under a sim-time ``Timeout``:

    Check the plan, then up to max_attempts times: Next grasp → rise clear → above the
    pre-grasp → pre-grasp → hand open (a failure so far: note it, try the next grasp) →
    settle and tare → approach → close → check the grip → lift to weigh, keeping the grip →
    weigh → check the weight (a failure here: note it, put the object down if still carried,
    open, back off, try the next grasp); after the last: give up.

Blackboard (absolute keys): ``/grasp/plan`` and ``/task/target`` in; ``/grasp/attempts``
(every attempt, across re-plans), ``/grasp/needs_reperceive`` (gave up after failed attempts)
and ``/grasp/active`` (the grasp that holds the object) out, meaning what they meant for the
one behaviour this tree replaces. Between the steps: ``/grasp/candidate`` (the ``Grasp`` being
tried), ``/grasp/execution`` (``GraspExecution``: the attempt under way, what its steps
measured, the failures so far) and ``/grasp/stage`` (``StageReport``: the attempt's stage and
why it failed, written by each step and by the motions with a ``stage``).

Each step follows the py_trees lifecycle (DESIGN.md); a device's error makes it FAILURE
naming the device, reported as a fault that ends the execution after the attempt is recorded;
cancelling the execution (INVALID from above) stops the arm and records the attempt under way
as ``interrupted``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.grasp.behaviour import (
    ACTIVE_KEY,
    ATTEMPTS_KEY,
    CANDIDATE_KEY,
    EXECUTION_KEY,
    PLAN_KEY,
    REPERCEIVE_KEY,
    SLIDE_M,
    STAGE_KEY,
    TARGET_KEY,
    expected_weight_n,
)
from behaviors.grasp.types import Grasp, GraspAttempt, GraspExecution, StageReport
from behaviors.work import fails_on_hardware_error, hardware_feedback
from hardware.interfaces import HardwareError, MotionStatus

EMPTY_M = 0.002  # fingers closer than this hold nothing


class GraspStep(py_trees.behaviour.Behaviour):
    """A step of a grasp attempt: declares the keys it reads and writes (``READS``,
    ``WRITES``), reports its ``STAGE`` on ``/grasp/stage`` when it starts (``STAGE`` set) and
    why when it fails. Subclasses implement ``start()`` and ``step()``; a ``HardwareError``
    in either is a fault: FAILURE, the device named."""

    STAGE = ""
    READS: tuple[str, ...] = ()
    WRITES: tuple[str, ...] = ()

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.board = self.attach_blackboard_client(name=name)
        for key in self.READS:
            self.board.register_key(key, access=Access.READ)
        for key in self.WRITES:
            self.board.register_key(key, access=Access.WRITE)
        self.hal = None
        self.failed = False
        self.since = 0.0

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]

    def initialise(self) -> None:
        self.failed = False
        self.since = self.hal.now()
        if self.STAGE:
            self.board.set(STAGE_KEY, StageReport(self.STAGE))
        if CANDIDATE_KEY in self.READS and self.candidate is None:
            self.failed = True  # a step run outside an attempt (a tree without Next grasp)
            self.feedback_message = "no grasp being tried"
            return
        try:
            self.start()
        except HardwareError as exc:
            self.fault(exc)

    def update(self) -> Status:
        if self.failed:
            return Status.FAILURE
        try:
            return self.step()
        except HardwareError as exc:
            self.fault(exc)
            return Status.FAILURE

    def start(self) -> None:
        """What the step starts (never blocks)."""

    def step(self) -> Status:
        raise NotImplementedError

    # ------------------------------------------------------------ helpers

    def get(self, key: str):
        return self.board.get(key) if self.board.exists(key) else None

    @property
    def execution(self) -> GraspExecution:
        return self.get(EXECUTION_KEY) or GraspExecution()

    def update_execution(self, **changes) -> GraspExecution:
        execution = dataclasses.replace(self.execution, **changes)
        self.board.set(EXECUTION_KEY, execution)
        return execution

    @property
    def candidate(self) -> Grasp | None:
        return self.get(CANDIDATE_KEY)

    def elapsed(self) -> float:
        return self.hal.now() - self.since

    def fail(self, reason: str) -> Status:
        """FAILURE, the reason reported for the attempt's record."""
        self.board.set(STAGE_KEY, StageReport(self.STAGE, reason))
        self.feedback_message = reason
        self.failed = True
        return Status.FAILURE

    def fault(self, exc: HardwareError) -> None:
        self.feedback_message = hardware_feedback(exc)
        if STAGE_KEY in self.WRITES:
            self.board.set(STAGE_KEY, StageReport(self.STAGE, self.feedback_message, True))
        self.failed = True

    def on_timeout(self, after_s: float) -> None:
        """Told by a ``Timeout`` (``trees.document.SimTimeout``) before it stops the step."""
        self.feedback_message = f"timed out after {after_s:.0f} s"
        if self.STAGE:
            self.board.set(STAGE_KEY, StageReport(self.STAGE, self.feedback_message))

    def record(self, outcome: str, reason: str, stage: str) -> None:
        """Append the attempt under way to ``/grasp/attempts`` and close it."""
        ex, g = self.execution, self.candidate
        attempts = list(self.get(ATTEMPTS_KEY) or [])
        lo, hi = ex.expected_weight_n
        attempts.append(GraspAttempt(
            number=len(attempts) + 1, rank=ex.rank, target=ex.label, family=g.family,
            score=round(g.score, 4), outcome=outcome, reason=reason, stage=stage,
            width_m=None if ex.width_m is None else round(ex.width_m, 5),
            planned_width_m=round(g.width_m, 5),
            weight_n=None if ex.weight_n is None else round(ex.weight_n, 4),
            expected_weight_n=(round(lo, 3), round(hi, 3)),
            started_s=round(ex.started_s, 4), ended_s=round(self.hal.now(), 4)))
        self.board.set(ATTEMPTS_KEY, attempts)
        self.update_execution(open=False)


# ---------------------------------------------------------------- the execution


@fails_on_hardware_error
class CheckPlan(GraspStep):
    """Starts an execution of ``/grasp/plan``: SUCCESS when it has grasps, FAILURE ("nothing
    to execute") otherwise. Clears ``/grasp/active`` and ``/grasp/needs_reperceive``, keeps
    ``/grasp/attempts`` (attempts add up across re-plans)."""

    READS = (PLAN_KEY, TARGET_KEY)
    WRITES = (ATTEMPTS_KEY, REPERCEIVE_KEY, ACTIVE_KEY, EXECUTION_KEY, CANDIDATE_KEY,
              STAGE_KEY)

    def __init__(self, name: str = "Check the plan") -> None:
        super().__init__(name)

    def start(self) -> None:
        self.board.set(REPERCEIVE_KEY, False)
        self.board.set(ACTIVE_KEY, None)
        self.board.set(CANDIDATE_KEY, None)
        self.board.set(STAGE_KEY, None)
        if self.get(ATTEMPTS_KEY) is None:
            self.board.set(ATTEMPTS_KEY, [])
        target = self.get(TARGET_KEY)
        kind = getattr(target, "kind", None)
        self.board.set(EXECUTION_KEY, GraspExecution(
            label=getattr(target, "label", "object"), kind=kind,
            expected_weight_n=expected_weight_n(kind)))

    def step(self) -> Status:
        plan = self.get(PLAN_KEY)
        if plan is None or not plan.ok:
            why = "no grasp plan" if plan is None else plan.summary()
            self.feedback_message = f"nothing to execute: {why}"
            return Status.FAILURE
        self.feedback_message = f"{len(plan.grasps)} grasps for the {self.execution.label}"
        return Status.SUCCESS


@fails_on_hardware_error
class NextGrasp(GraspStep):
    """Takes the plan's next grasp (``/grasp/candidate``), starts its attempt and opens the
    hand to the grasp's opening (without waiting). FAILURE when the plan has no more grasps,
    or a device failed in an earlier attempt. Cancelled while its attempt is under way, it
    stops the arm and records the attempt as ``interrupted``."""

    STAGE = "start"
    READS = (PLAN_KEY,)
    WRITES = (EXECUTION_KEY, CANDIDATE_KEY, STAGE_KEY, ATTEMPTS_KEY)

    def __init__(self, name: str = "Next grasp") -> None:
        super().__init__(name)
        self.outcome = Status.INVALID
        self.opened: tuple[int, float] | None = None  # the attempt this step started

    def initialise(self) -> None:
        ex = self.execution
        plan = self.get(PLAN_KEY)
        self.failed, self.opened = False, None
        if ex.fault:
            self.feedback_message, self.outcome = ex.fault, Status.FAILURE
            return
        if plan is None or ex.rank + 1 >= len(plan.grasps):
            self.update_execution(out_of_grasps=True)
            self.feedback_message, self.outcome = "the plan has no more grasps", Status.FAILURE
            return
        grasp = plan.grasps[ex.rank + 1]
        self.board.set(CANDIDATE_KEY, grasp)
        ex = self.update_execution(rank=ex.rank + 1, started_s=self.hal.now(), open=True,
                                   closed_width_m=None, width_m=None, weight_n=None)
        self.opened = (ex.rank, ex.started_s)
        super().initialise()  # reports the stage, then start()
        if self.failed:  # the hand did not open: the attempt ends here
            self.record("failed", self.feedback_message, self.STAGE)
            self.update_execution(failures=ex.failures + 1, last_reason=self.feedback_message,
                                  fault=self.feedback_message)
            self.outcome = Status.FAILURE
            return
        self.feedback_message = f"attempt {ex.attempt}: {grasp.describe()}"
        self.outcome = Status.SUCCESS

    def start(self) -> None:
        self.hal.gripper.open(self.candidate.opening_m, 0.1)

    def update(self) -> Status:
        return self.outcome

    def terminate(self, new_status: Status) -> None:
        ex = self.execution
        if new_status != Status.INVALID or self.hal is None or not ex.open or \
                self.opened != (ex.rank, ex.started_s):
            return  # no attempt of its own under way (the keys are shared by every execution)
        try:
            if self.hal.arm.motion_progress().status == MotionStatus.RUNNING:
                self.hal.arm.stop()
        except HardwareError:
            pass  # the arm is gone; the safety layer reports it
        report = self.get(STAGE_KEY)
        self.record("interrupted", "cancelled", report.stage if report else self.STAGE)


@fails_on_hardware_error
class GripperStopped(GraspStep):
    """Waits until the fingers stop moving (the hand opened): SUCCESS with the width."""

    STAGE = "pregrasp"
    WRITES = (STAGE_KEY,)

    def __init__(self, name: str = "Hand open") -> None:
        super().__init__(name)

    def step(self) -> Status:
        gripper = self.hal.gripper
        if gripper.is_moving():
            self.feedback_message = f"opening: {gripper.width() * 1000:.0f} mm"
            return Status.RUNNING
        self.feedback_message = f"open at {gripper.width() * 1000:.0f} mm"
        return Status.SUCCESS


@fails_on_hardware_error
class SettleAndTare(GraspStep):
    """Lets the arm settle for ``settle_s``, then tares the wrist F/T sensor (the load felt
    after the lift is then the object's weight)."""

    STAGE = "settle"
    WRITES = (STAGE_KEY,)

    def __init__(self, name: str = "Settle and tare", settle_s: float = 0.5) -> None:
        super().__init__(name)
        self.settle_s = settle_s

    def step(self) -> Status:
        if self.elapsed() < self.settle_s:
            self.feedback_message = "settling"
            return Status.RUNNING
        self.hal.ft_sensor.tare()
        self.feedback_message = f"tared after {self.settle_s:.1f} s"
        return Status.SUCCESS


@fails_on_hardware_error
class CloseGripper(GraspStep):
    """Closes the hand on the grasp being tried with its force (``force_n`` when the grasp
    has none); SUCCESS once the fingers stop (3 s at most), the width noted."""

    STAGE = "close"
    READS = (CANDIDATE_KEY,)
    WRITES = (EXECUTION_KEY, STAGE_KEY)

    def __init__(self, name: str = "Close", force_n: float = 40.0) -> None:
        super().__init__(name)
        self.force_n = force_n

    def start(self) -> None:
        g = self.candidate
        force = g.force_n or self.force_n
        self.hal.gripper.grasp(g.width_m, 0.05, force)
        self.feedback_message = f"closing with {force:.0f} N"

    def step(self) -> Status:
        gripper, elapsed = self.hal.gripper, self.elapsed()
        if elapsed < 0.1 or (gripper.is_moving() and elapsed < 3.0):
            self.feedback_message = f"closing: {gripper.width() * 1000:.0f} mm"
            return Status.RUNNING
        width = gripper.width()
        self.update_execution(closed_width_m=width, width_m=width)
        self.feedback_message = f"closed at {width * 1000:.0f} mm"
        return Status.SUCCESS


@fails_on_hardware_error
class CheckGrip(GraspStep):
    """SUCCESS when the fingers closed on something and grip it: FAILURE when they closed on
    nothing (about 0 mm) or stopped at the opening, or the hand does not hold."""

    STAGE = "close"
    READS = (CANDIDATE_KEY, EXECUTION_KEY)
    WRITES = (STAGE_KEY,)

    def __init__(self, name: str = "Check the grip") -> None:
        super().__init__(name)

    def step(self) -> Status:
        w = self.execution.closed_width_m
        if w is None:
            return self.fail("the hand was not closed")
        if w < EMPTY_M:
            return self.fail("the fingers closed on nothing (width 0 mm)")
        if w > self.candidate.opening_m - 0.003 or not self.hal.gripper.is_grasped():
            return self.fail(f"no grip: the fingers stopped at {w * 1000:.0f} mm")
        self.feedback_message = f"holding at {w * 1000:.0f} mm"
        return Status.SUCCESS


@fails_on_hardware_error
class KeepGrip(GraspStep):
    """RUNNING while the fingers hold something, FAILURE once the object slips out (run
    beside the lift)."""

    STAGE = "lift"
    WRITES = (STAGE_KEY,)

    def __init__(self, name: str = "Keep the grip") -> None:
        super().__init__(name)

    def step(self) -> Status:
        width = self.hal.gripper.width()
        if width < EMPTY_M:
            return self.fail("the object slipped out during the lift")
        self.feedback_message = f"holding at {width * 1000:.0f} mm"
        return Status.RUNNING


@fails_on_hardware_error
class Weigh(GraspStep):
    """Lets the load settle for ``settle_s``, then averages the F/T force for ``weigh_s``:
    the weight (and the finger width) noted for ``Check the weight``."""

    STAGE = "weigh"
    WRITES = (EXECUTION_KEY, STAGE_KEY)

    def __init__(self, name: str = "Weigh", settle_s: float = 0.3, weigh_s: float = 0.3) -> None:
        super().__init__(name)
        self.settle_s, self.weigh_s = settle_s, weigh_s
        self.samples: list[np.ndarray] = []

    def start(self) -> None:
        self.samples = []

    def step(self) -> Status:
        elapsed = self.elapsed()
        if elapsed < self.settle_s:
            self.feedback_message = "settling"
            return Status.RUNNING
        self.samples.append(np.asarray(self.hal.ft_sensor.wrench().force, dtype=float))
        if elapsed < self.settle_s + self.weigh_s:
            self.feedback_message = f"weighing ({len(self.samples)} samples)"
            return Status.RUNNING
        weight = float(np.linalg.norm(np.mean(self.samples, axis=0)))
        self.update_execution(weight_n=weight, width_m=self.hal.gripper.width())
        self.feedback_message = f"{weight:.2f} N"
        return Status.SUCCESS


@fails_on_hardware_error
class CheckWeight(GraspStep):
    """SUCCESS when the hand still grips, no tighter than it closed (else it slides), and the
    load weighed is what the target may weigh: records the attempt ``held`` and writes
    ``/grasp/active``."""

    STAGE = "weigh"
    READS = (CANDIDATE_KEY,)
    WRITES = (EXECUTION_KEY, STAGE_KEY, ATTEMPTS_KEY, ACTIVE_KEY)

    def __init__(self, name: str = "Check the weight") -> None:
        super().__init__(name)

    def step(self) -> Status:
        ex = self.execution
        width, weight, closed = ex.width_m, ex.weight_n, ex.closed_width_m
        if width is None or weight is None or closed is None:
            return self.fail("nothing was weighed")
        lo, hi = ex.expected_weight_n
        if width < EMPTY_M or not self.hal.gripper.is_grasped():
            return self.fail("the object slipped out after the lift")
        if closed - width > SLIDE_M:
            return self.fail(f"the grip is sliding: the width fell from {closed * 1000:.0f} "
                             f"to {width * 1000:.0f} mm")
        if weight < lo:
            return self.fail(f"the F/T sensor feels {weight:.2f} N, expected {lo:.1f}..{hi:.1f} "
                             "N: nothing lifted")
        if weight > hi:
            return self.fail(f"the F/T sensor feels {weight:.2f} N, expected {lo:.1f}..{hi:.1f} "
                             f"N: more than the {ex.label}")
        self.record("held", "", self.STAGE)
        self.board.set(ACTIVE_KEY, self.candidate)
        self.feedback_message = (f"holding the {ex.label}: {width * 1000:.0f} mm, "
                                 f"{weight:.2f} N (attempt {ex.attempt})")
        return Status.SUCCESS


# ---------------------------------------------------------------- after a failed attempt


@fails_on_hardware_error
class NoteFailure(GraspStep):
    """Records the failed attempt (its stage and reason from ``/grasp/stage``) and stops the
    arm if it moves: SUCCESS (the hand may clear away); FAILURE when a device failed (no
    clearing away with a broken device: the execution ends)."""

    READS = (STAGE_KEY, CANDIDATE_KEY)
    WRITES = (EXECUTION_KEY, ATTEMPTS_KEY)

    def __init__(self, name: str = "Note the failure") -> None:
        super().__init__(name)

    def step(self) -> Status:
        report = self.get(STAGE_KEY) or StageReport("start")
        reason = report.reason or f"{report.stage} failed"
        ex = self.execution
        if ex.open:
            self.record("failed", reason, report.stage)
        self.update_execution(failures=ex.failures + 1, last_reason=reason,
                              fault=reason if report.fault else "")
        self.feedback_message = f"attempt {ex.attempt} failed: {reason}"
        if report.fault:
            return Status.FAILURE
        if self.hal.arm.motion_progress().status == MotionStatus.RUNNING:
            self.hal.arm.stop()
        return Status.SUCCESS

    def fault(self, exc: HardwareError) -> None:
        super().fault(exc)  # the arm failed as it was stopped: the execution ends
        self.update_execution(fault=self.feedback_message)


@fails_on_hardware_error
class NothingToPutDown(GraspStep):
    """SUCCESS unless the attempt failed after lifting (lift, weigh) and the hand still
    carries a load (more than half the least the target may weigh): an object that already
    fell must not be pressed on."""

    READS = (STAGE_KEY, EXECUTION_KEY)

    def __init__(self, name: str = "Nothing to put down?") -> None:
        super().__init__(name)

    def step(self) -> Status:
        report = self.get(STAGE_KEY)
        if report is None or report.stage not in ("lift", "weigh"):
            self.feedback_message = "nothing lifted"
            return Status.SUCCESS
        load = float(np.linalg.norm(self.hal.ft_sensor.wrench().force))
        if load > 0.5 * self.execution.expected_weight_n[0]:
            self.feedback_message = f"still carrying {load:.2f} N"
            return Status.FAILURE
        self.feedback_message = f"the hand is empty ({load:.2f} N)"
        return Status.SUCCESS


@fails_on_hardware_error
class OpenForGrasp(GraspStep):
    """Opens the hand to the opening of the grasp being tried; SUCCESS once the fingers stop
    or after ``max_wait_s``."""

    READS = (CANDIDATE_KEY,)

    def __init__(self, name: str = "Open", max_wait_s: float = 2.0) -> None:
        super().__init__(name)
        self.max_wait_s = max_wait_s

    def start(self) -> None:
        self.hal.gripper.open(self.candidate.opening_m, 0.1)
        self.feedback_message = "opening"

    def step(self) -> Status:
        if self.hal.gripper.is_moving() and self.elapsed() < self.max_wait_s:
            return Status.RUNNING
        self.feedback_message = f"open at {self.hal.gripper.width() * 1000:.0f} mm"
        return Status.SUCCESS


@fails_on_hardware_error
class GiveUp(GraspStep):
    """FAILURE, after the attempts: asks for a fresh look (``/grasp/needs_reperceive``) and
    says how many attempts failed and why the last did; a device's failure instead."""

    READS = (EXECUTION_KEY,)
    WRITES = (REPERCEIVE_KEY,)

    def __init__(self, name: str = "Give up") -> None:
        super().__init__(name)

    def step(self) -> Status:
        ex = self.execution
        if ex.fault:
            self.feedback_message = ex.fault
            return Status.FAILURE
        self.board.set(REPERCEIVE_KEY, True)
        why = "planned grasps" if ex.out_of_grasps else "attempts"
        self.feedback_message = (f"gave up after {ex.failures} failed attempts (out of {why}); "
                                 f"last: {ex.last_reason}")
        return Status.FAILURE


__all__ = [
    "CheckGrip",
    "CheckPlan",
    "CheckWeight",
    "CloseGripper",
    "GiveUp",
    "GraspStep",
    "GripperStopped",
    "KeepGrip",
    "NextGrasp",
    "NoteFailure",
    "NothingToPutDown",
    "OpenForGrasp",
    "SettleAndTare",
    "Weigh",
]
