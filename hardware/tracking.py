"""The person seen by a camera: body position, reaching hand and height from RGB-D frames alone.

Depth segmentation, no learned model (MediaPipe's pose weights would pull jax and an old
protobuf into the distribution, and a person's 3-D hand still needs depth): each frame's depth
pixels go to the base frame with the camera's pose; the floor, the table top (and what lies
below it), the arm itself (inside its links' convex collision meshes, posed from its joint
state) and anything out of range are dropped; what is left is clustered in a voxel grid; the
person is the biggest cluster that rises as high as a standing person's head, with the parts
that come within ``join_m`` of it (an arm whose shoulder the head hides), not the objects on
the table. Then:

- height: the top of the cluster above the floor;
- body: the axis of the torso (a circle fitted to its visible surface in a band of heights
  between hip and chest), at the base frame's z = 0 (as the simulated person's body is); the
  head's middle (a sphere fitted to it) when the torso is hidden;
- hand: the person's extremity toward the robot (along the line from their body to the
  robot's base, the way a person at the table faces), the middle of its last few centimetres,
  set back by ``hand_offset_m`` to the hand's centre and ``hand_drop_m`` down (a camera
  looking down on the table sees the hand's upper side); none when nothing reaches out past
  ``hand_out_m`` from the body's axis (the hand is hidden, behind the object or the arm).

Whether the hand is closed is not estimated (``hand_closed`` is always False): the tree never
reads it. It lets go on the F/T sensor's pull with the hand near the object, and its safety
separation uses the hand's position only.

No py_trees here, no behaviours: this is the hardware layer.
"""

from __future__ import annotations

import functools
import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hardware.interfaces import Arm, Camera, DeviceNotConnected, HumanSensor, HumanState, RGBDFrame


@dataclass(frozen=True)
class TrackerParams:
    """Where the room's fixed surfaces are (base frame, m) and how the tracker works."""

    floor_z_m: float = -0.75
    table_x_m: tuple[float, float] = (0.10, 1.00)
    table_y_m: tuple[float, float] = (-0.65, 0.65)
    table_z_m: float = 0.0
    stride: int = 1  # every stride-th pixel of each row and column
    max_range_m: float = 4.0
    voxel_m: float = 0.04
    min_points: int = 120
    min_top_m: float = 1.0  # above the floor: a cluster reaching this high is a person
    robot_margin_m: float = 0.02
    join_m: float = 0.12  # a part this close to the person is theirs (an arm seen apart)
    torso_search_m: float = 0.17  # around the head: the torso, not the arms beside it
    hand_out_m: float = 0.21  # an extremity nearer the body's axis is its torso, not a hand
    hand_cap_m: float = 0.03
    hand_offset_m: float = 0.02
    hand_drop_m: float = 0.035


@dataclass(frozen=True)
class Estimate:
    """One frame's person, ``None`` where not seen."""

    body: np.ndarray | None
    hand: np.ndarray | None
    height_m: float | None
    points: int = 0


def frame_points(frame: RGBDFrame, stride: int, max_range_m: float) -> np.ndarray:
    """The frame's depth pixels (every ``stride``-th) as points (N x 3) in the base frame."""
    k = frame.intrinsics
    depth = frame.depth[::stride, ::stride]
    v, u = np.mgrid[0:frame.depth.shape[0]:stride, 0:frame.depth.shape[1]:stride]
    ok = (depth > 0) & (depth < max_range_m)
    z = depth[ok].astype(np.float64)
    cam = np.stack(((u[ok] - k.cx) / k.fx * z, (v[ok] - k.cy) / k.fy * z, z), axis=1)
    pose = frame.camera_pose
    return cam @ pose[:3, :3].T + pose[:3, 3]


class RobotShape:
    """The FR3's links as their convex collision meshes, posed from joint angles: points
    inside one (or within a margin of it) belong to the robot, not the person. A bounding box
    around each mesh picks the points worth the exact test."""

    def __init__(self) -> None:
        import mujoco
        from scipy.spatial import ConvexHull

        from hardware.fr3 import arm_mjcf

        self._mujoco = mujoco
        self.model = mujoco.MjModel.from_xml_string(arm_mjcf())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.geoms = np.array([g for g in range(m.ngeom)
                               if m.geom_contype[g] and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH])
        self.planes = []  # per geom: the hull's faces (normal, offset) in the geom's frame
        for g in self.geoms:
            mesh = m.geom_dataid[g]
            start, count = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            self.planes.append(ConvexHull(m.mesh_vert[start:start + count]).equations)

    def inside(self, points: np.ndarray, q: np.ndarray, gripper_width_m: float,
               margin_m: float) -> np.ndarray:
        m, d = self.model, self.data
        d.qpos[:7] = q
        d.qpos[7:9] = gripper_width_m / 2
        self._mujoco.mj_kinematics(m, d)
        near = np.linalg.norm(points, axis=1) < 1.4  # the arm reaches 1.2 m from its base
        hit = np.zeros(len(points), dtype=bool)
        idx = np.nonzero(near)[0]
        if not len(idx):
            return hit
        p = points[idx]
        inside = np.zeros(len(idx), dtype=bool)
        for g, planes in zip(self.geoms, self.planes):
            rot = d.geom_xmat[g].reshape(3, 3)
            local = (p - d.geom_xpos[g]) @ rot
            box = np.all(np.abs(local - m.geom_aabb[g][:3]) <= m.geom_aabb[g][3:] + margin_m,
                         axis=1)
            cand = np.nonzero(box & ~inside)[0]
            if len(cand):
                gap = local[cand] @ planes[:, :3].T + planes[:, 3]
                inside[cand[gap.max(axis=1) <= margin_m]] = True
        hit[idx] = inside
        return hit


@functools.lru_cache(maxsize=1)
def robot_shape() -> RobotShape:
    return RobotShape()


def person_points(points: np.ndarray, params: TrackerParams, q: np.ndarray | None = None,
                  gripper_width_m: float = 0.08) -> np.ndarray:
    """The points of the person: the biggest cluster, off the floor, the table and the arm,
    that rises to a standing person's head (none: an empty array)."""
    p = params
    z = points[:, 2]
    edge = 0.03  # the table's edges and sides, seen at a slant, with depth noise
    over_table = (points[:, 0] > p.table_x_m[0] - edge) & (points[:, 0] < p.table_x_m[1] + edge) \
        & (points[:, 1] > p.table_y_m[0] - edge) & (points[:, 1] < p.table_y_m[1] + edge)
    keep = (z > p.floor_z_m + 0.03) & ~(over_table & (z < p.table_z_m + 0.015))
    pts = points[keep]
    if q is not None and len(pts):
        pts = pts[~robot_shape().inside(pts, q, gripper_width_m, p.robot_margin_m)]
    if len(pts) < p.min_points:
        return np.zeros((0, 3))
    from scipy import ndimage

    cells = np.floor((pts - pts.min(axis=0)) / p.voxel_m).astype(np.int64)
    shape = cells.max(axis=0) + 1
    grid = np.zeros(shape, dtype=bool)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    point_label = labels[cells[:, 0], cells[:, 1], cells[:, 2]]
    counts = np.bincount(point_label, minlength=n + 1)
    tops = np.full(n + 1, -np.inf)
    np.maximum.at(tops, point_label, pts[:, 2])
    tall = (tops >= p.floor_z_m + p.min_top_m) & (counts >= p.min_points)
    tall[0] = False
    if not tall.any():
        return np.zeros((0, 3))
    best = int(np.argmax(np.where(tall, counts, -1)))
    person = point_label == best
    # an arm whose shoulder the head or the torso hides is a cluster of its own: join what
    # comes within join_m of the person, but not what lies on the table (the objects)
    from scipy.spatial import cKDTree

    for _ in range(2):
        tree = cKDTree(pts[person])
        joined = False
        for label in np.nonzero(counts >= 10)[0]:
            if label == 0 or person[point_label == label].any():
                continue
            part = pts[point_label == label]
            on_table = part[:, 2].max() < p.table_z_m + 0.15 and \
                np.all((part[:, 0] > p.table_x_m[0]) & (part[:, 0] < p.table_x_m[1]) &
                       (part[:, 1] > p.table_y_m[0]) & (part[:, 1] < p.table_y_m[1]))
            if on_table:
                continue
            dist, _ = tree.query(part, distance_upper_bound=p.join_m)
            if np.isfinite(dist).any():
                person |= point_label == label
                joined = True
        if not joined:
            break
    return pts[person]


def _circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (Kasa) through points in the plane: centre, radius."""
    a = np.column_stack((2 * xy, np.ones(len(xy))))
    b = (xy ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    centre = sol[:2]
    return centre, float(np.sqrt(max(sol[2] + centre @ centre, 0.0)))


def _sphere(pts: np.ndarray) -> np.ndarray:
    a = np.column_stack((2 * pts, np.ones(len(pts))))
    sol, *_ = np.linalg.lstsq(a, (pts ** 2).sum(axis=1), rcond=None)
    return sol[:3]


def estimate(points: np.ndarray, params: TrackerParams) -> Estimate:
    """Body, hand and height from the person's points (``person_points``)."""
    if len(points) < params.min_points:
        return Estimate(None, None, None, len(points))
    p = params
    top = float(np.percentile(points[:, 2], 99.8))
    height = top - p.floor_z_m
    head_pts = points[points[:, 2] > top - 0.18]
    head = head_pts[:, :2].mean(axis=0)
    if len(head_pts) >= 10:
        centre = _sphere(head_pts)
        if np.linalg.norm(centre[:2] - head) < 0.15:
            head = centre[:2]
    band = points[(points[:, 2] > p.floor_z_m + 0.50 * height) &
                  (points[:, 2] < p.floor_z_m + 0.72 * height)]
    band = band[np.linalg.norm(band[:, :2] - head, axis=1) < p.torso_search_m]
    body = head
    if len(band) >= 30:  # the torso's visible surface, the arms beside it left out
        xy = band[:, :2]
        centre, radius = _circle(xy)
        for _ in range(2):
            near = np.abs(np.linalg.norm(xy - centre, axis=1) - radius) < 0.015
            if near.sum() < 30:
                break
            xy = xy[near]
            centre, radius = _circle(xy)
        if 0.06 < radius < 0.30 and np.linalg.norm(centre - head) < 0.10:
            body = centre
    facing = -body / max(float(np.linalg.norm(body)), 1e-6)  # toward the robot's base
    limbs = points[(points[:, 2] > p.floor_z_m + 0.3 * height) & (points[:, 2] < top - 0.25)]
    hand = None
    if len(limbs):
        proj = (limbs[:, :2] - body) @ facing
        tip = int(np.argmax(proj))
    if len(limbs) and proj[tip] >= p.hand_out_m:  # else only the torso: the hand is hidden
        cap = limbs[(proj > proj[tip] - p.hand_cap_m) &
                    (np.linalg.norm(limbs - limbs[tip], axis=1) < 0.10)]
        hand = cap.mean(axis=0)
        hand[:2] -= facing * p.hand_offset_m
        hand[2] -= p.hand_drop_m
    return Estimate(np.array([body[0], body[1], 0.0]), hand, round(height, 3), len(points))


def track(frame: RGBDFrame, params: TrackerParams, q: np.ndarray | None = None,
          gripper_width_m: float = 0.08) -> Estimate:
    """One frame's person (``q``: the arm's joint angles, to leave the arm out)."""
    pts = frame_points(frame, params.stride, params.max_range_m)
    person = person_points(pts, params, q, gripper_width_m)
    return estimate(person, params)


class CameraHumanSensor(HumanSensor):
    """A HumanSensor from an RGB-D camera facing the person: a frame at most every
    ``1 / rate_hz`` s of the clock (the HAL's: sim time in a simulation), the estimate kept
    between frames; the arm's joint state (and the gripper's width) to leave the arm out.
    Nobody seen: every position ``None`` (never the last one seen)."""

    def __init__(self, camera: Camera, arm: Arm | None, params: TrackerParams,
                 rate_hz: float = 12.0, clock: Callable[[], float] | None = None,
                 gripper=None, name: str = "human") -> None:
        self.camera, self.arm, self.gripper = camera, arm, gripper
        self.params, self.period_s = params, 1.0 / rate_hz
        self.clock = clock or time.monotonic
        self.name = name
        self.timeout_s = getattr(camera, "timeout_s", 1.0)
        self._connected = False
        self._state: HumanState | None = None
        self._frame_at = -np.inf
        self.last_latency_s: float | None = None  # tracking a frame (s of wall time)
        self.last_capture_s: float | None = None  # getting the frame (s of wall time)
        self.frames = 0
        # called with (frame, estimate) after each frame: a bench scores it there
        self.on_frame: Callable[[RGBDFrame, Estimate], None] | None = None

    def connect(self) -> None:
        if not self.camera.is_connected:
            self.camera.connect()
        # the first frame is not the one to pay for loading these (0.5 s)
        for module in ("scipy.ndimage", "scipy.spatial"):
            importlib.import_module(module)

        if self.arm is not None:
            robot_shape()
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False
        self.camera.disconnect()

    @property
    def is_connected(self) -> bool:
        return self._connected

    def human_state(self) -> HumanState:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        now = self.clock()
        if self._state is None or now - self._frame_at >= self.period_s - 1e-9:
            started = time.perf_counter()
            frame = self.camera.capture()
            # the arm left out where its joint state is known (hw check reads one device
            # at a time: the arm is not connected then)
            arm = self.arm if self.arm is not None and self.arm.is_connected else None
            q = arm.joint_state().position if arm is not None else None
            hand = self.gripper if self.gripper is not None and self.gripper.is_connected \
                else None
            width = hand.width() if hand is not None else 0.08
            captured = time.perf_counter()
            est = track(frame, self.params, q, width)
            self.last_capture_s = captured - started
            self.last_latency_s = time.perf_counter() - captured
            self.frames += 1
            if self.on_frame is not None:
                self.on_frame(frame, est)
            self._frame_at = now
            self._state = HumanState(est.body, est.hand, False, frame.stamp_s, est.height_m)
        return self._state

    def read(self) -> dict:
        s = self.human_state()

        def vec(a):
            return None if a is None else [round(float(x), 3) for x in a]

        return {"body_position_m": vec(s.body_position), "hand_position_m": vec(s.hand_position),
                "height_m": s.height_m, "hand_closed": s.hand_closed,
                "latency_ms": None if self.last_latency_s is None
                else round(self.last_latency_s * 1000, 1)}
