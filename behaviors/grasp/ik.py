"""Inverse kinematics of the FR3 for reachability checks: damped least squares on the
Pinocchio model the simulation's controller also uses, with the joint limits enforced.

A pose counts as reachable when the solver converges (1 mm, about 0.6 degrees) with every arm
joint inside its limits less a small margin, so the arm's own controller never has to
drive a joint into its stop to get there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hardware.fr3 import (
    ARM_DOF,
    HOME_Q,
    REACH_M,
    SHOULDER_M,
    TCP_FRAME,
    TCP_OFFSET_M,
    fr3_model,
    self_collision,
)

MAX_SHOULDER_TO_FLANGE_M = REACH_M + 0.045  # beyond this, no iteration is needed


@dataclass(frozen=True)
class IKResult:
    """``q`` (7 arm joints, rad) when ``success``; else the last iterate and ``reason``."""

    success: bool
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    reason: str = ""


class IKSolver:
    """Damped-least-squares IK of the TCP frame. Not thread-safe (one Pinocchio data)."""

    def __init__(self, limit_margin_rad: float = 0.05, damping: float = 1e-3,
                 max_iterations: int = 80, tol_pos_m: float = 1e-3,
                 tol_rot_rad: float = 1e-2, seed: np.ndarray | None = None,
                 min_link_height_m: float = 0.06) -> None:
        self.model = fr3_model()
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(TCP_FRAME)
        lo = np.asarray(self.model.lowerPositionLimit[:ARM_DOF], dtype=float)
        hi = np.asarray(self.model.upperPositionLimit[:ARM_DOF], dtype=float)
        self.lower, self.upper = lo + limit_margin_rad, hi - limit_margin_rad
        self.damping = damping
        self.max_iterations = max_iterations
        self.tol_pos, self.tol_rot = tol_pos_m, tol_rot_rad
        self.seed = np.array(HOME_Q if seed is None else seed, dtype=float)
        self.min_link_height_m = min_link_height_m
        self.eye7 = np.eye(ARM_DOF)
        self.posture_gain = 0.2
        self._q = np.zeros(self.model.nq)
        self._q[ARM_DOF:] = 0.04  # fingers open: they do not move the TCP frame

    def forward(self, q: np.ndarray) -> np.ndarray:
        """TCP pose (4x4) at arm joints ``q``."""
        self._q[:ARM_DOF] = q
        pin.framesForwardKinematics(self.model, self.data, self._q)
        return self.data.oMf[self.frame].homogeneous.copy()

    def solve(self, pose: np.ndarray, q0: np.ndarray | None = None,
              table_z: float | None = 0.0) -> IKResult:
        """Joint angles that put the TCP at ``pose`` (4x4, base frame), starting from ``q0``
        (the home posture by default). With ``table_z``, the wrist joints (4 to 7) must also
        stay ``min_link_height_m`` above the table, which their links' radius needs."""
        pose = np.asarray(pose, dtype=float)
        flange = pose[:3, 3] - TCP_OFFSET_M * pose[:3, 2]
        if np.linalg.norm(flange - SHOULDER_M) > MAX_SHOULDER_TO_FLANGE_M:
            q = self.seed.copy() if q0 is None else np.asarray(q0, float).copy()
            return IKResult(False, q, float("inf"), float("inf"), 0, "beyond the arm's reach")
        target = pin.SE3(pose[:3, :3], pose[:3, 3])
        q = np.clip(self.seed if q0 is None else np.asarray(q0, dtype=float), self.lower,
                    self.upper).copy()
        model, data, frame, qf = self.model, self.data, self.frame, self._q
        eye6 = np.eye(6)
        pos_err = rot_err = float("inf")
        for it in range(1, self.max_iterations + 1):
            qf[:ARM_DOF] = q
            pin.framesForwardKinematics(model, data, qf)
            current_to_target = data.oMf[frame].actInv(target)
            err = pin.log6(current_to_target).vector  # in the TCP frame
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < self.tol_pos and rot_err < self.tol_rot:
                if table_z is not None:
                    low = min(data.oMi[j].translation[2] for j in range(4, ARM_DOF + 1))
                    if low < table_z + self.min_link_height_m:
                        return IKResult(False, q, pos_err, rot_err, it,
                                        "the arm would touch the table")
                return IKResult(True, q, pos_err, rot_err, it)
            jac = pin.computeFrameJacobian(model, data, qf, frame, pin.LOCAL)[:, :ARM_DOF]
            jac = pin.Jlog6(current_to_target.inverse()) @ jac
            # damping grows with the error so far targets do not make the step explode
            lam = self.damping + 0.05 * min(pos_err + 0.2 * rot_err, 1.0)
            jpinv = jac.T @ np.linalg.inv(jac @ jac.T + lam * eye6)
            dq = jpinv @ err
            if pos_err > 0.005 or rot_err > 0.05:
                # on the way, a pull towards the home posture in the null space (as the arm's
                # controller has), so the solution is the posture the arm will really take;
                # the last steps converge without it
                dq += (self.eye7 - jpinv @ jac) @ (self.posture_gain * (self.seed - q))
            step = np.max(np.abs(dq))
            if step > 0.5:
                dq *= 0.5 / step
            q = np.clip(q + dq, self.lower, self.upper)
        at_limit = np.any((q <= self.lower + 1e-6) | (q >= self.upper - 1e-6))
        reason = "a joint limit" if at_limit else "no convergence"
        return IKResult(False, q, pos_err, rot_err, self.max_iterations, reason)

    def reachable(self, pose: np.ndarray, q0: np.ndarray | None = None) -> bool:
        return self.solve(pose, q0).success


@dataclass(frozen=True)
class JointMove:
    """A move planned in joint space: ``q`` when ``ok``, else ``reason``."""

    ok: bool
    q: np.ndarray | None = None
    reason: str = ""


PATH_STEP_RAD = 0.05  # the joint path is checked at least this finely
DIP_M = 0.05  # how far the TCP may dip below the lower of its start and goal on the way


def plan_joint_move(solver: IKSolver, q_now: np.ndarray, pose: np.ndarray,
                    gripper_width_m: float, table_z: float = 0.0) -> JointMove:
    """Joint angles for ``pose`` whose straight joint path from ``q_now`` keeps the arm clear
    of itself (``fr3.self_collision``), its wrist links above the table and the TCP from
    dipping on the way. The IK starts from the current posture and then from home, and the
    first solution whose path is clear wins. A Cartesian move lets the arm's own IK pick the
    posture on the way, and on a large turn of the hand franky-sim's IK (which has no
    posture of its own to return to) folded the wrist into link 5 (110 N on the wrist F/T,
    bench putback seed 6002)."""
    q_now = np.asarray(q_now, dtype=float)
    reasons = []
    for seed in (q_now, np.asarray(HOME_Q)):
        result = solver.solve(pose, q0=seed, table_z=table_z)
        if not result.success:
            reasons.append(result.reason)
            continue
        why = _path_problem(solver, q_now, result.q, gripper_width_m, table_z)
        if why is None:
            return JointMove(True, result.q)
        reasons.append(why)
    return JointMove(False, reason=reasons[0] if reasons[0] == reasons[-1]
                     else f"{reasons[0]}; from home: {reasons[-1]}")


def _path_problem(solver: IKSolver, start: np.ndarray, goal: np.ndarray,
                  gripper_width_m: float, table_z: float) -> str | None:
    lowest = min(solver.forward(start)[2, 3], solver.forward(goal)[2, 3]) - DIP_M
    steps = max(2, int(np.ceil(np.max(np.abs(goal - start)) / PATH_STEP_RAD)))
    for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
        q = start + s * (goal - start)
        pair = self_collision(q, gripper_width_m)
        if pair is not None:
            return f"the arm would touch itself on the way ({pair})"
        tcp_z = solver.forward(q)[2, 3]  # also places the joints below
        wrist_z = min(solver.data.oMi[j].translation[2] for j in range(4, ARM_DOF + 1))
        if wrist_z < table_z + solver.min_link_height_m:
            return "the wrist would come down to the table on the way"
        if tcp_z < lowest:
            return f"the hand would dip to {tcp_z:.2f} m on the way"
    return None
