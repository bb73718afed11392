"""The FR3 arm and hand as a Pinocchio model, built from the same MJCF the simulation runs.

Shared by the simulated arm's controller and by planners that need kinematics (IK for
grasp reachability), so both agree on the robot exactly."""

from __future__ import annotations

import functools
import tempfile

import pinocchio as pin

from hardware.mujoco.scene import HOME_Q, TCP_OFFSET_M, arm_mjcf  # noqa: F401  (re-exported)

TCP_FRAME = "tcp"
ARM_DOF = 7


@functools.lru_cache(maxsize=1)
def fr3_model() -> pin.Model:
    """Nine joints (seven arm joints, two fingers); frames ``tcp`` and ``ft_site``."""
    with tempfile.NamedTemporaryFile("w", suffix=".xml") as f:
        f.write(arm_mjcf())
        f.flush()
        return pin.buildModelFromMJCF(f.name)
