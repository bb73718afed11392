"""Grasp stage: the planners on synthetic clouds with known answers, the IK, and tick tests of
the grasp's trees on the MuJoCo backend (plan, then the product file's ExecuteGrasp tree):
which steps finished, with what status and feedback, and the attempts recorded."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Access, Status

from behaviors.grasp.antipodal import (
    estimate_axis,
    extrude_top,
    mirror_complete,
    one_sided,
    plan_grasps,
)
from behaviors.grasp.behaviour import (
    ACTIVE_KEY,
    ATTEMPTS_KEY,
    OBJECTS_KEY,
    PLAN_KEY,
    REPERCEIVE_KEY,
    TARGET_KEY,
    TOLERANCE_M,
    PlanGrasp,
)
from behaviors.grasp.ik import DIP_M, IKSolver, plan_joint_move
from behaviors.grasp.naive import pca_normals_all_pairs, plan_grasps_naive
from behaviors.grasp.types import GraspPlan
from behaviors.perception.types import DetectedObject
from behaviors.work import wait_for_background_work
from hardware.fr3 import HOME_Q, self_collision
from hardware.interfaces import MotionStatus
from hardware.mujoco.scene import ObjectPlacement
from trees import PRODUCT_TREE
from trees.document import expand, read
from trees.grasp import create_execute_grasp_subtree, grasp_subtree

CAMERA = np.array([1.05, 0.0, 0.80])  # where the table camera sits: one-sided clouds
FINGERTIP_M = 0.009  # fingertips beyond the TCP along the approach


# ------------------------------------------------------------------ synthetic clouds


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_cloud(x: float, y: float, yaw: float, half=(0.025, 0.035, 0.030), n: int = 5000,
              seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points and outward normals on the sides and top of a box standing on z = 0."""
    rng = np.random.default_rng(seed)
    h = np.asarray(half)
    faces = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0)]
    areas = np.array([np.prod(np.delete(h, k)) for k, _ in faces])
    counts = rng.multinomial(n, areas / areas.sum())
    pts, nrm = [], []
    for (k, sign), c in zip(faces, counts):
        p = rng.uniform(-1, 1, (c, 3)) * h
        p[:, k] = sign * h[k]
        nv = np.zeros(3)
        nv[k] = sign
        pts.append(p)
        nrm.append(np.tile(nv, (c, 1)))
    p, nv = np.vstack(pts), np.vstack(nrm)
    p[:, 2] += h[2]
    return p @ rz(yaw).T + [x, y, 0.0], nv @ rz(yaw).T


def cylinder_cloud(x: float, y: float, r: float = 0.033, height: float = 0.115,
                   n: int = 5000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = int(n * 2 * height / (2 * height + r))
    th, z = rng.uniform(0, 2 * math.pi, side), rng.uniform(0, height, side)
    ps = np.stack((r * np.cos(th), r * np.sin(th), z), axis=1)
    ns = np.stack((np.cos(th), np.sin(th), np.zeros(side)), axis=1)
    rr, th = r * np.sqrt(rng.uniform(0, 1, n - side)), rng.uniform(0, 2 * math.pi, n - side)
    pt = np.stack((rr * np.cos(th), rr * np.sin(th), np.full(n - side, height)), axis=1)
    nt = np.tile([0.0, 0.0, 1.0], (n - side, 1))
    return np.vstack((ps, pt)) + [x, y, 0.0], np.vstack((ns, nt))


def sphere_cloud(x: float, y: float, r: float = 0.032, n: int = 4000,
                 seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * r + [x, y, r], v


def seen_from_camera(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The half a single camera sees (no occlusion inside a convex object)."""
    keep = np.einsum("ij,ij->i", normals, CAMERA - points) > 0
    return points[keep], normals[keep]


def fingertip_z(grasp) -> float:
    """Lowest fingertip height: the tip lies 9 mm beyond the TCP along the approach."""
    return float(grasp.pose[2, 3] + FINGERTIP_M * grasp.pose[2, 2])


# ------------------------------------------------------------------ planner


def test_a_box_is_grasped_across_its_narrow_faces():
    yaw = 0.6
    pts, nrm = seen_from_camera(*box_cloud(0.55, -0.05, yaw))
    plan = plan_grasps(pts, nrm)
    assert plan.ok, plan.summary()
    best = plan.best
    assert best.family == "top"
    assert best.width_m == pytest.approx(0.050, abs=0.004)
    narrow_axis = rz(yaw) @ np.array([1.0, 0.0, 0.0])
    assert abs(best.closing_axis @ narrow_axis) > 0.95
    assert np.linalg.norm(best.position[:2] - [0.55, -0.05]) < 0.006
    assert best.opening_m > best.width_m + 0.01  # room on both sides for the fingers
    assert best.q is not None and best.q.shape == (7,)
    # contacts lie on the two narrow faces, 25 mm either side of the centre
    offsets = (best.contacts[:, :2] - [0.55, -0.05]) @ narrow_axis[:2]
    assert sorted(np.round(np.abs(offsets), 3)) == pytest.approx([0.025, 0.025], abs=0.003)


def test_a_cylinder_is_grasped_across_its_diameter():
    pts, nrm = seen_from_camera(*cylinder_cloud(0.50, 0.10))
    plan = plan_grasps(pts, nrm)
    assert plan.ok, plan.summary()
    for g in plan.grasps[:3]:
        assert g.width_m == pytest.approx(0.066, abs=0.004)
        # the closing line passes through the axis
        rel = np.array([0.50, 0.10]) - g.position[:2]
        axis = g.closing_axis[:2] / np.linalg.norm(g.closing_axis[:2])
        assert abs(rel[0] * axis[1] - rel[1] * axis[0]) < 0.004


def test_grasps_are_ranked_best_first():
    plan = plan_grasps(*seen_from_camera(*cylinder_cloud(0.5, 0.1)))
    scores = [g.score for g in plan.grasps]
    assert len(scores) >= 3 and scores == sorted(scores, reverse=True)


def test_an_object_wider_than_the_opening_gets_no_grasp_and_says_why():
    pts, nrm = box_cloud(0.55, 0.0, 0.3, half=(0.05, 0.06, 0.03))
    plan = plan_grasps(pts, nrm)
    assert not plan.ok and plan.best is None
    assert "too wide" in plan.reason and "100 mm" in plan.reason
    assert set(plan.rejected) == {"top", "angled", "side"}
    assert all("too wide" in r for r in plan.rejected.values())
    assert plan.summary().startswith("no grasp: too wide")


def test_the_table_rejects_grasps_too_low():
    pts, nrm = sphere_cloud(0.55, 0.0)
    plan = plan_grasps(pts, nrm)
    assert plan.ok
    # coming in sideways at a 64 mm ball the palm would meet the table
    assert plan.rejections["side"].get("the hand would touch the table", 0) > 0
    for g in plan.grasps:
        assert fingertip_z(g) >= 0.006 - 1e-6
    # raise the table under the same cloud: every grasp rises with it
    raised = plan_grasps(pts, nrm, table_z=0.02)
    assert raised.ok and all(fingertip_z(g) >= 0.026 - 1e-6 for g in raised.grasps)
    assert min(g.pose[2, 3] for g in plan.grasps) < 0.034  # the equator, 32 mm up
    # a 5 mm slab cannot be pinched without the fingertips touching the table
    flat = plan_grasps(*box_cloud(0.55, 0.0, 0.2, half=(0.02, 0.03, 0.0025)))
    assert not flat.ok
    assert "table" in flat.rejected["top"] and "table" in flat.reason


def test_ik_rejects_an_object_out_of_reach():
    pts, nrm = seen_from_camera(*cylinder_cloud(0.90, 0.0))
    plan = plan_grasps(pts, nrm)
    assert not plan.ok
    assert plan.reason.startswith("out of the arm's reach")
    assert "reach" in plan.rejected["top"]
    # the same can where the scenario places objects is reachable
    assert plan_grasps(*seen_from_camera(*cylinder_cloud(0.60, 0.0))).ok


def test_a_neighbour_in_the_way_turns_the_grasp():
    yaw = 0.5  # the camera sees one face of each pair
    bx, by = rz(yaw)[:, 0], rz(yaw)[:, 1]  # the box's axes: across 50 mm and across 70 mm
    pts, nrm = seen_from_camera(*box_cloud(0.55, 0.0, yaw))
    free = plan_grasps(pts, nrm)
    assert abs(free.best.closing_axis @ bx) > 0.95  # across the 50 mm faces
    # a box 54 mm tall (under the palm) 15 mm beyond a 50 mm face: a finger would hit it
    at = np.array([0.55, 0.0, 0.0]) + (0.025 + 0.015 + 0.03) * bx
    low, _ = box_cloud(at[0], at[1], yaw, half=(0.03, 0.05, 0.027))
    plan = plan_grasps(pts, nrm, scene_points=low)
    assert plan.ok
    assert abs(plan.best.closing_axis @ by) > 0.95  # across the 70 mm faces instead
    assert plan.rejections["top"].get("a finger would hit a neighbouring object", 0) > 0
    # a tall neighbour there reaches into the palm too: no grasp across the 50 mm faces
    tall, _ = box_cloud(at[0], at[1], yaw, half=(0.03, 0.05, 0.1))
    crowded = plan_grasps(pts, nrm, scene_points=tall)
    assert all(abs(g.closing_axis @ bx) < 0.5 for g in crowded.grasps)
    assert crowded.rejections["top"].get("the palm would hit a neighbouring object", 0) > 0


def test_a_one_sided_cloud_is_completed_about_its_axis():
    full_pts, full_nrm = cylinder_cloud(0.45, -0.1)
    pts, nrm = seen_from_camera(full_pts, full_nrm)
    assert one_sided(nrm) and not one_sided(full_nrm)
    axis = estimate_axis(pts, nrm)
    assert np.linalg.norm(axis - [0.45, -0.1]) < 0.002
    done_pts, _ = mirror_complete(pts, nrm, axis)
    assert len(done_pts) == 2 * len(pts)
    radius = np.linalg.norm(done_pts[:, :2] - [0.45, -0.1], axis=1)
    side = done_pts[:, 2] < 0.11
    assert np.all(np.abs(radius[side] - 0.033) < 0.003)


def test_a_side_seen_edge_on_is_completed_from_the_top_outline():
    yaw = 5.10  # the narrow faces turned edge-on to the camera
    pts, nrm = box_cloud(0.47, -0.13, yaw)
    facing = np.einsum("ij,ij->i", nrm, CAMERA - pts) / np.linalg.norm(CAMERA - pts, axis=1)
    pts, nrm = pts[facing > 0.25], nrm[facing > 0.25]  # an edge-on face yields no points
    narrow_axis = rz(yaw) @ np.array([1.0, 0.0, 0.0])
    assert np.all(np.abs(nrm @ narrow_axis) < 0.5)  # nothing of the narrow faces is left
    walls, wall_normals = extrude_top(pts, nrm)
    assert len(walls) and np.allclose(wall_normals[:, 2], 0.0)
    offsets = np.abs((walls[:, :2] - [0.47, -0.13]) @ narrow_axis[:2])
    assert offsets.max() == pytest.approx(0.025, abs=0.002)  # the narrow faces, 25 mm out
    plan = plan_grasps(pts, nrm)
    assert abs(plan.best.closing_axis @ narrow_axis) > 0.95
    assert plan.best.width_m == pytest.approx(0.05, abs=0.004)


def test_plans_are_reproducible():
    pts, nrm = seen_from_camera(*box_cloud(0.5, 0.1, 1.0))
    a, b = plan_grasps(pts, nrm), plan_grasps(pts, nrm)
    assert [g.score for g in a.grasps] == [g.score for g in b.grasps]
    assert np.allclose(a.best.pose, b.best.pose)


def test_ik_solves_a_top_down_pose_and_refuses_the_far_corner():
    ik = IKSolver()
    pose = np.eye(4)
    pose[:3, :3] = rz(0.3) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (0.55, 0.2, 0.05)
    res = ik.solve(pose)
    assert res.success and res.q.shape == (7,)
    assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
    assert np.linalg.norm(ik.forward(res.q)[:3, 3] - pose[:3, 3]) < 0.0015
    pose[:3, 3] = (0.75, 0.35, 0.03)  # the spec's corner, out of top-down reach
    assert not ik.solve(pose).success


def test_naive_normals_and_plan():
    rng = np.random.default_rng(1)
    plane = np.column_stack((rng.uniform(0, 0.1, 400), rng.uniform(0, 0.1, 400),
                             np.full(400, 0.02)))
    normals = pca_normals_all_pairs(plane, viewpoint=np.array([0.0, 0.0, 1.0]))
    assert np.allclose(normals, [0.0, 0.0, 1.0], atol=1e-6)
    pts, _ = box_cloud(0.55, 0.0, 0.4, n=2500)  # seen all round: it has no completion
    plan = plan_grasps_naive(pts)
    assert plan.ok and plan.planner == "naive"
    assert plan.best.width_m == pytest.approx(0.05, abs=0.004) or \
        plan.best.width_m == pytest.approx(0.07, abs=0.004)
    assert fingertip_z(plan.best) >= 0.006
    few = plan_grasps_naive(pts[:10])
    assert not few.ok and few.reason == "too few object points (10)"


# ------------------------------------------------------------------ behaviours


BOX = ObjectPlacement("box", "green", 0.55, -0.05, 0.6)
BOX_MASS_KG = 0.20


def detected(points: np.ndarray, normals: np.ndarray, kind: str, axis_xy: tuple[float, float],
             ident: int = 0, color: str = "green") -> DetectedObject:
    """A DetectedObject around a synthetic cloud (what perception would hand over: the
    centroid on the object's axis, at half its height)."""
    centre = np.array([*axis_xy, points[:, 2].max() / 2])
    return DetectedObject(id=ident, kind=kind, color=color, centroid=centre, axes=np.eye(3),
                          size=np.ptp(points, axis=0), height_m=float(points[:, 2].max()),
                          confidence=1.0, points=points.astype(np.float32),
                          normals=normals.astype(np.float32),
                          colors=np.zeros((len(points), 3), np.uint8))


@pytest.fixture
def board():
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="test")
    for key in (TARGET_KEY, OBJECTS_KEY, PLAN_KEY):
        client.register_key(key, access=Access.WRITE)
    for key in (ATTEMPTS_KEY, REPERCEIVE_KEY, ACTIVE_KEY):
        client.register_key(key, access=Access.READ)
    yield client
    py_trees.blackboard.Blackboard.clear()


def tick_planned(behaviour) -> None:
    """Tick; the planner runs in the background: wait for it (as the lockstep runner does),
    then tick again for its result."""
    behaviour.tick_once()
    if behaviour.status == Status.RUNNING:
        wait_for_background_work()
        behaviour.tick_once()


def perceived(hal):
    from behaviors.perception import perceive

    hal.advance(0.2)
    return perceive(hal.camera.capture()).objects


class Steps:
    """The steps of a grasp tree as they finish: (sim time, name, status, feedback), leaves
    only, as ``handover run`` prints them, and again when a finished step's feedback changes
    (a step that ends as it did in the previous attempt, in the tick the attempt restarts)."""

    def __init__(self, hal, root) -> None:
        self.hal, self.root = hal, root
        self.done: list[tuple[float, str, str, str]] = []
        self._last: dict = {}

    def tick(self) -> None:
        self.root.tick_once()
        wait_for_background_work()  # as the runner does in lockstep
        for b in self.root.iterate():
            now = (b.status, b.feedback_message)
            if not b.children and b.status in (Status.SUCCESS, Status.FAILURE) and \
                    self._last.get(b.id) != now:
                self.done.append((self.hal.now(), b.name, b.status.value, b.feedback_message))
            self._last[b.id] = now

    def run(self, max_sim_s: float = 40.0, step_s: float = 0.05) -> None:
        """Tick, advancing sim time between ticks, until the root is done."""
        t0 = self.hal.now()
        while self.hal.now() - t0 < max_sim_s:
            self.tick()
            if self.root.status != Status.RUNNING:
                return
            self.hal.advance(step_s)

    @property
    def names(self) -> list[str]:
        return [name for _, name, _, _ in self.done]

    def said(self, name: str) -> list[tuple[str, str]]:
        """(status, feedback) of each time the step ``name`` finished."""
        return [(status, fb) for _, n, status, fb in self.done if n == name]

    def __str__(self) -> str:
        return "\n".join(f"{t:6.2f} {s:8} {n}: {f}" for t, n, s, f in self.done)


GRASPED = ["Check the plan", "Next grasp", "Rise clear", "Above the pre-grasp", "Pre-grasp",
           "Hand open", "Settle and tare", "Approach", "Close", "Check the grip",
           "Lift to weigh", "Weigh", "Check the weight"]


def test_plan_and_execute_lift_a_box(make_hal, board):
    hal = make_hal("mujoco", objects=[BOX])
    objects = perceived(hal)
    assert [o.kind for o in objects] == ["box"]
    board.set(TARGET_KEY, objects[0])
    board.set(OBJECTS_KEY, objects)
    root = grasp_subtree()
    py_trees.trees.setup(root, hal=hal)
    plan_b, exec_b = root.children
    assert exec_b.name == "Execute grasp"
    start_z = hal.world.object_truth()[0]["position"][2]
    steps = Steps(hal, root)

    steps.tick()
    assert plan_b.status == Status.RUNNING and exec_b.status == Status.INVALID
    assert plan_b.feedback_message.startswith("planning")  # in the background: no wait
    steps.tick()
    assert plan_b.status == Status.SUCCESS
    assert plan_b.feedback_message.startswith("green box: ") and "grasps" in plan_b.feedback_message
    assert exec_b.status == Status.RUNNING and root.status == Status.RUNNING
    # the execution went as far as it could in the same tick: up and over to the pre-grasp
    assert steps.names == ["Plan grasp", "Check the plan", "Next grasp", "Rise clear"]
    assert steps.said("Next grasp")[0][1].startswith("attempt 1: top grasp at")
    assert steps.said("Rise clear") == [("SUCCESS", "not needed: clear of the objects at 0.49 m")]
    running = {b.name: b.feedback_message for b in root.iterate() if b.status == Status.RUNNING}
    assert "Above the pre-grasp" in running and "Transit within 12 s" in running
    plan = board.get(PLAN_KEY)
    assert isinstance(plan, GraspPlan) and plan.ok
    assert plan.best.width_m == pytest.approx(0.05, abs=0.006)  # across the narrow faces

    steps.run()
    assert root.status == Status.SUCCESS, steps
    assert steps.names == ["Plan grasp", *GRASPED], steps
    assert all(status == "SUCCESS" for _, _, status, _ in steps.done), steps
    assert steps.said("Settle and tare") == [("SUCCESS", "tared after 0.5 s")]
    assert steps.said("Check the weight")[0][1].startswith("holding the green box: 50 mm, ")
    assert steps.said("Check the weight")[0][1].endswith(" N (attempt 1)")
    attempts = board.get(ATTEMPTS_KEY)
    assert len(attempts) == 1 and attempts[0].outcome == "held" and attempts[0].reason == ""
    assert attempts[0].stage == "weigh" and attempts[0].rank == 0
    assert attempts[0].weight_n == pytest.approx(BOX_MASS_KG * 9.81, rel=0.1)
    assert board.get(ACTIVE_KEY) is plan.best and board.get(REPERCEIVE_KEY) is False
    hal.advance(2.0)  # held 2 s
    assert hal.world.object_truth()[0]["position"][2] - start_z > 0.09
    assert hal.gripper.is_grasped()


def test_an_empty_plan_fails_with_its_reason(make_hal, board):
    hal = make_hal("mujoco")
    wide = detected(*box_cloud(0.55, 0.0, 0.3, half=(0.05, 0.06, 0.03)), "box", (0.55, 0.0))
    board.set(TARGET_KEY, wide)
    board.set(OBJECTS_KEY, [wide])
    root = grasp_subtree()
    py_trees.trees.setup(root, hal=hal)
    home = hal.arm.ee_pose()
    tick_planned(root)
    plan_b, exec_b = root.children
    assert root.status == Status.FAILURE and plan_b.status == Status.FAILURE
    assert "no grasp: too wide" in plan_b.feedback_message
    assert exec_b.status == Status.INVALID  # never started
    assert not board.get(PLAN_KEY).ok
    # the execution on its own, handed the empty plan, refuses at once and moves nothing
    execute = create_execute_grasp_subtree()
    py_trees.trees.setup(execute, hal=hal)
    steps = Steps(hal, execute)
    steps.tick()
    assert execute.status == Status.FAILURE
    assert steps.done == [(hal.now(), "Check the plan", "FAILURE",
                           "nothing to execute: " + board.get(PLAN_KEY).summary())]
    assert steps.done[0][3].startswith("nothing to execute: no grasp: too wide")
    hal.advance(0.5)
    assert np.allclose(hal.arm.ee_pose(), home, atol=1e-3)
    assert board.get(ATTEMPTS_KEY) == []


def test_an_unreachable_object_fails_planning(make_hal, board):
    hal = make_hal("mujoco", objects=[ObjectPlacement("can", "red", 0.90, 0.0)])
    can = detected(*seen_from_camera(*cylinder_cloud(0.90, 0.0)), "can", (0.90, 0.0),
                   color="red")
    board.set(TARGET_KEY, can)
    board.set(OBJECTS_KEY, [can])
    plan_b = PlanGrasp()
    plan_b.setup(hal=hal)
    tick_planned(plan_b)
    assert plan_b.status == Status.FAILURE
    assert plan_b.feedback_message.startswith("red can: no grasp:")
    assert "reach" in plan_b.feedback_message
    assert hal.arm.motion_progress().status == MotionStatus.IDLE


def planned(hal, board, placement: ObjectPlacement):
    """The scene's one object perceived, on the board as the target, and its plan."""
    objects = perceived(hal)
    board.set(TARGET_KEY, objects[0])
    board.set(OBJECTS_KEY, objects)
    tick_planned(PlanGrasp())
    return board.get(PLAN_KEY)


def test_a_failed_verify_is_recorded_and_the_next_grasp_tried(make_hal, board):
    hal = make_hal("mujoco", objects=[BOX])
    plan = planned(hal, board, BOX)
    good = plan.best
    # a deliberately bad first grasp: the same one 6 cm off the box, closing on air
    off = good.pose[:3, 0] * 0.06
    bad_pose, bad_pre = good.pose.copy(), good.pregrasp.copy()
    bad_pose[:3, 3] += off
    bad_pre[:3, 3] += off
    bad = dataclasses.replace(good, pose=bad_pose, pregrasp=bad_pre)
    board.set(PLAN_KEY, dataclasses.replace(plan, grasps=(bad, good)))
    execute = create_execute_grasp_subtree()
    py_trees.trees.setup(execute, hal=hal)
    steps = Steps(hal, execute)
    steps.run()
    assert execute.status == Status.SUCCESS, steps
    empty = "the fingers closed on nothing (width 0 mm)"
    assert steps.said("Check the grip") == [("FAILURE", empty), ("SUCCESS", "holding at 50 mm")]
    assert steps.said("Note the failure") == [("SUCCESS", f"attempt 1 failed: {empty}")]
    # closed on nothing at the box: nothing to put down, open, back off, then the next grasp
    first, second = steps.names.index("Check the grip"), steps.names.index("Next grasp", 2)
    assert steps.names[first:second] == ["Check the grip", "Note the failure",
                                         "Nothing to put down?", "Open", "Back off"], steps
    assert steps.said("Nothing to put down?") == [("SUCCESS", "nothing lifted")]
    assert steps.said("Next grasp")[1][1].startswith("attempt 2: top grasp")
    assert steps.done[-1][1:3] == ("Check the weight", "SUCCESS")
    assert steps.done[-1][3].startswith("holding the green box") and \
        steps.done[-1][3].endswith("(attempt 2)")
    attempts = board.get(ATTEMPTS_KEY)
    assert [a.outcome for a in attempts] == ["failed", "held"]
    assert attempts[0].reason == empty and attempts[0].stage == "close"
    assert attempts[0].width_m < 0.002 and attempts[0].weight_n is None
    assert [a.rank for a in attempts] == [0, 1] and [a.number for a in attempts] == [1, 2]
    assert attempts[0].ended_s <= attempts[1].started_s
    assert hal.world.object_truth()[0]["position"][2] > 0.1


def test_a_grip_that_slips_is_retried_and_gives_up_after_n_failures(make_hal, board):
    bottle = ObjectPlacement("bottle", "blue", 0.55, 0.05, 0.3)
    hal = make_hal("mujoco", objects=[bottle])
    plan = planned(hal, board, bottle)
    weak = tuple(dataclasses.replace(g, force_n=1.0) for g in plan.grasps[:2])
    board.set(PLAN_KEY, dataclasses.replace(plan, grasps=weak))
    execute = create_execute_grasp_subtree(max_attempts=2)
    py_trees.trees.setup(execute, hal=hal)
    steps = Steps(hal, execute)
    steps.run()
    assert execute.status == Status.FAILURE
    attempts = board.get(ATTEMPTS_KEY)
    assert len(attempts) == 2 and all(a.outcome == "failed" for a in attempts)
    assert all(a.stage in ("lift", "weigh") for a in attempts)
    assert all("slip" in a.reason or "sliding" in a.reason or "feels" in a.reason
               for a in attempts)
    assert steps.done[-1] == (steps.done[-1][0], "Give up", "FAILURE",
                              "gave up after 2 failed attempts (out of attempts); last: "
                              + attempts[-1].reason)
    assert board.get(REPERCEIVE_KEY) is True
    assert [f for s, f in steps.said("Note the failure")] == [
        f"attempt {i + 1} failed: {a.reason}" for i, a in enumerate(attempts)]
    assert hal.world.object_truth()[0]["position"][2] < 0.02  # back on the table
    assert not hal.gripper.is_grasped()


def test_the_plan_running_out_gives_up_before_the_attempts(make_hal, board):
    hal = make_hal("mujoco", objects=[BOX])
    plan = planned(hal, board, BOX)
    far = plan.best.pregrasp.copy()
    far[:3, 3] = (0.0, 0.95, 0.1)  # out of the arm's reach: the transit fails
    board.set(PLAN_KEY, dataclasses.replace(plan, grasps=(dataclasses.replace(
        plan.best, pregrasp=far),)))
    execute = create_execute_grasp_subtree()
    py_trees.trees.setup(execute, hal=hal)
    steps = Steps(hal, execute)
    steps.run()
    assert execute.status == Status.FAILURE
    (attempt,) = board.get(ATTEMPTS_KEY)
    assert attempt.stage == "transit" and attempt.reason.startswith("transit: ")
    # failed on the way, away from the object: nothing to clear away; then the plan has no
    # more grasps
    assert steps.names[-4:] == ["Above the pre-grasp", "Note the failure", "Next grasp",
                                "Give up"], steps
    assert steps.said("Next grasp")[-1] == ("FAILURE", "the plan has no more grasps")
    assert steps.done[-1][3] == ("gave up after 1 failed attempts (out of planned grasps); "
                                 f"last: {attempt.reason}")


def test_a_stage_times_out_in_sim_time(make_hal, board, monkeypatch):
    """A paused arm (speed limit 0, as the safety layer sets it) never reaches the transit:
    the stage's Timeout fires after state_timeout_s of sim time, however little wall time
    passed (time.monotonic stands still here), and the attempt fails with that reason."""
    import trees.document

    hal = make_hal("mujoco", objects=[BOX])
    planned(hal, board, BOX)
    execute = create_execute_grasp_subtree(max_attempts=1, state_timeout_s=2.0)
    py_trees.trees.setup(execute, hal=hal)
    monkeypatch.setattr(trees.document.time, "monotonic", lambda: 0.0)
    hal.arm.set_speed_limit(0.0)
    steps = Steps(hal, execute)
    steps.tick()
    t0 = hal.now()
    while hal.now() - t0 < 1.95:
        hal.advance(0.05)
        steps.tick()
        assert execute.status == Status.RUNNING
    while execute.status == Status.RUNNING and hal.now() - t0 < 3.0:
        hal.advance(0.05)
        steps.tick()
    assert execute.status == Status.FAILURE
    assert hal.now() - t0 == pytest.approx(2.05, abs=0.03)  # the first tick past 2 s
    (attempt,) = board.get(ATTEMPTS_KEY)
    assert (attempt.outcome, attempt.stage, attempt.reason) == (
        "failed", "transit", "timed out after 2 s")
    assert attempt.ended_s - attempt.started_s == pytest.approx(2.05, abs=0.03)
    assert steps.done[-1][1:] == ("Give up", "FAILURE", (
        "gave up after 1 failed attempts (out of attempts); last: timed out after 2 s"))
    assert hal.arm.motion_progress().status == MotionStatus.STOPPED  # the timeout stopped it


def test_cancelling_stops_the_arm_and_records_the_attempt(make_hal, board):
    hal = make_hal("mujoco", objects=[BOX])
    objects = perceived(hal)
    board.set(TARGET_KEY, objects[0])
    board.set(OBJECTS_KEY, objects)
    root = grasp_subtree()
    py_trees.trees.setup(root, hal=hal)
    for _ in range(10):
        root.tick_once()
        wait_for_background_work()
        hal.advance(0.05)
    assert root.status == Status.RUNNING
    assert hal.arm.motion_progress().status == MotionStatus.RUNNING
    root.stop(Status.INVALID)
    assert hal.arm.motion_progress().status == MotionStatus.STOPPED
    attempts = board.get(ATTEMPTS_KEY)
    assert [(a.outcome, a.reason, a.stage) for a in attempts] == [
        ("interrupted", "cancelled", "transit")]
    root.stop(Status.INVALID)  # once only
    assert len(board.get(ATTEMPTS_KEY)) == 1


def test_the_execute_grasp_tree_is_in_the_product_file_twice():
    """Both rounds of the Grasp tree run the file's ExecuteGrasp tree, renamed; its motions'
    tolerances are the stages' (TOLERANCE_M)."""
    doc = read(PRODUCT_TREE)
    grasp = doc.trees["Grasp"]
    uses = [(n.subtree, n.name) for n, _ in grasp.walk() if n.tag == "SubTree"]
    assert uses == [("ExecuteGrasp", "Execute grasp"), ("ExecuteGrasp", "Execute grasp again")]
    moves = {n.ports.get("stage", n.label): n.ports["tolerance_m"]
             for n, _ in expand(doc, "ExecuteGrasp").walk() if n.tag == "MoveArm"}
    named = {"Lower": "lower", "Put it down": "lower", "Back off": "backoff"}
    assert {named.get(k, k): v for k, v in moves.items()} == TOLERANCE_M
    built = create_execute_grasp_subtree(max_attempts=5, state_timeout_s=3.0)
    retry = next(b for b in built.iterate() if isinstance(b, py_trees.decorators.Retry))
    assert retry.num_failures == 5
    assert {b.duration for b in built.iterate()
            if isinstance(b, py_trees.decorators.Timeout)} == {3.0}


# ---------------------------------------------------------------- moves planned in joint space

# The posture franky-sim's Cartesian IK drifted into while turning the hand for a second grasp
# (bench putback, seed 6002): link 5 against the hand, 110 N on the wrist F/T.
FOLDED_Q = (0.7375, 0.8404, -0.112, -2.0105, -2.2016, 0.6256, -0.3585)
BEFORE_FOLDING_Q = (0.51, 0.64, 0.47, -1.69, -1.46, 1.07, 0.01)


def test_self_collision_names_the_parts_that_meet():
    assert self_collision(np.array(FOLDED_Q)) == "link5 and hand"
    assert self_collision(np.array(HOME_Q)) is None
    assert self_collision(np.array(BEFORE_FOLDING_Q)) is None


def test_the_turn_that_folded_the_wrist_is_planned_clear_of_it():
    ik = IKSolver()
    start = np.array(BEFORE_FOLDING_Q)
    goal = ik.forward(np.array(FOLDED_Q))
    plan = plan_joint_move(ik, start, goal, 0.08)
    assert plan.ok, plan.reason
    assert np.linalg.norm(ik.forward(plan.q)[:3, 3] - goal[:3, 3]) < 0.0015
    for s in np.linspace(0.0, 1.0, 41):
        assert self_collision(start + s * (plan.q - start)) is None, s


@pytest.mark.parametrize("yaw", [0.0, 1.5, 3.0, -1.0])
def test_a_turn_of_the_hand_is_planned_clear_in_joint_space(yaw):
    ik = IKSolver()
    goal = np.eye(4)
    goal[:3, :3] = rz(yaw) @ np.diag([1.0, -1.0, -1.0])
    goal[:3, 3] = (0.52, 0.29, 0.30)
    start = np.array(HOME_Q)
    plan = plan_joint_move(ik, start, goal, 0.08)
    assert plan.ok, plan.reason
    assert np.linalg.norm(ik.forward(plan.q)[:3, 3] - goal[:3, 3]) < 0.0015
    for s in np.linspace(0.0, 1.0, 41):  # finer than the planner checks
        q = start + s * (plan.q - start)
        assert self_collision(q) is None, s
        assert ik.forward(q)[2, 3] > min(ik.forward(start)[2, 3], 0.30) - DIP_M - 1e-6
