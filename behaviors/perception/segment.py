"""Table removal and object segmentation.

1. A robust table-plane fit: RANSAC (seeded, vectorised: all hypotheses scored at once on a
   subsample) restricted to near-horizontal planes, refined by least squares on its inliers.
2. Everything more than ``min_height_m`` above the plane (and below ``max_height_m``) is an
   object candidate.
3. Euclidean clustering on a voxel grid (``voxel_m``): voxel centroids are linked when closer
   than ``cluster_tol_m`` (a k-d tree finds the pairs) and connected components are clusters;
   every full-resolution point takes its voxel's label. Depth holes only remove points, so an
   object with holes stays one cluster as long as the holes are narrower than the tolerance.
4. Touching objects: a cluster with two or more well supported colours is split by colour
   (a few unsaturated points, e.g. highlights, join the nearest coloured voxel; a large
   unsaturated part, e.g. the robot's fingers at an object, becomes a cluster of its own); a
   cluster wider than any single object (``max_footprint_m``) is split in the table plane by
   k-means, when every piece then looks like a known kind (two balls side by side, not one
   long bar).
5. A small fragment (a cup's handle that the rim hides from its body) joins the nearest
   cluster of its colour. Clusters too small or too flat to be an object are dropped (no
   invented objects), and clusters that touch the image border or the workspace boundary
   are flagged ``truncated``.

No py_trees here: the behaviour in ``behaviour.py`` runs this in a worker thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from behaviors.perception.cloud import (
    DEFAULT_WORKSPACE,
    Cloud,
    OrganizedCloud,
    Workspace,
    estimate_normals,
)
from behaviors.perception.describe import classify, point_color_labels, shape_features
from behaviors.perception.types import UNKNOWN


@dataclass(frozen=True)
class SegmentConfig:
    """Tuning of the segmentation; lengths in metres."""

    plane_threshold_m: float = 0.004  # RANSAC inlier distance: depth noise plus calibration
    plane_iterations: int = 48
    plane_sample: int = 2000  # points the hypotheses are scored on
    plane_max_tilt_deg: float = 25.0  # the table is near horizontal in the base frame
    plane_min_inliers: float = 0.25  # of the sample; below this there is no table in view
    min_height_m: float = 0.006  # above the plane: an object point, not table noise
    max_height_m: float = 0.30  # above this: the arm or the person, not an object
    voxel_m: float = 0.005
    cluster_tol_m: float = 0.0075  # voxel centroids closer than this are connected
    min_points: int = 40  # smaller clusters are noise
    min_object_height_m: float = 0.015  # flatter clusters are table texture or noise
    max_footprint_m: float = 0.115  # wider (in the table plane) is more than one object
    fragment_points: int = 250  # a smaller cluster may be a piece cut off a larger one ...
    fragment_merge_m: float = 0.025  # ... and joins it when this close and of its colour
    color_min_share: float = 0.12  # of a cluster's coloured points, to count as a colour
    neutral_min_share: float = 0.25  # of a cluster's points: an uncoloured thing touching it
    border_px: int = 2  # a cluster this close to the image border is partly out of view
    workspace_margin_m: float = 0.004  # ... and this close to the workspace boundary
    seed: int = 0


DEFAULT_CONFIG = SegmentConfig()
PLANE_SAMPLE_STRIDE_PX = 3  # the table fit draws its sample from every third row and column


@dataclass(frozen=True)
class Plane:
    """The table: unit ``normal`` pointing up and ``offset`` with ``normal·p + offset`` the
    signed height (m) of a point above it; ``inliers`` is the inlier share of the sample and
    ``rms_m`` the residual of the inliers."""

    normal: np.ndarray
    offset: float
    inliers: float = 1.0
    rms_m: float = 0.0

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal.astype(points.dtype) + np.asarray(self.offset, points.dtype)

    def frame(self) -> np.ndarray:
        """Columns e1, e2 (in the plane, e1 along base x as far as possible) and the normal."""
        n = self.normal / np.linalg.norm(self.normal)
        e1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
        if np.linalg.norm(e1) < 1e-6:
            e1 = np.array([0.0, 1.0, 0.0]) - n[1] * n
        e1 /= np.linalg.norm(e1)
        return np.stack([e1, np.cross(n, e1), n], axis=1)


@dataclass(frozen=True)
class Segmentation:
    """The table plane (None when no table was found), the points above it (``objects``,
    with their ``heights`` in m) and the clusters as index arrays into them."""

    plane: Plane | None
    objects: Cloud
    heights: np.ndarray
    clusters: list[np.ndarray] = field(default_factory=list)
    truncated: list[bool] = field(default_factory=list)
    dropped: int = 0  # clusters thrown away as too small or too flat
    color_labels: np.ndarray | None = None  # per object point: index into the colour names


# ---------------------------------------------------------------- plane


def fit_plane(points: np.ndarray, rng: np.random.Generator,
              config: SegmentConfig = DEFAULT_CONFIG) -> Plane | None:
    """RANSAC plane through ``points`` (Nx3) among near-horizontal planes, refined by least
    squares on the inliers; None when fewer than ``plane_min_inliers`` of them agree."""
    pts = np.asarray(points, dtype=np.float64)
    n = pts.shape[0]
    if n < 3:
        return None
    if n > config.plane_sample:
        pts = pts[rng.choice(n, config.plane_sample, replace=False)]
        n = pts.shape[0]
    k = config.plane_iterations
    tri = rng.integers(0, n, size=(k, 3))
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    normals = np.cross(b - a, c - a)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    normals[ok] /= norm[ok, None]
    normals[normals[:, 2] < 0] *= -1.0
    ok &= normals[:, 2] >= np.cos(np.radians(config.plane_max_tilt_deg))
    if not ok.any():
        return None
    normals, a = normals[ok], a[ok]
    offsets = -np.einsum("ij,ij->i", normals, a)
    dist = np.abs(pts @ normals.T + offsets)  # n x hypotheses
    counts = (dist < config.plane_threshold_m).sum(axis=0)
    best = int(np.argmax(counts))
    inl = dist[:, best] < config.plane_threshold_m
    normal, offset = normals[best], offsets[best]
    for _ in range(2):  # least squares on the inliers, then re-select them
        if inl.sum() < 3:
            break
        centre = pts[inl].mean(axis=0)
        _, _, vt = np.linalg.svd(pts[inl] - centre, full_matrices=False)
        normal = vt[2] if vt[2, 2] >= 0 else -vt[2]
        offset = -float(normal @ centre)
        inl = np.abs(pts @ normal + offset) < config.plane_threshold_m
    share = float(inl.mean())
    if share < config.plane_min_inliers:
        return None
    rms = float(np.sqrt(np.mean((pts[inl] @ normal + offset) ** 2)))
    return Plane(normal, float(offset), share, rms)


# ---------------------------------------------------------------- clustering


def _voxelize(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Voxel of every point (inverse index), voxel centroids and point counts per voxel."""
    keys = np.floor(points / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    m = counts.shape[0]
    cent = np.empty((m, 3), dtype=np.float64)
    for k in range(3):
        cent[:, k] = np.bincount(inverse, weights=points[:, k], minlength=m) / counts
    return inverse, cent, counts


def _components(m: int, pairs: np.ndarray) -> np.ndarray:
    """Connected-component label of each of ``m`` nodes joined by ``pairs`` (Px2)."""
    if pairs.size == 0:
        return np.arange(m)
    graph = coo_matrix((np.ones(pairs.shape[0], dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(m, m))
    return connected_components(graph, directed=False)[1]


def _majority(labels: np.ndarray, groups: np.ndarray, n_groups: int, n_labels: int) -> tuple[
        np.ndarray, np.ndarray]:
    """Most frequent non-negative label per group (-1 where none) and its count."""
    ok = labels >= 0
    table = np.bincount(groups[ok] * n_labels + labels[ok], minlength=n_groups * n_labels)
    table = table.reshape(n_groups, n_labels)
    best = table.argmax(axis=1)
    count = table[np.arange(n_groups), best]
    return np.where(count > 0, best, -1), count


NEUTRAL = 6  # the colour class of unsaturated points (after the six colour names)


def _significant_classes(vcolor: np.ndarray, vcount: np.ndarray,
                         config: SegmentConfig) -> list[int]:
    """Colour classes with enough support in one cluster's voxels to be an object of their
    own: a colour with at least ``color_min_share`` of the coloured points, and the neutral
    class (a robot finger, a hand) with at least ``neutral_min_share`` of all points when
    the cluster also has a colour."""
    support = np.bincount(vcolor, weights=vcount, minlength=NEUTRAL + 1)
    colored = support[:NEUTRAL].sum()
    floor = max(config.min_points / 2, config.color_min_share * colored)
    classes = [c for c in range(NEUTRAL) if support[c] > 0 and support[c] >= floor]
    neutral_floor = max(config.min_points, config.neutral_min_share * support.sum())
    if classes and support[NEUTRAL] >= neutral_floor:
        classes.append(NEUTRAL)
    return classes


def _split_by_color(vox: np.ndarray, cent: np.ndarray, vcolor: np.ndarray,
                    pairs_in: np.ndarray, colors: list[int]) -> np.ndarray:
    """Sub-labels of the voxels ``vox`` of one cluster: voxels take their own colour when it
    is one of ``colors``, else the colour of the nearest voxel that has one; then connected
    components within each colour."""
    own = np.isin(vcolor[vox], colors)
    lab = np.where(own, vcolor[vox], -1)
    if (~own).any():
        tree = cKDTree(cent[vox[own]])
        _, nearest = tree.query(cent[vox[~own]])
        lab[~own] = lab[own][nearest]
    local = np.full(cent.shape[0], -1, dtype=np.int64)
    local[vox] = np.arange(vox.shape[0])
    a, b = local[pairs_in[:, 0]], local[pairs_in[:, 1]]
    same = lab[a] == lab[b]
    comp = _components(vox.shape[0], np.stack([a[same], b[same]], axis=1))
    return comp


def _kmeans_split(xy: np.ndarray, weights: np.ndarray, max_extent: float,
                  max_k: int = 5) -> np.ndarray:
    """Labels that split 2-D points ``xy`` into the fewest k-means groups each no wider than
    ``max_extent``; farthest-point initialisation keeps it deterministic."""
    labels = np.zeros(xy.shape[0], dtype=np.int64)
    for k in range(2, max_k + 1):
        centres = [xy[0]]
        for _ in range(1, k):
            d = np.min([np.sum((xy - c) ** 2, axis=1) for c in centres], axis=0)
            centres.append(xy[int(np.argmax(d))])
        c = np.array(centres)
        for _ in range(15):
            labels = np.argmin(((xy[:, None, :] - c[None]) ** 2).sum(axis=2), axis=1)
            new = np.array([np.average(xy[labels == j], axis=0, weights=weights[labels == j])
                            if np.any(labels == j) else c[j] for j in range(k)])
            if np.allclose(new, c, atol=1e-5):
                break
            c = new
        if all(_extent(xy[labels == j]) <= max_extent for j in range(k) if np.any(labels == j)):
            return labels
    return labels


def _merge_fragments(groups: list[np.ndarray], cent: np.ndarray, counts: np.ndarray,
                     vcolor: np.ndarray, vcount: np.ndarray,
                     config: SegmentConfig) -> list[np.ndarray]:
    """Join each fragment (fewer than ``fragment_points`` points, e.g. a cup's handle that
    self-occlusion cut off its body) to the nearest larger cluster of the same colour within
    ``fragment_merge_m``; a fragment with no such neighbour stays on its own."""
    def colour(g: np.ndarray) -> int:
        has = vcolor[g] < NEUTRAL
        if not has.any():
            return -1
        return int(np.bincount(vcolor[g][has], weights=vcount[g][has],
                               minlength=NEUTRAL).argmax())

    size = np.array([counts[g].sum() for g in groups])
    col = [colour(g) for g in groups]
    small = [i for i in range(len(groups)) if size[i] < config.fragment_points and col[i] >= 0]
    big = [i for i in range(len(groups)) if size[i] >= config.fragment_points]
    if not small or not big:
        return groups
    owner = np.concatenate([np.full(groups[i].shape[0], i) for i in big])
    tree = cKDTree(cent[np.concatenate([groups[i] for i in big])])
    merged = {i: [groups[i]] for i in big}
    out_small = [groups[i] for i in range(len(groups)) if i not in merged and i not in small]
    for i in small:
        dist, near = tree.query(cent[groups[i]], k=4, distance_upper_bound=config.fragment_merge_m)
        ok = np.isfinite(dist)
        cands = [int(owner[j]) for j in near[ok][np.argsort(dist[ok])]]
        target = next((c for c in cands if col[c] == col[i]), None)
        if target is None:
            out_small.append(groups[i])
        else:
            merged[target].append(groups[i])
    return [np.concatenate(merged[i]) for i in big] + out_small


def _pieces_are_objects(pieces: list[np.ndarray], pts: np.ndarray, inverse: np.ndarray,
                        m: int, plane: Plane) -> bool:
    """Does every piece of a split (voxel index arrays) look like a known kind?"""
    frame = plane.frame()
    for piece in pieces:
        inside = np.zeros(m, dtype=bool)
        inside[piece] = True
        kind, _, _ = classify(shape_features(pts[inside[inverse]], frame, plane.offset))
        if kind == UNKNOWN:
            return False
    return True


def _extent(xy: np.ndarray) -> float:
    """Largest extent (m) of 2-D points along their principal axes."""
    if xy.shape[0] < 3:
        return 0.0
    centred = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    proj = centred @ vecs
    return float((proj.max(axis=0) - proj.min(axis=0)).max())


def euclidean_clusters(points: np.ndarray, color_labels: np.ndarray | None = None,
                       config: SegmentConfig = DEFAULT_CONFIG,
                       plane: Plane | None = None) -> list[np.ndarray]:
    """Clusters of ``points`` (Nx3) as index arrays, largest first. ``color_labels`` (N, -1
    for no colour) splits touching objects of different colours. ``plane`` (the table) is
    where footprints are measured, and lets a cluster wider than one object be split only
    when every piece then looks like a known kind (two balls side by side are split, a long
    bar is not); without it the table is z = 0 and wide clusters are always split."""
    n = points.shape[0]
    if n == 0:
        return []
    pts = np.asarray(points, dtype=np.float64)
    inverse, cent, counts = _voxelize(pts, config.voxel_m)
    m = cent.shape[0]
    tree = cKDTree(cent, balanced_tree=False, compact_nodes=False)  # cheaper to build
    pairs = tree.query_pairs(config.cluster_tol_m, output_type="ndarray")
    vlab = _components(m, pairs)
    if color_labels is not None:
        cls = np.asarray(color_labels, np.int64)
        cls = np.where(cls >= 0, cls, NEUTRAL)
        vcolor, vcount = _majority(cls, inverse, m, NEUTRAL + 1)
    axes = plane.frame()[:, :2] if plane is not None else np.eye(3)[:, :2]
    order = np.argsort(vlab, kind="stable")
    groups: list[np.ndarray] = []  # voxel indices of each final cluster
    for vox in np.split(order, np.flatnonzero(np.diff(vlab[order])) + 1):
        if counts[vox].sum() < config.min_points:
            continue
        parts = [vox]
        if color_labels is not None:
            classes = _significant_classes(vcolor[vox], vcount[vox], config)
            if len(classes) >= 2:
                inside = np.zeros(m, dtype=bool)
                inside[vox] = True
                pin = pairs[inside[pairs[:, 0]] & inside[pairs[:, 1]]]
                sub = _split_by_color(vox, cent, vcolor, pin, classes)
                parts = [vox[sub == s] for s in np.unique(sub)]
        for part in parts:
            xy = cent[part] @ axes
            if part.shape[0] >= 3 and _extent(xy) > config.max_footprint_m:
                sub = _kmeans_split(xy, counts[part].astype(float), config.max_footprint_m)
                pieces = [part[sub == s] for s in np.unique(sub)]
                if plane is None or _pieces_are_objects(pieces, pts, inverse, m, plane):
                    groups.extend(pieces)
                else:
                    groups.append(part)
            else:
                groups.append(part)
    if color_labels is not None and len(groups) > 1:
        groups = _merge_fragments(groups, cent, counts, vcolor, vcount, config)
    final = np.full(m, -1, dtype=np.int64)
    for i, g in enumerate(groups):
        final[g] = i
    labels = final[inverse]
    order = np.argsort(labels, kind="stable")
    order = order[labels[order] >= 0]
    clusters = [g for g in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)
                if g.shape[0] >= config.min_points]
    clusters.sort(key=len, reverse=True)
    return clusters


# ---------------------------------------------------------------- the stage


def _truncated(cloud: Cloud, idx: np.ndarray, workspace: Workspace | None,
               config: SegmentConfig) -> bool:
    """Does cluster ``idx`` touch the image border or the workspace boundary?"""
    h, w = cloud.shape
    if h and w:
        pix = cloud.pixels[idx]
        b = config.border_px
        if (pix[:, 0].min() < b or pix[:, 1].min() < b or pix[:, 0].max() >= h - b
                or pix[:, 1].max() >= w - b):
            return True
    if workspace is not None:
        p = cloud.points[idx]
        mg = config.workspace_margin_m
        for k, (lo, hi) in enumerate((workspace.x, workspace.y)):
            if p[:, k].min() < lo + mg or p[:, k].max() > hi - mg:
                return True
    return False


def _finish(plane: Plane, objects: Cloud, heights: np.ndarray, workspace: Workspace | None,
            config: SegmentConfig) -> Segmentation:
    labels = point_color_labels(objects.colors)
    clusters = euclidean_clusters(objects.points, labels, config, plane)
    kept, truncated = [], []
    has_normal = None if objects.normals is None else np.isfinite(objects.normals[:, 0])
    for idx in clusters:
        if heights[idx].max() < config.min_object_height_m:
            continue
        if has_normal is not None:  # isolated pixels whose normal is unknown: left out
            idx = idx[has_normal[idx]]
        kept.append(idx)
        truncated.append(_truncated(objects, idx, workspace, config))
    return Segmentation(plane, objects, heights, kept, truncated, len(clusters) - len(kept),
                        labels)


def segment_organized(cloud: OrganizedCloud, config: SegmentConfig = DEFAULT_CONFIG,
                      workspace: Workspace | None = DEFAULT_WORKSPACE) -> Segmentation:
    """Segment a frame's organised cloud: fit the table on a pixel subsample, then gather and
    cluster only the points above it."""
    rng = np.random.default_rng(config.seed)
    stride = PLANE_SAMPLE_STRIDE_PX
    sub = cloud.valid[::stride, ::stride]
    rows, cols = np.nonzero(sub)
    if rows.shape[0] > config.plane_sample:
        pick = rng.choice(rows.shape[0], config.plane_sample, replace=False)
        rows, cols = rows[pick], cols[pick]
    sample = np.stack([cloud.xyz[k][::stride, ::stride][rows, cols] for k in range(3)], axis=1)
    plane = fit_plane(sample, rng, config)
    empty = Cloud.empty(cloud.shape, cloud.camera_pose, cloud.stamp_s)
    if plane is None:
        return Segmentation(None, empty, np.zeros(0, np.float32))
    n = plane.normal.astype(np.float32)
    height = cloud.xyz[0] * n[0]
    height += cloud.xyz[1] * n[1]
    height += cloud.xyz[2] * n[2]
    height += np.float32(plane.offset)
    mask = cloud.valid & (height > config.min_height_m) & (height < config.max_height_m)
    objects = cloud.gather(mask, normals=True)
    return _finish(plane, objects, height[mask], workspace, config)


def segment_cloud(cloud: Cloud, config: SegmentConfig = DEFAULT_CONFIG,
                  workspace: Workspace | None = None) -> Segmentation:
    """Segment an unorganised cloud (synthetic data, other sensors): the same stages."""
    rng = np.random.default_rng(config.seed)
    plane = fit_plane(cloud.points, rng, config)
    if plane is None:
        return Segmentation(None, Cloud.empty(cloud.shape, cloud.camera_pose, cloud.stamp_s),
                            np.zeros(0, np.float32))
    height = plane.height(cloud.points)
    mask = (height > config.min_height_m) & (height < config.max_height_m)
    objects = cloud.subset(mask)
    if objects.normals is None:
        objects = replace(objects, normals=estimate_normals(objects.points,
                                                            objects.camera_position))
    return _finish(plane, objects, height[mask], workspace, config)
