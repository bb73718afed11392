"""``handover bench grasp``: grasp planning time and grasp success in simulation.

**Planning time.** Object clouds of about 5,000 points: the table camera rendered at
1600x1200, run through the perception pipeline (so the clouds are what perception hands the
grasp stage, with its normals, one-sided), each object's cloud cut to at most 5,000 points.
The antipodal planner and the naive baseline run on the same clouds, alternating, a few
repeats each; the figures are medians of wall time and their ratio. The antipodal planner
takes perception's normals; ``plan_with_normals_ms_p50`` adds estimating them from scratch
(k-d tree PCA), the fair match for the naive planner, which computes its own.

**Success.** Randomised scenes: ``SINGLE_SCENES`` with one object (all five kinds equally),
``CLUTTER_SCENES`` with 3 to 5 objects (footprints at least ``GAP_M`` apart), a random one the
target. Per scene and planner the world is reloaded, one 640x480 frame goes through
perception, the detection nearest the target's placement becomes ``/task/target`` (the
dialogue's job in the app), and the grasp subtree (``PlanGrasp``, then the product tree's
``ExecuteGrasp``: ``trees.grasp.grasp_subtree``) is ticked in lockstep sim time. When it
gives up asking to re-perceive, the bench does what the task tree does: one fresh frame and
one more plan, within ``MAX_SIM_S`` of sim time per scene.
Success: the behaviour reports the object held, and after holding 2 s more the simulator's
ground truth (read here only, to score) has the target at least 8 cm above where it stood,
its centre within 15 cm of the TCP (it went up with the hand). ``*_first_plan`` counts
success without the re-perception round.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np
import py_trees
from py_trees.common import Access, Status

from app.bench import Result, percentile, try_place
from app.runner import board
from behaviors.grasp.antipodal import plan_grasps
from behaviors.grasp.behaviour import ATTEMPTS_KEY, REPERCEIVE_KEY
from behaviors.grasp.naive import plan_grasps_naive
from behaviors.perception import perceive
from behaviors.perception.cloud import estimate_normals
from behaviors.work import wait_for_background_work
from hardware.hal import build_hal
from hardware.mujoco.scene import CameraSpec, ObjectPlacement, SceneSpec
from hardware.profile import load_profile
from language.vocabulary import KINDS
from trees.grasp import grasp_subtree

SEED = 31
SINGLE_SCENES = 100
CLUTTER_SCENES = 50
TIMING_SCENES = 4
TIMING_REPEATS = 2
TIMING_POINTS = 5000
TICK_S = 0.05  # the app ticks at 50 Hz; 20 Hz here keeps the bench short, same behaviour
MAX_SIM_S = 45.0
HOLD_S = 2.0
LIFT_OK_M = 0.08
GAP_M = 0.02
MATCH_M = 0.04
PLACE_X = (0.36, 0.71)
PLACE_Y = (-0.31, 0.31)
PLANNERS = ("antipodal", "naive")


# ------------------------------------------------------------------ scenes


def _place(rng: np.random.Generator, kinds: list[str]) -> tuple[ObjectPlacement, ...]:
    placed: list[ObjectPlacement] = []
    for kind in kinds:
        spot = try_place(rng, kind, placed, PLACE_X, PLACE_Y, GAP_M, tries=500)
        if spot is not None:
            placed.append(spot)
    return tuple(placed)


def single_scenes(rng: np.random.Generator, n: int) -> list[tuple[SceneSpec, int]]:
    kinds = [KINDS[i % len(KINDS)] for i in range(n)]
    return [(SceneSpec(objects=_place(rng, [k])), 0) for k in kinds]


def clutter_scenes(rng: np.random.Generator, n: int) -> list[tuple[SceneSpec, int]]:
    out = []
    for _ in range(n):
        kinds = [str(k) for k in rng.choice(KINDS, int(rng.integers(3, 6)))]
        objects = _place(rng, kinds)
        out.append((SceneSpec(objects=objects), int(rng.integers(len(objects)))))
    return out


# ------------------------------------------------------------------ timing


def _hires_profile():
    profile = load_profile("sim")
    devices = dict(profile.devices)
    devices["camera"] = {**devices["camera"], "width": 1600, "height": 1200}
    return dataclasses.replace(profile, devices=devices)


def timing(result: Result, rng: np.random.Generator) -> None:
    """Both planners on the same ~5,000-point clouds, alternating."""
    clouds = []
    profile = _hires_profile()
    hal = None
    for spec, _ in clutter_scenes(rng, TIMING_SCENES):
        spec = dataclasses.replace(spec, camera=CameraSpec(width=1600, height=1200))
        if hal is None:
            hal = build_hal(profile, scene=spec, seed=SEED)
            hal.connect()
        else:
            hal.world.load(spec, hal.world.human.config)
        hal.advance(0.2)
        frame = hal.camera.capture()
        objects = perceive(frame).objects
        for obj in objects:
            idx = np.arange(len(obj.points))
            if len(idx) > TIMING_POINTS:
                idx = np.sort(rng.choice(idx, TIMING_POINTS, replace=False))
            scene = [o.points for o in objects if o.id != obj.id]
            clouds.append((obj.points[idx], obj.normals[idx], obj.centroid,
                           np.vstack(scene) if scene else np.zeros((0, 3)), frame.camera_pose))
    if hal is not None:
        hal.disconnect()
    ours, with_normals, naive = [], [], []
    plan_grasps(*clouds[0][:2], clouds[0][3], center=clouds[0][2])  # warm caches (IK model)
    for points, normals, centre, scene, cam in clouds:
        for _ in range(TIMING_REPEATS):
            t0 = time.perf_counter()
            plan_grasps(points, normals, scene, 0.0, center=centre)
            ours.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            plan_grasps_naive(points, scene, 0.0, viewpoint=cam[:3, 3])
            naive.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            est = estimate_normals(points, cam[:3, 3])
            plan_grasps(points, est, scene, 0.0, center=centre)
            with_normals.append((time.perf_counter() - t0) * 1e3)
    f = result.figures
    f["plan_clouds"] = len(clouds)
    f["plan_points_median"] = int(np.median([len(c[0]) for c in clouds]))
    f["plan_ms_p50"] = round(percentile(ours, 50), 2)
    f["plan_ms_p90"] = round(percentile(ours, 90), 2)
    f["plan_with_normals_ms_p50"] = round(percentile(with_normals, 50), 2)
    f["naive_plan_ms_p50"] = round(percentile(naive, 50), 2)
    f["naive_speedup_x"] = round(f["naive_plan_ms_p50"] / f["plan_ms_p50"], 1)
    f["naive_speedup_with_normals_x"] = round(f["naive_plan_ms_p50"] /
                                             f["plan_with_normals_ms_p50"], 1)


# ------------------------------------------------------------------ success


def _perceive_target(hal, target_xy: np.ndarray):
    objects = perceive(hal.camera.capture()).objects
    if not objects:
        return None, objects
    best = min(objects, key=lambda o: float(np.linalg.norm(o.centroid[:2] - target_xy)))
    if np.linalg.norm(best.centroid[:2] - target_xy) > MATCH_M:
        return None, objects
    return best, objects


def run_scene(hal, spec: SceneSpec, target: int, planner: str) -> dict:
    """One grasp of ``spec``'s object ``target`` with ``planner``: what happened."""
    hal.world.load(spec, hal.world.human.config)
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="bench")
    for key in ("/task/target", "/perception/objects"):
        client.register_key(key, access=Access.WRITE)
    hal.advance(0.2)
    start_z = float(hal.world.object_truth()[target]["position"][2])
    xy = np.array([spec.objects[target].x, spec.objects[target].y])
    out = {"kind": spec.objects[target].kind, "planner": planner, "ok": False, "first": False,
           "rounds": 0, "reason": ""}
    t0 = hal.now()
    held_reported = False
    for round_ in range(2):  # the plan, then one re-perception when asked for
        obj, objects = _perceive_target(hal, xy)
        if obj is None:
            seen = ", ".join(f"{o.label} at ({o.centroid[0]:.2f}, {o.centroid[1]:.2f})"
                             for o in objects) or "nothing"
            stage = "perception" if round_ == 0 else "re-perception after a failed round"
            out["reason"] = f"{stage}: no detection within {MATCH_M * 100:.0f} cm of " \
                f"({xy[0]:.2f}, {xy[1]:.2f}); saw {seen}"
            out["perception_miss"] = round_ == 0
            break
        client.set("/task/target", obj)
        client.set("/perception/objects", objects)
        root = grasp_subtree(planner=planner)
        py_trees.trees.setup(root, hal=hal)
        out["rounds"] = round_ + 1
        while hal.now() - t0 < MAX_SIM_S:
            root.tick_once()
            if root.status in (Status.SUCCESS, Status.FAILURE):
                break
            wait_for_background_work(hal)  # planning runs in a worker: lockstep, as the runner
            hal.advance(TICK_S)
        if root.status == Status.SUCCESS:
            held_reported = True
            break
        step = root.tip()  # the step that failed, or the one still running
        out["reason"] = f"{step.name}: {step.feedback_message}" if step else "no step ran"
        if root.status == Status.RUNNING:
            out["reason"] = f"still running after {MAX_SIM_S:.0f} s: {out['reason']}"
        if root.status != Status.FAILURE or not board().get(REPERCEIVE_KEY):
            root.stop(Status.INVALID)
            break
        root.stop(Status.INVALID)
    storage = board()
    plan = storage.get("/grasp/plan")
    out["empty_plan"] = plan is not None and not plan.ok
    out["attempts"] = len(storage.get(ATTEMPTS_KEY) or [])
    if held_reported:
        hal.advance(HOLD_S)
        truth = hal.world.object_truth()[target]
        tcp = hal.arm.ee_pose()[:3, 3]
        lifted = float(truth["position"][2]) - start_z
        with_hand = float(np.linalg.norm(truth["com"] - tcp)) < 0.15  # it went up with the hand
        out["ok"] = lifted >= LIFT_OK_M and with_hand
        out["first"] = out["ok"] and out["rounds"] == 1
        if not out["ok"]:
            out["reason"] = f"reported held, but after {HOLD_S:.0f} s the object is " \
                f"{lifted * 100:.1f} cm up{'' if with_hand else ', away from the hand'}"
    out["sim_s"] = hal.now() - t0
    return out


def success(result: Result, rng: np.random.Generator) -> None:
    singles = single_scenes(rng, SINGLE_SCENES)
    clutter = clutter_scenes(rng, CLUTTER_SCENES)
    hal = build_hal(load_profile("sim"), scene=singles[0][0], seed=SEED)
    hal.lockstep = True  # sim time stands still while a behaviour's worker runs
    runs: dict[tuple[str, str], list[dict]] = {}
    with hal:
        for group, scenes in (("single", singles), ("clutter", clutter)):
            for i, (spec, target) in enumerate(scenes):
                for planner in PLANNERS:
                    r = run_scene(hal, spec, target, planner)
                    runs.setdefault((group, planner), []).append(r)
                    if not r["ok"]:
                        where = "; ".join(f"{o.kind} ({o.x:.3f}, {o.y:.3f}, {o.yaw:.2f})"
                                          for o in spec.objects)
                        print(f"grasp bench: {group} scene {i}, {planner}, target "
                              f"{r['kind']} of [{where}]: {r['reason']}", file=sys.stderr)
    f = result.figures
    for group in ("single", "clutter"):
        for planner in PLANNERS:
            rs = runs[(group, planner)]
            prefix = f"{group}" if planner == "antipodal" else f"naive_{group}"
            f[f"{prefix}_scenes"] = len(rs)
            f[f"{prefix}_success_pct"] = round(100.0 * np.mean([r["ok"] for r in rs]), 1)
            f[f"{prefix}_first_plan_success_pct"] = round(100.0 * np.mean([r["first"]
                                                                           for r in rs]), 1)
            f[f"{prefix}_attempts_mean"] = round(float(np.mean([r["attempts"] for r in rs])), 2)
            f[f"{prefix}_empty_plans"] = int(sum(r["empty_plan"] for r in rs))
            f[f"{prefix}_perception_misses"] = int(sum(r.get("perception_miss", False)
                                                       for r in rs))
            if group == "single":
                for kind in KINDS:
                    ks = [r["ok"] for r in rs if r["kind"] == kind]
                    f[f"{prefix}_{kind}_success_pct"] = round(100.0 * np.mean(ks), 1)
    f["sim_s_per_grasp_mean"] = round(float(np.mean(
        [r["sim_s"] for rs in runs.values() for r in rs])), 2)


def run() -> Result:
    result = Result("grasp")
    rng = np.random.default_rng(SEED)
    t0, c0 = time.perf_counter(), time.process_time()
    timing(result, rng)
    success(result, rng)
    result.figures["wall_s"] = round(time.perf_counter() - t0, 1)
    result.figures["cpu_s"] = round(time.process_time() - c0, 1)  # the machine may be shared
    result.goal("plan_ms_p50", "<", 50)
    result.goal("single_success_pct", ">=", 98)
    result.goal("clutter_success_pct", ">=", 95)
    return result
