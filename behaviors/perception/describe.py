"""What each cluster is: colour name, shape features, kind with a confidence, pose and size.

Colour: the hue (HSV) of the cluster's saturated, lit points votes for the nearest of the six
vocabulary hues. Hue does not change when a surface is darker (shading) or washed with
white light (highlights), which lowers only value and saturation; unsaturated points
(highlights, shadows, the grey table, the white arm, skin) do not vote.

Kind: shape features in the table frame (height above the table, footprint, the extent and
fill of the top slice, how well a sphere fits) are compared with a prototype per kind. Each
feature has a tolerance; a kind's likelihood falls with the sum of squared normalised
deviations, and the confidence is the best kind's posterior against the other kinds and a
"none of these" hypothesis. A cluster that fits no kind well (a truncated object, two merged
objects, something new) is reported as ``unknown``. The prototypes describe the objects the
robot knows (the simulated vocabulary of ``hardware/mujoco/objects.py`` as the table camera
sees it; a lab would measure its own objects).

Pose: objects stand on the table, so the centroid is completed from what the camera sees
of the top, which nothing in front hides: the centre of the top slice (a box's top face, a
can's lid, a cup's rim, a bottle's neck) at half the object's height; for a ball, the
centre of the fitted sphere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from behaviors.perception.types import UNKNOWN, DetectedObject
from language.vocabulary import COLORS

# ---------------------------------------------------------------- colour

COLOR_NAMES = COLORS
# Hue (degrees) of each colour as the camera sees it; overexposed orange drifts to ~37 and
# yellow to ~60, still on their side of the half-way boundaries (43 between them).
_HUE_DEG = {"red": 0.0, "green": 125.0, "blue": 230.0, "yellow": 56.0, "orange": 30.0,
            "purple": 281.0}
COLOR_HUES_DEG = np.array([_HUE_DEG[c] for c in COLOR_NAMES], dtype=np.float32)
MIN_SATURATION = 0.45  # below: grey, white, skin, highlights
MIN_VALUE = 0.12  # below: too dark for the hue to mean anything
MAX_HUE_DISTANCE_DEG = 40.0  # farther from every vocabulary hue: no colour
MIN_COLORED_SHARE = 0.3  # a cluster with fewer coloured points is not one of our objects
MIN_COLOR_CONFIDENCE = 0.6  # fewer agreeing votes: the colour is reported as unknown


def rgb_to_hsv(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees 0..360), saturation and value (0..1) of Nx3 uint8 colours."""
    c = np.asarray(rgb, dtype=np.float32).reshape(-1, 3) / 255.0
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    mx = c.max(axis=1)
    mn = c.min(axis=1)
    delta = mx - mn
    safe = np.where(delta > 0, delta, 1.0)
    hue = np.where(mx == r, ((g - b) / safe) % 6.0,
                   np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0)) * 60.0
    hue = np.where(delta > 0, hue, 0.0)
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return hue.astype(np.float32), sat.astype(np.float32), mx


def _classify_colors(rgb: np.ndarray) -> np.ndarray:
    """Colour label of each colour (Nx3 uint8): index into ``COLOR_NAMES`` or -1."""
    hue, sat, val = rgb_to_hsv(rgb)
    dist = np.abs(hue[:, None] - COLOR_HUES_DEG[None, :])
    dist = np.minimum(dist, 360.0 - dist)
    label = dist.argmin(axis=1)
    ok = (sat >= MIN_SATURATION) & (val >= MIN_VALUE) & (dist.min(axis=1) <= MAX_HUE_DISTANCE_DEG)
    return np.where(ok, label, -1).astype(np.int8)


_LUT_BITS = 6  # colours are looked up at 6 bits per channel: hue moves by a degree or two
_lut: np.ndarray | None = None


def _color_lut() -> np.ndarray:
    """The label of every 6-bit RGB colour (262,144 entries), built once on first use."""
    global _lut
    if _lut is None:
        levels = np.arange(1 << _LUT_BITS, dtype=np.uint16)
        scale = 255.0 / ((1 << _LUT_BITS) - 1)
        grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1)
        _lut = _classify_colors(np.round(grid.reshape(-1, 3) * scale).astype(np.uint8))
    return _lut


def point_color_labels(rgb: np.ndarray) -> np.ndarray:
    """Index into ``COLOR_NAMES`` of each colour (Nx3 uint8), -1 where it has none; a table
    lookup, so labelling every object point costs next to nothing."""
    c = np.asarray(rgb, dtype=np.uint8).reshape(-1, 3)
    if c.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    shift = 8 - _LUT_BITS
    q = (c >> shift).astype(np.int32)
    index = (q[:, 0] << (2 * _LUT_BITS)) | (q[:, 1] << _LUT_BITS) | q[:, 2]
    return _color_lut()[index].astype(np.int64)


def name_color(rgb: np.ndarray, labels: np.ndarray | None = None) -> tuple[str, float, float]:
    """Colour name of a set of points, the share of coloured points that voted for it and
    the share of points that are coloured at all (``labels``: their point labels, when
    already known)."""
    labels = point_color_labels(rgb) if labels is None else labels
    colored = labels[labels >= 0]
    if labels.shape[0] == 0 or colored.shape[0] == 0:
        return UNKNOWN, 0.0, 0.0
    votes = np.bincount(colored, minlength=len(COLOR_NAMES))
    best = int(votes.argmax())
    return (COLOR_NAMES[best], float(votes[best] / colored.shape[0]),
            float(colored.shape[0] / labels.shape[0]))


# ---------------------------------------------------------------- shape


@dataclass(frozen=True)
class ShapeFeatures:
    """Shape of one cluster in the table frame (m): height of its top above the table,
    footprint extents (major, minor), extents of the top slice and how much of the slice's
    middle is filled (a cup's rim is a ring: 0), and the residual and radius of a sphere fit."""

    height: float
    major: float
    minor: float
    top_major: float
    top_minor: float
    top_fill: float
    sphere_rms: float
    sphere_radius: float

    def vector(self) -> np.ndarray:
        return np.array([self.height, self.major, self.minor, self.top_major, self.top_minor,
                         self.top_fill, self.sphere_rms, self.sphere_radius])


FEATURE_NAMES = ("height", "major", "minor", "top_major", "top_minor", "top_fill",
                 "sphere_rms", "sphere_radius")
TOP_SLICE_M = 0.008  # the top slice: points within this of the object's top


@dataclass(frozen=True)
class _Geometry:
    """Intermediate results the pose and size are read from (plane-frame coordinates)."""

    features: ShapeFeatures
    foot_axes: np.ndarray  # 2x2, columns major and minor axis in the plane
    top_centre: np.ndarray  # (a, b) centre of the top slice
    sphere_centre: np.ndarray  # (a, b, h)


def _fit_sphere(p: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere (centre, radius, rms residual) through Nx3 points (the algebraic
    fit, solved by its 4x4 normal equations on centred coordinates)."""
    mean = p.mean(axis=0)
    q = p - mean
    a = np.empty((q.shape[0], 4))
    a[:, :3] = 2.0 * q
    a[:, 3] = 1.0
    rhs = (q * q).sum(axis=1)
    try:
        sol = np.linalg.solve(a.T @ a, a.T @ rhs)
    except np.linalg.LinAlgError:  # degenerate (all points on a plane or a line)
        return mean, 0.0, float("inf")
    centre = sol[:3]
    radius = float(np.sqrt(max(sol[3] + centre @ centre, 0.0)))
    dist = np.sqrt(((q - centre) ** 2).sum(axis=1))
    rms = float(np.sqrt(np.mean((dist - radius) ** 2)))
    return centre + mean, radius, rms


HULL_POINTS = 400


def min_area_rect(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smallest-area rectangle around 2-D points (rotating calipers on the convex hull):
    its axes (2x2 columns, the longer side first), and the min and max of the points along
    them. PCA axes would tilt off a box's sides when only some faces are seen."""
    pts = np.asarray(xy, dtype=np.float64)
    # the orientation comes from the hull of a subsample (a degree or so off at worst), the
    # extents from every point
    hull = pts[::max(1, pts.shape[0] // HULL_POINTS)]
    if hull.shape[0] >= 4:
        try:
            hull = hull[ConvexHull(hull).vertices]
        except QhullError:  # all on a line
            pass
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    if angles.size == 0:
        angles = np.zeros(1)
    c, s = np.cos(angles), np.sin(angles)
    u = hull @ np.stack([c, s])  # hull points x angle
    v = hull @ np.stack([-s, c])
    area = (u.max(0) - u.min(0)) * (v.max(0) - v.min(0))
    k = int(np.argmin(area))
    axes = np.array([[c[k], -s[k]], [s[k], c[k]]])
    proj = pts @ axes
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    if hi[1] - lo[1] > hi[0] - lo[0]:
        axes = axes[:, ::-1] * np.array([1.0, -1.0])
        proj = pts @ axes
        lo, hi = proj.min(axis=0), proj.max(axis=0)
    return axes, lo, hi


def _geometry(local: np.ndarray) -> _Geometry:
    """Features and pose cues of a cluster given in plane coordinates (a, b, height)."""
    xy, h = local[:, :2], local[:, 2]
    k = h.shape[0] // 333  # the top is the 99.7th percentile: one stray point does not count
    top = float(np.partition(h, h.shape[0] - 1 - k)[h.shape[0] - 1 - k])
    axes, lo, hi = min_area_rect(xy)
    ext = hi - lo
    sl = xy[h >= top - TOP_SLICE_M]
    if sl.shape[0] >= 3:
        # measured along the footprint's axes: a box's top shares its sides, and a round
        # top (lid, rim, neck, cap) has no direction of its own
        tproj = sl @ axes
        tlo, thi = tproj.min(axis=0), tproj.max(axis=0)
        tmid = (tlo + thi) / 2
        text = thi - tlo
        half = max(float(text.min()) / 2, 1e-4)
        d = tproj - tmid
        fill = float(np.mean((d * d).sum(axis=1) < (0.4 * half) ** 2))
        top_centre = axes @ tmid
        if text[1] > text[0]:
            text = text[::-1]
    else:
        text = np.zeros(2)
        fill = 0.0
        top_centre = xy.mean(axis=0)
    centre, radius, rms = _fit_sphere(local)
    feats = ShapeFeatures(top, float(ext[0]), float(ext[1]), float(text[0]), float(text[1]),
                          fill, rms, radius)
    return _Geometry(feats, axes, top_centre, centre)


# ---------------------------------------------------------------- kind


@dataclass(frozen=True)
class KindPrototype:
    """Expected feature values of one kind and how far a true instance may plausibly be off
    (same units; ``inf`` leaves the feature out for this kind)."""

    kind: str
    mean: tuple[float, ...]
    tol: tuple[float, ...]


# Features: height, major, minor, top_major, top_minor, top_fill, sphere_rms, sphere_radius.
# The top of an object (height, top slice) is rarely hidden, so it carries the most weight;
# the footprint can be occluded by a nearer object and gets wide tolerances. Measured means
# are those of the camera's view (the far side is hidden: a ball's footprint looks 0.055 m
# deep, not 0.064 m; a bottle's neck hides the back of its shoulder).
INF = float("inf")
PROTOTYPES = (
    KindPrototype("ball", (0.064, 0.061, 0.055, 0.040, 0.039, 0.15, 0.0004, 0.032),
                  (0.006, 0.012, INF, 0.007, 0.008, INF, 0.0015, 0.004)),
    KindPrototype("box", (0.061, 0.0705, 0.0505, 0.0705, 0.0505, 0.08, 0.0054, 0.038),
                  (0.006, 0.012, 0.012, 0.006, 0.006, INF, INF, INF)),
    KindPrototype("can", (0.116, 0.0655, 0.0645, 0.065, 0.064, 0.14, 0.0075, 0.053),
                  (0.008, 0.012, 0.012, 0.006, 0.006, 0.05, INF, INF)),
    KindPrototype("bottle", (0.1905, 0.0595, 0.049, 0.025, 0.0245, 0.11, 0.013, 0.085),
                  (0.010, 0.012, INF, 0.006, 0.006, 0.05, INF, INF)),
    KindPrototype("cup", (0.086, 0.085, 0.073, 0.072, 0.0715, 0.0, 0.0065, 0.042),
                  (0.007, INF, 0.012, 0.006, 0.006, 0.04, INF, INF)),
)
# The "none of these" hypothesis: as likely as a kind whose squared normalised distance is
# this (about five features each off by 1.5 tolerances). A cluster that fits no kind better
# (a truncated object, two merged objects, something new) is reported as unknown.
UNKNOWN_CHI2 = 12.0
MIN_KIND_CONFIDENCE = 0.5
TRUNCATED_PENALTY = 0.6  # a partly visible object's shape is less trustworthy


def classify(features: ShapeFeatures) -> tuple[str, float, tuple[tuple[str, float], ...]]:
    """Kind (or ``unknown``), its confidence and every kind's posterior, best first.

    Each kind's likelihood is exp(-chi2/2) with chi2 the sum of its squared normalised
    feature deviations; the confidence is the best kind's share of all the likelihoods,
    the "none of these" hypothesis included."""
    f = features.vector()
    chi2 = []
    for proto in PROTOTYPES:
        mean, tol = np.array(proto.mean), np.array(proto.tol)
        use = np.isfinite(tol)
        chi2.append(float(np.sum(((f[use] - mean[use]) / tol[use]) ** 2)))
    c = np.array(chi2 + [UNKNOWN_CHI2])
    lik = np.exp(-0.5 * (c - c.min()))  # shifted: no underflow, same ratios
    post = lik / lik.sum()
    order = np.argsort(-post[:-1])
    ranked = tuple((PROTOTYPES[i].kind, round(float(post[i]), 4)) for i in order)
    best = int(order[0])
    confidence = float(post[best])
    kind = PROTOTYPES[best].kind if confidence >= MIN_KIND_CONFIDENCE else UNKNOWN
    return kind, confidence, ranked


# ---------------------------------------------------------------- one object


def describe_cluster(ident: int, points: np.ndarray, colors: np.ndarray, normals: np.ndarray,
                     plane_frame: np.ndarray, plane_offset: float, truncated: bool = False,
                     stamp_s: float = 0.0,
                     color_labels: np.ndarray | None = None) -> DetectedObject | None:
    """A :class:`DetectedObject` for one cluster, or None when it is not one of the objects
    the robot knows by colour (mostly unsaturated: the arm, the person, table clutter).

    ``plane_frame`` (3x3) has the table's in-plane axes and its normal as columns;
    ``plane_offset`` places it: height = normal·p + offset."""
    color, color_conf, colored_share = name_color(colors, color_labels)
    if colored_share < MIN_COLORED_SHARE:
        return None
    if color_conf < MIN_COLOR_CONFIDENCE:
        color = UNKNOWN
    pts = np.asarray(points, dtype=np.float64)
    e = plane_frame
    local = pts @ e
    local[:, 2] += plane_offset
    geo = _geometry(local)
    feats = geo.features
    kind, conf, ranked = classify(feats)
    if truncated:
        conf *= TRUNCATED_PENALTY
        if conf < MIN_KIND_CONFIDENCE:
            kind = UNKNOWN
    # centre of the body in plane coordinates, then back to the base frame
    a, b = geo.sphere_centre[:2] if kind == "ball" else geo.top_centre
    centroid = e @ np.array([a, b, feats.height / 2 - plane_offset])
    foot = geo.foot_axes  # right-handed in the plane, so (major, minor, normal) is too
    axes = np.stack([e[:, :2] @ foot[:, 0], e[:, :2] @ foot[:, 1], e[:, 2]], axis=1)
    if kind == "ball":
        size = np.array([feats.height, feats.height, feats.height])
    else:
        size = np.array([feats.major, feats.minor, feats.height])
    return DetectedObject(
        id=ident, kind=kind, color=color, centroid=centroid, axes=axes, size=size,
        height_m=feats.height, confidence=round(conf, 4),
        points=np.asarray(points, dtype=np.float32), normals=np.asarray(normals, np.float32),
        colors=np.asarray(colors, dtype=np.uint8), color_confidence=round(color_conf, 4),
        truncated=truncated, kind_scores=ranked, stamp_s=stamp_s)


def shape_features(points: np.ndarray, plane_frame: np.ndarray,
                   plane_offset: float) -> ShapeFeatures:
    """The shape features of one cluster (exposed for tests and calibration)."""
    local = np.asarray(points, dtype=np.float64) @ plane_frame
    local[:, 2] += plane_offset
    return _geometry(local).features
