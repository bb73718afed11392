"""The arithmetic of the 1 kHz control law, compiled with numba: at 1 kHz the cost of many
small numpy calls would exceed the physics step itself. Plain functions of arrays; the
model terms (Jacobian, gravity and Coriolis) come from Pinocchio in controller.py."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LIMIT_MARGIN_RAD = 0.1
LIMIT_STIFFNESS = 200.0  # N·m/rad inside the last LIMIT_MARGIN_RAD of a joint's range


@njit(cache=True)
def rotation_log(r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle, rad) of a rotation matrix."""
    cos = min(1.0, max(-1.0, (r[0, 0] + r[1, 1] + r[2, 2] - 1.0) * 0.5))
    angle = math.acos(cos)
    out = np.empty(3)
    out[0] = r[2, 1] - r[1, 2]
    out[1] = r[0, 2] - r[2, 0]
    out[2] = r[1, 0] - r[0, 1]
    if angle < 1e-6:
        out *= 0.5
        return out
    if math.pi - angle < 1e-3:  # near a half turn the skew part vanishes: use r = 2aa^T - I
        k = 0
        for i in range(1, 3):
            if r[i, i] > r[k, k]:
                k = i
        axis = np.empty(3)
        axis[k] = math.sqrt(max(0.0, (r[k, k] + 1.0) * 0.5))
        for i in range(3):
            if i != k:
                axis[i] = (r[k, i] + r[i, k]) / (4.0 * axis[k])
        if axis[0] * out[0] + axis[1] * out[1] + axis[2] * out[2] < 0.0:
            axis = -axis
        return axis * angle
    return out * (angle / (2.0 * math.sin(angle)))


@njit(cache=True)
def _limit_and_saturate(tau, q, nle, lower, upper, tau_limit):
    for i in range(7):
        low = q[i] - (lower[i] + LIMIT_MARGIN_RAD)
        high = q[i] - (upper[i] - LIMIT_MARGIN_RAD)
        if low < 0.0:
            tau[i] -= LIMIT_STIFFNESS * low
        if high > 0.0:
            tau[i] -= LIMIT_STIFFNESS * high
        tau[i] = min(tau_limit[i], max(-tau_limit[i], tau[i] + nle[i]))
    return tau


@njit(cache=True)
def cartesian_impedance(jac, pos, rot, ref_pos, ref_rot, ref_vel, q, dq, nle, projector,
                        home_q, kt, kr, kn, lower, upper, tau_limit):
    """tau = J^T (K e - D (v - v_ref)) + N (posture) + nle, limited and saturated."""
    v = jac @ dq
    err_rot = rotation_log(ref_rot @ np.ascontiguousarray(rot.T))
    dt_ = 2.0 * math.sqrt(kt * 3.0)
    dr = 2.0 * math.sqrt(kr * 0.08)
    wrench = np.empty(6)
    for i in range(3):
        wrench[i] = kt * (ref_pos[i] - pos[i]) + dt_ * (ref_vel[i] - v[i])
        wrench[3 + i] = kr * err_rot[i] - dr * v[3 + i]
    dn = 2.0 * math.sqrt(kn)
    posture = kn * (home_q - q) - dn * dq
    tau = jac.T @ wrench + projector @ posture
    return _limit_and_saturate(tau, q, nle, lower, upper, tau_limit)


@njit(cache=True)
def joint_impedance(q_ref, q, dq, nle, k, lower, upper, tau_limit):
    d = 2.0 * math.sqrt(k * 0.5)
    tau = k * (q_ref - q) - d * dq
    return _limit_and_saturate(tau, q, nle, lower, upper, tau_limit)


@njit(cache=True)
def rotation_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    angle = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    out = np.eye(3)
    if angle < 1e-12:
        return out
    k = w / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return out + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


@njit(cache=True)
def path_reference(start_pos, start_rot, dp, dr, u):
    """Point ``u`` (0..1) of a straight line and a slerp: position and rotation."""
    return start_pos + u * dp, rotation_exp(u * dr) @ start_rot


@njit(cache=True)
def nullspace_projector(jac):
    """I - J^T (J J^T + damping)^-1 J: torques that leave the TCP task alone."""
    jjt = jac @ jac.T + 1e-4 * np.eye(6)
    return np.eye(7) - jac.T @ np.linalg.solve(jjt, jac)
