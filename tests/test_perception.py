"""Perception: the pipeline on synthetic clouds with known answers, then on the MuJoCo
backend (known scenes, empty table, an object partly out of view, depth holes, touching
objects, the robot's hand in view), and the ``Perceive`` behaviour ticked step by step."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import threading
import time
from types import SimpleNamespace

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from behaviors.perception import UNKNOWN, DetectedObject, perceive
from behaviors.perception import behaviour as behaviour_module
from behaviors.perception.behaviour import OBJECTS_KEY, STAMP_KEY, Perceive
from behaviors.perception.cloud import Cloud, estimate_normals, frame_to_cloud
from behaviors.perception.describe import (
    COLOR_NAMES,
    classify,
    describe_cluster,
    name_color,
    point_color_labels,
    shape_features,
)
from behaviors.perception.segment import (
    SegmentConfig,
    euclidean_clusters,
    fit_plane,
    segment_cloud,
)
from hardware.interfaces import RGBDFrame

CAMERA = np.array([1.05, 0.0, 0.80])  # where the table camera is: synthetic views match it
RGB = {  # the vocabulary's colours (hardware/mujoco/objects.py), 0..1
    "red": (0.85, 0.08, 0.08), "green": (0.10, 0.65, 0.15), "blue": (0.10, 0.22, 0.85),
    "yellow": (0.95, 0.85, 0.10), "orange": (1.00, 0.48, 0.02), "purple": (0.50, 0.12, 0.68),
}
GREY = (0.55, 0.53, 0.50)


# ---------------------------------------------------------------- synthetic clouds


def _shade(color: tuple[float, float, float], normals: np.ndarray) -> np.ndarray:
    """Lambert shading from a light above plus ambient, clipped like a camera (uint8)."""
    light = 0.35 + 1.0 * np.clip(normals[:, 2], 0, 1)[:, None]
    return (np.clip(np.asarray(color)[None] * light, 0, 1) * 255).astype(np.uint8)


def _grid(n_u: int, n_v: int) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.linspace(0, 1, n_u), np.linspace(0, 1, n_v), indexing="ij")
    return u.ravel(), v.ravel()


def _visible(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", normals, CAMERA - points) > 0


def _cylinder(x, y, r, z0, z1, spacing=0.0025, inward=False):
    n_a = max(8, int(2 * math.pi * r / spacing))
    n_z = max(2, int((z1 - z0) / spacing))
    a, t = _grid(n_a, n_z)
    a *= 2 * math.pi
    pts = np.stack([x + r * np.cos(a), y + r * np.sin(a), z0 + t * (z1 - z0)], axis=1)
    nrm = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1) * (-1 if inward else 1)
    return pts, nrm


def _disc(x, y, r_in, r_out, z, spacing=0.0025):
    g = np.arange(-r_out, r_out + 1e-9, spacing)
    gx, gy = np.meshgrid(g, g)
    rr = np.hypot(gx, gy).ravel()
    keep = (rr <= r_out) & (rr >= r_in)
    pts = np.stack([x + gx.ravel()[keep], y + gy.ravel()[keep], np.full(keep.sum(), z)], axis=1)
    return pts, np.tile([0.0, 0.0, 1.0], (pts.shape[0], 1))


def _box(x, y, yaw, hx, hy, hz, z0=0.0, spacing=0.0025):
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1, 1):
            half = [hx, hy, hz]
            others = [k for k in range(3) if k != axis]
            n_a = max(2, int(2 * half[others[0]] / spacing))
            n_b = max(2, int(2 * half[others[1]] / spacing))
            a, b = _grid(n_a, n_b)
            p = np.zeros((a.shape[0], 3))
            p[:, axis] = sign * half[axis]
            p[:, others[0]] = (2 * a - 1) * half[others[0]]
            p[:, others[1]] = (2 * b - 1) * half[others[1]]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    p, n = np.vstack(pts), np.vstack(nrm)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return p @ rot.T + [x, y, z0 + hz], n @ rot.T


def _sphere(x, y, r, spacing=0.0025):
    n = int(4 * math.pi * r * r / spacing ** 2)
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = math.pi * (1 + 5 ** 0.5) * i
    nrm = np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)
    return np.array([x, y, r]) + r * nrm, nrm


def synthetic_object(kind: str, x: float, y: float, yaw: float = 0.0) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """Points and normals of the camera-facing surfaces of one vocabulary object."""
    parts = []
    if kind == "ball":
        parts.append(_sphere(x, y, 0.032))
    elif kind == "box":
        parts.append(_box(x, y, yaw, 0.025, 0.035, 0.030))
    elif kind == "can":
        parts += [_cylinder(x, y, 0.033, 0.0, 0.115), _disc(x, y, 0.0, 0.033, 0.115)]
    elif kind == "bottle":
        parts += [_cylinder(x, y, 0.030, 0.0, 0.13), _disc(x, y, 0.0215, 0.030, 0.13),
                  _cylinder(x, y, 0.0215, 0.13, 0.15), _disc(x, y, 0.013, 0.0215, 0.15),
                  _cylinder(x, y, 0.013, 0.15, 0.19), _disc(x, y, 0.0, 0.013, 0.19)]
    elif kind == "cup":
        parts += [_cylinder(x, y, 0.036, 0.0, 0.085), _disc(x, y, 0.030, 0.036, 0.085),
                  _cylinder(x, y, 0.030, 0.008, 0.085, inward=True),
                  _box(x + 0.046 * math.cos(yaw), y + 0.046 * math.sin(yaw), yaw,
                       0.012, 0.005, 0.026, z0=0.047 - 0.026)]
    pts = np.vstack([p for p, _ in parts])
    nrm = np.vstack([n for _, n in parts])
    keep = _visible(pts, nrm) & (pts[:, 2] > -1e-9)
    return pts[keep], nrm[keep]


def table_points(rng: np.random.Generator, spacing: float = 0.004, tilt=(0.0, 0.0),
                 z0: float = 0.0, noise: float = 0.0005) -> np.ndarray:
    g = np.arange(0.28, 0.80, spacing)
    h = np.arange(-0.40, 0.40, spacing)
    gx, gy = np.meshgrid(g, h)
    z = z0 + tilt[0] * gx + tilt[1] * gy + rng.normal(0, noise, gx.shape)
    return np.stack([gx.ravel(), gy.ravel(), z.ravel()], axis=1)


def scene_cloud(objects: list[tuple[str, str, float, float, float]], seed: int = 0,
                holes: float = 0.0) -> Cloud:
    """A table with objects (kind, colour, x, y, yaw), shaded, with depth noise; ``holes``
    drops that share of the points at random."""
    rng = np.random.default_rng(seed)
    table = table_points(rng)
    pts, cols = [table], [_shade(GREY, np.tile([0, 0, 1.0], (len(table), 1)))]
    for kind, color, x, y, yaw in objects:
        p, n = synthetic_object(kind, x, y, yaw)
        p = p + rng.normal(0, 0.0004, p.shape)
        pts.append(p)
        cols.append(_shade(RGB[color], n))
    points, colors = np.vstack(pts), np.vstack(cols)
    if holes:
        keep = rng.random(len(points)) >= holes
        points, colors = points[keep], colors[keep]
    return Cloud.from_points(points, colors)


def describe_all(cloud: Cloud, config: SegmentConfig | None = None) -> list[DetectedObject]:
    seg = segment_cloud(cloud, config or SegmentConfig())
    assert seg.plane is not None
    frame = seg.plane.frame()
    out = []
    for idx, trunc in zip(seg.clusters, seg.truncated):
        obj = describe_cluster(len(out), seg.objects.points[idx], seg.objects.colors[idx],
                               seg.objects.normals[idx], frame, seg.plane.offset, trunc)
        if obj is not None:
            out.append(obj)
    return out


# ---------------------------------------------------------------- plane


def test_plane_fit_finds_a_tilted_table_among_outliers():
    rng = np.random.default_rng(1)
    table = table_points(rng, tilt=(0.02, -0.01), z0=0.003)
    clutter = rng.uniform([0.3, -0.3, 0.01], [0.7, 0.3, 0.2], size=(len(table) // 2, 3))
    pts = np.vstack([table, clutter])
    plane = fit_plane(pts, np.random.default_rng(0))
    expected = np.array([-0.02, 0.01, 1.0]) / np.linalg.norm([-0.02, 0.01, 1.0])
    assert math.degrees(math.acos(min(1.0, float(plane.normal @ expected)))) < 0.2
    assert abs(float(plane.height(np.array([[0.5, 0.1, 0.003 + 0.01 - 0.001]]))[0])) < 0.001
    assert plane.rms_m < 0.001
    # seeded: the same answer every time
    again = fit_plane(pts, np.random.default_rng(0))
    assert np.array_equal(plane.normal, again.normal) and plane.offset == again.offset


def test_plane_fit_refuses_a_cloud_without_a_plane_or_with_a_wall_only():
    rng = np.random.default_rng(2)
    assert fit_plane(rng.uniform(0, 0.5, size=(5000, 3)), rng) is None
    wall = np.stack([np.full(4000, 0.5), rng.uniform(-0.3, 0.3, 4000),
                     rng.uniform(0, 0.4, 4000)], axis=1)
    assert fit_plane(wall, rng) is None  # vertical: not a table
    assert fit_plane(np.zeros((0, 3)), rng) is None


# ---------------------------------------------------------------- clustering


def test_empty_cloud_and_bare_table_give_no_objects():
    seg = segment_cloud(Cloud.from_points(np.zeros((0, 3))))
    assert seg.plane is None and seg.clusters == []
    bare = scene_cloud([])
    assert describe_all(bare) == []


def test_separate_objects_are_separate_clusters_with_their_points():
    cloud = scene_cloud([("ball", "red", 0.45, -0.2, 0), ("can", "blue", 0.6, 0.1, 0),
                         ("box", "green", 0.5, 0.2, 0.5)])
    objs = describe_all(cloud)
    assert sorted(o.label for o in objs) == ["blue can", "green box", "red ball"]
    for o in objs:
        assert len(o.points) == len(o.normals) == len(o.colors) > 200
        assert np.allclose(np.linalg.norm(o.normals, axis=1), 1.0, atol=1e-4)


def test_touching_objects_of_different_colours_are_split_by_colour():
    # two boxes face to face (x 0.525..0.575 and 0.575..0.625): together no wider than one
    # object may be, so only their colours tell them apart
    cloud = scene_cloud([("box", "red", 0.55, 0.0, 0.0), ("box", "blue", 0.60, 0.0, 0.0)])
    points = segment_cloud(cloud).objects.points
    assert len(euclidean_clusters(points)) == 1  # one blob by distance alone
    objs = describe_all(cloud)
    assert sorted(o.label for o in objs) == ["blue box", "red box"]
    for o in objs:
        x = 0.55 if o.color == "red" else 0.60
        assert np.linalg.norm(o.centroid - [x, 0.0, 0.03]) < 0.004


def test_touching_objects_of_one_colour_are_split_by_footprint():
    cloud = scene_cloud([("ball", "green", 0.55, -0.032, 0), ("ball", "green", 0.55, 0.032, 0)])
    objs = describe_all(cloud)
    assert [o.label for o in objs] == ["green ball", "green ball"]
    ys = sorted(o.centroid[1] for o in objs)
    assert abs(ys[0] + 0.032) < 0.006 and abs(ys[1] - 0.032) < 0.006


def test_depth_holes_do_not_split_or_drop_objects():
    objects = [("cup", "yellow", 0.5, -0.1, 1.0), ("bottle", "purple", 0.62, 0.15, 0.0)]
    full = describe_all(scene_cloud(objects))
    holed = describe_all(scene_cloud(objects, holes=0.35))
    assert sorted(o.label for o in holed) == sorted(o.label for o in full) == [
        "purple bottle", "yellow cup"]
    for a in full:
        b = next(o for o in holed if o.label == a.label)
        assert np.linalg.norm(a.centroid - b.centroid) < 0.003


def test_a_fragment_cut_off_by_self_occlusion_joins_its_object():
    cloud = scene_cloud([("can", "orange", 0.55, 0.0, 0.0)])
    pts, cols = cloud.points, cloud.colors
    # a separate orange piece just behind the can's rim (like a cup's handle seen over it)
    piece = np.array([0.55 - 0.033 - 0.013, 0.0, 0.105]) + np.random.default_rng(3).uniform(
        -0.004, 0.004, size=(80, 3))
    cloud = Cloud.from_points(np.vstack([pts, piece]),
                              np.vstack([cols, np.tile(cols[-1], (80, 1))]))
    seg = segment_cloud(cloud)
    assert len(euclidean_clusters(seg.objects.points)) == 2  # apart by distance
    objs = describe_all(cloud)
    assert len(objs) == 1 and objs[0].label == "orange can" and len(objs[0].points) > 80


# ---------------------------------------------------------------- colour


@pytest.mark.parametrize("color", COLOR_NAMES)
def test_colour_names_hold_under_shading_and_highlights(color):
    base = np.asarray(RGB[color])
    light = np.linspace(0.3, 1.5, 25)[:, None]  # from deep shadow to overexposed
    shaded = np.clip(base[None] * light, 0, 1)
    highlight = np.clip(base[None] * 0.8 + np.linspace(0, 0.25, 10)[:, None], 0, 1)
    samples = (np.vstack([shaded, highlight]) * 255).astype(np.uint8)
    labels = point_color_labels(samples)
    assert np.all(labels == COLOR_NAMES.index(color)), samples[labels != COLOR_NAMES.index(color)]
    name, agree, colored = name_color(samples)
    assert (name, agree, colored) == (color, 1.0, 1.0)


def test_grey_white_skin_and_black_have_no_colour():
    samples = (np.array([GREY, (1, 1, 1), (0.9, 0.75, 0.6), (0.02, 0.02, 0.03),
                         (0.35, 0.35, 0.4), (0.5, 0.5, 0.5)]) * 255).astype(np.uint8)
    assert np.all(point_color_labels(samples) == -1)
    assert name_color(samples)[0] == UNKNOWN


def test_an_uncoloured_cluster_is_not_reported():
    # a grey block (the robot's hand, say) on the table is not one of the objects
    p, n = synthetic_object("box", 0.55, 0.0)
    rng = np.random.default_rng(0)
    table = table_points(rng)
    cloud = Cloud.from_points(np.vstack([table, p]),
                              np.vstack([_shade(GREY, np.tile([0, 0, 1.0], (len(table), 1))),
                                         _shade((0.9, 0.9, 0.9), n)]))
    assert describe_all(cloud) == []


# ---------------------------------------------------------------- kind


@pytest.mark.parametrize("kind", ["ball", "box", "can", "bottle", "cup"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, 2.5])
def test_kind_from_shape(kind, yaw):
    objs = describe_all(scene_cloud([(kind, "red", 0.55, 0.05, yaw)]))
    assert len(objs) == 1
    obj = objs[0]
    assert obj.kind == kind, obj.kind_scores
    assert obj.confidence >= 0.8
    assert obj.label == f"red {kind}"
    heights = {"ball": 0.064, "box": 0.06, "can": 0.115, "bottle": 0.19, "cup": 0.085}
    assert abs(obj.height_m - heights[kind]) < 0.003
    # the centroid is the centre of the body: on the axis, at half height
    assert np.linalg.norm(obj.centroid - [0.55, 0.05, heights[kind] / 2]) < 0.004


def test_shapes_outside_the_vocabulary_are_unknown():
    rng = np.random.default_rng(5)
    table = table_points(rng)
    odd = [_box(0.55, 0.0, 0.3, 0.08, 0.015, 0.02),  # a long flat bar
           _cylinder(0.55, 0.0, 0.05, 0.0, 0.03)]  # a wide low tin (side only)
    for p, n in odd:
        keep = _visible(p, n)
        cloud = Cloud.from_points(np.vstack([table, p[keep]]),
                                  np.vstack([_shade(GREY, np.tile([0, 0, 1.0], (len(table), 1))),
                                             _shade(RGB["blue"], n[keep])]))
        objs = describe_all(cloud)
        assert len(objs) == 1 and objs[0].kind == UNKNOWN and objs[0].color == "blue"
        assert objs[0].label == "blue object" and objs[0].confidence < 0.5


def test_classifier_confidence_drops_between_kinds():
    p, _ = synthetic_object("can", 0.55, 0.0)
    frame = np.eye(3)
    feats = shape_features(p, frame, 0.0)
    kind, conf, ranked = classify(feats)
    assert kind == "can" and conf > 0.9 and ranked[0][0] == "can"
    # stretched from a can's height towards a bottle's: less and less sure, then unknown
    confs = [classify(dataclasses.replace(feats, height=h))[1]
             for h in (0.115, 0.125, 0.135, 0.145, 0.155)]
    assert all(a >= b for a, b in itertools.pairwise(confs))
    kind, conf, _ = classify(dataclasses.replace(feats, height=0.15))
    assert kind == UNKNOWN and conf < 0.5


def test_normals_of_a_sphere_point_out_of_it():
    p, n_true = synthetic_object("ball", 0.55, 0.0)
    n = estimate_normals(p, CAMERA)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n, n_true), -1, 1)))
    assert np.median(angle) < 3 and np.percentile(angle, 95) < 10


def test_detected_object_is_frozen_and_labelled():
    obj = describe_all(scene_cloud([("box", "purple", 0.5, 0.0, 0.2)]))[0]
    assert obj.label == "purple box"
    with pytest.raises(dataclasses.FrozenInstanceError):
        obj.kind = "cup"
    assert obj.axes.shape == (3, 3) and obj.size.shape == (3,) and obj.centroid.shape == (3,)
    assert np.allclose(obj.axes.T @ obj.axes, np.eye(3), atol=1e-6)
    assert np.allclose(sorted(obj.size[:2]), [0.05, 0.07], atol=0.004)
    assert "purple box" in repr(obj)


# ---------------------------------------------------------------- MuJoCo backend


@pytest.fixture(scope="module")
def sim():
    """One simulated HAL for the module; each test loads its own scene."""
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    hal = build_hal(load_profile("sim"))
    hal.connect()
    yield hal
    hal.disconnect()


def load(hal, objects=(), camera=None, capture: bool = True):
    """Load a scene (kind, colour, x, y, yaw per object) and take a frame of it."""
    from hardware.mujoco.human import HumanConfig
    from hardware.mujoco.scene import CameraSpec, ObjectPlacement, SceneSpec

    placed = tuple(ObjectPlacement(*o) for o in objects)
    scene = SceneSpec(objects=placed, camera=camera or CameraSpec())
    hal.world.clear_faults()
    hal.world.load(scene, HumanConfig())
    return hal.camera.capture() if capture else None


def body_centre(truth: dict) -> np.ndarray:
    """Scoring only: the true centre of the body (axis, half height)."""
    return np.array([truth["position"][0], truth["position"][1], truth["height_m"] / 2])


KNOWN = [("cup", "red", 0.55, 0.12, 0.0), ("ball", "blue", 0.50, -0.15, 0.0),
         ("box", "green", 0.62, -0.02, 0.6), ("bottle", "yellow", 0.42, 0.05, 0.0),
         ("can", "purple", 0.68, 0.22, 1.0), ("box", "orange", 0.40, -0.27, 2.0)]


def test_sim_scene_with_known_objects(sim):
    frame = load(sim, KNOWN)
    result = perceive(frame)
    assert result.table_found and len(result.objects) == len(KNOWN)
    assert abs(result.plane[1]) < 0.002 and result.plane[0][2] > 0.999  # the table is z = 0
    for truth in sim.world.object_truth():
        obj = min(result.objects,
                  key=lambda o: np.linalg.norm(o.centroid[:2] - truth["position"][:2]))
        assert (obj.kind, obj.color) == (truth["kind"], truth["color"])
        assert np.linalg.norm(obj.centroid - body_centre(truth)) < 0.01
        assert obj.confidence > 0.9 and not obj.truncated
        assert obj.stamp_s == frame.stamp_s
        # the grasp planner's inputs: points on the object, unit normals towards the camera
        assert len(obj.points) > 300 and np.all(obj.points[:, 2] > 0.005)
        assert np.allclose(np.linalg.norm(obj.normals, axis=1), 1.0, atol=1e-4)
        view = frame.camera_pose[:3, 3] - obj.points
        assert np.all(np.einsum("ij,ij->i", obj.normals, view) > 0)
    assert sorted(result.timings_ms) == ["cloud", "describe", "segment"]


def test_sim_box_normals_match_its_faces(sim):
    frame = load(sim, [("box", "red", 0.55, 0.0, 0.0)])
    (box,) = perceive(frame).objects
    top = box.points[:, 2] > 0.055
    assert np.median(box.normals[top][:, 2]) > 0.99  # the top faces up
    front = box.points[:, 0] > 0.55 + 0.025 - 0.002  # the face towards the camera (+x)
    assert np.median(box.normals[front & ~top][:, 0]) > 0.97


def test_sim_empty_table(sim):
    result = perceive(load(sim, []))
    assert result.table_found and result.objects == []


def test_sim_object_partly_out_of_view(sim):
    from hardware.mujoco.scene import CameraSpec

    # the camera turned to the right: the can on the left is cut by the image border
    frame = load(sim, [("can", "green", 0.55, -0.35, 0.0), ("box", "red", 0.5, 0.1, 0.3)],
                 camera=CameraSpec(look_at=(0.52, 0.26, 0.0)))
    objs = perceive(frame).objects
    assert len(objs) == 2  # nothing invented from the cut-off part
    can = next(o for o in objs if o.color == "green")
    box = next(o for o in objs if o.color == "red")
    intr, world_to_cam = frame.intrinsics, np.linalg.inv(frame.camera_pose)
    cam = can.points @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    cols = intr.fx * cam[:, 0] / cam[:, 2] + intr.cx
    assert cols.min() < 1.0  # the can reaches the image's left border
    assert can.truncated and can.kind == UNKNOWN and can.label == "green object"
    assert box.kind == "box" and not box.truncated


def test_sim_depth_holes(sim):
    frame = load(sim, KNOWN[:4])
    rng = np.random.default_rng(0)
    depth = frame.depth.copy()
    depth[rng.random(depth.shape) < 0.3] = 0.0  # 30 % of the pixels unknown
    depth[:, 300:303] = 0.0  # and a stripe of dead columns
    depth[200:204, :] = np.nan  # and rows that a driver filled with NaN
    holed = dataclasses.replace(frame, depth=depth)
    objs = perceive(holed).objects
    assert sorted(o.label for o in objs) == sorted(f"{c} {k}" for k, c, *_ in KNOWN[:4])
    clean = {o.label: o for o in perceive(frame).objects}
    for o in objs:
        assert np.linalg.norm(o.centroid - clean[o.label].centroid) < 0.005
    assert len(frame_to_cloud(holed)) < 0.75 * len(frame_to_cloud(frame))


def test_sim_touching_objects(sim):
    # a red box against a blue can, a yellow cup against a yellow ball
    objs = perceive(load(sim, [("box", "red", 0.5, -0.1, 0.0), ("can", "blue", 0.5, -0.0325, 0.0),
                               ("cup", "yellow", 0.62, 0.15, 3.14),
                               ("ball", "yellow", 0.62, 0.218, 0.0)])).objects
    assert sorted(o.label for o in objs) == ["blue can", "red box", "yellow ball", "yellow cup"]


def test_sim_robot_and_person_are_not_objects(sim):
    load(sim, [("ball", "orange", 0.45, 0.28, 0.0)])
    # the hand above the table, right next to the ball
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (0.45, 0.18, 0.08)
    sim.arm.move_to_pose(pose, 0.5)
    for _ in range(100):
        sim.advance(0.05)
        if sim.arm.motion_progress().status.value != "running":
            break
    result = perceive(sim.camera.capture())
    assert [o.label for o in result.objects] == ["orange ball"]
    assert result.rejected >= 1  # the hand's clusters, seen and thrown away


# ---------------------------------------------------------------- the behaviour


@pytest.fixture
def blackboard():
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="test")
    client.register_key(key=OBJECTS_KEY, access=py_trees.common.Access.READ)
    client.register_key(key=STAMP_KEY, access=py_trees.common.Access.READ)
    yield client
    py_trees.blackboard.Blackboard.clear()


@contextlib.contextmanager
def busy_worker():
    """Hold the perception thread busy: work handed to it waits until the block ends."""
    gate = threading.Event()
    behaviour_module._shared_worker().submit(gate.wait, 10.0)
    try:
        yield
    finally:
        gate.set()


def drain_worker() -> None:
    """Wait until everything handed to the one worker thread so far is over (it runs jobs in
    order, so a job submitted now runs last)."""
    behaviour_module._shared_worker().submit(lambda: None).result(timeout=10.0)


def tick_until_done(behaviour: Perceive, timeout_s: float = 10.0) -> list[Status]:
    """Tick until the behaviour leaves RUNNING; every tick must leave feedback."""
    statuses = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        behaviour.tick_once()
        statuses.append(behaviour.status)
        assert behaviour.feedback_message
        if behaviour.status != Status.RUNNING:
            return statuses
        time.sleep(0.005)
    raise AssertionError("Perceive never finished")


def test_perceive_runs_then_succeeds_with_objects_on_the_blackboard(sim, blackboard):
    load(sim, KNOWN[:3])
    perceive_ = Perceive()
    perceive_.setup(hal=sim)
    try:
        with busy_worker():  # the pipeline cannot finish yet: the tick must not wait for it
            t0 = time.monotonic()
            perceive_.tick_once()
            assert time.monotonic() - t0 < 0.5  # one capture, no pipeline
            assert perceive_.status == Status.RUNNING
            assert perceive_.feedback_message.startswith("looking at the table")
            perceive_.tick_once()
            assert perceive_.status == Status.RUNNING
        statuses = tick_until_done(perceive_)
        assert statuses[-1] == Status.SUCCESS, perceive_.feedback_message
        assert set(statuses[:-1]) <= {Status.RUNNING}
        objects = blackboard.get(OBJECTS_KEY)
        assert sorted(o.label for o in objects) == ["blue ball", "green box", "red cup"]
        assert all(isinstance(o, DetectedObject) for o in objects)
        assert blackboard.get(STAMP_KEY) == pytest.approx(sim.now(), abs=0.01)
        assert perceive_.feedback_message.startswith("3 objects: ")
        assert "red cup" in perceive_.feedback_message
        # ticked again it looks again: a fresh frame, a fresh result
        assert tick_until_done(perceive_)[-1] == Status.SUCCESS
    finally:
        perceive_.shutdown()


def test_perceive_on_an_empty_table_succeeds_with_no_objects(sim, blackboard):
    load(sim, [])
    perceive_ = Perceive()
    perceive_.setup(hal=sim)
    try:
        assert tick_until_done(perceive_)[-1] == Status.SUCCESS
        assert blackboard.get(OBJECTS_KEY) == []
        assert "empty" in perceive_.feedback_message
    finally:
        perceive_.shutdown()


def test_perceive_fails_on_a_camera_fault(sim, blackboard):
    load(sim, KNOWN[:2])
    sim.world.inject_fault("camera", "error")
    perceive_ = Perceive()
    perceive_.setup(hal=sim)
    try:
        assert tick_until_done(perceive_)[-1] == Status.FAILURE
        assert perceive_.feedback_message.startswith("camera fault")
        assert not blackboard.exists(OBJECTS_KEY)
    finally:
        sim.world.clear_faults()
        perceive_.shutdown()


def test_perceive_halted_drops_its_result(sim, blackboard):
    load(sim, KNOWN[:2])
    perceive_ = Perceive()
    perceive_.setup(hal=sim)
    try:
        with busy_worker():
            perceive_.tick_once()
            assert perceive_.status == Status.RUNNING
            perceive_.stop(Status.INVALID)  # a higher priority took over
        assert perceive_.status == Status.INVALID
        assert perceive_.feedback_message == "cancelled"
        drain_worker()  # whatever was handed to the worker is over ...
        assert not blackboard.exists(OBJECTS_KEY)  # ... and its result was never written
    finally:
        perceive_.shutdown()


class RecordedCamera:
    """A camera that returns a recorded frame, after ``delay_s`` (from any thread)."""

    def __init__(self, frame: RGBDFrame, delay_s: float = 0.0) -> None:
        self.frame, self.delay_s = frame, delay_s

    def capture(self) -> RGBDFrame:
        time.sleep(self.delay_s)
        return self.frame


def test_perceive_can_capture_in_the_worker_and_times_out(sim, blackboard):
    frame = load(sim, KNOWN[:2])
    hal = SimpleNamespace(camera=RecordedCamera(frame))
    perceive_ = Perceive(capture_in_worker=True)
    perceive_.setup(hal=hal)
    assert tick_until_done(perceive_)[-1] == Status.SUCCESS
    assert sorted(o.label for o in blackboard.get(OBJECTS_KEY)) == ["blue ball", "red cup"]
    hal.camera.delay_s = 0.5  # a camera that hangs
    slow = Perceive("Slow", capture_in_worker=True, timeout_s=0.1)
    slow.setup(hal=hal)
    t0 = time.monotonic()
    statuses = tick_until_done(slow)
    assert statuses[-1] == Status.FAILURE and Status.RUNNING in statuses
    assert slow.feedback_message == "no perception result within 0.1 s"
    assert time.monotonic() - t0 < 0.4  # it did not wait for the camera
    drain_worker()  # the hung capture ends before the next test uses the thread


def test_perceive_fails_when_no_table_is_in_view(sim, blackboard):
    frame = load(sim, KNOWN[:2])
    blind = dataclasses.replace(frame, depth=np.zeros_like(frame.depth))  # all holes
    result = perceive(blind)
    assert not result.table_found and result.objects == []
    perceive_ = Perceive()
    perceive_.setup(hal=SimpleNamespace(camera=RecordedCamera(blind)))
    assert tick_until_done(perceive_)[-1] == Status.FAILURE
    assert perceive_.feedback_message.startswith("no table in view")
    assert not blackboard.exists(OBJECTS_KEY)


def test_perceive_needs_a_hal():
    with pytest.raises(KeyError, match="hal"):
        Perceive().setup()
    with pytest.raises(RuntimeError, match="setup"):
        Perceive().initialise()


def test_perceive_in_a_tree(sim, blackboard):
    load(sim, KNOWN[3:5])
    root = py_trees.composites.Sequence("Task", memory=True, children=[Perceive("Look")])
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(hal=sim)
    try:
        for _ in range(2000):
            tree.tick()
            if root.status != Status.RUNNING:
                break
            time.sleep(0.005)
        assert root.status == Status.SUCCESS
        assert sorted(o.label for o in blackboard.get(OBJECTS_KEY)) == [
            "purple can", "yellow bottle"]
    finally:
        tree.shutdown()


def test_perception_uses_only_the_frame(sim):
    """The same frame perceived twice gives the same answer; the world's state is never read
    (a frame of one scene, perceived after the world moved on to another, still shows it)."""
    frame = load(sim, KNOWN[:3])
    first = perceive(frame)
    load(sim, [])
    second = perceive(frame)
    assert [o.label for o in first.objects] == [o.label for o in second.objects]
    assert all(np.array_equal(a.centroid, b.centroid)
               for a, b in zip(first.objects, second.objects))
    assert isinstance(frame, RGBDFrame)
