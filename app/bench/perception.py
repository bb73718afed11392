"""``handover bench perception``: the perception pipeline over randomised simulated tables.

Each scene has 1 to 5 objects of random kind and colour, at random positions (the placement
area x 0.35..0.72, y -0.32..0.32) and yaw, never overlapping (their footprint circles at least
``GAP_M`` apart), and the person standing at a random spot beside the table. The world is
reloaded per scene (``world.load``), one frame is taken with the HAL's camera and the pipeline
runs on it. Ground truth is read from the simulator only here, to score:

- detections are matched to the true objects by their distance in the table plane
  (Hungarian assignment, at most ``MATCH_M`` apart); a true object without a match counts
  as wrong in both colour and kind, a detection without a true object is an invented one;
- the centroid is compared with the centre of the object's body: its axis (a cup's without
  the handle) or a box's centre, at half the object's height. That is the centroid
  ``DetectedObject`` reports.

The pipeline time is the wall time of ``perceive(frame)`` on a 640x480 frame (capture
excluded). Each frame is timed ``TIMING_REPEATS`` times and counts with its fastest run, as
``timeit`` does, so that other work on the machine does not pass for pipeline cost; the goal
is judged on the median over the frames. The median of every run and the CPU time (thread
time) of the runs are reported beside it.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from app.bench import Result, percentile, try_place
from behaviors.perception import perceive
from hardware.hal import build_hal
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.objects import SPECS
from hardware.mujoco.scene import ObjectPlacement, SceneSpec
from hardware.profile import load_profile
from language.vocabulary import KINDS

SCENES = 120
SEED = 2024
GAP_M = 0.01
MATCH_M = 0.05
TIMING_REPEATS = 3
PLACE_X = (0.35, 0.72)
PLACE_Y = (-0.32, 0.32)


def random_scene(rng: np.random.Generator, n_objects: int | None = None) -> SceneSpec:
    """1 to 5 objects that do not overlap, and the person somewhere beside the table."""
    n = int(rng.integers(1, 6)) if n_objects is None else n_objects
    placed: list[ObjectPlacement] = []
    while len(placed) < n:
        spot = try_place(rng, str(rng.choice(KINDS)), placed, PLACE_X, PLACE_Y, GAP_M,
                         tries=200)
        if spot is None:
            break  # the table is full: a smaller scene
        placed.append(spot)
    human_xy = (float(rng.uniform(0.2, 0.5)), float(rng.uniform(0.70, 0.80)))
    return SceneSpec(objects=tuple(placed), human_xy=human_xy)


def true_centre(obj: dict) -> np.ndarray:
    """Centre of the body of a true object: on its axis (xy of the body origin) at half its
    height, which for a ball, box and can is the body origin itself."""
    pos = np.asarray(obj["position"], dtype=float)
    return np.array([pos[0], pos[1], SPECS[obj["kind"]].height_m / 2])


def score_scene(objects: list, truth: list[dict]) -> dict:
    """Match detections to truth; per true object: colour ok, kind ok, centroid error."""
    t_xy = np.array([true_centre(t)[:2] for t in truth]).reshape(-1, 2)
    d_xy = np.array([o.centroid[:2] for o in objects]).reshape(-1, 2)
    pairs: dict[int, int] = {}
    if len(truth) and len(objects):
        cost = np.linalg.norm(t_xy[:, None] - d_xy[None], axis=2)
        rows, cols = linear_sum_assignment(cost)
        pairs = {int(r): int(c) for r, c in zip(rows, cols) if cost[r, c] <= MATCH_M}
    out = {"color_ok": 0, "kind_ok": 0, "missed": 0, "errors": [], "wrong": []}
    for i, t in enumerate(truth):
        if i not in pairs:
            out["missed"] += 1
            out["wrong"].append((t["kind"], t["color"], None))
            continue
        o = objects[pairs[i]]
        out["color_ok"] += o.color == t["color"]
        out["kind_ok"] += o.kind == t["kind"]
        if o.color != t["color"] or o.kind != t["kind"]:
            out["wrong"].append((t["kind"], t["color"], o.label))
        out["errors"].append(float(np.linalg.norm(o.centroid - true_centre(t))))
    out["invented"] = len(objects) - len(pairs)
    return out


def run(scenes: int = SCENES, seed: int = SEED, verbose: bool = False) -> Result:
    result = Result("perception")
    rng = np.random.default_rng(seed)
    hal = build_hal(load_profile("sim"), seed=seed)
    n_truth = color_ok = kind_ok = missed = invented = 0
    errors: list[float] = []
    times: list[float] = []  # every timed run (ms)
    best: list[float] = []  # per frame, the least disturbed of its runs (ms)
    cpu: list[float] = []
    with hal:
        for s in range(scenes):
            scene = random_scene(rng)
            hal.world.load(scene, HumanConfig(position=scene.human_xy))
            frame = hal.camera.capture()
            perception = perceive(frame)
            runs = []
            for _ in range(TIMING_REPEATS):
                t0, c0 = time.perf_counter(), time.thread_time()
                perceive(frame)
                runs.append((time.perf_counter() - t0) * 1000)
                cpu.append((time.thread_time() - c0) * 1000)
            times += runs
            best.append(min(runs))
            sc = score_scene(perception.objects, hal.world.object_truth())
            n_truth += len(scene.objects)
            color_ok += sc["color_ok"]
            kind_ok += sc["kind_ok"]
            missed += sc["missed"]
            invented += sc["invented"]
            errors += sc["errors"]
            if verbose and (sc["wrong"] or sc["invented"]):
                print(f"scene {s}: wrong {sc['wrong']} invented {sc['invented']}")
    result.figures["scenes"] = scenes
    result.figures["objects"] = n_truth
    result.figures["color_accuracy_pct"] = round(100.0 * color_ok / max(n_truth, 1), 2)
    result.figures["kind_accuracy_pct"] = round(100.0 * kind_ok / max(n_truth, 1), 2)
    result.figures["missed_objects"] = missed
    result.figures["invented_objects"] = invented
    result.figures["centroid_error_m_median"] = round(percentile(errors, 50), 4) if errors else None
    result.figures["centroid_error_m_p95"] = round(percentile(errors, 95), 4) if errors else None
    result.figures["frame_640x480_ms_p50"] = round(percentile(best, 50), 2)
    result.figures["frame_640x480_ms_p95"] = round(percentile(best, 95), 2)
    result.figures["frame_640x480_ms_p50_all_runs"] = round(percentile(times, 50), 2)
    result.figures["frame_640x480_cpu_ms_p50"] = round(percentile(cpu, 50), 2)
    result.goal("color_accuracy_pct", ">=", 98)
    result.goal("kind_accuracy_pct", ">=", 98)
    result.goal("centroid_error_m_median", "<", 0.01)
    result.goal("frame_640x480_ms_p50", "<", 30)
    return result


if __name__ == "__main__":  # python -m bench.perception: the figures and every miss
    import json

    print(json.dumps(run(verbose=True).as_dict(), indent=1))
