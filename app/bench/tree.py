"""``handover bench tree``: the tree's own tick cost (hardware calls excluded, run record
written) and end-to-end success over randomised scenarios."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from app.bench import Result, percentile
from app.bench.scenarios import random_scenario
from app.core import Run, open_hal, run_profile
from app.record import RunRecord
from app.scripted import run_scenario
from hardware.profile import load_profile

RUNS = 50
FIRST_SEED = 1000


class _Timed:
    """Wraps a device; time spent inside its calls is added to ``spent``."""

    def __init__(self, device, spent: list[float]) -> None:
        self._device, self._spent = device, spent

    def __getattr__(self, name):
        attr = getattr(self._device, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                self._spent[0] += time.perf_counter() - t0
        return call


def tick_costs(seed: int = FIRST_SEED) -> tuple[list[float], float]:
    """Per-tick cost (ms) of one delivery with device time subtracted, and the tick rate the
    runner sustains including everything (ticks per wall second)."""
    scenario = random_scenario(seed)
    profile = run_profile(load_profile("sim"), scenario)[0]
    hal = open_hal(profile, scenario, seed, lockstep=True)
    spent = [0.0]
    for name in ("arm", "gripper", "ft_sensor", "camera", "human", "speech_in", "speech_out"):
        setattr(hal, name, _Timed(getattr(hal, name), spent))
    costs = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = Run(hal, scenario, record=RunRecord(Path(tmp) / "app.bench.jsonl",
                                                      {"bench": "tree"}))
            try:
                wall0 = time.perf_counter()
                while not run.done and hal.now() < 120:
                    spent[0] = 0.0
                    t0 = time.perf_counter()
                    run.step(advance=False)
                    costs.append((time.perf_counter() - t0 - spent[0]) * 1000)
                    hal.advance(run.runner.tick_period_s)
                rate = run.ticks / (time.perf_counter() - wall0)
            finally:
                run.close()
    finally:
        hal.disconnect()
    return costs, rate


def run() -> Result:
    result = Result("tree")
    costs, rate = tick_costs()
    result.figures["tick_ms_p50"] = round(percentile(costs, 50), 4)
    result.figures["tick_ms_p99"] = round(percentile(costs, 99), 4)
    result.figures["ticks_per_wall_s"] = round(rate, 1)
    profile = load_profile("sim")
    delivered, latencies, sim_times, walls, drops, failures = 0, [], [], [], 0, []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(FIRST_SEED, FIRST_SEED + RUNS):
            summary = run_scenario(random_scenario(seed), profile, record_dir=Path(tmp))
            walls.append(summary["wall_time_s"] / max(summary["sim_time_s"], 1e-9))
            if summary["passed"]:
                delivered += 1
                latencies.append(summary["release_latency_ms"])
                sim_times.append(summary["sim_time_s"])
            else:
                failures.append(f"{seed}: {summary['outcome']} {summary.get('reason', '')}")
            drops += "fell" in summary.get("reason", "")
    result.figures["runs"] = RUNS
    result.figures["success_pct"] = round(100.0 * delivered / RUNS, 1)
    result.figures["release_latency_ms_p50"] = round(percentile(latencies, 50), 1) \
        if latencies else None
    result.figures["release_latency_ms_max"] = round(max(latencies), 1) if latencies else None
    result.figures["drops"] = drops
    result.figures["sim_s_per_delivery_p50"] = round(percentile(sim_times, 50), 2) \
        if sim_times else None
    result.figures["sim_per_wall_p50"] = round(1.0 / float(np.median(walls)), 2)
    result.figures["failures"] = failures[:10]
    result.goal("tick_ms_p50", "<", 0.5)
    result.goal("success_pct", ">=", 98.0)
    result.goal("release_latency_ms_max", "<", 100.0)
    result.goal("drops", "<=", 0)
    result.goal("sim_per_wall_p50", ">=", 5.0)
    return result
