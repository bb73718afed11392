"""Where to present the object: a reachable pose in front of the person, outside their
intimate zone but within their reach. Plain numpy: no py_trees here."""

from __future__ import annotations

import numpy as np

# the region the arm presents in: reachable with the object upright, clear of the table
WORKSPACE_X = (0.30, 0.65)
WORKSPACE_Y = (-0.45, 0.45)
# and no farther from the base than this: the workspace's far corners (0.79 m out) put the
# flange at 93 % of the FR3's reach, where the arm tracks poorly with a load (franka_sim read
# 67..290 N on the wrist while carrying there for a person who had walked away; issue 20)
MAX_PRESENT_RADIUS_M = 0.68
PRESENT_Z_M = 0.30
PERSON_REACH_M = 0.80


def choose_handover_position(body_xy: np.ndarray, intimate_m: float,
                             margin_m: float = 0.08) -> np.ndarray:
    """The point of the workspace nearest to the person that keeps ``intimate_m + margin_m``
    between the person's body and the TCP."""
    xs = np.linspace(*WORKSPACE_X, 15)
    ys = np.linspace(*WORKSPACE_Y, 37)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    grid = grid[np.linalg.norm(grid, axis=1) <= MAX_PRESENT_RADIUS_M]
    dist = np.linalg.norm(grid - body_xy[:2], axis=1)
    keep = dist >= intimate_m + margin_m
    if not keep.any():  # the person stands on top of the robot: present as far away as we can
        best = grid[np.argmax(dist)]
    else:
        candidates, d = grid[keep], dist[keep]
        best = candidates[np.argmin(d)]
    return np.array([best[0], best[1], PRESENT_Z_M])


def within_reach(body_xy: np.ndarray, point: np.ndarray) -> bool:
    return bool(np.linalg.norm(point[:2] - body_xy[:2]) <= PERSON_REACH_M)
