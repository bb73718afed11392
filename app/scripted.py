"""One scripted tree run: a scenario, in sim time, headless, with a run record and a summary
whose keys docs/scenario.md fixes."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from pathlib import Path

from app.core import Run, open_hal, open_record, run_profile
from app.scenario import Scenario
from hardware.interfaces import HardwareError
from hardware.profile import Profile


def scenario_profile(profile: Profile, scenario: Scenario) -> Profile:
    """The profile with the scenario playing the person (``app.core.run_profile``)."""
    return run_profile(profile, scenario)[0]


def run_scenario(scenario: Scenario, profile: Profile, seed: int | None = None,
                 record_dir: Path = Path("runs"), progress: Callable[[str], None] | None = None,
                 tree: Path | None = None) -> dict:
    """One run of ``scenario``; ``tree``: a tree file (the product's tree by default)."""
    seed = scenario.seed if seed is None else seed
    profile = scenario_profile(profile, scenario)
    record = open_record(record_dir, scenario, seed, profile.name)
    wall0 = time.monotonic()
    summary = {"scenario": scenario.name, "seed": seed, "outcome": "failed",
               "expected": scenario.expect_outcome, "passed": False, "object": None,
               "sim_time_s": 0.0, "wall_time_s": 0.0, "ticks": 0, "grasp_attempts": 0,
               "release_latency_ms": None, "max_contact_force_n": 0.0,
               "min_human_distance_m": None, "record": str(record.path)}
    hal = run = None
    try:
        hal = open_hal(profile, scenario, seed, lockstep=True)
        run = Run(hal, scenario, tree, record)
        last_status: dict[str, str] = {}

        def show(snap) -> None:
            for line in step_lines(snap.sim_time, map(vars, snap.behaviours), last_status):
                progress(line)

        summary.update(run.play(show if progress else None))
    except HardwareError as exc:  # the devices did not connect, or the tree's set-up failed
        summary["reason"] = f"device fault: {exc}"
        record.event(hal.now() if hal else 0.0, "error", message=summary["reason"])
    except Exception as exc:  # a bug: the record still ends with the outcome line
        summary["reason"] = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        summary["sim_time_s"] = round(hal.now(), 3) if hal else 0.0
        summary["wall_time_s"] = round(time.monotonic() - wall0, 3)
        summary["ticks"] = run.ticks if run else 0
        summary["passed"] = summary["outcome"] == scenario.expect_outcome and (
            scenario.expect_object is None or summary["object"] == scenario.expect_object)
        if run is not None:
            run.finish(summary)
        else:
            record.event(hal.now() if hal else 0.0, "outcome", **summary)
            record.close()
        if hal is not None:
            hal.disconnect()
    return summary


def step_lines(sim_time: float, tree: Iterable[dict], last_status: dict[str, str]) -> list[str]:
    """What ``handover run`` prints for one tick (a snapshot's behaviours as dicts, as a run
    record's tick holds them): each leaf below the top two levels that has just finished, with
    its last word. ``last_status`` carries each behaviour's status on to the next tick."""
    lines = []
    for b in tree:
        if b["kind"] == "behaviour" and b["depth"] > 1 and b["status"] in (
                "SUCCESS", "FAILURE") and last_status.get(b["id"]) != b["status"]:
            mark = "ok  " if b["status"] == "SUCCESS" else "FAIL"
            lines.append(f"{sim_time:7.2f} s  {mark} {b['name']}: {b['feedback']}")
        last_status[b["id"]] = b["status"]
    return lines
