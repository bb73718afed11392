"""Antipodal grasp planning for the FR3 hand on an object's point cloud with normals.

The method, all vectorised numpy on a voxel-thinned cloud:

1. **Completion.** One camera sees an object from one side, and an antipodal pair needs
   both. Every kind on the table is symmetric under a half turn about its vertical axis
   (a cup up to its handle), so a one-sided cloud is completed by rotating it half a turn
   about that axis (the perception centroid, or an estimate from the normals and the top);
   sides seen only edge-on are added as walls under the outline of the top face.
2. **Contact pairs.** Seeds against all side-facing points: a pair is antipodal when the
   line between the two points lies inside both friction cones and is near horizontal
   (nothing can close under an object standing on the table), and its length fits the
   80 mm opening. Pairs are binned by midpoint and closing direction; the best of each
   bin is kept.
3. **Hand placement.** Each pair gives a closing axis and a midpoint; each family tilts the
   approach about that axis (top-down, 45 degrees, horizontal, always from the robot's side).
   The hand backs off along the approach until its palm clears the object and its
   fingertips clear the table; the closing region between the pads then gives the real
   width and contacts, which must again be antipodal. The widest opening (80 mm, or a
   narrower one in tight spots) whose swept fingers miss the object and its neighbours
   is chosen.
4. **Ranking.** Antipodality, centring on the object's centre of mass (a hanging object
   must not twist), contact on the pads, finger clearance, a clear approach path, and the
   family's reliability; then the best are checked with IK (grasp, pre-grasp, lift).

Every rejected candidate is counted under its reason, per family, so an empty plan says
why (too wide, the table, a neighbour, out of reach, ...).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from behaviors.grasp.ik import IKSolver
from behaviors.grasp.types import FAMILIES, Grasp, GraspPlan

HOME_X = np.array([1.0, 0.0, 0.0])  # TCP axes at the home posture: a top-down hand, yaw 0
HOME_Y = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class HandGeometry:
    """The Franka hand in the TCP frame (z along the approach, y the closing axis), from the
    FR3 model's collision geometry: pads, fingers and the palm."""

    max_opening_m: float = 0.080
    min_width_m: float = 0.003
    pad_half_x_m: float = 0.0085
    pad_z_m: tuple[float, float] = (-0.009, 0.008)
    finger_half_x_m: float = 0.0105
    finger_z_m: tuple[float, float] = (-0.045, 0.009)  # finger root .. fingertip
    finger_thickness_m: float = 0.025  # outward from the pad surface
    palm_half_x_m: float = 0.032
    palm_half_y_m: float = 0.104
    palm_z_m: tuple[float, float] = (-0.129, -0.037)


@dataclass(frozen=True)
class PlannerConfig:
    friction: float = 0.4  # assumed coefficient: a conservative cone (about 22 degrees)
    max_axis_tilt_deg: float = 15.0  # closing axis off horizontal
    seeds: int = 160
    max_pairs: int = 80
    voxel_m: float = 0.004
    max_points: int = 900  # the thinned cloud is coarsened until it has at most this many
    scene_voxel_m: float = 0.006
    margin_m: float = 0.002  # fingers to the object's own points
    scene_margin_m: float = 0.006  # hand to a neighbour
    table_clearance_m: float = 0.006
    approach_m: float = 0.10
    lift_m: float = 0.10
    max_backoff_m: float = 0.20
    max_grasps: int = 6
    scene_checks: int = 48
    max_ik_checks: int = 24
    families: tuple[str, ...] = FAMILIES
    family_weight: dict[str, float] = field(
        default_factory=lambda: {"top": 1.0, "angled": 0.5, "side": 0.2})
    check_ik: bool = True
    complete: str = "auto"  # auto | always | never
    seed: int = 0


DEFAULT_HAND = HandGeometry()
DEFAULT_CONFIG = PlannerConfig()
TILT = {"top": 0.0, "angled": math.radians(45.0), "side": math.radians(90.0)}
WEIGHTS = {"antipodal": 0.20, "centring": 0.20, "pads": 0.15, "clearance": 0.15,
           "path": 0.10, "family": 0.20}

_IK: IKSolver | None = None


def default_ik() -> IKSolver:
    """One shared solver (building the Pinocchio data is the slow part)."""
    global _IK
    if _IK is None:
        _IK = IKSolver()
    return _IK


class _Rejections:
    """Counts of rejection reasons per family."""

    def __init__(self, families: tuple[str, ...]) -> None:
        self.counts: dict[str, dict[str, int]] = {f: {} for f in families}

    def add(self, family: str, reason: str, n: int = 1) -> None:
        if n > 0:
            c = self.counts[family]
            c[reason] = c.get(reason, 0) + int(n)

    def add_all(self, reason: str, n: int = 1) -> None:
        for f in self.counts:
            self.add(f, reason, n)

    @staticmethod
    def stage(reason: str) -> int:
        """How far down the pipeline a reason arises: the furthest stage a family reached
        explains best why it has no grasp."""
        if reason.startswith("not checked"):
            return 0
        if "reach" in reason:
            return 3
        if "neighbouring" in reason:
            return 2
        return 1

    def main_reason(self, family: str) -> str:
        c = self.counts[family]
        if not c:
            return "no candidate"
        return max(c, key=lambda r: (self.stage(r), c[r]))

    def overall(self) -> str:
        """The reason of the furthest stage over all families, with how often it arose."""
        merged: dict[str, int] = {}
        for c in self.counts.values():
            for r, n in c.items():
                merged[r] = merged.get(r, 0) + n
        if not merged:
            return "no candidate"
        best = max(merged, key=lambda r: (self.stage(r), merged[r]))
        return f"{best} ({merged[best]} candidates)"


# ------------------------------------------------------------------ cloud helpers


def voxel_thin(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of one point per occupied voxel (the first in input order)."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    keys = np.floor(points / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, first = np.unique(flat, return_index=True)
    return np.sort(first)


def estimate_axis(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The (x, y) of an object's vertical symmetry axis from a partial view.

    Side points' normal lines pass through the axis of a round object (and through the
    centre of a box face), and the top face is seen whole from above, so the axis is the
    weighted least-squares point closest to those normal lines and to the top points,
    re-weighted twice to shrug off a cup's handle and stray points."""
    pts, nrm = np.asarray(points, float), np.asarray(normals, float)
    nh = nrm[:, :2]
    nlen = np.linalg.norm(nh, axis=1)
    side = nlen > 0.6
    d = nh[side] / nlen[side, None]
    ps = pts[side, :2]
    top_z = pts[:, 2].max()
    top = (nrm[:, 2] > 0.9) & (pts[:, 2] > top_z - 0.01)
    pt = pts[top, :2]
    c = pts[:, :2].mean(axis=0)
    ws, wt = np.ones(len(ps)), np.ones(len(pt))
    for _ in range(3):
        # side lines: (I - d d^T)(c - p) = 0; top points: c - p = 0
        proj = np.eye(2)[None] - d[:, :, None] * d[:, None, :]
        a = np.einsum("n,nij->ij", ws, proj) + wt.sum() * np.eye(2)
        b = np.einsum("n,nij,nj->i", ws, proj, ps) + (wt[:, None] * pt).sum(axis=0)
        if np.linalg.cond(a) > 1e6:
            return c
        c = np.linalg.solve(a, b)
        r_side = np.abs((c - ps)[:, 0] * d[:, 1] - (c - ps)[:, 1] * d[:, 0])
        r_top = np.linalg.norm(c - pt, axis=1)
        ws = 1.0 / (1.0 + (r_side / 0.006) ** 2)
        wt = 1.0 / (1.0 + (r_top / 0.03) ** 2)
    return c


def one_sided(normals: np.ndarray, bins: int = 12) -> bool:
    """True when most side-facing points have no points facing the opposite way: the cloud
    saw the object from one side only."""
    nh = normals[:, :2]
    nlen = np.linalg.norm(nh, axis=1)
    side = nlen > 0.7
    if side.sum() < 10:
        return False
    az = np.arctan2(nh[side, 1], nh[side, 0])
    b = ((az + math.pi) / (2 * math.pi) * bins).astype(int) % bins
    counts = np.bincount(b, minlength=bins)
    occupied = counts >= max(3, 0.02 * side.sum())
    opposite = np.roll(occupied, bins // 2)
    lonely = counts[occupied & ~opposite].sum()
    return bool(lonely > 0.5 * side.sum())


def mirror_complete(points: np.ndarray, normals: np.ndarray,
                    axis_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cloud plus its half turn about the vertical axis through ``axis_xy``."""
    p2 = points.copy()
    p2[:, :2] = 2.0 * np.asarray(axis_xy)[None, :2] - p2[:, :2]
    n2 = normals.copy()
    n2[:, :2] *= -1.0
    return np.vstack((points, p2)), np.vstack((normals, n2))


def extrude_top(points: np.ndarray, normals: np.ndarray, table_z: float = 0.0,
                step_m: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """Side walls under the outline of the object's top face, down to the table.

    An elevated camera sees the whole top of an object but may see a side only at a grazing
    angle (a box turned edge-on), too thinly to hold on to. Objects standing on a table have
    no overhang below their top face here (box, can, cup rim; a bottle's and a ball's top is
    their narrowest part, so the walls fall inside them), so the top's convex outline,
    extruded down, is where the sides are at least. Normals point horizontally outwards."""
    from scipy.spatial import ConvexHull, QhullError

    z_top = float(points[:, 2].max())
    top = points[(normals[:, 2] > 0.9) & (points[:, 2] > z_top - 0.008)]
    empty = np.zeros((0, 3))
    if len(top) < 10 or z_top - table_z < 0.01:
        return empty, empty
    try:
        hull = top[ConvexHull(top[:, :2]).vertices, :2]
    except (QhullError, ValueError):
        return empty, empty
    a, b = hull, np.roll(hull, -1, axis=0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    out = np.stack((edge[:, 1], -edge[:, 0]), axis=1) / np.maximum(length, 1e-9)[:, None]
    if np.mean(np.einsum("ij,ij->i", out, a - hull.mean(axis=0))) < 0:
        out = -out  # the hull's winding: make the normals point away from its centre
    per_edge = np.maximum(1, np.ceil(length / step_m)).astype(int)
    t = np.concatenate([(np.arange(n) + 0.5) / n for n in per_edge])
    e = np.repeat(np.arange(len(hull)), per_edge)
    xy = a[e] + t[:, None] * edge[e]
    heights = np.arange(z_top - 0.003, table_z + 0.003, -step_m)
    pts = np.column_stack((np.repeat(xy, len(heights), axis=0),
                           np.tile(heights, len(xy))))
    nrm = np.column_stack((np.repeat(out[e], len(heights), axis=0), np.zeros(len(pts))))
    return pts, nrm


def completed_points(points: np.ndarray, normals: np.ndarray,
                     center: np.ndarray | None = None) -> np.ndarray:
    """An object's points with its unseen back completed when the view was one-sided: what
    a neighbour occupies, for collision checks."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=float).reshape(-1, 3)
    if len(pts) < 10 or not one_sided(nrm):
        return pts
    axis = np.asarray(center, float)[:2] if center is not None else estimate_axis(pts, nrm)
    return mirror_complete(pts, nrm, axis)[0]


def narrowest_extent(points: np.ndarray) -> float:
    """Smallest width (m) of the cloud's footprint over horizontal directions: the minimum
    is across one of the edges of the footprint's convex hull (rotating calipers)."""
    from scipy.spatial import ConvexHull, QhullError

    xy = np.asarray(points, dtype=float)[:, :2]
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):  # degenerate: a line or a point
        ang = np.linspace(0.0, math.pi, 36, endpoint=False)
        proj = xy @ np.stack((np.cos(ang), np.sin(ang)))
        return float(np.min(proj.max(axis=0) - proj.min(axis=0)))
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.stack((-edges[:, 1], edges[:, 0]), axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    proj = hull @ normals.T
    return float(np.min(proj.max(axis=0) - proj.min(axis=0)))


# ------------------------------------------------------------------ planner


def _frames(mid: np.ndarray, axis: np.ndarray, tilt: float) -> np.ndarray:
    """Rotations (G,3,3) with y along the horizontal closing ``axis`` and z the approach,
    tilted by ``tilt`` from straight down towards coming in from the robot's side; each
    turned half a turn about its approach when that brings it nearer the home orientation."""
    y = axis.copy()
    y[:, 2] = 0.0
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    h = np.stack((-y[:, 1], y[:, 0], np.zeros(len(y))), axis=1)
    h[np.einsum("ij,ij->i", h[:, :2], mid[:, :2]) < 0] *= -1.0  # away from the robot base
    z = math.cos(tilt) * np.array([0.0, 0.0, -1.0])[None] + math.sin(tilt) * h
    x = np.cross(y, z)
    flip = (x @ HOME_X + y @ HOME_Y) < 0
    x[flip] *= -1.0
    y[flip] *= -1.0
    return np.stack((x, y, z), axis=2)


def _box_lowest(rot: np.ndarray, centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Lowest world z offset (relative to the TCP) of a box given in the TCP frame."""
    rz = rot[:, 2, :]  # z components of the frame's axes, (G,3)
    return rz @ centre - np.abs(rz) @ half


def plan_grasps(object_points: np.ndarray, object_normals: np.ndarray,
                scene_points: np.ndarray | None = None, table_z: float = 0.0,
                center: np.ndarray | None = None, config: PlannerConfig = DEFAULT_CONFIG,
                hand: HandGeometry = DEFAULT_HAND, ik: IKSolver | None = None) -> GraspPlan:
    """Ranked antipodal grasps of one object.

    ``object_points``/``object_normals`` (Nx3, base frame; normals out of the surface),
    ``scene_points`` (Mx3) the rest of the scene the hand must not touch (other objects; the
    table is the plane ``z = table_z``), ``center`` the object's centre of mass if known
    (its x, y are the symmetry axis used to complete a one-sided view)."""
    t0 = time.perf_counter()
    cfg = config
    fams = tuple(f for f in cfg.families if f in TILT)
    rej = _Rejections(fams)

    valid: set[str] = set()  # families with a candidate that passed every check

    def finish(grasps: list[Grasp], n_cand: int, reason: str = "") -> GraspPlan:
        rejected = {f: rej.main_reason(f) for f in fams if f not in valid}
        if not grasps and not reason:
            reason = rej.overall()
        return GraspPlan(tuple(grasps), rejected, rej.counts, n_cand,
                         (time.perf_counter() - t0) * 1e3, "antipodal", reason)

    pts = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(object_normals, dtype=np.float64).reshape(-1, 3)
    if pts.shape != nrm.shape:
        raise ValueError(f"{len(pts)} points but {len(nrm)} normals")
    good = np.all(np.isfinite(pts), axis=1) & np.all(np.isfinite(nrm), axis=1) & \
        (pts[:, 2] > table_z + 0.002)
    pts, nrm = pts[good], nrm[good]
    nlen = np.linalg.norm(nrm, axis=1)
    pts, nrm = pts[nlen > 0.5], nrm[nlen > 0.5] / nlen[nlen > 0.5, None]
    if len(pts) < 30:
        rej.add_all("too few object points")
        return finish([], 0, f"too few object points ({len(pts)})")

    # 1. completion and thinning
    axis_xy = np.asarray(center, float)[:2] if center is not None else estimate_axis(pts, nrm)
    if cfg.complete == "always" or (cfg.complete == "auto" and one_sided(nrm)):
        walls = extrude_top(pts, nrm, table_z)
        pts, nrm = mirror_complete(pts, nrm, axis_xy)
        pts, nrm = np.vstack((pts, walls[0])), np.vstack((nrm, walls[1]))
    voxel = cfg.voxel_m
    keep = voxel_thin(pts, voxel)
    while len(keep) > cfg.max_points:
        # a surface's voxel count goes with 1/size^2: one coarser pass usually does
        voxel *= max(1.1, 1.02 * math.sqrt(len(keep) / cfg.max_points))
        keep = voxel_thin(pts, voxel)
    P, N = pts[keep], nrm[keep]
    top_z = float(P[:, 2].max())
    com = np.array([axis_xy[0], axis_xy[1], 0.5 * (table_z + top_z)]) if center is None \
        else np.asarray(center, dtype=float).copy()
    if center is not None and len(com) == 2:
        com = np.array([com[0], com[1], 0.5 * (table_z + top_z)])

    # 2. antipodal contact pairs with a near-horizontal closing axis
    rng = np.random.default_rng(cfg.seed)
    cos_cone = math.cos(math.atan(cfg.friction))
    sin_tilt = math.sin(math.radians(cfg.max_axis_tilt_deg))
    side = np.nonzero(np.abs(N[:, 2]) < math.sin(math.atan(cfg.friction) +
                                                 math.radians(cfg.max_axis_tilt_deg)))[0]
    if len(side) < 2:
        rej.add_all("no side surface to hold")
        return finish([], 0, "no side surface to hold: the cloud shows only the top")
    seeds = side if len(side) <= cfg.seeds else rng.choice(side, cfg.seeds, replace=False)
    partners = side
    ps, ns, pp, np_ = P[seeds], N[seeds], P[partners], N[partners]
    # pair geometry as matrix products (no seeds x partners x 3 array): d = p_j - p_i
    dist = np.sqrt(np.maximum((ps * ps).sum(1)[:, None] + (pp * pp).sum(1)[None] -
                              2.0 * ps @ pp.T, 1e-12))
    ci = ((ps * ns).sum(1)[:, None] - ns @ pp.T) / dist  # -(d . n_i) / |d|
    cj = ((pp * np_).sum(1)[None] - ps @ np_.T) / dist  # (d . n_j) / |d|
    uz = (pp[:, 2][None] - ps[:, 2][:, None]) / dist
    antipodal = (ci >= cos_cone) & (cj >= cos_cone) & (np.abs(uz) <= sin_tilt) & \
        (dist >= hand.min_width_m)
    fits = antipodal & (dist <= hand.max_opening_m - 2 * cfg.margin_m)
    if not fits.any():
        if antipodal.any():
            narrow = narrowest_extent(P)
            reason = (f"too wide: {narrow * 1000:.0f} mm across at its narrowest, more than "
                      f"the {hand.max_opening_m * 1000:.0f} mm opening")
        else:
            reason = "no antipodal contact pair inside the friction cone"
        rej.add_all(reason)
        return finish([], 0, reason)
    si, pj = np.nonzero(fits)
    if len(si) > 20000:  # plenty: a random share keeps the binning cheap
        pick = rng.choice(len(si), 20000, replace=False)
        si, pj = si[pick], pj[pick]
    quality = np.minimum(ci[si, pj], cj[si, pj])
    a_pts, b_pts = ps[si], pp[pj]
    mid = 0.5 * (a_pts + b_pts)
    axis = (b_pts - a_pts) / dist[si, pj][:, None]
    yaw = np.mod(np.arctan2(axis[:, 1], axis[:, 0]), math.pi)
    key = np.floor(mid / np.array([0.004, 0.004, 0.006])).astype(np.int64)
    key -= key.min(axis=0)
    flat = ((key[:, 0] * 4096 + key[:, 1]) * 4096 + key[:, 2]) * 32 + \
        np.floor(yaw / (math.pi / 18)).astype(np.int64)
    order = np.lexsort((-quality, flat))  # by bin, best first within a bin
    first = order[np.r_[True, flat[order][1:] != flat[order][:-1]]]
    # every height gets its turn: the best bin of each 6 mm level, then the second, ...
    level = key[first, 2]
    by_level = np.lexsort((-quality[first], level))
    lv = level[by_level]
    starts = np.r_[0, np.nonzero(lv[1:] != lv[:-1])[0] + 1]
    rank = np.arange(len(lv)) - np.repeat(starts, np.diff(np.r_[starts, len(lv)]))
    turn = by_level[np.lexsort((-quality[first][by_level], rank))]
    best = first[turn][: cfg.max_pairs]
    mid, axis, pair_w = mid[best], axis[best], dist[si[best], pj[best]]

    # 3. hand placement per family
    P32, N32 = P.astype(np.float32), N.astype(np.float32)
    cand: list[dict] = []
    for fam in fams:
        c = _evaluate_family(fam, mid, axis, pair_w, P32, N32, com, table_z, cfg, hand,
                             cos_cone, rej)
        if c is not None:
            cand.append(c)
    n_cand = len(mid) * len(fams)
    if not cand:
        return finish([], n_cand)
    C = {k: np.concatenate([c[k] for c in cand]) for k in cand[0]}
    fam_w = np.array([cfg.family_weight.get(f, 0.5) for f in C["family"]])
    pre = (WEIGHTS["antipodal"] * C["antipodal"] + WEIGHTS["centring"] * C["centring"] +
           WEIGHTS["pads"] * C["pads"] +
           WEIGHTS["clearance"] * np.clip((C["opening"] - C["width"]) / 2 / 0.012, 0, 1) +
           WEIGHTS["path"] + WEIGHTS["family"] * fam_w)
    order = np.argsort(-pre)
    first = np.zeros(len(order), dtype=bool)
    first[order[: cfg.scene_checks]] = True
    for f in fams:  # every family gets its best few checked, so its reason is a real one
        first[order[C["family"][order] == f][:8]] = True
    batches = [order[first[order]]]
    rest = order[~first[order]]
    batches += [rest[i:i + cfg.scene_checks] for i in range(0, len(rest), cfg.scene_checks)]

    # 4. neighbours (batch after batch until enough survive), final score, IK
    survivors: list[dict] = []
    n_ok = 0
    near = None
    if scene_points is not None and len(scene_points):
        near = _near_scene(np.asarray(scene_points, dtype=float).reshape(-1, 3), com, cfg)
    for batch in batches:
        B = {k: v[batch] for k, v in C.items()}
        B["fam_w"] = fam_w[batch]
        B["path"] = np.ones(len(batch))
        if near is not None and len(near):
            ok, path, opening, shift = _scene_check(B, near, cfg, hand, rej)
            B["opening"], B["shift"], B["path"] = opening, shift, path
            B = {k: v[ok] for k, v in B.items()}
        survivors.append(B)
        n_ok += len(B["tcp"])
        if n_ok >= 2 * cfg.max_grasps:
            break
    C = {k: np.concatenate([b[k] for b in survivors]) for k in survivors[0]}
    fam_w, path = C["fam_w"], C["path"]
    terms = {"antipodal": C["antipodal"], "centring": C["centring"], "pads": C["pads"],
             "clearance": np.clip((C["opening"] - C["width"]) / 2 / 0.012, 0, 1),
             "path": path, "family": fam_w}
    score = sum(WEIGHTS[k] * v for k, v in terms.items())
    ranked = np.argsort(-score)
    solver = ik or (default_ik() if cfg.check_ik else None)
    grasps: list[Grasp] = []
    checks = 0
    unreachable: list[tuple[np.ndarray, np.ndarray, str]] = []
    for n_seen, i in enumerate(ranked):
        if len(grasps) >= cfg.max_grasps:
            # families whose candidates were only outranked are not rejected
            valid.update(str(f) for f in C["family"][ranked[n_seen:]])
            break
        fam = str(C["family"][i])
        rot = C["rot"][i]
        pos = C["tcp"][i] + rot[:, 1] * C["shift"][i]
        if any(_similar(g, fam, rot, pos) for g in grasps):
            continue  # a retry should differ from the grasp that just failed
        q = None
        if solver is not None:
            known = next((why for p, a, why in unreachable if np.linalg.norm(p - pos) < 0.015
                          and float(a @ rot[:, 2]) > 0.95), None)
            if known is not None:  # next to a pose that failed: the same arm, the same answer
                rej.add(fam, f"out of the arm's reach ({known})")
                continue
            if checks >= cfg.max_ik_checks:
                rej.add(fam, "not checked: the IK budget ran out")
                continue
            checks += 1
            rot, q, why = _reachable(solver, rot, pos, cfg, table_z,
                                     grasps[-1].q if grasps else None)
            if q is None:
                rej.add(fam, f"out of the arm's reach ({why})")
                unreachable.append((pos, rot[:, 2].copy(), why))
                continue
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = rot, pos
        pre_pose = pose.copy()
        pre_pose[:3, 3] -= cfg.approach_m * rot[:, 2]
        sign = 1.0 if np.dot(rot[:, 1], C["rot"][i][:, 1]) > 0 else -1.0
        contacts = np.stack((pos + sign * rot[:, 1] * C["width"][i] / 2,
                             pos - sign * rot[:, 1] * C["width"][i] / 2))
        valid.add(fam)
        grasps.append(Grasp(pose, pre_pose, float(C["width"][i]), float(C["opening"][i]),
                            contacts, float(score[i]), fam,
                            {k: round(float(v[i]), 4) for k, v in terms.items()}, q))
    return finish(grasps, n_cand)


def _similar(g: Grasp, family: str, rot: np.ndarray, pos: np.ndarray) -> bool:
    """Same family, within 8 mm and 20 degrees of closing direction (either way round)."""
    return (g.family == family and float(np.linalg.norm(g.pose[:3, 3] - pos)) < 0.008 and
            abs(float(np.dot(g.pose[:3, 1], rot[:, 1]))) > math.cos(math.radians(20)))


def _masked_median(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Per-row median of ``values`` where ``mask`` holds (-1 for an empty row)."""
    v = np.sort(np.where(mask, values, np.inf), axis=1)
    n = mask.sum(axis=1)
    rows = np.arange(len(v))
    lo = v[rows, np.maximum((n - 1) // 2, 0)]
    hi = v[rows, np.maximum(n // 2, 0)]
    return np.where(n > 0, 0.5 * (lo + hi), -1.0)


def _evaluate_family(fam: str, mid: np.ndarray, axis: np.ndarray, pair_w: np.ndarray,
                     P: np.ndarray, N: np.ndarray, com: np.ndarray, table_z: float,
                     cfg: PlannerConfig, hand: HandGeometry, cos_cone: float,
                     rej: _Rejections) -> dict | None:
    """Place the hand for every pair in one family; the survivors' arrays, or None."""
    rot = _frames(mid, axis, TILT[fam])  # (G,3,3)
    approach = rot[:, :, 2]
    tcp = mid.copy()
    m = cfg.margin_m
    # back off until the fingertips and palm clear the table
    fz0, fz1 = hand.finger_z_m
    fy = hand.max_opening_m / 2 + hand.finger_thickness_m
    fingers = _box_lowest(rot, np.array([0.0, 0.0, (fz0 + fz1) / 2]),
                          np.array([hand.finger_half_x_m, fy, (fz1 - fz0) / 2]))
    pz0, pz1 = hand.palm_z_m
    palm = _box_lowest(rot, np.array([0.0, 0.0, (pz0 + pz1) / 2]),
                       np.array([hand.palm_half_x_m, hand.palm_half_y_m, (pz1 - pz0) / 2]))
    lowest = tcp[:, 2] + np.minimum(fingers, palm)
    need = table_z + cfg.table_clearance_m - lowest
    az = approach[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        back_table = np.where(need > 0, np.where(az < -0.2, need / -az, np.inf), 0.0)
    # back off until the palm clears the object
    rot32 = rot.astype(np.float32)
    off = np.einsum("gk,gkj->gj", tcp, rot).astype(np.float32)
    lx, ly, lz = (rot32[:, :, j] @ P.T - off[:, j:j + 1] for j in range(3))
    footprint = (np.abs(lx) <= hand.palm_half_x_m + m) & (np.abs(ly) <= hand.palm_half_y_m + m)
    zmin = np.where(footprint, lz, np.inf).min(axis=1)
    back_palm = np.maximum(0.0, pz1 + m - zmin)
    back = np.maximum(back_table, back_palm)
    alive = np.isfinite(back) & (back <= cfg.max_backoff_m)
    rej.add(fam, "the hand would touch the table", int((~np.isfinite(back_table)).sum()))
    rej.add(fam, "the palm would hit the object", int((np.isfinite(back_table) &
                                                      (back > cfg.max_backoff_m)).sum()))
    back = np.where(alive, back, 0.0)
    tcp = tcp - back[:, None] * approach
    lz = lz + back[:, None].astype(np.float32)
    # the closing region and the swept fingers, for three openings (widest first)
    slab = (np.abs(lx) <= hand.pad_half_x_m) & (lz >= fz0) & (lz <= fz1)
    sweep_x = np.abs(lx) <= hand.finger_half_x_m + m
    sweep_z = (lz >= fz0 - cfg.approach_m) & (lz <= fz1 + m)
    sweep = sweep_x & sweep_z
    o_max = hand.max_opening_m
    openings = np.stack((np.full(len(tcp), o_max), np.minimum(o_max, pair_w + 0.02),
                         np.minimum(o_max, pair_w + 0.01)), axis=1)
    chosen = np.full(len(tcp), -1)
    width = np.zeros(len(tcp))
    shift = np.zeros(len(tcp))
    ymax_k = np.zeros((len(tcp), 3))
    ymin_k = np.zeros((len(tcp), 3))
    why = np.zeros((len(tcp), 3), dtype=np.int8)  # 1 nothing held, 2 too wide, 3 finger hits
    ok_k = np.zeros((len(tcp), 3), dtype=bool)
    w_k = np.zeros((len(tcp), 3))
    s_k = np.zeros((len(tcp), 3))
    for k in range(2, -1, -1):  # narrowest first so the widest valid one wins
        o = openings[:, k][:, None].astype(np.float32)
        region = slab & (np.abs(ly) < o / 2)
        has = region.any(axis=1)
        ymax = np.where(region, ly, -np.inf).max(axis=1)
        ymin = np.where(region, ly, np.inf).min(axis=1)
        w = ymax - ymin
        with np.errstate(invalid="ignore"):
            s = np.where(has, 0.5 * (ymax + ymin), 0.0)
        yr = np.abs(ly - s[:, None].astype(np.float32))
        band = sweep & (yr >= o / 2 - m) & (yr <= o / 2 + hand.finger_thickness_m + m)
        hit = band.any(axis=1)
        wide = w > openings[:, k] - 2 * m
        ok = alive & has & ~wide & ~hit & (w >= hand.min_width_m)
        why[:, k] = np.where(hit, 3, np.where(wide, 2, 1))
        chosen = np.where(ok, k, chosen)
        width = np.where(ok, w, width)
        shift = np.where(ok, s, shift)
        ymax_k[:, k], ymin_k[:, k] = ymax, ymin
        ok_k[:, k], w_k[:, k], s_k[:, k] = ok, np.where(ok, w, 0.0), s
    placed = chosen >= 0
    if (alive & ~placed).any():
        lost = alive & ~placed
        worst = why[lost].max(axis=1)  # the furthest any opening got
        raised = back_table[lost] > 0  # lifted off the table, the pads passed above it
        rej.add(fam, "too low: the fingertips would touch the table",
                int(((worst == 1) & raised).sum()))
        rej.add(fam, "no object between the fingers", int(((worst == 1) & ~raised).sum()))
        rej.add(fam, "wider than the opening at this height", int((worst == 2).sum()))
        rej.add(fam, "a finger would hit the object on the way in", int((worst == 3).sum()))
    idx = np.nonzero(placed)[0]
    if len(idx) == 0:
        return None
    k = chosen[idx]
    o = openings[idx, k]
    ly_i, lz_i = ly[idx], lz[idx]
    region = slab[idx] & (np.abs(ly_i) < (o / 2)[:, None])
    ymax, ymin = ymax_k[idx, k], ymin_k[idx, k]
    yaxis = rot[idx, :, 1].astype(np.float32)
    ny = yaxis @ N.T
    # a pad presses on side-facing surface (a box's top edge shares the extreme but is not
    # the contact); the median shrugs off the odd flipped normal of a thin neck
    side = (np.linalg.norm(N[:, :2], axis=1) > 0.5)[None, :]
    near_hi = region & (ly_i >= (ymax - 0.003)[:, None])
    near_lo = region & (ly_i <= (ymin + 0.003)[:, None])
    c_hi = _masked_median(ny, near_hi & side)
    c_lo = _masked_median(-ny, near_lo & side)
    contact_cos = np.minimum(c_hi, c_lo)
    cone_ok = contact_cos >= cos_cone
    rej.add(fam, "the contacts are outside the friction cone", int((~cone_ok).sum()))
    # contact on the pads: the share of the pad height the object fills at each contact
    pad0, pad1 = hand.pad_z_m

    def pad_fill(near: np.ndarray) -> np.ndarray:
        hi = np.where(near, lz_i, -np.inf).max(axis=1)
        lo = np.where(near, lz_i, np.inf).min(axis=1)
        return np.clip((np.minimum(hi, pad1) - np.maximum(lo, pad0)) / (pad1 - pad0), 0, 1)

    pads = np.minimum(pad_fill(near_hi), pad_fill(near_lo))
    # centring: the centre of mass must not hang off the closing line
    tcp_i = tcp[idx] + rot[idx, :, 1] * shift[idx, None]
    r = com[None] - tcp_i
    r[:, 2] = 0.0
    y_h = rot[idx, :, 1].copy()
    along = np.einsum("gk,gk->g", r, y_h)
    perp = np.linalg.norm(r - along[:, None] * y_h, axis=1)
    outside = np.maximum(0.0, np.abs(along) - width[idx] / 2)
    centring = np.exp(-(perp / 0.015) ** 2) * np.exp(-(outside / 0.02) ** 2)
    # normals are noisy: anything within 5 degrees of the closing axis is as good as exact
    antip = np.clip((contact_cos - cos_cone) / (math.cos(math.radians(5)) - cos_cone), 0, 1)
    keep = cone_ok
    sel = idx[keep]
    # the openings a neighbour may force instead: valid for the object, same contacts
    same = ok_k[sel] & (np.abs(w_k[sel] - width[sel, None]) < 0.002)
    return {"family": np.full(len(sel), fam), "rot": rot[sel], "tcp": tcp[sel],
            "shift": shift[sel], "width": width[sel], "opening": o[keep],
            "openings": openings[sel], "open_ok": same, "shifts": s_k[sel],
            "antipodal": antip[keep], "centring": centring[keep],
            "pads": pads[keep]}


def _near_scene(scene: np.ndarray, com: np.ndarray, cfg: PlannerConfig) -> np.ndarray:
    """The neighbours' points the hand could reach near the object, thinned."""
    # the palm reaches 0.11 m from the TCP, the TCP stays within the object's 0.05 m
    near = np.linalg.norm(scene[:, :2] - com[None, :2], axis=1) < 0.20
    S = scene[near]
    return S[voxel_thin(S, cfg.scene_voxel_m)] if len(S) else S


def _scene_check(C: dict, S: np.ndarray, cfg: PlannerConfig, hand: HandGeometry,
                 rej: _Rejections) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which candidates the neighbours ``S`` allow (possibly with a narrower opening), and a
    0..1 score of how clear the approach path is."""
    n = len(C["tcp"])
    ok = np.ones(n, dtype=bool)
    path = np.ones(n)
    opening, shift = C["opening"].copy(), C["shift"].copy()
    if len(S) == 0 or n == 0:
        return ok, path, opening, shift
    rot, tcp = C["rot"], C["tcp"]  # the TCP before centring on the contacts
    off = np.einsum("gk,gkj->gj", tcp, rot)
    lx, ly0, lz = (rot[:, :, j] @ S.T - off[:, j:j + 1] for j in range(3))
    sm = cfg.scene_margin_m
    pz0, pz1 = hand.palm_z_m
    fz0, fz1 = hand.finger_z_m
    ly = ly0 - C["shift"][:, None]
    palm = (np.abs(lx) <= hand.palm_half_x_m + sm) & (np.abs(ly) <= hand.palm_half_y_m + sm) & \
        (lz <= pz1 + sm) & (lz >= pz0 - cfg.approach_m - 0.05)
    palm_hit = palm.any(axis=1)
    fx = np.abs(lx) <= hand.finger_half_x_m + sm
    fzr = (lz >= fz0 - cfg.approach_m) & (lz <= fz1 + sm)
    best_o = np.full(n, -1.0)
    between_any = np.zeros(n, dtype=bool)
    for k in range(2, -1, -1):  # narrowest first so the widest allowed one wins
        o = C["openings"][:, k][:, None]
        ay = np.abs(ly0 - C["shifts"][:, k][:, None])
        band = fx & fzr & (ay >= o / 2 - sm) & (ay <= o / 2 + hand.finger_thickness_m + sm)
        between = fx & (lz >= fz0) & (lz <= fz1 + sm) & (ay < o / 2 - sm)
        good = ~band.any(axis=1) & ~between.any(axis=1) & C["open_ok"][:, k]
        between_any |= between.any(axis=1)
        best_o = np.where(good, C["openings"][:, k], best_o)
        shift = np.where(good, C["shifts"][:, k], shift)
    fam = C["family"]
    for f in np.unique(fam):
        sel = fam == f
        rej.add(str(f), "the palm would hit a neighbouring object", int((palm_hit & sel).sum()))
        rej.add(str(f), "a neighbouring object is between the fingers",
                int((~palm_hit & (best_o < 0) & between_any & sel).sum()))
        rej.add(str(f), "a finger would hit a neighbouring object",
                int((~palm_hit & (best_o < 0) & ~between_any & sel).sum()))
    ok = ~palm_hit & (best_o > 0)
    opening = np.where(ok, best_o, opening)
    # clearance: distance of the nearest neighbour point to the swept fingers at that opening
    o = opening[:, None]
    ay = np.abs(ly0 - shift[:, None])
    dx = np.maximum(np.abs(lx) - hand.finger_half_x_m, 0.0)
    dz = np.maximum(np.maximum(lz - fz1, fz0 - cfg.approach_m - lz), 0.0)
    dy = np.maximum(np.maximum(ay - (o / 2 + hand.finger_thickness_m), o / 2 - ay), 0.0)
    dist = np.sqrt(dx ** 2 + dy ** 2 + dz ** 2).min(axis=1)
    path = np.clip(dist / 0.02, 0.0, 1.0)
    return ok, path, opening, shift


def _reachable(solver: IKSolver, rot: np.ndarray, pos: np.ndarray, cfg: PlannerConfig,
               table_z: float, q0: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray | None, str]:
    """The grasp's rotation (possibly turned half a turn about the approach) and joint
    solution when the grasp, pre-grasp and lift poses are all reachable. ``q0`` seeds the
    solver (a neighbouring grasp's solution converges in a few steps)."""
    why = ""
    flip = np.diag([-1.0, -1.0, 1.0])
    for r in (rot, rot @ flip):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = r, pos
        res = solver.solve(pose, q0, table_z=table_z)
        if not res.success:
            why = res.reason
            continue
        pre = pose.copy()
        pre[:3, 3] -= cfg.approach_m * r[:, 2]
        res_pre = solver.solve(pre, res.q, table_z=table_z)
        if not res_pre.success:
            why = "pre-grasp: " + res_pre.reason
            continue
        lift = pose.copy()
        lift[2, 3] += cfg.lift_m
        res_lift = solver.solve(lift, res.q, table_z=table_z) if r[2, 2] > -0.99 else res_pre
        if not res_lift.success:
            why = "lift: " + res_lift.reason
            continue
        return r, res.q, ""
    return rot, None, why
