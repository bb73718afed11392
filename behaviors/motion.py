"""The one behaviour that moves the arm: it starts a motion and watches it (py_trees
``demos/action.py`` style). Its target is one of the named targets in ``TARGETS``, evaluated
when the behaviour starts, so one class serves every named move of the task and a tree file
can say which (``<MoveArm target="above_grasp" dz="0.1"/>``).

The grasp's steps are motions too (``trees/handover.xml``, tree ``ExecuteGrasp``): their
targets are poses of the grasp being tried (``/grasp/candidate``), and with ``stage`` set a
motion reports the attempt's stage, and why it failed or timed out, on ``/grasp/stage`` for
the attempt's record."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import py_trees
from py_trees.common import Access, Status

from behaviors.grasp.behaviour import ACTIVE_KEY as GRASP_KEY  # the Grasp that holds the object
from behaviors.grasp.behaviour import CANDIDATE_KEY, STAGE_KEY  # the Grasp tried; its stage
from behaviors.grasp.ik import IKSolver, JointMove, plan_joint_move
from behaviors.grasp.types import StageReport
from behaviors.task import OBJECTS_KEY, TARGET_KEY
from behaviors.work import BackgroundJob, fails_on_hardware_error, hardware_feedback
from hardware.fr3 import HOME_Q, self_collision
from hardware.interfaces import HardwareError, MotionStatus

CLEAR_M = 0.02  # a TCP at most this far below the transit height is clear of the objects
# after a guarded move touched: ease off to 3 mm above where the TCP stands, at 2 cm/s (an arm
# whose command runs ahead of its position, franky-sim's, pressed on with 70 N once stopped)
EASE_OFF_M, EASE_OFF_MPS = 0.003, 0.02
CARRY_CLEARANCE_M = 0.05  # how far the held object passes above every other object

TARGETS = {  # name: what the arm moves to
    "above_grasp": "the TCP pose of the grasp that holds the object (/grasp/active), "
                   "raised by dz metres",
    "stored": "the TCP pose stored at a blackboard key (pose_key; port pose in a tree file)",
    "home": "the arm's home posture (joint space)",
    "rise": "straight up to height_m from where the TCP is, before a transit; no motion when "
            "no transit is needed or the TCP is clear already (at most 2 cm lower)",
    "transit": "above the pre-grasp of the grasp being tried (/grasp/candidate) at height_m, "
               "in its orientation; no motion when the TCP is near the pre-grasp already or "
               "the pre-grasp is at height_m or higher",
    "pregrasp": "the pre-grasp pose of the grasp being tried (/grasp/candidate)",
    "grasp": "the TCP pose of the grasp being tried (/grasp/candidate), raised by dz metres",
    "backoff": "back from where the TCP is along the approach of the grasp being tried "
               "(/grasp/candidate), by its approach distance",
    "withdraw": "back from where the TCP is along the approach of the grasp that held the "
                "object (/grasp/active), by its approach distance: the open hand leaves the "
                "object it put down the way it came",
    "lift_clear": "straight up to height_m from where the TCP is; no motion when the TCP is "
                  "clear already (at most 2 cm lower)",
    "carry_height": "straight up from where the TCP is to the carrying height: the held "
                    "object (/grasp/active) 5 cm above every other object seen "
                    "(/perception/objects but /task/target), and at least height_m; no motion "
                    "when the TCP is that high already (at most 2 cm lower)",
    "over_spot": "above the spot the held object was taken from (/grasp/active), at the "
                 "carrying height (see carry_height), in the grasp's orientation",
}
CARRY_TARGETS = ("carry_height", "over_spot")
CANDIDATE_TARGETS = ("rise", "transit", "pregrasp", "grasp", "backoff")
HEIGHT_TARGETS = ("rise", "transit", "lift_clear", *CARRY_TARGETS)
DZ_TARGETS = ("above_grasp", "grasp")
STAGE_LABELS = {"pregrasp": "pre-grasp"}  # how a failure reason names its stage


@dataclass(frozen=True)
class NoMotion:
    """A target that needs no motion now, and why (the behaviour succeeds at once)."""

    why: str


def needs_transit(tcp: np.ndarray, pregrasp: np.ndarray, height_m: float) -> bool:
    """Whether the way from ``tcp`` to ``pregrasp`` goes up and over at ``height_m``: not
    when the TCP is near it already (2 cm, about 6 degrees) or it is that high itself."""
    near = np.linalg.norm(tcp[:3, 3] - pregrasp[:3, 3]) < 0.02 and \
        np.trace(tcp[:3, :3].T @ pregrasp[:3, :3]) > 2.99
    return not near and pregrasp[2, 3] < height_m


@fails_on_hardware_error
class MoveArm(py_trees.behaviour.Behaviour):
    """SUCCESS when the TCP reached the target pose (or the target needs no motion), FAILURE
    when the motion failed, was stopped, or there is no target; the motion is stopped if the
    behaviour is cancelled. A stopped motion within ``tolerance_m`` of the target counts as
    arrived unless a contact stopped it.

    With ``touch_n`` the move is guarded: it stops, and counts as arrived, once the wrist F/T's
    force has changed by ``touch_n`` newtons from what it read when the move began (the
    table taking a carried object's weight, the hand touching something). It reads every F/T
    sample since the previous tick, so the stop comes within a tick of the touch; then it
    eases off to just above where the TCP stands, so that nothing keeps pressing."""

    def __init__(self, name: str, target: str, speed_mps: float | None = None,
                 tolerance_m: float = 0.0, dz: float = 0.0, pose_key: str | None = None,
                 height_m: float | None = None, stage: str | None = None,
                 touch_n: float | None = None, joint_space: bool = False) -> None:
        super().__init__(name)
        if target not in TARGETS:
            raise ValueError(f"target must be one of {', '.join(TARGETS)}, not {target!r}")
        if bool(pose_key) != (target == "stored"):
            raise ValueError("pose_key goes with target 'stored', and only with it")
        if dz and target not in DZ_TARGETS:
            raise ValueError(f"dz goes with target {' or '.join(DZ_TARGETS)}, and only with them")
        if (height_m is not None) != (target in HEIGHT_TARGETS):
            raise ValueError(f"height_m goes with target {', '.join(HEIGHT_TARGETS)}, and "
                             "only with them")
        if touch_n is not None and not touch_n > 0:
            raise ValueError(f"touch_n must be a positive force in newtons, not {touch_n!r}")
        if touch_n is not None and target == "home":
            raise ValueError("touch_n guards a Cartesian move, not the joint move home")
        if joint_space and (touch_n is not None or target == "home"):
            raise ValueError("joint_space plans a pose target's move in joint space: not with "
                             "touch_n (a guarded move is Cartesian) or target 'home'")
        self.touch_n = touch_n
        self.ft_start: np.ndarray | None = None  # the F/T force when a guarded move began
        self.ft_seen_s = -np.inf  # the stamp of the newest F/T sample read
        self.touched = ""  # what the guarded move felt; it is easing off
        self.target, self.dz, self.pose_key = target, dz, pose_key
        self.height_m, self.stage = height_m, stage or None
        self.speed, self.joints = speed_mps, target == "home"
        self.joint_space = joint_space
        self._solver: IKSolver | None = None  # made in setup()
        self.planning: BackgroundJob | None = None  # a joint-space plan being made
        # a held load sags an impedance-controlled arm a few millimetres below its target;
        # a motion that stopped that close counts as arrived
        self.tolerance_m = tolerance_m
        self.board = self.attach_blackboard_client(name=name)
        for key in self.reads(target, pose_key):
            self.board.register_key(key=key, access=Access.READ)
        for key in self.writes(self.stage):
            self.board.register_key(key=key, access=Access.WRITE)
        self.hal = None
        self.started = False
        self.skipped = ""

    @staticmethod
    def reads(target: str, pose_key: str | None = None) -> tuple[str, ...]:
        """The blackboard keys a target reads."""
        if target in CANDIDATE_TARGETS:
            return (CANDIDATE_KEY,)
        if target in CARRY_TARGETS:
            return (GRASP_KEY, OBJECTS_KEY, TARGET_KEY)
        return {"above_grasp": (GRASP_KEY,), "withdraw": (GRASP_KEY,),
                "stored": (pose_key,)}.get(target, ())

    @staticmethod
    def writes(stage: str | None) -> tuple[str, ...]:
        """The blackboard keys a motion writes: a grasp stage's report."""
        return (STAGE_KEY,) if stage else ()

    def _value(self, key: str):
        return self.board.get(key) if self.board.exists(key) else None

    def goal(self) -> np.ndarray | NoMotion | None:
        """The target's pose (joint posture for ``home``), ``NoMotion`` when there is nothing
        to do, None when there is no target yet."""
        if self.target == "home":
            return self.hal.arm.home_joints
        if self.target == "stored":
            return self._value(self.pose_key)
        if self.target == "lift_clear":
            return _up_to(self.hal.arm.ee_pose(), self.height_m)
        if self.target in ("above_grasp", "withdraw", *CARRY_TARGETS):
            grasp = self._value(GRASP_KEY)
            if grasp is None:
                return None
            if self.target in CARRY_TARGETS:
                height = carrying_height(grasp, self._value(OBJECTS_KEY) or (),
                                         self._value(TARGET_KEY), self.height_m)
                if self.target == "carry_height":
                    return _up_to(self.hal.arm.ee_pose(), height)
                over = grasp.pose.copy()
                over[2, 3] = height
                return over
            if self.target == "withdraw":
                return _backed_off(self.hal.arm.ee_pose(), grasp)
            return _raised(grasp.pose, self.dz)
        grasp = self._value(CANDIDATE_KEY)
        if grasp is None:
            return None
        if self.target == "pregrasp":
            return grasp.pregrasp.copy()
        if self.target == "grasp":
            return _raised(grasp.pose, self.dz)
        tcp = self.hal.arm.ee_pose()
        if self.target == "backoff":
            return _backed_off(tcp, grasp)
        if not needs_transit(tcp, grasp.pregrasp, self.height_m):
            return NoMotion("the pre-grasp is near" if grasp.pregrasp[2, 3] < self.height_m
                            else f"the pre-grasp is {self.height_m:.2f} m high or more")
        if self.target == "rise":
            return _up_to(tcp, self.height_m)
        over = grasp.pregrasp.copy()  # transit
        over[2, 3] = self.height_m
        return over

    def setup(self, **kwargs) -> None:
        self.hal = kwargs["hal"]
        if self.joint_space:
            self._solver = IKSolver()
            self_collision(np.asarray(HOME_Q))  # builds the collision model now, not mid-task

    def initialise(self) -> None:
        self.started, self.planning = False, None
        self.skipped = self.touched = ""
        try:
            goal = self.goal()
            if isinstance(goal, NoMotion):
                self.skipped = self.feedback_message = f"not needed: {goal.why}"
                return
            if goal is None:
                self._report("no target")
                self.feedback_message = "no target"
                return
            self._report()
            if self.touch_n is not None:
                start = self.hal.ft_sensor.wrench()
                self.ft_start, self.ft_seen_s = start.force.copy(), start.stamp_s
            if self.joints:
                self.hal.arm.move_to_joints(goal, self.speed or 0.5)
            elif self.joint_space:  # planned on the worker; update() sends it
                self.planning = BackgroundJob(plan_joint_move, self._solver,
                                              self.hal.arm.joint_state().position, goal,
                                              self.hal.gripper.width())
                self.feedback_message = "planning the way"
                return
            else:
                self.hal.arm.move_to_pose(goal, self.speed)
            self.started = True
            self.feedback_message = "moving"
        except HardwareError as exc:
            self._report(hardware_feedback(exc), fault=True)
            self.feedback_message = f"cannot start: {exc}"

    def _send_planned(self) -> Status:
        """The joint-space plan is in: send it (RUNNING), or FAILURE with why there is none."""
        job, self.planning = self.planning, None
        try:
            plan = job.result()
        except Exception as exc:  # noqa: BLE001 - the planner's error is the step's failure
            plan = JointMove(False, reason=f"planning failed: {exc}")
        if not plan.ok:
            self._report(plan.reason)
            self.feedback_message = f"no clear way: {plan.reason}"
            return Status.FAILURE
        self.hal.arm.move_to_joints(plan.q, 1.0, max_tcp_mps=self.speed)
        self.started = True
        self.feedback_message = "moving"
        return Status.RUNNING

    def update(self) -> Status:
        if self.skipped:
            return Status.SUCCESS
        if self.planning is not None:
            if self.planning.done():
                return self._send_planned()
            if self.planning.overdue:
                self.planning.cancel()
                self.planning = None
                self._report("planning the way timed out")
                self.feedback_message = "planning the way timed out"
                return Status.FAILURE
            return Status.RUNNING
        if not self.started:
            return Status.FAILURE
        try:
            progress = self.hal.arm.motion_progress()
            speed = self.hal.arm.ee_speed()
        except HardwareError as exc:
            self._report(hardware_feedback(exc), fault=True)
            self.feedback_message = f"arm fault: {exc}"
            return Status.FAILURE
        if self.touched:
            if progress.status == MotionStatus.RUNNING:
                return Status.RUNNING
            self.feedback_message = self.touched
            return Status.SUCCESS
        if progress.status == MotionStatus.RUNNING and self.touch_n is not None:
            try:
                if self._touch():
                    return Status.RUNNING  # easing off
            except HardwareError as exc:
                self._report(hardware_feedback(exc), fault=True)
                self.feedback_message = f"F/T fault: {exc}"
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
        self._report(progress.message)
        return Status.FAILURE

    def _touch(self) -> bool:
        """A guarded move: True once the F/T force changed by ``touch_n`` from its value at
        the start, in any sample since the previous tick. The move then hands over at once to
        easing off to just above where the arm stands (no stop in between: on an FR3 a stop
        holds the last command, pressing, until the next motion can start)."""
        times, forces = self.hal.ft_sensor.history(self.ft_seen_s)
        if not len(times):
            return False
        self.ft_seen_s = float(times[-1])
        change = float(np.max(np.linalg.norm(forces - self.ft_start, axis=1)))
        if change < self.touch_n:
            return False
        here = self.hal.arm.ee_pose()
        self.touched = (f"touched at z = {here[2, 3]:.3f} m: the F/T changed by "
                        f"{change:.1f} N")
        self.feedback_message = self.touched + "; easing off"
        self.hal.arm.move_to_pose(_raised(here, EASE_OFF_M), EASE_OFF_MPS)
        return True

    def terminate(self, new_status: Status) -> None:
        if self.planning is not None:
            self.planning.cancel()
            self.planning = None
        if new_status == Status.INVALID and self.started and self.hal is not None:
            try:
                if self.hal.arm.motion_progress().status == MotionStatus.RUNNING:
                    self.hal.arm.stop()
            except HardwareError:
                pass  # already unreachable; the safety layer reports it
        self.started = False

    def on_timeout(self, after_s: float) -> None:
        """Told by a ``Timeout`` (``trees.document.SimTimeout``) before it stops the motion."""
        self.feedback_message = f"timed out after {after_s:.0f} s"
        if self.stage:
            self.board.set(STAGE_KEY, StageReport(self.stage, self.feedback_message))

    def _report(self, failure: str = "", fault: bool = False) -> None:
        """A grasp stage's report: started (no failure), or why it failed."""
        if not self.stage:
            return
        label = STAGE_LABELS.get(self.stage, self.stage)
        reason = failure if fault or not failure else f"{label}: {failure}"
        self.board.set(STAGE_KEY, StageReport(self.stage, reason, fault))


def carrying_height(grasp, objects, held, at_least_m: float) -> float:
    """The TCP height at which the held object clears every other object on the table by
    ``CARRY_CLEARANCE_M``: it hangs below the TCP by the height it was grasped at (it stood
    on the table), so the TCP goes that much above the tallest of the others."""
    others = [o.height_m for o in objects if held is None or o.id != held.id]
    hang = max(float(grasp.pose[2, 3]), 0.0)
    return max(at_least_m, max(others, default=0.0) + hang + CARRY_CLEARANCE_M)


def _up_to(tcp: np.ndarray, height_m: float) -> np.ndarray | NoMotion:
    if tcp[2, 3] >= height_m - CLEAR_M:
        return NoMotion(f"clear of the objects at {tcp[2, 3]:.2f} m")
    up = tcp.copy()
    up[2, 3] = height_m
    return up


def _backed_off(tcp: np.ndarray, grasp) -> np.ndarray:
    """``tcp`` moved back along ``grasp``'s approach by its approach distance (10 cm if the
    grasp has none)."""
    back = tcp.copy()
    distance = float(np.linalg.norm(grasp.pose[:3, 3] - grasp.pregrasp[:3, 3])) or 0.10
    back[:3, 3] -= grasp.approach * distance
    return back


def _raised(pose: np.ndarray, dz: float) -> np.ndarray:
    raised = pose.copy()
    raised[2, 3] += dz
    return raised
