"""Where to present the object: where this person can take it comfortably. Within a comfortable
reach of their shoulder (about 0.6 m, not the 0.8 m maximum), the object's middle between their
waist and chest, and the arm far enough from their body for the profile's collaboration modes.
Plain numpy: no py_trees here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from behaviors.safety.ssm import SHOULDER_HEIGHT, SHOULDER_OUT_M, TRUNK_RADIUS_M

# the region the arm presents in: reachable with the object upright, clear of the table
WORKSPACE_X = (0.30, 0.65)
WORKSPACE_Y = (-0.45, 0.45)
# and no farther from the base than this: the workspace's far corners (0.79 m out) put the
# flange at 93 % of the FR3's reach, where the arm tracks poorly with a load (franka_sim read
# 67..290 N on the wrist while carrying there for a person who had walked away; issue 20)
MAX_PRESENT_RADIUS_M = 0.68
# the TCP's height range the arm presents at with a held object upright
PRESENT_Z_M = (0.20, 0.55)
COMFORTABLE_REACH_M = 0.60  # from the shoulder to the object's middle
WAIST, CHEST = 0.58, 0.75  # of the standing height
# under power and force limiting: the held object this far out from the body's surface
PFL_CLEARANCE_M = 0.20


@dataclass(frozen=True)
class Presentation:
    position: np.ndarray  # the TCP (m, base frame)
    comfortable: bool  # within the person's comfortable reach
    reach_m: float  # from their shoulder to the object's middle


def comfortable_middle_z(height_m: float, floor_z: float) -> float:
    """The height (base frame) halfway between the person's waist and chest."""
    return floor_z + (WAIST + CHEST) / 2 * height_m


def choose_handover_position(body: np.ndarray, height_m: float, floor_z: float,
                             middle_below_tcp_m: float, keep_m: float) -> Presentation:
    """The TCP position to present at. The object's middle (``middle_below_tcp_m`` under the
    TCP) goes halfway between the person's waist and chest, clamped to what the arm reaches;
    in the plane, the workspace point nearest to the person whose held object keeps ``keep_m``
    from the body's surface. Someone out of comfortable reach gets the nearest point toward
    them (``comfortable`` False)."""
    body = np.asarray(body, dtype=float)
    z = float(np.clip(comfortable_middle_z(height_m, floor_z) + middle_below_tcp_m,
                      *PRESENT_Z_M))
    xs = np.linspace(*WORKSPACE_X, 15)
    ys = np.linspace(*WORKSPACE_Y, 37)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    grid = grid[np.linalg.norm(grid, axis=1) <= MAX_PRESENT_RADIUS_M]
    dist = np.linalg.norm(grid - body[:2], axis=1)
    keep = dist >= TRUNK_RADIUS_M + keep_m
    if not keep.any():  # the person stands on top of the robot: present as far away as we can
        best = grid[np.argmax(dist)]
    else:
        candidates, d = grid[keep], dist[keep]
        best = candidates[np.argmin(d)]
    middle = np.array([best[0], best[1], z - middle_below_tcp_m])
    reach = float(np.linalg.norm(middle - shoulder(body, middle, height_m, floor_z)))
    return Presentation(np.array([best[0], best[1], z]), reach <= COMFORTABLE_REACH_M, reach)


def shoulder(body: np.ndarray, toward: np.ndarray, height_m: float, floor_z: float
             ) -> np.ndarray:
    """The person's shoulder on the side of ``toward`` (their nearer shoulder)."""
    side = np.asarray(toward[:2], float) - body[:2]
    side = side / max(float(np.linalg.norm(side)), 1e-6) * SHOULDER_OUT_M
    return np.array([body[0] + side[0], body[1] + side[1],
                     floor_z + SHOULDER_HEIGHT * height_m])


def within_reach(body: np.ndarray, point: np.ndarray, height_m: float, floor_z: float,
                 reach_m: float = COMFORTABLE_REACH_M) -> bool:
    """``point`` (an object's middle) within ``reach_m`` of the person's nearer shoulder."""
    return bool(np.linalg.norm(point - shoulder(body, point, height_m, floor_z)) <= reach_m)
