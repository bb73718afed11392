"""``handover bench tracking``: the person seen by the camera (issue 15) against the
simulator's truth, and what the tree decides on it.

Two parts, both on held-out seeds:

- **standing**: people of 1.50 to 1.95 m standing where the people bench puts them (the
  table's far edge and sides, ``app.bench.people._spot``), one frame each of ``sim_seen``'s
  person camera: body, hand and height error, and dropouts (nobody found);
- **runs**: the people bench's random scenarios (still, walking up, crossing, walking away,
  never taking it, stepping in beside the arm, staying in the way), each run on ``sim`` (the
  tree told the true person) and on ``sim_seen`` (the tree told the tracked one): every
  frame's error against the truth at the moment it was taken (the hand's also while it
  reaches for or holds the object), the tracker's latency per frame, and the release
  decisions of both runs (outcomes, releases without the true hand at the object, release
  latency), with their wall times.

Errors count frames where the person's body is within 2 m of the robot's base. Seeds
8000-8499 are the tuning half (the tracker was tuned on runs 8000-8005 and standing people
8300-8359: the hand's set-back and drop, joining an arm seen apart, the table's edges; a hand
put at the gripper when the arm ends there was tried and dropped, hand p95 5.9 -> 7.7 cm);
the runs use 8500 on, the standing people 8800 on, held out. ``HANDOVER_BENCH_TRACKING_RUNS`` (default
16) and ``HANDOVER_BENCH_TRACKING_STANDING`` (default 120) set the counts;
``HANDOVER_BENCH_TRACKING_HALF=tuning`` runs the tuning seeds instead.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
import time

import numpy as np

from app.bench import Result, percentile, play_recorded, runs_from_env
from app.bench.people import HAND_AT_OBJECT_M, _spot, correct, random_people_scenario
from app.bench.scenarios import random_table
from app.core import run_profile
from hardware.profile import load_profile

FIRST_RUN_SEED, FIRST_STANDING_SEED = 8500, 8800
TUNING_SEED = 8000
WITHIN_M = 2.0
REACHING = {"reaching", "holding", "hovering"}


def _errors(est, truth) -> dict:
    body, hand, _, _, height = truth
    within = float(np.linalg.norm(body[:2])) <= WITHIN_M
    out = {"within": within, "seen": est.body is not None, "body": None, "hand": None,
           "height": None}
    if est.body is not None:
        out["body"] = float(np.linalg.norm(est.body[:2] - body[:2]))
    if est.hand is not None:
        out["hand"] = float(np.linalg.norm(est.hand - hand))
    if est.height_m is not None:
        out["height"] = abs(est.height_m - height)
    return out


def standing_one(seed: int) -> dict:
    """One person standing at a random spot, one frame of the person camera."""
    from hardware.hal import build_hal
    from hardware.mujoco.human import HumanConfig
    from hardware.mujoco.scene import SceneSpec

    rng = np.random.default_rng(seed)
    at = tuple(_spot(rng))
    height = round(float(rng.uniform(1.50, 1.95)), 2)
    table = random_table(rng, 3)
    from hardware.mujoco.scene import ObjectPlacement

    objects = tuple(ObjectPlacement(o["kind"], o["color"], *o["at"], o["yaw"])
                    for o in table.objects(rng))
    hal = build_hal(load_profile("sim_seen"), scene=SceneSpec(objects=objects, human_xy=at,
                                                             human_height_m=height),
                    human=HumanConfig(position=at, height_m=height), seed=seed)
    try:
        hal.connect()
        hal.advance(0.3)
        state = hal.human.human_state()
        from hardware.tracking import Estimate

        est = Estimate(state.body_position, state.hand_position, state.height_m)
        row = _errors(est, hal.world.human_snapshot())
        row.update(seed=seed, at=at, latency_s=hal.human.last_latency_s,
                   capture_s=hal.human.last_capture_s,
                   signed_hand=None if est.hand is None else
                   (est.hand - hal.world.human.hand).tolist())
        return row
    finally:
        hal.disconnect()


def run_one(seed: int, profile_name: str, record_dir: str) -> dict:
    """One people scenario on ``profile_name``; on sim_seen every frame scored."""
    scenario, behaviour = random_people_scenario(seed)
    profile = run_profile(load_profile(profile_name), scenario)[0]
    frames: list[dict] = []
    releases: list[dict] = []

    def prepare(run) -> None:
        hal = run.hal
        if hasattr(hal.human, "on_frame"):
            def on_frame(frame, est) -> None:
                row = _errors(est, hal.world.human_snapshot())
                row["phase"] = hal.world.human.phase.value
                row["latency_s"] = hal.human.last_latency_s
                row["capture_s"] = hal.human.last_capture_s
                row["signed_hand"] = None if est.hand is None else \
                    (est.hand - hal.world.human.hand).tolist()
                frames.append(row)

            hal.human.on_frame = on_frame

    def watch(snap, hal) -> None:
        if any(b.name.startswith("Hand over") and "letting go" in b.feedback
               for b in snap.behaviours) and not releases:
            tcp = hal.arm.ee_pose()[:3, 3]
            true_hand = hal.world.human.hand
            releases.append({"t": hal.now(),
                             "true_hand_to_tcp_m": float(np.linalg.norm(true_hand - tcp))})

    wall = time.monotonic()
    out, said, _ = play_recorded(profile, scenario, record_dir, watch, prepare)
    return {"seed": seed, "profile": profile_name, "behaviour": behaviour,
            "expected": scenario.expect_outcome, "outcome": out["outcome"],
            "correct": correct(out, scenario.expect_outcome, behaviour, said),
            "release_latency_ms": out.get("release_latency_ms"),
            "released": bool(releases), "release_t": releases[0]["t"] if releases else None,
            "hand_off_release": bool(releases) and
            releases[0]["true_hand_to_tcp_m"] > HAND_AT_OBJECT_M,
            "wall_s": time.monotonic() - wall, "frames": frames}


def _job(args) -> dict:
    if args[0] == "standing":
        return standing_one(args[1])
    return run_one(*args[1:])


def _p95(values) -> float | None:
    values = [v for v in values if v is not None]
    return round(percentile(values, 95), 4) if values else None


def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return round(percentile(values, 50), 4) if values else None


def frame_figures(prefix: str, rows: list[dict]) -> dict:
    within = [r for r in rows if r["within"]]
    seen = [r for r in within if r["seen"]]
    out = {f"{prefix}_frames": len(within),
           f"{prefix}_dropout_pct": round(100.0 * (len(within) - len(seen)) / len(within), 2)
           if within else None,
           f"{prefix}_body_err_median_m": _median(r["body"] for r in seen),
           f"{prefix}_body_err_p95_m": _p95(r["body"] for r in seen),
           f"{prefix}_hand_err_median_m": _median(r["hand"] for r in seen),
           f"{prefix}_hand_err_p95_m": _p95(r["hand"] for r in seen),
           f"{prefix}_height_err_p95_m": _p95(r["height"] for r in seen),
           f"{prefix}_hand_unseen_pct": round(100.0 * sum(r["hand"] is None for r in seen)
                                              / len(seen), 2) if seen else None}
    reaching = [r for r in seen if r.get("phase") in REACHING]
    if prefix == "runs":
        out["runs_hand_err_p95_reaching_m"] = _p95(r["hand"] for r in reaching)
        out["runs_reaching_frames"] = len(reaching)
        out["runs_hand_unseen_reaching_pct"] = round(
            100.0 * sum(r["hand"] is None for r in reaching) / len(reaching), 2) \
            if reaching else None
    signed = np.array([r["signed_hand"] for r in seen if r.get("signed_hand") is not None])
    if len(signed):
        out[f"{prefix}_hand_bias_m"] = [round(float(v), 4) for v in signed.mean(axis=0)]
    return out


def run() -> Result:
    runs = runs_from_env("HANDOVER_BENCH_TRACKING_RUNS", 16)
    standing = runs_from_env("HANDOVER_BENCH_TRACKING_STANDING", 120)
    tuning = os.environ.get("HANDOVER_BENCH_TRACKING_HALF", "held_out") == "tuning"
    first_run = TUNING_SEED if tuning else FIRST_RUN_SEED
    first_standing = TUNING_SEED + 300 if tuning else FIRST_STANDING_SEED
    result = Result("tracking")
    jobs = [("standing", s) for s in range(first_standing, first_standing + standing)]
    jobs += [("run", s, p) for s in range(first_run, first_run + runs)
             for p in ("sim_seen", "sim")]
    workers = max(1, os.cpu_count() or 1)
    done: list[dict] = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [j if j[0] == "standing" else (*j, tmp) for j in jobs]
        print(f"tracking: {standing} people standing, {runs} scenarios x 2 profiles "
              f"({'tuning' if tuning else 'held-out'} seeds) on {workers} processes ...",
              flush=True)
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, maxtasksperchild=20) as pool:
            for r in pool.imap_unordered(_job, jobs):
                done.append(r)
                if "profile" in r:
                    what = (f"#{r['seed']} {r['profile']} {r['behaviour']}: {r['outcome']}"
                            f"{'' if r['correct'] else ' (WRONG)'}, {len(r['frames'])} frames,"
                            f" {r['wall_s']:.0f} s")
                else:
                    body = "not seen" if r["body"] is None else f"{r['body'] * 100:.1f} cm off"
                    what = f"standing #{r['seed']} at {r['at']}: body {body}"
                print(f"tracking {len(done)}/{len(jobs)}: {what} "
                      f"({time.monotonic() - started:.0f} s so far)", flush=True)
    still = sorted((r for r in done if "profile" not in r), key=lambda r: r["seed"])
    played = sorted((r for r in done if "profile" in r), key=lambda r: (r["seed"], r["profile"]))
    seen_runs = [r for r in played if r["profile"] == "sim_seen"]
    true_runs = [r for r in played if r["profile"] == "sim"]
    frames = [f for r in seen_runs for f in r["frames"]]
    f = result.figures
    f.update(frame_figures("standing", still))
    f.update(frame_figures("runs", frames))
    every = [r for r in still + frames if r["within"] and r["seen"]]
    f["body_err_p95_m"] = _p95(r["body"] for r in every)
    f["hand_err_p95_m"] = _p95(r["hand"] for r in every)
    f["dropout_pct"] = round(100.0 * sum(not r["seen"] for r in still + frames if r["within"])
                             / max(1, sum(r["within"] for r in still + frames)), 2)
    f["latency_ms_p95"] = _p95(1000 * r["latency_s"] for r in still + frames
                               if r["latency_s"] is not None)
    f["latency_ms_median"] = _median(1000 * r["latency_s"] for r in still + frames
                                     if r["latency_s"] is not None)
    f["capture_ms_median"] = _median(1000 * r["capture_s"] for r in still + frames
                                     if r["capture_s"] is not None)
    for name, group in (("true", true_runs), ("tracked", seen_runs)):
        f[f"{name}_correct_pct"] = round(100.0 * sum(r["correct"] for r in group)
                                         / max(1, len(group)), 1)
        f[f"{name}_delivered"] = sum(r["outcome"] == "delivered" for r in group)
        f[f"{name}_releases_without_hand"] = sum(r["hand_off_release"] for r in group)
        f[f"{name}_release_latency_ms_median"] = _median(r["release_latency_ms"]
                                                         for r in group)
        f[f"{name}_wall_s_median"] = _median(r["wall_s"] for r in group)
    pairs = list(zip(true_runs, seen_runs))
    f["same_outcome_pct"] = round(100.0 * sum(a["outcome"] == b["outcome"] for a, b in pairs)
                                  / max(1, len(pairs)), 1)
    f["release_time_diff_s_median"] = _median(
        abs(a["release_t"] - b["release_t"]) for a, b in pairs
        if a["release_t"] is not None and b["release_t"] is not None)
    f["differing"] = [f"{a['seed']} {a['behaviour']}: true {a['outcome']}, tracked "
                      f"{b['outcome']}" for a, b in pairs if a["outcome"] != b["outcome"]][:8]
    f["first_run_seed"], f["first_standing_seed"] = first_run, first_standing
    result.goal("body_err_p95_m", "<", 0.05)
    result.goal("hand_err_p95_m", "<", 0.03)
    result.goal("latency_ms_p95", "<", 30.0)
    result.goal("tracked_releases_without_hand", "<=", 0)
    return result

