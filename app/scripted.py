"""One scripted tree run: a scenario, in sim time, headless, with a run record and a summary
whose keys docs/scenario.md fixes."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import py_trees

from app.record import RunRecord
from app.runner import TreeRunner, reset_blackboard
from app.scenario import Scenario
from behaviors.safety.behaviour import press_estop
from hardware.hal import build_hal
from hardware.interfaces import HardwareError
from hardware.profile import Profile
from trees import load_tree

MAX_SIM_S = 150.0
SETTLE_S = 1.0  # after the tree ends, let the world settle before it is scored


def scenario_profile(profile: Profile, scenario: Scenario) -> Profile:
    """The profile with the scenario playing the person: its lines are what the robot hears,
    and the robot's sentences take sim time instead of sound."""
    entries = []
    for entry in scenario.dialogue:
        if "audio" in entry:
            entries.append({"audio": str(scenario.audio_path(entry))})
        else:
            entries.append(dict(entry))
    devices = dict(profile.devices)
    devices["speech_in"] = {"backend": "text", "entries": entries}
    devices["speech_out"] = {**devices.get("speech_out", {"backend": "console"}),
                             "sim_clock": True, "stream": "none"}
    return dataclasses.replace(profile, devices=devices)


def run_scenario(scenario: Scenario, profile: Profile, seed: int | None = None,
                 record_dir: Path = Path("runs"), progress: Callable[[str], None] | None = None,
                 tree: Path | None = None) -> dict:
    """One run of ``scenario``; ``tree``: a tree file (the product's tree by default)."""
    seed = scenario.seed if seed is None else seed
    reset_blackboard()
    profile = scenario_profile(profile, scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    record_path = record_dir / f"{stamp}-{scenario.path.stem}-seed{seed}.jsonl"
    record = RunRecord(record_path, {"scenario": str(scenario.path), "name": scenario.name,
                                     "seed": seed, "profile": profile.name})
    wall0 = time.monotonic()
    hal = build_hal(profile, scene=scenario.scene(seed), human=scenario.human, seed=seed)
    hal.lockstep = True
    summary = {"scenario": scenario.name, "seed": seed, "outcome": "failed",
               "expected": scenario.expect_outcome, "passed": False, "object": None,
               "sim_time_s": 0.0, "wall_time_s": 0.0, "ticks": 0, "grasp_attempts": 0,
               "release_latency_ms": None, "max_contact_force_n": 0.0,
               "min_human_distance_m": None, "record": str(record_path)}
    reason = ""
    runner = None
    try:
        hal.connect()
        runner = TreeRunner(load_tree(tree), hal, record)
        events = list(scenario.events)
        last_status: dict[str, str] = {}
        max_force, min_dist = 0.0, None
        while not runner.done and hal.now() < MAX_SIM_S:
            while events and events[0]["at"] <= hal.now():
                _apply_event(events.pop(0), hal, record)
            snap = runner.step()
            status = py_trees.blackboard.Blackboard.storage.get("/safety/status")
            if status is not None:
                max_force = max(max_force, status.contact_force_n)
                if status.separation and status.separation.distance_m is not None:
                    d = status.separation.distance_m
                    min_dist = d if min_dist is None else min(min_dist, d)
            if progress:
                for line in step_lines(snap.sim_time, map(vars, snap.behaviours), last_status):
                    progress(line)
        if not runner.done:
            reason = f"no outcome within {MAX_SIM_S:.0f} s of sim time"
            runner.shutdown()
        hal.advance(SETTLE_S)
        summary.update(max_contact_force_n=round(max_force, 2),
                       min_human_distance_m=None if min_dist is None else round(min_dist, 3))
        summary.update(_outcome(runner, hal, scenario, reason))
    except HardwareError as exc:
        reason = f"device fault: {exc}"
        record.event(hal.now(), "error", message=reason)
        summary["reason"] = reason
        _safe_stop(hal)
    finally:
        summary["sim_time_s"] = round(hal.now(), 3)
        summary["wall_time_s"] = round(time.monotonic() - wall0, 3)
        summary["ticks"] = runner.ticks if runner else 0
        summary["passed"] = summary["outcome"] == scenario.expect_outcome and (
            scenario.expect_object is None or summary["object"] == scenario.expect_object)
        record.event(hal.now(), "outcome", **summary)
        record.close()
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


def _apply_event(event: dict, hal, record: RunRecord) -> None:
    if event.get("estop"):
        press_estop(hal, "operator (scenario event)")
        record.event(hal.now(), "estop", source="scenario")
    elif "human_to" in event:
        hal.world.walk_human_to(tuple(event["human_to"]))
        record.event(hal.now(), "human_to", position=event["human_to"])


def _safe_stop(hal) -> None:
    try:
        hal.arm.stop()
    except HardwareError:
        pass  # the arm itself is gone; nothing more can be commanded


def _outcome(runner: TreeRunner, hal, scenario: Scenario, reason: str) -> dict:
    """The tree's outcome, checked against what really happened in the world."""
    board = py_trees.blackboard.Blackboard.storage
    claimed = board.get("/task/outcome")
    safety = board.get("/safety/status")
    target = board.get("/task/target")
    attempts = board.get("/grasp/attempts") or []
    result = board.get("/handover/result")
    out = {"grasp_attempts": len(attempts),
           "release_latency_ms": result.release_latency_ms if result and result.taken else None}
    if safety is not None and safety.stopped:
        claimed = "aborted"
        reason = reason or safety.reason
    elif claimed is None:
        claimed = "delivered" if runner.root.status.value == "SUCCESS" else "failed"
    obj = {"kind": target.kind, "color": target.color} if target is not None else None
    truth = hal.world.object_truth() if hal.world is not None else None
    if truth is not None:
        in_hand = [t for t in truth if t["held_by_human"]]
        if claimed == "delivered":
            gripper_open = hal.gripper.width() > 0.06
            dropped = [t for t in truth if t["position"][2] < -0.05]
            if not in_hand or not gripper_open or dropped:
                reason = "the tree reported delivered, but the object is not in the person's hand"
                claimed = "failed"
            else:
                obj = {"kind": in_hand[0]["kind"], "color": in_hand[0]["color"]}
        elif claimed == "not_taken":
            on_table = [t for t in truth if abs(t["com"][2]) < 0.15 and not t["held_by_human"]]
            if len(on_table) != len(truth) or hal.gripper.is_grasped():
                reason = "not taken, but the object was not put back on the table"
                claimed = "failed"
        elif claimed in ("declined", "not_found") and hal.gripper.is_grasped():
            reason = f"{claimed}, but the robot still holds an object"
            claimed = "failed"
        if np.any([t["position"][2] < -0.05 for t in truth]):
            reason = reason or "an object fell off the table"
    out["outcome"] = claimed
    out["object"] = obj if claimed == "delivered" else None
    if reason:
        out["reason"] = reason
    return out
