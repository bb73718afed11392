"""The arm's 1 kHz controller: Cartesian impedance (operational space) control with gravity
and Coriolis compensation from Pinocchio, built from the same MJCF MuJoCo simulates.

Motions are paths with a scalar progress ``s`` whose rate is limited by the TCP speed limit
at every control step, so a lowered limit slows a running motion at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hardware.fr3 import TCP_FRAME, TORQUE_LIMITS_NM, fr3_model, joint_path_tcp_speed
from hardware.interfaces import MotionStatus
from hardware.mujoco.control_law import (
    cartesian_impedance,
    joint_impedance,
    nullspace_projector,
    path_reference,
)

ACCEL_MPS2 = 1.5  # path acceleration (m/s^2): gentle enough to carry a cup
ROT_RADIUS_M = 0.15  # converts rotation to an equivalent path length
REACHED_POS_M = 0.004
REACHED_ROT_RAD = 0.03
REACHED_SPEED_MPS = 0.02


@dataclass
class ControlGains:
    translational: float = 2000.0  # N/m
    rotational: float = 120.0  # N·m/rad
    nullspace: float = 8.0  # N·m/rad towards the home posture
    joint: float = 300.0  # N·m/rad for joint-space motions


def pose_error(target: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation-vector (rad) errors of ``target`` relative to ``current``,
    both in the base frame."""
    dp = target[:3, 3] - current[:3, 3]
    dr = pin.log3(target[:3, :3] @ current[:3, :3].T)
    return dp, dr


class CartesianPath:
    """A straight line and a slerp from ``start`` to ``goal`` (4x4 poses)."""

    def __init__(self, start: np.ndarray, goal: np.ndarray) -> None:
        self.start, self.goal = start.copy(), goal.copy()
        self.dp, dr = pose_error(goal, start)
        self.dr = dr
        self.length = max(float(np.linalg.norm(self.dp)), float(np.linalg.norm(dr)) * ROT_RADIUS_M)
        self.s = 0.0
        self.s_dot = 0.0
        self._start_pos = np.ascontiguousarray(start[:3, 3])
        self._start_rot = np.ascontiguousarray(start[:3, :3])

    def advance(self, dt: float, v_max: float) -> None:
        remaining = self.length - self.s
        v_stop = math.sqrt(2.0 * ACCEL_MPS2 * max(remaining, 0.0))
        target = min(v_max, v_stop)
        if target > self.s_dot:
            self.s_dot = min(target, self.s_dot + ACCEL_MPS2 * dt)
        else:  # brake at up to twice the path acceleration when the limit drops
            self.s_dot = max(target, self.s_dot - 2 * ACCEL_MPS2 * dt)
        self.s = min(self.length, self.s + self.s_dot * dt)
        if self.length - self.s < 1e-6:
            self.s, self.s_dot = self.length, 0.0

    @property
    def done(self) -> bool:
        return self.s >= self.length

    def reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, rotation and linear velocity."""
        if self.length == 0:
            return self.goal[:3, 3], self.goal[:3, :3], np.zeros(3)
        pos, rot = path_reference(self._start_pos, self._start_rot, self.dp, self.dr,
                                  self.s / self.length)
        return pos, rot, self.dp * (self.s_dot / self.length)


class JointPath:
    """A linear interpolation in joint space with a speed scaled to the joint limits, run
    slower where needed to keep the TCP within a speed cap."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, speed_rad_s: float) -> None:
        self.start, self.goal = start.copy(), goal.copy()
        span = float(np.max(np.abs(goal - start)))
        self.duration = max(span / max(speed_rad_s, 1e-3), 0.05) * 1.5
        self.t = 0.0
        # the TCP's top speed at full rate: the smooth step's rate peaks at 1.5 / duration
        self.peak_tcp_mps = joint_path_tcp_speed(start, goal) * 1.5 / self.duration

    def advance(self, dt: float, max_tcp_mps: float) -> None:
        """Move along the path for ``dt`` seconds, no faster than ``max_tcp_mps`` at the TCP."""
        scale = min(1.0, max_tcp_mps / self.peak_tcp_mps) if self.peak_tcp_mps > 0 else 1.0
        self.t = min(self.duration, self.t + dt * scale)

    @property
    def done(self) -> bool:
        return self.t >= self.duration

    def reference(self) -> np.ndarray:
        u = self.t / self.duration
        u = u * u * (3 - 2 * u)  # smooth start and stop
        return self.start + u * (self.goal - self.start)


class ArmController:
    """Torques for the seven arm joints from the state MuJoCo measures."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, home_q: np.ndarray,
                 gains: ControlGains | None = None) -> None:
        self.model = fr3_model()
        self.data = self.model.createData()
        self.tcp = self.model.getFrameId(TCP_FRAME)
        self.lower, self.upper = lower, upper
        self.home_q = home_q.copy()
        self.gains = gains or ControlGains()
        self.tau_limit = np.array(TORQUE_LIMITS_NM)
        self.q9 = np.zeros(self.model.nq)
        self.v9 = np.zeros(self.model.nv)
        # filled by update_kinematics()
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self._projector = np.eye(7)
        self._steps_since_projector = 5
        self.jac = np.zeros((6, 7))
        self.nle = np.zeros(7)

    def update_kinematics(self, q9: np.ndarray, v9: np.ndarray) -> None:
        self.q9, self.v9 = q9, v9
        jac = pin.computeFrameJacobian(self.model, self.data, q9, self.tcp, pin.LOCAL_WORLD_ALIGNED)
        self.jac = np.ascontiguousarray(jac[:, :7])
        placement = self.data.oMf[self.tcp]
        self.position = placement.translation
        self.rotation = placement.rotation
        self.nle = pin.nonLinearEffects(self.model, self.data, q9, v9)[:7]
        self._steps_since_projector += 1

    @property
    def tcp_velocity(self) -> np.ndarray:
        """Linear and angular TCP velocity (m/s, rad/s) in the base frame."""
        return self.jac @ self.v9[:7]

    @property
    def pose(self) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = self.rotation, self.position
        return pose

    def cartesian_torque(self, ref_pos: np.ndarray, ref_rot: np.ndarray, ref_vel: np.ndarray,
                         stiffness: tuple[float, float]) -> np.ndarray:
        # posture task in the nullspace of the TCP task; the projector changes slowly with q,
        # so it is refreshed every few steps to keep the 1 kHz loop cheap
        if self._steps_since_projector >= 5:
            self._projector = nullspace_projector(self.jac)
            self._steps_since_projector = 0
        return cartesian_impedance(
            self.jac, self.position, self.rotation, ref_pos, ref_rot, ref_vel, self.q9[:7],
            self.v9[:7], self.nle, self._projector, self.home_q, stiffness[0], stiffness[1],
            self.gains.nullspace, self.lower, self.upper, self.tau_limit)

    def joint_torque(self, q_ref: np.ndarray) -> np.ndarray:
        return joint_impedance(q_ref, self.q9[:7], self.v9[:7], self.nle, self.gains.joint,
                               self.lower, self.upper, self.tau_limit)


@dataclass
class MotionState:
    status: MotionStatus = MotionStatus.IDLE
    message: str = ""
    position_error_m: float = 0.0
    orientation_error_rad: float = 0.0
