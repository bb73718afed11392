"""RGB-D frame → coloured point cloud in the robot base frame.

Two forms, both vectorised numpy in float32:

- :class:`OrganizedCloud` keeps the image layout: x, y and z planes (base frame) for the
  pixels that can see the table workspace. The workspace box is projected into the image and
  the frame is cropped to its bounding rectangle, so only those pixels are back-projected.
  Per-pixel work stays a handful of elementwise operations, cheap enough for the 30 ms frame
  budget; later stages gather only the pixels they need (a subsample for the table fit, the
  points above the table for the objects).
- :class:`Cloud` is an unorganised set of points with their colours and the pixel each came
  from (so a cluster touching the image border is known to be partly out of view).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from hardware.interfaces import Intrinsics, RGBDFrame


@dataclass(frozen=True)
class Workspace:
    """The box (m, base frame) perception looks into: the table area objects are placed in
    (x 0.35..0.72, y -0.32..0.32) with a margin for their size, from a little below the table
    top to above the tallest object. Anything outside (the robot's base and arm above the
    table, the person, the floor) is never considered."""

    x: tuple[float, float] = (0.27, 0.80)
    y: tuple[float, float] = (-0.40, 0.40)
    z: tuple[float, float] = (-0.05, 0.30)

    def corners(self) -> np.ndarray:
        """The eight corners (8x3)."""
        return np.array([[x, y, z] for x in self.x for y in self.y for z in self.z])


DEFAULT_WORKSPACE = Workspace()


@dataclass(frozen=True)
class Cloud:
    """Points (Nx3 float32, m, base frame), their colours (Nx3 uint8), the pixel (row, col)
    each came from (Nx2 int32, full-image coordinates), the image shape (height, width), the
    camera pose (4x4) and the frame's stamp (s)."""

    points: np.ndarray
    colors: np.ndarray
    pixels: np.ndarray
    shape: tuple[int, int]
    camera_pose: np.ndarray
    stamp_s: float = 0.0
    normals: np.ndarray | None = None  # Nx3 unit normals facing the camera, when estimated

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def camera_position(self) -> np.ndarray:
        return np.asarray(self.camera_pose[:3, 3], dtype=np.float64)

    def subset(self, index: np.ndarray) -> Cloud:
        """The points at ``index`` (indices or a boolean mask)."""
        normals = None if self.normals is None else self.normals[index]
        return Cloud(self.points[index], self.colors[index], self.pixels[index], self.shape,
                     self.camera_pose, self.stamp_s, normals)

    @staticmethod
    def empty(shape: tuple[int, int] = (0, 0), camera_pose: np.ndarray | None = None,
              stamp_s: float = 0.0) -> Cloud:
        pose = np.eye(4) if camera_pose is None else camera_pose
        return Cloud(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8),
                     np.zeros((0, 2), np.int32), shape, pose, stamp_s,
                     np.zeros((0, 3), np.float32))

    @staticmethod
    def from_points(points: np.ndarray, colors: np.ndarray | None = None,
                    camera_pose: np.ndarray | None = None) -> Cloud:
        """A cloud without an image behind it (synthetic data, tests); pixels are -1."""
        pts = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
        n = pts.shape[0]
        cols = (np.full((n, 3), 128, np.uint8) if colors is None
                else np.ascontiguousarray(colors, dtype=np.uint8).reshape(-1, 3))
        pose = np.eye(4) if camera_pose is None else np.asarray(camera_pose, dtype=np.float64)
        if camera_pose is None:
            pose[:3, 3] = (1.05, 0.0, 0.80)  # a camera above the table, to orient normals
        return Cloud(pts, cols, np.full((n, 2), -1, np.int32), (0, 0), pose, 0.0)


@dataclass(frozen=True)
class OrganizedCloud:
    """Base-frame coordinates of the pixels in ``roi`` (row0, row1, col0, col1) as three
    float32 planes ``xyz`` (3 x h x w), with ``valid`` (h x w) true where depth was measured
    and the point lies in the workspace; ``rgb`` is the matching crop of the colour image."""

    xyz: np.ndarray
    valid: np.ndarray
    rgb: np.ndarray
    roi: tuple[int, int, int, int]
    shape: tuple[int, int]
    camera_pose: np.ndarray
    stamp_s: float
    depth: np.ndarray  # (h x w) the cropped depth (m)

    def gather(self, mask: np.ndarray, normals: bool = False, step_px: int = 2,
               max_jump_m: float = 0.012) -> Cloud:
        """The points where ``mask`` (h x w, bool) holds, as a :class:`Cloud`; with
        ``normals``, also their normals from image-space differences (see ``_grid_normals``)."""
        rows, cols = np.nonzero(mask)
        pts = np.empty((rows.shape[0], 3), dtype=np.float32)
        for k in range(3):
            pts[:, k] = self.xyz[k][rows, cols]
        pix = np.empty((rows.shape[0], 2), dtype=np.int32)
        pix[:, 0] = rows + self.roi[0]
        pix[:, 1] = cols + self.roi[2]
        nrm = None
        if normals:
            nrm = _grid_normals(self.xyz, mask, rows, cols, pts, self.camera_pose[:3, 3],
                                step_px, max_jump_m)
        return Cloud(pts, self.rgb[rows, cols], pix, self.shape, self.camera_pose, self.stamp_s,
                     nrm)

    def to_cloud(self) -> Cloud:
        """Every valid point."""
        return self.gather(self.valid)


@lru_cache(maxsize=8)
def _pixel_rays(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Per-column x/z and per-row y/z of the optical ray (float32), cached per camera."""
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    return u.astype(np.float32), v.astype(np.float32)


def workspace_roi(intr: Intrinsics, camera_pose: np.ndarray,
                  workspace: Workspace | None) -> tuple[int, int, int, int]:
    """Image rectangle (row0, row1, col0, col1) that can see the workspace box; the whole
    image when there is no workspace or part of the box lies behind the camera."""
    full = (0, intr.height, 0, intr.width)
    if workspace is None:
        return full
    world_to_cam = np.linalg.inv(camera_pose)
    c = workspace.corners() @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    if np.any(c[:, 2] <= 1e-3):
        return full
    u = intr.fx * c[:, 0] / c[:, 2] + intr.cx
    v = intr.fy * c[:, 1] / c[:, 2] + intr.cy
    col0 = int(np.clip(np.floor(u.min()) - 1, 0, intr.width))
    col1 = int(np.clip(np.ceil(u.max()) + 2, 0, intr.width))
    row0 = int(np.clip(np.floor(v.min()) - 1, 0, intr.height))
    row1 = int(np.clip(np.ceil(v.max()) + 2, 0, intr.height))
    return row0, row1, col0, col1


def organize(frame: RGBDFrame, workspace: Workspace | None = DEFAULT_WORKSPACE,
             max_range_m: float = 4.0) -> OrganizedCloud:
    """Back-project the part of ``frame`` that sees ``workspace`` (all of it when None).
    Holes (depth 0), non-finite depth and depth beyond ``max_range_m`` are not valid."""
    intr = frame.intrinsics
    pose = np.asarray(frame.camera_pose, dtype=np.float64)
    depth = np.asarray(frame.depth)
    h, w = depth.shape
    if (h, w) != (intr.height, intr.width):
        raise ValueError(f"depth is {w}x{h} but the intrinsics say {intr.width}x{intr.height}")
    r0, r1, c0, c1 = roi = workspace_roi(intr, pose, workspace)
    d = np.asarray(depth[r0:r1, c0:c1], dtype=np.float32)
    ru, rv = _pixel_rays(intr)
    ru, rv = ru[c0:c1][None, :], rv[r0:r1][:, None]
    rot, t = pose[:3, :3].astype(np.float32), pose[:3, 3].astype(np.float32)
    xyz = np.empty((3, r1 - r0, c1 - c0), dtype=np.float32)
    for k in range(3):
        ray = rot[k, 0] * ru + rot[k, 1] * rv + rot[k, 2]  # base-frame axis k of the ray
        np.multiply(d, ray, out=xyz[k])
        xyz[k] += t[k]
    with np.errstate(invalid="ignore"):
        valid = (d > 0) & (d < max_range_m)
        if workspace is not None:
            for k, (lo, hi) in enumerate((workspace.x, workspace.y, workspace.z)):
                valid &= (xyz[k] >= lo) & (xyz[k] <= hi)
    rgb = np.asarray(frame.rgb)[r0:r1, c0:c1]
    return OrganizedCloud(xyz, valid, rgb, roi, (h, w), pose, float(frame.stamp_s), d)


def _grid_normals(xyz: np.ndarray, mask: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                  pts: np.ndarray, viewpoint: np.ndarray, step: int,
                  max_jump_m: float) -> np.ndarray:
    """Normals of the masked pixels from the cross product of their image-row and
    image-column tangents, taken ``step`` pixels either side: the cost of a few gathers
    instead of a k-d tree per point. A neighbour counts only when it is masked too and
    within ``max_jump_m`` (so an edge never mixes two surfaces); where both sides count the
    difference is central, else one-sided; thin structures retry with the next pixel, and
    then borrow a neighbour's normal. The few points left (isolated pixels) get NaN, and
    segmentation leaves them out of the objects."""
    h, w = mask.shape
    n = rows.shape[0]
    fx, fy, fz = (xyz[k].reshape(-1) for k in range(3))
    flat_mask = mask.reshape(-1)
    flat = rows.astype(np.int64) * w + cols
    px, py, pz = pts[:, 0], pts[:, 1], pts[:, 2]
    jump2 = np.float32(max_jump_m ** 2)
    tangents = []
    for pos, size, stride in ((cols, w, 1), (rows, h, w)):
        t = np.zeros((3, n), dtype=np.float32)
        ok = np.zeros(n, dtype=bool)
        for s in (step, 1) if step > 1 else (1,):
            got = np.zeros(n, dtype=bool)
            for sign in (1, -1):
                inside = (pos >= s) if sign < 0 else (pos < size - s)
                nb = np.where(inside, flat + sign * s * stride, flat)
                dx, dy, dz = fx[nb] - px, fy[nb] - py, fz[nb] - pz
                good = inside & flat_mask[nb] & (dx * dx + dy * dy + dz * dz < jump2) & ~ok
                g = good.astype(np.float32) * np.float32(sign)
                t[0] += dx * g
                t[1] += dy * g
                t[2] += dz * g
                got |= good
            ok |= got
            if ok.all():
                break
        tangents.append((t, ok))
    (u, oku), (v, okv) = tangents
    nrm = np.stack([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                    u[0] * v[1] - u[1] * v[0]])
    length = np.sqrt((nrm * nrm).sum(axis=0))
    ok = oku & okv & (length > 1e-12)
    # unit length, facing the camera
    view = viewpoint.astype(np.float32)[:, None] - pts.T
    facing = np.where((nrm * view).sum(axis=0) < 0, np.float32(-1), np.float32(1))
    nrm *= np.where(ok, facing / np.where(ok, length, 1), np.float32(np.nan))
    nrm = np.ascontiguousarray(nrm.T)
    bad = np.flatnonzero(~ok)
    if bad.size and ok.any():  # borrow the normal of an 8-neighbour on the same surface
        index = np.full(h * w, -1, dtype=np.int32)
        index[flat] = np.arange(n, dtype=np.int32)
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
            r, c = rows[bad] + dr, cols[bad] + dc
            inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            j = np.where(inside, index[np.where(inside, r * w + c, 0)], -1)
            j = np.where(j >= 0, j, bad)
            d = pts[j] - pts[bad]
            good = ok[j] & (np.einsum("ij,ij->i", d, d) < max_jump_m ** 2)
            nrm[bad[good]] = nrm[j[good]]
            ok[bad[good]] = True
            bad = bad[~good]
            if bad.size == 0:
                break
    return nrm


def estimate_normals(points: np.ndarray, viewpoint: np.ndarray, k: int = 12) -> np.ndarray:
    """Unit normals (Nx3 float32, facing ``viewpoint``) from PCA of each point's ``k``
    nearest neighbours: the general method, for clouds without an image behind them."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    view = np.asarray(viewpoint, dtype=np.float64) - pts
    if pts.shape[0] < 3:  # too few for a plane: face the camera
        return (view / np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)).astype(
            np.float32)
    _, idx = cKDTree(pts).query(pts, k=min(k, pts.shape[0]))
    nb = pts[idx]
    nb -= nb.mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    out = vecs[:, :, 0].astype(np.float32)
    out[np.einsum("ij,ij->i", out, view) < 0] *= -1.0
    return out


def frame_to_cloud(frame: RGBDFrame, workspace: Workspace | None = DEFAULT_WORKSPACE,
                   max_range_m: float = 4.0) -> Cloud:
    """Every valid point of ``frame`` inside ``workspace`` as a :class:`Cloud`."""
    return organize(frame, workspace, max_range_m).to_cloud()
