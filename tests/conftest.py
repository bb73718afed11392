"""Shared fixtures: HALs built from the real profiles, stepped in lockstep sim time."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def wait_until(hal, predicate, timeout_s: float, step_s: float = 0.01) -> bool:
    """Advance sim time until ``predicate()`` holds or ``timeout_s`` of sim time passed."""
    t0 = hal.now()
    while hal.now() - t0 < timeout_s:
        if predicate():
            return True
        hal.advance(step_s)
    return predicate()


@pytest.fixture
def make_hal():
    """Build and connect a HAL for a backend; everything is disconnected afterwards."""
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    made = []

    def make(backend: str = "mujoco", objects=(), human=None, seed: int = 0):
        from hardware.mujoco.human import HumanConfig
        from hardware.mujoco.scene import SceneSpec

        profile = {"mujoco": "sim"}[backend]
        hal = build_hal(load_profile(profile), scene=SceneSpec(objects=tuple(objects)),
                        human=human or HumanConfig(), seed=seed)
        hal.connect()
        made.append(hal)
        return hal

    yield make
    for hal in made:
        hal.disconnect()
