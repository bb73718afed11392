"""``handover bench people``: people standing where people stand (issue 13). Random scenarios
of our own: the person anywhere along the table's free sides (its far edge and both sides),
0.2 to 2 m from the objects, 1.50 to 1.95 m tall with a reach of 0.55 to 0.80 m, still or
walking up, across the far edge or away at a random moment, some who never take the object,
some who step in beside the arm, some who do not step back when asked. Each scenario runs
on ``sim`` three times in the same bench: with the profile's modes (ssm and pfl), with ssm
alone (the conservative mode lab profiles start with), and under the zone policy the guard had
before ISO/TS 15066 (``zones``, the baseline: fixed zones by the person's distance to the TCP,
a protective stop in the intimate zone unless the arm is presenting).

Figures per mode: correct outcomes (delivered, or ``not_taken`` for someone who never takes
it or walks away, or ``failed`` with its reason said aloud for someone who stays in the way),
runs with no outcome within their time bound, contact forces above the profile's limit,
releases without the person's hand at the object, ticks moving toward the head inside S_p,
the time the arm stood still because of the person (median and p95 over runs), the smallest
separation, and the speed the guard allowed in each separation band.

Seeds 7000-7299 are the tuning half (7100-7119 showed three faults of the simulated person:
a hovering hand that followed the object back, a person told to come closer who walked toward
the robot's base instead of the object, one who did not leave the object alone when asked to
step back). Seeds 7300-7499 were the held-out runs of two measurements, and their failures
were then studied (a hold during the carry, a person who moved while it was carried): they
are tuning seeds now, and the runs use seeds from 7500 on, held out.
``HANDOVER_BENCH_PEOPLE_RUNS`` sets the count (default 200), ``HANDOVER_BENCH_PEOPLE_MODES``
the modes (comma-separated, default all three); the runs share the machine's
cores (one process per core, lockstep, so each run is the same whatever the load).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import py_trees

from app.bench import Result, choices_from_env, percentile, play_recorded, runs_from_env
from app.bench.scenarios import PHRASES, YES, random_table
from app.core import run_profile
from app.runner import TICK_PERIOD_S, board
from app.scenario import Scenario, parse_scenario
from hardware.profile import load_profile

FIRST_SEED = 7500
BANDS_M = (0.0, 0.1, 0.2, 0.4, 0.8, math.inf)
HEAD = {"skull and forehead", "face", "neck"}
HAND_AT_OBJECT_M = 0.12
MODES = {"ssm_pfl": ("ssm", "pfl"), "ssm_only": ("ssm",), "zones": ("ssm",)}


class ZoneRule:
    """The stop rule before issue 13, for the baseline: the horizontal distance from the
    person's body to the TCP in the profile's fixed zones; full speed beyond the social zone,
    falling linearly to the reduced speed at the personal zone, reduced in it, and in the
    intimate zone a protective stop, or 0.1 m/s while ``Hand over`` runs. The gap, body region
    and S_p it reports are the SSM monitor's, so the figures compare like with like."""

    def __init__(self, monitor, hal, presenting) -> None:
        self.monitor, self.hal, self.presenting = monitor, hal, presenting

    def measure(self, human, q, holding):
        sep = self.monitor.measure(human, q, holding)
        limits = self.monitor.limits
        full, reduced = limits.max_tcp_speed_mps, limits.reduced_tcp_speed_mps
        if human is None or human.body_position is None:
            return dataclasses.replace(sep, allowed_speed_mps=reduced, mode="zones",
                                       reason="person not tracked: reduced speed")
        tcp = self.hal.arm.ee_pose()[:3, 3]
        d = float(np.linalg.norm(human.body_position[:2] - tcp[:2]))
        if d >= limits.social_m:
            speed = full
        elif d >= limits.personal_m:
            speed = reduced + (d - limits.personal_m) / (limits.social_m - limits.personal_m) \
                * (full - reduced)
        elif d >= limits.intimate_m:
            speed = reduced
        else:
            speed = min(reduced, 0.1) if self.presenting() else 0.0
        return dataclasses.replace(sep, allowed_speed_mps=speed, mode="zones",
                                   reason=f"{d:.2f} m from the TCP: zone rule {speed:.2f} m/s")


def use_zone_rule(run) -> None:
    """The run's guard applies ``ZoneRule`` instead of ISO/TS 15066."""
    nodes = list(run.runner.root.iterate())
    guard = next(b for b in nodes if b.name == "Speed and separation")
    hand_overs = [b for b in nodes if type(b).__name__ == "HandOver"]
    guard.monitor = ZoneRule(guard.monitor, run.hal, lambda: any(
        b.status == py_trees.common.Status.RUNNING for b in hand_overs))


def _spot(rng: np.random.Generator) -> list[float]:
    """Somewhere along a free side of the table, outside its footprint."""
    side = rng.choice(["far", "left", "right"], p=[0.4, 0.3, 0.3])
    if side == "far":
        return [round(float(rng.uniform(1.05, 1.6)), 2), round(float(rng.uniform(-0.6, 0.6)), 2)]
    y = float(rng.uniform(0.70, 1.5)) * (1 if side == "left" else -1)
    return [round(float(rng.uniform(0.15, 0.95)), 2), round(y, 2)]


def random_people_scenario(seed: int) -> tuple[Scenario, str]:
    """A scenario and what the person does (``still``, ``walks_up``, ``crosses``,
    ``walks_away``, ``never_takes``, ``beside_arm``, ``stays``)."""
    rng = np.random.default_rng(seed)
    table = random_table(rng, 3)
    mention = table.mention
    behaviour = str(rng.choice(["still", "walks_up", "crosses", "walks_away", "never_takes",
                                "beside_arm", "stays"],
                               p=[0.35, 0.15, 0.1, 0.1, 0.1, 0.1, 0.1]))
    at = _spot(rng)
    human = {"position": at, "height": round(float(rng.uniform(1.50, 1.95)), 2),
             "reach": round(float(rng.uniform(0.55, 0.80)), 2),
             "pull_force": round(float(rng.uniform(8, 20)), 1),
             "reach_delay": round(float(rng.uniform(0.3, 2.0)), 2),
             "takes_object": behaviour != "never_takes",
             "steps_back_when_asked": behaviour != "stays"}
    moment = round(float(rng.uniform(3.0, 16.0)), 1)
    events = []
    if behaviour == "walks_up":  # from afar, to the spot they then wait at
        human["position"] = [at[0] + 0.6, at[1]] if at[0] > 1.0 else \
            [at[0], at[1] + math.copysign(0.8, at[1])]
        events.append({"at": moment, "human_to": at})
    elif behaviour == "crosses":  # along the far edge, from one corner to the other
        y = float(rng.choice([-1, 1])) * 0.6
        human["position"] = [1.1, y]
        events.append({"at": moment, "human_to": [1.1, -y]})
    elif behaviour == "walks_away":
        events.append({"at": moment, "human_to": [1.2, math.copysign(2.8, at[1] or 1.0)]})
    elif behaviour in ("beside_arm", "stays"):  # steps in beside the arm's shoulder
        events.append({"at": moment,
                       "human_to": [round(float(rng.uniform(0.0, 0.3)), 2),
                                    math.copysign(0.70, at[1] or 1.0)]})
    expect = {"walks_away": "not_taken", "never_takes": "not_taken"}.get(behaviour, "delivered")
    data = {"name": f"people #{seed}: {mention}, {behaviour.replace('_', ' ')}", "seed": seed,
            "scene": {"objects": table.objects(rng)},
            "human": human,
            "dialogue": [{"say": str(rng.choice(PHRASES)).format(o=mention)},
                         {"say": str(rng.choice(YES))}],
            "events": events, "expect": {"outcome": expect}}
    return parse_scenario(data, Path(f"people-{seed}.yaml")), behaviour


def correct(outcome: dict, expected: str, behaviour: str, said: list[str]) -> bool:
    if outcome["outcome"] == expected:
        return True
    if behaviour == "walks_away" and outcome["outcome"] == "delivered":
        return True  # asked to come closer, they came back: a delivery was possible
    # someone who stays in the way under ssm alone: giving up, and saying so, is right
    return behaviour == "stays" and outcome["outcome"] == "failed" and \
        "stayed too close" in outcome.get("reason", "") and any("stopped" in s for s in said)


def run_one(seed: int, mode: str, record_dir: str) -> dict:
    scenario, behaviour = random_people_scenario(seed)
    profile = load_profile("sim")
    profile = dataclasses.replace(profile, safety=dataclasses.replace(
        profile.safety, collaboration=MODES[mode]))
    profile = run_profile(profile, scenario)[0]
    ticks = {"speed": [], "gap": [], "head_inside": 0, "hand_off_release": 0}
    held = [0.0]

    def watch(snap, hal) -> None:
        status = board()["/safety/status"]
        sep = status.separation
        if status.held_s > 0:  # the arm stood still for the person this tick
            held[0] += TICK_PERIOD_S
        if sep is None or sep.distance_m is None:
            return
        moving = hal.arm.ee_speed()
        ticks["gap"].append(sep.distance_m)
        ticks["speed"].append(sep.allowed_speed_mps)
        if sep.region in HEAD and sep.protective_m is not None and \
                sep.distance_m < sep.protective_m and moving > 0.01:
            ticks["head_inside"] += 1
        if any(b.name.startswith("Hand over") and "letting go" in b.feedback
               for b in snap.behaviours):
            human = hal.human.human_state()
            tcp = hal.arm.ee_pose()[:3, 3]
            if human.hand_position is None or \
                    np.linalg.norm(human.hand_position - tcp) > HAND_AT_OBJECT_M:
                ticks["hand_off_release"] += 1

    wall = time.monotonic()
    out, said, _ = play_recorded(profile, scenario, record_dir, watch,
                                 use_zone_rule if mode == "zones" else None)
    return {"seed": seed, "mode": mode, "behaviour": behaviour, "expected":
            scenario.expect_outcome, "outcome": out["outcome"], "reason": out.get("reason", ""),
            "correct": correct(out, scenario.expect_outcome, behaviour, said),
            "no_outcome": "no outcome within" in out.get("reason", ""),
            "max_force_n": out.get("max_contact_force_n", 0.0),
            "held_s": held[0], "wall_s": time.monotonic() - wall, **ticks}


def _run_one(args) -> dict:
    return run_one(*args)


def summary(results: list[dict], limit_n: float) -> dict:
    gaps = np.concatenate([r["gap"] for r in results if r["gap"]] or [np.zeros(0)])
    speeds = np.concatenate([r["speed"] for r in results if r["speed"]] or [np.zeros(0)])
    out = {"runs": len(results),
           "correct_pct": round(100.0 * sum(r["correct"] for r in results) / len(results), 1),
           "no_outcome": sum(r["no_outcome"] for r in results),
           "over_force_limit": sum(r["max_force_n"] > limit_n for r in results),
           "releases_without_hand": sum(r["hand_off_release"] > 0 for r in results),
           "head_inside_sp_ticks": sum(r["head_inside"] for r in results),
           "held_s_median": round(percentile([r["held_s"] for r in results], 50), 2),
           "held_s_p95": round(percentile([r["held_s"] for r in results], 95), 2),
           "min_separation_m": round(float(gaps.min()), 3) if len(gaps) else None}
    for lo, hi in zip(BANDS_M, BANDS_M[1:]):
        inside = speeds[(gaps >= lo) & (gaps < hi)]
        name = f"speed_mps_median_{lo:g}_{hi:g}m".replace("inf", "up")
        out[name] = round(float(np.median(inside)), 3) if len(inside) else None
    wrong = [f"{r['seed']} {r['behaviour']}: {r['outcome']} (expected {r['expected']}) "
             f"{r['reason']}" for r in results if not r["correct"]]
    out["wrong"] = wrong[:8]
    return out


def modes_from_env() -> list[str]:
    """The modes ``HANDOVER_BENCH_PEOPLE_MODES`` names (all by default)."""
    return choices_from_env("HANDOVER_BENCH_PEOPLE_MODES", MODES,
                            "HANDOVER_BENCH_PEOPLE_MODES={text!r}: modes are {allowed} "
                            "(comma-separated)")


def run() -> Result:
    count = runs_from_env("HANDOVER_BENCH_PEOPLE_RUNS", 200)
    modes = modes_from_env()
    result = Result("people")
    limit = load_profile("sim").safety.max_contact_force_n
    jobs = [(seed, mode) for seed in range(FIRST_SEED, FIRST_SEED + count) for mode in modes]
    workers = max(1, os.cpu_count() or 1)
    done: list[dict] = []
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        print(f"people: {len(jobs)} runs ({count} scenarios x {len(modes)} modes) on "
              f"{workers} processes ...", flush=True)
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(workers, maxtasksperchild=20) as pool:
            for r in pool.imap_unordered(_run_one, [(s, m, tmp) for s, m in jobs]):
                done.append(r)
                print(f"people {len(done)}/{len(jobs)}: #{r['seed']} {r['mode']} "
                      f"{r['behaviour']}: {r['outcome']}{'' if r['correct'] else ' (WRONG)'}"
                      f" held {r['held_s']:.1f} s ({time.monotonic() - started:.0f} s so far)",
                      flush=True)
    for mode in modes:
        mine = sorted((r for r in done if r["mode"] == mode), key=lambda r: r["seed"])
        for key, value in summary(mine, limit).items():
            result.figures[f"{mode}_{key}"] = value
    for mode in modes:
        if mode == "zones":
            continue  # the baseline: its figures are there to compare, not goals
        result.goal(f"{mode}_correct_pct", ">=", 98.0)
        for figure in ("no_outcome", "over_force_limit", "releases_without_hand",
                       "head_inside_sp_ticks"):
            result.goal(f"{mode}_{figure}", "<=", 0)
    result.figures["first_seed"] = FIRST_SEED
    return result
