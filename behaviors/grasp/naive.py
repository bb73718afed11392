"""The naive baseline grasp planner, after the textbook method, for comparison.

1. Normals by PCA of each point's k nearest neighbours, found from the full matrix of
   pairwise distances (O(N^2), in row blocks to bound memory), oriented towards the sensor.
2. Candidates: at sampled surface points the hand approaches against the normal, its pads
   a fixed depth below the surface, in eight orientations about the normal (the two-finger
   hand is symmetric, so eight steps over half a turn).
3. Each candidate is checked on its own (a loop over candidates): points between the
   fingers, no point in the swept fingers or behind the palm, no neighbour, the table, then
   ranked by a hand-made quality (normals lined up with the closing axis, how much of the
   object the fingers hold, centring, coming from above). The best are checked with IK,
   the same solver the antipodal planner uses.

It shares the hand geometry and the output types with ``antipodal`` so the two can be run
on the same clouds and executed by the same behaviour.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from behaviors.grasp.antipodal import DEFAULT_HAND, HOME_X, HOME_Y, HandGeometry, default_ik
from behaviors.grasp.ik import IKSolver
from behaviors.grasp.types import Grasp, GraspPlan


@dataclass(frozen=True)
class NaiveConfig:
    k_neighbours: int = 16
    samples: int = 150
    orientations: int = 8
    depth_m: float = 0.02  # pads this far below the surface point, along the approach
    margin_m: float = 0.002
    scene_margin_m: float = 0.006
    table_clearance_m: float = 0.006
    approach_m: float = 0.10
    lift_m: float = 0.10
    max_grasps: int = 8
    max_ik_checks: int = 24
    block_rows: int = 512
    check_ik: bool = True
    seed: int = 0


DEFAULT_NAIVE = NaiveConfig()


def pca_normals_all_pairs(points: np.ndarray, k: int = 16, viewpoint: np.ndarray | None = None,
                          block_rows: int = 512) -> np.ndarray:
    """Unit normals from PCA of the ``k`` nearest neighbours, searched by brute force over
    all pairwise distances; oriented towards ``viewpoint`` (away from the centroid if None)."""
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    k = min(k, n - 1)
    sq = (pts * pts).sum(axis=1)
    neighbours = np.empty((n, k + 1), dtype=np.int64)
    for start in range(0, n, block_rows):
        block = pts[start:start + block_rows]
        d2 = sq[start:start + block_rows, None] + sq[None, :] - 2.0 * block @ pts.T
        neighbours[start:start + block_rows] = np.argpartition(d2, k, axis=1)[:, : k + 1]
    nb = pts[neighbours]
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)
    normals = vecs[:, :, 0]
    ref = (viewpoint[None, :] - pts) if viewpoint is not None else (pts - pts.mean(axis=0))
    normals[np.einsum("ij,ij->i", normals, ref) < 0] *= -1.0
    return normals


def _frame(approach: np.ndarray, theta: float) -> np.ndarray:
    """Rotation with z along ``approach`` and the closing axis at ``theta`` about it."""
    z = approach / np.linalg.norm(approach)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(z, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z, e1)
    y = math.cos(theta) * e1 + math.sin(theta) * e2
    x = np.cross(y, z)
    if x @ HOME_X + y @ HOME_Y < 0:  # the same grasp half a turn round: nearer home
        x, y = -x, -y
    return np.stack((x, y, z), axis=1)


def _lowest(rot: np.ndarray, pos: np.ndarray, hand: HandGeometry) -> float:
    """Lowest world z of the open hand (fingers and palm boxes)."""
    rz = rot[2, :]
    fz0, fz1 = hand.finger_z_m
    pz0, pz1 = hand.palm_z_m
    boxes = ((np.array([0, 0, (fz0 + fz1) / 2]),
              np.array([hand.finger_half_x_m, hand.max_opening_m / 2 + hand.finger_thickness_m,
                        (fz1 - fz0) / 2])),
             (np.array([0, 0, (pz0 + pz1) / 2]),
              np.array([hand.palm_half_x_m, hand.palm_half_y_m, (pz1 - pz0) / 2])))
    return float(pos[2] + min(rz @ c - np.abs(rz) @ h for c, h in boxes))


def plan_grasps_naive(object_points: np.ndarray, scene_points: np.ndarray | None = None,
                      table_z: float = 0.0, viewpoint: np.ndarray | None = None,
                      config: NaiveConfig = DEFAULT_NAIVE, hand: HandGeometry = DEFAULT_HAND,
                      ik: IKSolver | None = None) -> GraspPlan:
    """Ranked grasps of one object by the textbook method (see the module docstring)."""
    t0 = time.perf_counter()
    cfg = config
    pts = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1) & (pts[:, 2] > table_z + 0.002)]
    reasons: dict[str, int] = {}

    def fail(reason: str) -> None:
        reasons[reason] = reasons.get(reason, 0) + 1

    def done(grasps: list[Grasp], n: int, reason: str = "") -> GraspPlan:
        if not grasps and not reason:
            reason = max(reasons, key=reasons.get) if reasons else "no candidate"
        rejected = {} if grasps else {"all": reason}
        return GraspPlan(tuple(grasps), rejected, {"all": reasons}, n,
                         (time.perf_counter() - t0) * 1e3, "naive", reason)

    if len(pts) < 30:
        return done([], 0, f"too few object points ({len(pts)})")
    normals = pca_normals_all_pairs(pts, cfg.k_neighbours, viewpoint, cfg.block_rows)
    scene = np.zeros((0, 3)) if scene_points is None else np.asarray(scene_points, float)
    if len(scene):
        scene = scene[np.linalg.norm(scene[:, :2] - pts[:, :2].mean(0), axis=1) < 0.3]
    rng = np.random.default_rng(cfg.seed)
    samples = rng.choice(len(pts), min(cfg.samples, len(pts)), replace=False)
    fz0, fz1 = hand.finger_z_m
    pz1 = hand.palm_z_m[1]
    o = hand.max_opening_m
    m, sm = cfg.margin_m, cfg.scene_margin_m
    found: list[tuple[float, np.ndarray, np.ndarray, float, np.ndarray]] = []
    n_cand = 0
    for s in samples:
        approach = -normals[s]
        for k in range(cfg.orientations):
            n_cand += 1
            rot = _frame(approach, math.pi * k / cfg.orientations)
            pos = pts[s] + cfg.depth_m * rot[:, 2]
            if _lowest(rot, pos, hand) < table_z + cfg.table_clearance_m:
                fail("the hand would touch the table")
                continue
            local = (pts - pos) @ rot
            lx, ly, lz = local[:, 0], local[:, 1], local[:, 2]
            palm = (np.abs(lx) <= hand.palm_half_x_m + m) & \
                (np.abs(ly) <= hand.palm_half_y_m + m) & (lz < pz1 + m)
            if palm.any():
                fail("the palm would hit the object")
                continue
            finger = (np.abs(lx) <= hand.finger_half_x_m + m) & (lz <= fz1 + m) & \
                (np.abs(ly) >= o / 2 - m) & (np.abs(ly) <= o / 2 + hand.finger_thickness_m + m)
            if finger.any():
                fail("a finger would hit the object on the way in")
                continue
            region = (np.abs(lx) <= hand.pad_half_x_m) & (lz >= fz0) & (lz <= fz1) & \
                (np.abs(ly) < o / 2)
            if region.sum() < 5:
                fail("no object between the fingers")
                continue
            ry = ly[region]
            width = float(ry.max() - ry.min())
            if width < hand.min_width_m:
                fail("no object between the fingers")
                continue
            if len(scene):
                sl = (scene - pos) @ rot
                sx, sy, sz = sl[:, 0], sl[:, 1], sl[:, 2]
                near = (np.abs(sx) <= hand.palm_half_x_m + sm) & \
                    (np.abs(sy) <= hand.palm_half_y_m + sm) & (sz < pz1 + sm)
                near |= (np.abs(sx) <= hand.finger_half_x_m + sm) & (sz <= fz1 + sm) & \
                    (np.abs(sy) <= o / 2 + hand.finger_thickness_m + sm)
                if near.any():
                    fail("a neighbouring object is in the way")
                    continue
            rn = normals[region]
            hi = ry >= ry.max() - 0.003
            lo = ry <= ry.min() + 0.003
            align = 0.5 * (np.abs(rn[hi] @ rot[:, 1]).mean() + np.abs(rn[lo] @ rot[:, 1]).mean())
            fill = min(1.0, region.sum() / 200.0)
            centring = 1.0 - min(1.0, abs(float(ry.max() + ry.min()) / 2) / (o / 2))
            above = max(0.0, -float(rot[2, 2]))
            quality = 0.4 * align + 0.3 * fill + 0.2 * centring + 0.1 * above
            contacts = np.stack((pos + rot[:, 1] * ry.max(), pos + rot[:, 1] * ry.min()))
            found.append((quality, rot, pos, width, contacts))
    found.sort(key=lambda c: -c[0])
    solver = ik or (default_ik() if cfg.check_ik else None)
    grasps: list[Grasp] = []
    checks = 0
    for quality, rot, pos, width, contacts in found:
        if len(grasps) >= cfg.max_grasps or checks >= cfg.max_ik_checks:
            break
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rot, pos
        pre = pose.copy()
        pre[:3, 3] -= cfg.approach_m * rot[:, 2]
        lift = pose.copy()
        lift[2, 3] += cfg.lift_m
        q = None
        if solver is not None:
            checks += 1
            res = solver.solve(pose)
            ok = res.success and solver.solve(pre, res.q).success and \
                solver.solve(lift, res.q).success
            if not ok:
                fail("out of the arm's reach")
                continue
            q = res.q
        az = float(rot[2, 2])
        family = "top" if az < -0.9 else "side" if az > -0.4 else "angled"
        grasps.append(Grasp(pose, pre, width, o, contacts, float(quality), family,
                            {"quality": round(float(quality), 4)}, q))
    return done(grasps, n_cand)
