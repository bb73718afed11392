"""``handover bench putback``: runs in which nobody takes the object, so the robot puts it back
(issue 20): the person never reaches for it, or walks away during the task and never comes
back. Random objects, positions, people and moments, on ``sim`` and ``franka_sim``, each batch
once on a quiet machine and once beside a CPU hog (a busy process per core). Figures: outcome
``not_taken`` in every run, the largest contact force of each run, and the maximum and p99 of
the contact force the safety guard read on the ticks of the put-back.

``HANDOVER_BENCH_PUTBACK_RUNS`` sets the runs per batch (default 30); a franka_sim run takes
about a minute of wall time on 2 cores (franky-sim paces itself in real time), so the four
batches take about two hours. ``HANDOVER_BENCH_PUTBACK_BATCHES`` picks batches, e.g.
``sim:quiet,franka_sim:hog`` (default: all four). The record of every run that does not end
``not_taken`` is kept in ``runs/bench-putback/``.

The runs use seeds from 6000 on, held out: the put-back was tuned on seeds 2000 to 2029 and
fixed after 5000 to 5004 (5002: a box carried back into a bottle, now a test).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from app.bench import (
    Result,
    choices_from_env,
    on_own_address,
    percentile,
    play_recorded,
    runs_from_env,
)
from app.bench.scenarios import PEOPLE, PHRASES, YES, random_table
from app.core import run_profile
from app.runner import board
from app.scenario import Scenario, parse_scenario
from hardware.franka.sim import free_loopback_host
from hardware.profile import load_profile
from trees import PRODUCT_TREE
from trees.document import read as read_tree


BATCHES = ("sim:quiet", "sim:hog", "franka_sim:quiet", "franka_sim:hog")


def batches() -> list[tuple[str, bool]]:
    """``HANDOVER_BENCH_PUTBACK_BATCHES`` (default all four) as (profile, hog) pairs;
    BadInput naming it when it lists something else."""
    chosen = choices_from_env("HANDOVER_BENCH_PUTBACK_BATCHES", BATCHES,
                              "HANDOVER_BENCH_PUTBACK_BATCHES lists batches from {allowed}, "
                              "not {text!r}")
    return [(b.split(":")[0], b.endswith(":hog")) for b in chosen]


RUNS = 30
FIRST_SEED = 6000  # held out (tuned on 2000..2029, fixed after 5000..5004)
KEPT = Path("runs") / "bench-putback"  # the records of the runs that did not end not_taken


def putback_steps() -> set[str]:
    """The names of the product tree's put-back steps (its PutBack subtree)."""
    return {node.label for node, _ in read_tree(PRODUCT_TREE).trees["PutBack"].walk()}


def random_putback_scenario(seed: int) -> Scenario:
    """Someone asks for an object and then does not take it: half never reach for it, half
    walk away at a random moment of the task to a far corner and stay there."""
    rng = np.random.default_rng(seed)
    table = random_table(rng, 3)
    mention = table.mention
    person = PEOPLE[int(rng.integers(len(PEOPLE)))]
    walks_away = bool(rng.random() < 0.5)
    data = {
        "name": f"put back #{seed}: {mention}, "
                f"{'walks away' if walks_away else 'never takes it'}",
        "seed": seed,
        "scene": {"objects": table.objects(rng)},
        "human": {"position": list(person), "takes_object": walks_away,
                  "pull_force": round(float(rng.uniform(8, 20)), 1),
                  "steps_back_when_asked": False},  # and never come back when asked
        "dialogue": [{"say": str(rng.choice(PHRASES)).format(o=mention)},
                     {"say": str(rng.choice(YES))}],
        "expect": {"outcome": "not_taken"},
    }
    if walks_away:
        far = [round(float(rng.uniform(1.0, 1.2)), 2),
               round(math.copysign(float(rng.uniform(2.5, 2.9)), person[1]), 2)]
        data["events"] = [{"at": round(float(rng.uniform(4.0, 14.0)), 1), "human_to": far}]
    return parse_scenario(data, Path(f"putback-{seed}.yaml"))


def run_one(scenario: Scenario, profile_name: str, record_dir: Path,
            steps: set[str]) -> dict:
    """One run; its outcome, the largest contact force, and the forces during put-back."""
    profile = load_profile(profile_name)
    if profile_name == "franka_sim":  # an address of its own: never meets another franky-sim
        on_own_address(profile, HOST[0])
    profile = run_profile(profile, scenario)[0]
    forces: list[float] = []

    def watch(snap, hal) -> None:
        if any(b.status == "RUNNING" and b.name in steps for b in snap.behaviours):
            forces.append(float(board()["/safety/status"].contact_force_n))

    out, _, record = play_recorded(profile, scenario, record_dir, watch)
    return {"outcome": out["outcome"], "reason": out.get("reason", ""),
            "max_force_n": out.get("max_contact_force_n", 0.0), "putback_forces": forces,
            "record": record}


HOST = [""]


def _spin() -> None:
    # an ordinary process: a child inherits its parent's scheduling, which must not be real time
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    while True:
        pass


@contextmanager
def cpu_hog(on: bool):
    """A busy process per core beside the runs (``on``), stopped afterwards."""
    procs = [multiprocessing.Process(target=_spin, daemon=True)
             for _ in range(os.cpu_count() or 1)] if on else []
    for p in procs:
        p.start()
    try:
        yield
    finally:
        for p in procs:
            p.terminate()
            p.join()


def batch(profile_name: str, hog: bool, steps: set[str], record_dir: Path) -> dict:
    load = "hog" if hog else "quiet"
    runs, started = [], time.monotonic()
    with cpu_hog(hog):
        for i, seed in enumerate(range(FIRST_SEED, FIRST_SEED + RUNS)):
            scenario = random_putback_scenario(seed)
            print(f"putback {profile_name} {load} {i + 1}/{RUNS}: {scenario.name} ...",
                  flush=True)
            r = run_one(scenario, profile_name, record_dir, steps)
            if r["outcome"] != "not_taken":  # its record is kept, to be looked at
                KEPT.mkdir(parents=True, exist_ok=True)
                r["record"] = str(shutil.copy(r["record"], KEPT))
            runs.append(r)
            print(f"  {r['outcome']}, max {r['max_force_n']:.1f} N"
                  f"{', ' + r['reason'] if r['reason'] else ''} "
                  f"({time.monotonic() - started:.0f} s so far)", flush=True)
    putback = [f for r in runs for f in r["putback_forces"]]
    wrong = [f"{FIRST_SEED + i}: {r['outcome']} {r['reason']} ({r['record']})"
             for i, r in enumerate(runs) if r["outcome"] != "not_taken"]
    return {"not_taken_pct": round(100.0 * (len(runs) - len(wrong)) / len(runs), 1),
            "max_force_n": round(max(r["max_force_n"] for r in runs), 1),
            "putback_force_n_max": round(max(putback), 1) if putback else None,
            "putback_force_n_p99": round(percentile(putback, 99), 1) if putback else None,
            "wrong": wrong[:5]}


def run() -> Result:
    global RUNS
    RUNS = runs_from_env("HANDOVER_BENCH_PUTBACK_RUNS", 30)
    chosen = batches()
    result = Result("putback")
    steps = putback_steps()
    HOST[0] = free_loopback_host()
    with tempfile.TemporaryDirectory() as tmp:
        for profile_name, hog in chosen:
            prefix = f"{profile_name}_{'hog' if hog else 'quiet'}"
            figures = batch(profile_name, hog, steps, Path(tmp))
            for key, value in figures.items():
                result.figures[f"{prefix}_{key}"] = value
            result.goal(f"{prefix}_not_taken_pct", ">=", 100.0)
            result.goal(f"{prefix}_max_force_n", "<=",
                        load_profile(profile_name).safety.max_contact_force_n)
    result.figures["runs_per_batch"] = RUNS
    return result
