"""One run of the tree: what ``handover run``, the console and the benchmarks share.

``run_profile`` rewrites a profile for a run (the person's lines come from the scenario or are
typed), ``open_hal`` builds and connects its devices (the safety layer's emergency-stop latch
guards the arm and the gripper), ``open_record`` starts the run record, and a :class:`Run`
ticks a fresh tree on those devices: it applies the scenario's events when they fall due, scores
the outcome against the world, and writes every tick, event and the outcome to the record.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from app.record import RunRecord
from app.runner import TICK_PERIOD_S, TickSnapshot, TreeRunner, board, reset_blackboard
from app.scenario import Scenario
from behaviors.safety.behaviour import apply_latch, latch_motion, press_estop
from hardware.hal import HAL, build_hal
from hardware.interfaces import HardwareError
from hardware.profile import Profile
from trees import load_tree

MAX_SIM_S = 150.0
SETTLE_S = 1.0  # after the tree ends, let the world settle before it is scored
SCENARIO_ESTOP = "operator (scenario event)"


def run_profile(profile: Profile, scenario: Scenario | None = None,
                typed: bool = False) -> tuple[Profile, dict | None]:
    """The profile as a run uses it, and the microphone's config (or None).

    Scripted (``typed`` false): the scenario plays the person, its lines are what the robot
    hears, and the robot's sentences take sim time instead of sound. Typed (the console): the
    caller provides speech input (a microphone in the profile is returned, for push-to-talk)
    and speech output never writes to the terminal."""
    devices = dict(profile.devices)
    mic = None
    if typed:
        speech_in = devices.pop("speech_in", None)
        mic = speech_in if speech_in and speech_in.get("backend") == "microphone" else None
        out = dict(devices.get("speech_out") or {"backend": "console"})
        out["stream"] = "none"
        if out.get("backend", "console") == "console":
            out["sim_clock"] = profile.uses_mujoco()  # sentences take sim time, paused with it
        devices["speech_out"] = out
    else:
        entries = [{"audio": str(scenario.audio_path(e))} if "audio" in e else dict(e)
                   for e in scenario.dialogue]
        devices["speech_in"] = {"backend": "text", "entries": entries}
        devices["speech_out"] = {**devices.get("speech_out", {"backend": "console"}),
                                 "sim_clock": True, "stream": "none"}
    return dataclasses.replace(profile, devices=devices), mic


def open_hal(profile: Profile, scenario: Scenario | None = None, seed: int = 0,
             lockstep: bool = False, speech_in: Callable[[HAL], Any] | None = None) -> HAL:
    """The devices of ``profile`` with the scenario's scene and person (the demo table without
    one), connected; ``speech_in`` makes the speech input from the HAL. Raises HardwareError
    (naming the device) or ConfigError; on a failure nothing stays connected."""
    scene = scenario.scene(seed) if scenario else None
    hal = build_hal(profile, scene=scene, human=scenario.human if scenario else None, seed=seed)
    hal.lockstep = lockstep
    if speech_in is not None:
        hal.speech_in = speech_in(hal)
    try:
        hal.connect()
    except BaseException:
        hal.disconnect()
        raise
    latch_motion(hal)
    return hal


def open_record(record_dir: Path, scenario: Scenario | None, seed: int, profile: str,
                console_run: int | None = None) -> RunRecord:
    """A new run record in ``record_dir``: a scripted run's, or the console's run number
    ``console_run``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    if console_run is None:
        path = Path(record_dir) / f"{stamp}-{scenario.path.stem}-seed{seed}.jsonl"
        return RunRecord(path, {"scenario": str(scenario.path), "name": scenario.name,
                                "seed": seed, "profile": profile})
    name = scenario.path.stem if scenario else "table"
    path = Path(record_dir) / f"{stamp}-console-{name}-run{console_run}.jsonl"
    return RunRecord(path, {"source": "console", "profile": profile,
                            "scenario": str(scenario.path) if scenario else None,
                            "name": scenario.name if scenario else "console", "seed": seed})


class Run:
    """A fresh tree on connected devices, from an empty blackboard (a latched emergency stop
    stays latched). ``estop_events``: whether the scenario's e-stops are pressed (the console
    leaves them to the operator). ``in_main_thread`` sets the tree up (py_trees' setup timeout
    needs the main thread's signal handler). Once made, the run owns the record (if any):
    ``finish`` or ``close`` closes it."""

    def __init__(self, hal: HAL, scenario: Scenario | None = None, tree: Path | None = None,
                 record: RunRecord | None = None, tick_period_s: float = TICK_PERIOD_S,
                 estop_events: bool = True,
                 in_main_thread: Callable[[Callable[[], Any]], Any] | None = None) -> None:
        self.hal, self.scenario, self.record = hal, scenario, record
        self.events = [e for e in (scenario.events if scenario else ())
                       if estop_events or not e.get("estop")]
        self.outcome: dict | None = None
        self.max_force_n, self.min_distance_m = 0.0, None
        self.said = len(getattr(hal.speech_out, "spoken", ()))  # sentences the person heard
        reset_blackboard()
        build = lambda: TreeRunner(load_tree(tree), hal, record, tick_period_s)  # noqa: E731
        self.runner = in_main_thread(build) if in_main_thread else build()
        apply_latch(hal)

    @property
    def done(self) -> bool:
        return self.runner.done

    @property
    def ticks(self) -> int:
        return self.runner.ticks

    def step(self, advance: bool = True) -> TickSnapshot:
        """The scenario's events now due, one tick (its record lines), then (``advance``) one
        tick period of sim time."""
        self.apply_due_events()
        snap = self.runner.step(advance=advance)
        self.person_hears()
        status = board().get("/safety/status")
        if status is not None:
            self.max_force_n = max(self.max_force_n, status.contact_force_n)
            d = status.separation.distance_m if status.separation else None
            if d is not None:
                self.min_distance_m = d if self.min_distance_m is None else min(
                    self.min_distance_m, d)
        return snap

    def person_hears(self) -> None:
        """A simulated person hears what the robot said since the last tick."""
        spoken = getattr(self.hal.speech_out, "spoken", None)
        if spoken is None or self.hal.world is None:
            return
        for text in spoken[self.said:]:
            self.hal.world.human_hears(text)
        self.said = len(spoken)

    def apply_due_events(self) -> None:
        hal = self.hal
        while self.events and self.events[0]["at"] <= hal.now():
            event = self.events.pop(0)
            if event.get("estop"):
                press_estop(hal, SCENARIO_ESTOP)
                self.event("estop", source="scenario")
            elif "say" in event or "audio" in event:
                self.interject(event)
            elif hal.world is not None:
                hal.world.walk_human_to(tuple(event["human_to"]))
                self.event("human_to", position=event["human_to"])

    def interject(self, event: dict) -> None:
        """The person says something out of turn: the speech input's stop spotter hears it
        (a stop latches the e-stop at once). Recorded whatever it was."""
        entry = {"say": event["say"]} if "say" in event else \
            {"audio": str(self.scenario.audio_path(event))}
        speech_in = self.hal.speech_in
        stop = speech_in.interject(entry) if speech_in is not None else False
        self.event("interjection", **entry, stop=stop)

    def event(self, kind: str, **data: Any) -> None:
        """An event line, after the safety events logged since the last tick (say, the stop
        pressed just now), so that nothing logged is missing from the record."""
        if self.record is not None:
            now = self.hal.now()
            self.runner.record_events(now)
            self.record.event(now, kind, **data)

    def play(self, on_tick: Callable[[TickSnapshot], None] | None = None,
             max_sim_s: float = MAX_SIM_S, settle_s: float = SETTLE_S) -> dict:
        """Lockstep to the end: tick until the tree ends (or ``max_sim_s``), let the world
        settle ``settle_s`` (the scenario's events still apply), score. A device fault ends the
        run failed, with the arm stopped."""
        hal = self.hal
        try:
            while not self.done and hal.now() < max_sim_s:
                snap = self.step()
                if on_tick is not None:
                    on_tick(snap)
            reason = ""
            if not self.done:
                reason = f"no outcome within {max_sim_s:.0f} s of sim time"
                self.runner.shutdown()
            for _ in range(round(settle_s / self.runner.tick_period_s)):
                hal.advance(self.runner.tick_period_s)
                self.apply_due_events()
            return self.score(reason)
        except HardwareError as exc:
            reason = f"device fault: {exc}"
            self.event("error", message=reason)
            with contextlib.suppress(HardwareError):  # the arm itself may be what is gone
                hal.arm.stop()
            self.outcome = {"outcome": "failed", "reason": reason}
            return self.outcome

    def score(self, reason: str = "") -> dict:
        """The tree's outcome, checked against what really happened in the world: outcome,
        object, grasp_attempts, release_latency_ms, max_contact_force_n, min_human_distance_m
        and (when something went wrong) reason. A device fault scores failed."""
        try:
            out = self._score(reason)
        except HardwareError as exc:
            out = {"outcome": "failed", "reason": f"device fault: {exc}"}
        out["max_contact_force_n"] = round(self.max_force_n, 2)
        out["min_human_distance_m"] = None if self.min_distance_m is None else round(
            self.min_distance_m, 3)
        self.outcome = out
        return out

    def _score(self, reason: str) -> dict:
        hal = self.hal
        b = board()
        claimed = b.get("/task/outcome")
        safety = b.get("/safety/status")
        target = b.get("/task/target")
        attempts = b.get("/grasp/attempts") or []
        result = b.get("/handover/result")
        out = {"grasp_attempts": len(attempts),
               "release_latency_ms": result.release_latency_ms if result and result.taken
               else None}
        if safety is not None and safety.stopped:
            claimed = "aborted"
            reason = reason or safety.reason
        elif safety is not None and safety.gave_up:
            claimed = "failed"
            reason = reason or safety.gave_up
        elif claimed is None:
            claimed = "delivered" if self.runner.root.status.value == "SUCCESS" else "failed"
        obj = {"kind": target.kind, "color": target.color} if target is not None else None
        truth = hal.world.object_truth() if hal.world is not None else None
        if truth is not None:
            in_hand = [t for t in truth if t["held_by_human"]]
            if claimed == "delivered":
                gripper_open = hal.gripper.width() > 0.06
                dropped = [t for t in truth if t["position"][2] < -0.05]
                if not in_hand or not gripper_open or dropped:
                    reason = "the tree reported delivered, but the object is not in the " \
                             "person's hand"
                    claimed = "failed"
                else:
                    obj = {"kind": in_hand[0]["kind"], "color": in_hand[0]["color"]}
            elif claimed == "not_taken":
                on_table = [t for t in truth
                            if abs(t["com"][2]) < 0.15 and not t["held_by_human"]]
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

    def finish(self, line: dict | None = None) -> None:
        """The outcome line (``line``, else the scored outcome), after every event logged
        until now; then the record is closed."""
        if self.record is not None:
            self.event("outcome", **(line if line is not None else self.outcome or {}))
        self.close()

    def close(self) -> None:
        """Invalidate what still runs (its behaviours stop their motions), close the record;
        never raises a HardwareError, and the record is closed whatever happens."""
        try:
            with contextlib.suppress(HardwareError):
                self.runner.shutdown()
        finally:
            if self.record is not None:
                self.record.close()
