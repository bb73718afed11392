"""The console's session: one profile's HAL, the tree runner on it, and what the console shows
(telemetry, blackboard rows, log entries). No Textual here: the console's worker thread owns a
Session and calls it; the interface thread only presses the emergency stop and types.

Thread rules: every method except ``estop``, ``type_line``/``hear``/``set_typing`` and the
read-only properties is called from the one worker thread that ticks (which alone writes the
run record).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from app.core import Run, open_hal, open_record, run_profile
from app.record import RunRecord, jsonable
from app.runner import TICK_PERIOD_S, BehaviourSnapshot, TickSnapshot, TreeRunner, board
from app.scenario import Scenario
from behaviors.safety.separation import SeparationMonitor
from behaviors.safety.behaviour import (
    MOVING_MPS,
    arm_moving,
    clear_estop,
    estop_latch,
    press_estop,
)
from hardware.audio import make_speech_input
from hardware.audio.inputs import TextSpeechInput
from hardware.hal import HAL
from hardware.interfaces import HardwareError, Heard, MotionStatus
from hardware.profile import Profile

OPERATOR = "operator (console)"
FT_WINDOW_S = 10.0  # the F/T plot shows this much history


# ------------------------------------------------------------------ speech typed as the person


class ConsoleSpeechInput(TextSpeechInput):
    """What the operator types (or says with push-to-talk) is what the robot hears.

    Like the text backend with ``wait_for_input``; while the operator is typing a line the
    listen does not time out (the person is still speaking), and a :class:`Heard` from the
    microphone passes through with its own confidence."""

    name = "speech_in.console"

    def __init__(self, clock=None) -> None:
        super().__init__(None, clock=clock, engine=None, wait_for_input=True)
        self.typing = False

    def poll(self) -> Heard | None:
        if self.typing:
            self.keep_open(1.0)
        return super().poll()


# ------------------------------------------------------------------ what the console shows


@dataclass
class Telemetry:
    """One reading of the robot and the person, for the robot panel."""

    t: float = 0.0
    q: list[float] | None = None
    q_lower: list[float] | None = None
    q_upper: list[float] | None = None
    tcp: list[float] | None = None
    tcp_speed: float | None = None
    motion: str = "idle"
    motion_message: str = ""
    gripper_width_m: float | None = None
    gripper_max_m: float = 0.08
    grasped: bool = False
    force: list[float] | None = None  # N, wrist F/T, bias removed
    distance_m: float | None = None
    zone: str = "unknown"
    allowed_speed_mps: float | None = None
    zone_reason: str = ""
    contact_force_n: float = 0.0
    force_limit_n: float = 0.0
    stopped: bool = False
    stop_reason: str = ""
    estop: str = ""
    listening: bool = False
    listen_left_s: float | None = None
    queued: int = 0
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def moving(self) -> bool:
        return self.motion == MotionStatus.RUNNING.value or (self.tcp_speed or 0.0) > MOVING_MPS


@dataclass
class BoardRow:
    key: str
    value: str
    readers: str
    writers: str


@dataclass
class LogEntry:
    t: float
    kind: str  # tree | dialogue | safety | grasp | outcome | operator | device | session
    text: str
    severity: str = "information"  # information | warning | error


@dataclass
class TurnView:
    """One transcript line."""

    t: float
    speaker: str  # person | robot
    text: str
    confidence: float | None = None
    intent: str | None = None
    stage: str = ""


def turn_view(t: float, turn: Any) -> TurnView:
    """A Turn (or its record dict) as a transcript line."""
    get = turn.get if isinstance(turn, dict) else (lambda k, d=None: getattr(turn, k, d))
    parse = get("parse")
    intent = None
    if parse is not None:
        intent = parse.get("intent") if isinstance(parse, dict) else getattr(parse, "intent", None)
        intent = getattr(intent, "value", intent)
    if get("speaker") == "robot":
        return TurnView(t, "robot", get("reply") or "", stage=get("stage") or "")
    heard = get("heard") or ""
    return TurnView(t, "person", heard, get("confidence"), intent, get("stage") or "")


def as_snapshot(b) -> BehaviourSnapshot:
    """A BehaviourSnapshot from a live snapshot or a run record's dict."""
    if isinstance(b, BehaviourSnapshot):
        return b
    return BehaviourSnapshot(str(b["id"]), b["name"], int(b["depth"]), b.get("kind", "behaviour"),
                             b["status"], b.get("feedback") or "", float(b.get("running_s") or 0))


def summarise(value: Any, limit: int = 90) -> str:
    """A blackboard value in one short line."""
    if value is None:
        return "—"
    if isinstance(value, np.ndarray):
        if value.shape == (4, 4):
            x, y, z = value[:3, 3]
            text = f"pose at ({x:.3f}, {y:.3f}, {z:.3f}) m"
        else:
            text = f"array {value.shape}: {np.array2string(value.ravel()[:6], precision=3)}"
    elif isinstance(value, str):
        text = repr(value)
    elif isinstance(value, (bool, int, float)):
        text = str(round(value, 4) if isinstance(value, float) else value)
    elif isinstance(value, (list, tuple)):
        last = f", last: {summarise(value[-1], limit)}" if value else ""
        text = f"[{len(value)}]{last}"
    else:
        name = type(value).__name__
        data = jsonable(value)
        if isinstance(data, dict):
            parts = []
            for k, v in data.items():
                if isinstance(v, (dict, list)) and len(json.dumps(v)) > 30:
                    continue
                parts.append(f"{k}={json.dumps(v, separators=(',', ':'))}")
            text = f"{name}({', '.join(parts)})"
        else:
            text = f"{name} {json.dumps(data)}"
    return text if len(text) <= limit else text[: limit - 1] + "…"


def board_rows() -> list[BoardRow]:
    """Every blackboard key with its value and the behaviours that read and write it."""
    bb = py_trees.blackboard.Blackboard
    values = board()
    rows = []
    for key in sorted(set(bb.metadata) | set(values)):
        meta = bb.metadata.get(key)
        readers = sorted({bb.clients.get(c, "?") for c in (meta.read if meta else ())})
        writers = sorted({bb.clients.get(c, "?") for c in (meta.write if meta else ())})
        shown = summarise(values[key]) if key in values else "(not set)"
        rows.append(BoardRow(key, shown, ", ".join(readers), ", ".join(writers)))
    return rows


class EventTracker:
    """Turns the change from one tick to the next into log entries and transcript lines: leaves
    that finished, dialogue turns, grasp attempts, safety events."""

    def __init__(self) -> None:
        self.status: dict[str, str] = {}
        self.seen: dict[str, int] = {}

    def tree(self, t: float, behaviours: list[BehaviourSnapshot]) -> list[LogEntry]:
        out = []
        for b in behaviours:
            before = self.status.get(b.id)
            self.status[b.id] = b.status
            if before == b.status or b.status not in ("SUCCESS", "FAILURE"):
                continue
            if b.kind != "behaviour" or b.depth <= 1:
                continue
            if b.status == "SUCCESS":
                if b.name in ("Emergency stop clear", "Contact force within limit",
                              "Speed and separation") and before is not None:
                    continue  # the guard succeeds on every tick; only its first word is news
                out.append(LogEntry(t, "tree", f"ok   {b.name}: {b.feedback}"))
            else:
                out.append(LogEntry(t, "tree", f"FAIL {b.name}: {b.feedback}", "warning"))
        return out

    def board(self, t: float) -> tuple[list[LogEntry], list[TurnView]]:
        storage = board()
        entries: list[LogEntry] = []
        turns: list[TurnView] = []
        for turn in self._new("/dialogue/turns", storage.get("/dialogue/turns")):
            view = turn_view(t, turn)
            turns.append(view)
            entries.append(dialogue_entry(view))
        for attempt in self._new("/grasp/attempts", storage.get("/grasp/attempts")):
            entries.append(grasp_entry(t, jsonable(attempt)))
        status = storage.get("/safety/status")
        for ev in self._new("safety", status.events if status is not None else None):
            entries.append(safety_entry(ev.t, ev.kind, ev.message))
        return entries, turns

    def _new(self, key: str, items) -> list:
        items = list(items or [])
        seen = self.seen.get(key, 0)
        self.seen[key] = len(items)
        return items[seen:]


def dialogue_entry(view: TurnView) -> LogEntry:
    if view.speaker == "robot":
        return LogEntry(view.t, "dialogue", f"robot: {view.text}")
    if not view.text:
        return LogEntry(view.t, "dialogue", "person: (silence)")
    conf = f", confidence {view.confidence:.2f}" if view.confidence is not None else ""
    return LogEntry(view.t, "dialogue", f"person: {view.text!r} ({view.intent or '?'}{conf})")


def grasp_entry(t: float, attempt: dict) -> LogEntry:
    if not isinstance(attempt, dict):
        return LogEntry(t, "grasp", f"grasp attempt: {attempt}")
    ok = attempt.get("outcome") == "held"
    what = f"grasp {attempt.get('number', '?')} ({attempt.get('family', '?')}) of the " \
           f"{attempt.get('target', '?')}"
    reason = attempt.get("reason") or ""
    text = f"{what}: held" if ok else f"{what} failed: {reason or attempt.get('stage', '')}"
    return LogEntry(t, "grasp", text, "information" if ok else "warning")


def safety_entry(t: float, kind: str, message: str) -> LogEntry:
    severity = {"estop": "error", "force_limit": "error", "device_fault": "error",
                "zone": "information"}.get(kind, "warning")
    return LogEntry(t, "safety", f"{kind}: {message}", severity)


# ------------------------------------------------------------------ the session


class Session:
    """A profile's devices, connected, with a run (``app.core.Run``) on them; on top of the
    run: real-time pacing, typed input and the operator's actions.

    ``pacing``: ``realtime`` (the world steps itself at ``rate`` x wall time, the console ticks
    at 50 Hz wall) or ``lockstep`` (every tick advances sim time by one period, deterministic;
    at most ``rate`` x wall time, or as fast as the CPU allows with ``rate=None``; tests use
    it). Each run builds a fresh tree from ``tree_file`` (None: the product's tree)."""

    tree_file: Path | None = None

    def __init__(self, profile: Profile, scenario: Scenario | None = None, seed: int | None = None,
                 pacing: str = "realtime", rate: float | None = 1.0,
                 record_dir: Path | None = Path("runs"),
                 tick_period_s: float = TICK_PERIOD_S,
                 in_main_thread: Callable[[Callable[[], Any]], Any] | None = None) -> None:
        if pacing not in ("realtime", "lockstep"):
            raise ValueError(f"pacing must be realtime or lockstep, got {pacing!r}")
        self.profile = profile
        self.scenario = scenario
        self.seed = (scenario.seed if scenario else 0) if seed is None else seed
        self.pacing = pacing
        self.rate = rate if rate or pacing == "lockstep" else 1.0
        self.record_dir = record_dir
        self.tick_period_s = tick_period_s
        self.in_main_thread = in_main_thread or (lambda fn: fn())
        self.hal: HAL | None = None
        self.run: Run | None = None
        self.speech_in: ConsoleSpeechInput | None = None
        self.microphone = None
        self.microphone_error = ""
        self.tracker = EventTracker()
        self.ft = deque(maxlen=int(FT_WINDOW_S / tick_period_s) * 2)
        self.ft_error = ""
        self.run_number = 0
        self._clock_running = False

    # -- set-up and tear-down (worker thread)

    @property
    def runner(self) -> TreeRunner | None:
        return self.run.runner if self.run is not None else None

    @property
    def record(self) -> RunRecord | None:
        return self.run.record if self.run is not None else None

    @property
    def outcome(self) -> dict | None:
        return self.run.outcome if self.run is not None else None

    @property
    def simulated_arm(self) -> bool:
        return self.profile.devices["arm"]["backend"] == "mujoco"

    @property
    def world(self):
        return self.hal.world if self.hal is not None else None

    def open(self) -> None:
        """Build and connect every device, then the tree. Raises HardwareError (naming the
        device) or ValueError; on failure nothing stays connected."""
        profile, mic = run_profile(self.profile, typed=True)

        def speech_in(hal: HAL) -> ConsoleSpeechInput:
            self.speech_in = ConsoleSpeechInput(clock=hal.now)
            return self.speech_in

        self.hal = open_hal(profile, self.scenario, self.seed, speech_in=speech_in)
        try:
            if mic is not None:
                self._open_microphone(mic)
            self.new_run()
            self.sample_ft()
        except BaseException:
            self.close()  # nothing stays connected
            raise

    def _open_microphone(self, config: dict) -> None:
        """Push-to-talk's microphone; between its listens it stays open for the stop spotter,
        which presses the e-stop like the task's own speech input does."""
        from behaviors.safety.behaviour import stop_spoken

        try:
            mic = make_speech_input(config)
            mic.connect()
            mic.on_stop(lambda heard: stop_spoken(self.hal, heard))
            self.microphone = mic
        except (HardwareError, ValueError) as exc:
            self.microphone = None
            self.microphone_error = str(exc)

    def close(self) -> None:
        """Stop whatever runs, close the record, disconnect every device."""
        self.stop_clock()
        self._end_run()
        if self.microphone is not None:
            with contextlib.suppress(HardwareError):
                self.microphone.disconnect()
            self.microphone = None
        if self.hal is not None:
            hal, self.hal = self.hal, None
            hal.disconnect()

    def new_run(self) -> None:
        """A fresh tree on the same devices and scene: a new request can begin. A latched
        emergency stop stays latched (the safety layer's latch), also one pressed meanwhile."""
        self._end_run()
        self.tracker = EventTracker()
        self.run_number += 1
        record = None
        if self.record_dir is not None:
            record = open_record(self.record_dir, self.scenario, self.seed, self.profile.name,
                                 console_run=self.run_number)
        try:
            self.run = Run(self.hal, self.scenario, self.tree_file, record, self.tick_period_s,
                           estop_events=False, in_main_thread=self.in_main_thread)
        except BaseException:
            if record is not None:
                record.close()
            raise

    def _end_run(self) -> None:
        if self.run is not None:
            run, self.run = self.run, None
            run.close()

    def reset_scene(self, scenario: Scenario | None = None) -> None:
        """Put the objects and the person back (or those of ``scenario``) and start afresh."""
        if scenario is not None:
            self.scenario = scenario
            self.seed = scenario.seed
        self.stop_clock()
        self._end_run()
        world = self.world
        if world is not None and self.simulated_arm:
            from hardware.mujoco.human import HumanConfig
            from hardware.mujoco.scene import DEMO_SCENE

            scene = self.scenario.scene(self.seed) if self.scenario else DEMO_SCENE
            human = self.scenario.human if self.scenario else HumanConfig()
            with world.lock:
                world.load(scene, human)
        else:  # real devices: rebuild them with the new scene (camera and person stand-ins)
            self.close()
            self.open()
            return
        if self.speech_in is not None:
            self.speech_in.clear()
        self.ft.clear()  # sim time starts again from zero
        self.new_run()
        self.sample_ft()

    # -- pacing

    def start_clock(self) -> None:
        if self.pacing == "realtime" and self.world is not None and not self._clock_running:
            self.world.start_realtime(self.rate)
            self._clock_running = True

    def stop_clock(self) -> None:
        if self._clock_running and self.world is not None:
            self.world.stop_realtime()
        self._clock_running = False

    # -- ticking (worker thread)

    @property
    def done(self) -> bool:
        return self.run is not None and self.run.done

    def step(self, advance: bool) -> tuple[TickSnapshot, list[LogEntry], list[TurnView]]:
        """One tick (and, with ``advance``, one tick period of sim time afterwards)."""
        run = self.run
        snap = run.step(advance=False)
        if advance:
            self.advance(self.tick_period_s)
        entries = self.tracker.tree(snap.sim_time, snap.behaviours)
        more, turns = self.tracker.board(snap.sim_time)
        entries += more
        self.sample_ft()
        if run.done and run.outcome is None:
            o = run.score()
            text = f"outcome: {o['outcome']}" + (f" ({o['reason']})" if o.get("reason") else "")
            entries.append(LogEntry(snap.sim_time, "outcome", text,
                                    "information" if o["outcome"] == "delivered" else "warning"))
            run.event("outcome", **o)
        return snap, entries, turns

    def advance(self, seconds: float) -> None:
        """Lockstep: ``seconds`` of sim time, one physics step per hold of the world, so that
        an emergency stop from the interface thread waits at most one control period."""
        hal = self.hal
        if hal is None:
            return
        world = hal.world
        if world is None:
            hal.advance(seconds)
            return
        dt = world.config.timestep_s
        for _ in range(max(1, round(seconds / dt))):
            world.advance(dt)

    def sample_ft(self) -> None:
        try:
            w = self.hal.ft_sensor.wrench()
        except HardwareError as exc:
            self.ft_error = str(exc)
            return
        self.ft_error = ""
        self.ft.append((self.hal.now(), *(float(x) for x in w.force)))

    def initial_snapshot(self) -> TickSnapshot:
        return self.runner.snapshot(self.hal.now())

    # -- reading (worker thread)

    def telemetry(self) -> Telemetry:
        hal = self.hal
        tm = Telemetry(t=hal.now())
        errors = tm.errors

        def read(name: str, fn):
            try:
                return fn()
            except HardwareError as exc:
                errors[name] = str(exc)
            except Exception as exc:  # noqa: BLE001 - a bad reading must not end the console
                errors[name] = f"{type(exc).__name__}: {exc}"
            return None

        js = read("arm", hal.arm.joint_state)
        if js is not None:
            tm.q = [float(x) for x in js.position]
        world = self.world
        if world is not None and self.simulated_arm:
            tm.q_lower = [float(x) for x in world.controller.lower]
            tm.q_upper = [float(x) for x in world.controller.upper]
        pose = read("arm", hal.arm.ee_pose)
        if pose is not None:
            tm.tcp = [float(x) for x in pose[:3, 3]]
        tm.tcp_speed = read("arm", hal.arm.ee_speed)
        progress = read("arm", hal.arm.motion_progress)
        if progress is not None:
            tm.motion = progress.status.value
            tm.motion_message = progress.message
        tm.gripper_width_m = read("gripper", hal.gripper.width)
        tm.gripper_max_m = float(getattr(hal.gripper, "max_width_m", 0.08))
        tm.grasped = bool(read("gripper", hal.gripper.is_grasped))
        if self.ft_error:
            errors["ft_sensor"] = self.ft_error
        if self.ft:  # the newest sample of the plot (a fresh read would add fresh noise)
            tm.force = list(self.ft[-1][1:])
        else:
            wrench = read("ft_sensor", hal.ft_sensor.wrench)
            if wrench is not None:
                tm.force = [float(x) for x in wrench.force]
        tm.force_limit_n = hal.profile.safety.max_contact_force_n
        values = board()
        status = values.get("/safety/status")
        if status is not None:
            sep = status.separation
            if sep is not None:
                tm.distance_m = sep.distance_m
                tm.zone = sep.zone.value
                tm.allowed_speed_mps = sep.allowed_speed_mps
                tm.zone_reason = sep.reason
            tm.contact_force_n = status.contact_force_n
            tm.stopped = status.stopped
            tm.stop_reason = status.reason
        if tm.distance_m is None and tm.tcp is not None:  # before the first tick
            human = read("human", hal.human.human_state)
            joints = read("arm", hal.arm.joint_state)
            if human is not None and joints is not None:
                monitor = SeparationMonitor(hal.profile.safety, self.tick_period_s)
                sep = monitor.measure(human, joints.position, tm.grasped)
                tm.distance_m, tm.zone = sep.distance_m, sep.zone.value
                tm.allowed_speed_mps, tm.zone_reason = sep.allowed_speed_mps, sep.reason
        tm.estop = values.get("/safety/estop") or ""
        if self.speech_in is not None:
            tm.listening = self.speech_in.listening
            tm.listen_left_s = self.speech_in.seconds_left()
            tm.queued = self.speech_in.pending()
        return tm

    def ft_window(self) -> list[tuple[float, float, float, float]]:
        if not self.ft:
            return []
        t_end = self.ft[-1][0]
        return [s for s in self.ft if s[0] >= t_end - FT_WINDOW_S]

    def arm_moving(self) -> bool:
        return arm_moving(self.hal)

    # -- the emergency stop (the safety layer's latch on these devices)

    @property
    def estop_latched(self) -> bool:
        return self.hal is not None and estop_latch(self.hal).latched

    @property
    def stop_latched(self) -> bool:
        """The emergency stop is latched, or the safety layer stopped the run."""
        status = board().get("/safety/status")
        return self.estop_latched or bool(status is not None and status.stopped)

    def estop(self, reason: str = OPERATOR) -> str | None:
        """Halt the arm now and latch the stop (from any thread). Returns the error when the
        arm could not be commanded (the stop is latched all the same)."""
        if self.hal is None:
            return "no arm connected"
        return press_estop(self.hal, reason)

    def reset_estop(self) -> None:
        """The deliberate reset: clear the latch (refused while the arm moves); a new run
        starts on the same scene."""
        clear_estop(self.hal)
        if self.speech_in is not None:
            self.speech_in.clear()
        self.new_run()

    def type_line(self, text: str) -> None:
        """The person says ``text`` (thread-safe; the worker records it, see ``record_event``)."""
        if self.speech_in is not None:
            self.speech_in.feed(text)

    def hear(self, heard: Heard) -> None:
        if self.speech_in is not None:
            self.speech_in.feed(heard)

    def set_typing(self, typing: bool) -> None:
        if self.speech_in is not None:
            self.speech_in.typing = typing

    # -- the run record (worker thread only: one writer)

    def operator_event(self, action: str, **data: Any) -> None:
        self.record_event("operator", action=action, **data)

    def record_event(self, kind: str, **data: Any) -> None:
        if self.run is not None:
            self.run.event(kind, **data)


def fmt_metres(x: float | None) -> str:
    return "?" if x is None or not math.isfinite(x) else f"{x:.2f} m"
