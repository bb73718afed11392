"""The console's session: one profile's HAL, the tree runner on it, and what the console shows
(telemetry, blackboard rows, log entries). No Textual here: the console's worker thread owns a
Session and calls it; the interface thread only presses the emergency stop and types.

Thread rules: every method except ``estop``, ``type_line``/``hear``/``set_typing`` and the
read-only properties is called from the one worker thread that ticks (which alone writes the
run record).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import py_trees

from app.record import RunRecord, jsonable
from app.runner import TICK_PERIOD_S, BehaviourSnapshot, TickSnapshot, TreeRunner, reset_blackboard
from app.scenario import Scenario
from behaviors.safety.behaviour import press_estop, reset_estop, safety_board
from hardware.audio import make_speech_input
from hardware.audio.inputs import TextSpeechInput
from hardware.hal import HAL, build_hal
from hardware.interfaces import CommandRejected, HardwareError, Heard, MotionStatus
from hardware.profile import Profile
from trees import load_tree

OPERATOR = "operator (console)"
FT_WINDOW_S = 10.0  # the F/T plot shows this much history
MOVING_MPS = 0.005  # above this TCP speed the arm counts as moving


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

    def feed(self, entry: str | Heard) -> None:
        super().feed(entry)

    @property
    def listening(self) -> bool:
        return self._listening

    def clear(self) -> None:
        """Forget what was typed but not heard yet (the scene or the stop was reset)."""
        with self._lock:
            self._queue.clear()
        self.cancel()

    def seconds_left(self) -> float | None:
        if not self._listening or self._deadline is None:
            return None
        return max(0.0, self._deadline - self._clock())

    def poll(self) -> Heard | None:
        if self.typing and self._listening and self._deadline is not None:
            self._deadline = max(self._deadline, self._clock() + 1.0)
        return super().poll()

    def _entry_to_heard(self, entry) -> Heard:
        if isinstance(entry, Heard):
            return entry
        return super()._entry_to_heard(entry)


def console_profile(profile: Profile) -> tuple[Profile, dict | None]:
    """The profile as the console runs it: speech input is typed (the microphone, when the
    profile has one, is kept for push-to-talk) and speech output never writes to the terminal.
    Returns the profile and the microphone's config (or None)."""
    devices = dict(profile.devices)
    speech_in = devices.pop("speech_in", None)
    mic = speech_in if speech_in and speech_in.get("backend") == "microphone" else None
    out = dict(devices.get("speech_out") or {"backend": "console"})
    out["stream"] = "none"
    if out.get("backend", "console") == "console":
        out["sim_clock"] = profile.uses_mujoco()  # sentences take sim time, paused with it
    devices["speech_out"] = out
    return dataclasses.replace(profile, devices=devices), mic


# ------------------------------------------------------------------ the emergency-stop latch


class _Latched:
    """A device whose motion commands are refused while the emergency stop is latched, so
    that nothing the tree does in the tick under way can start the arm again."""

    _REFUSED: tuple[str, ...] = ()

    def __init__(self, device, session: Session) -> None:
        object.__setattr__(self, "_device", device)
        object.__setattr__(self, "_session", session)

    def __getattr__(self, name: str):
        attr = getattr(self._device, name)
        if name in self._REFUSED:
            def refused(*args, **kwargs):
                if self._session.estop_latched:
                    raise CommandRejected(f"{self._device.name}: emergency stop pressed; "
                                          "reset it first")
                return attr(*args, **kwargs)
            return refused
        return attr

    def __setattr__(self, name: str, value) -> None:
        setattr(self._device, name, value)


class _LatchedArm(_Latched):
    _REFUSED = ("move_to_pose", "move_to_joints")


class _LatchedGripper(_Latched):
    _REFUSED = ("open", "grasp")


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
    rows = []
    for key in sorted(set(bb.metadata) | set(bb.storage)):
        meta = bb.metadata.get(key)
        readers = sorted({bb.clients.get(c, "?") for c in (meta.read if meta else ())})
        writers = sorted({bb.clients.get(c, "?") for c in (meta.write if meta else ())})
        shown = summarise(bb.storage[key]) if key in bb.storage else "(not set)"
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
        storage = py_trees.blackboard.Blackboard.storage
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
    """A profile's devices, connected, with a tree runner on them.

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
        self.runner: TreeRunner | None = None
        self.record: RunRecord | None = None
        self.speech_in: ConsoleSpeechInput | None = None
        self.microphone = None
        self.microphone_error = ""
        self.tracker = EventTracker()
        self.ft = deque(maxlen=int(FT_WINDOW_S / tick_period_s) * 2)
        self.ft_error = ""
        self.run_number = 0
        self.estop_latched = False
        self._estop_presses = 0
        self._estop_reason = ""
        self.outcome: dict | None = None
        self._events_applied = 0
        self._clock_running = False

    # -- set-up and tear-down (worker thread)

    @property
    def simulated_arm(self) -> bool:
        return self.profile.devices["arm"]["backend"] == "mujoco"

    @property
    def world(self):
        return self.hal.world if self.hal is not None else None

    def open(self) -> None:
        """Build and connect every device, then the tree. Raises HardwareError (naming the
        device) or ValueError; on failure nothing stays connected."""
        profile, mic = console_profile(self.profile)
        scene = self.scenario.scene(self.seed) if self.scenario else None
        human = self.scenario.human if self.scenario else None
        hal = build_hal(profile, scene=scene, human=human, seed=self.seed)
        clock = (lambda: hal.world.time) if hal.world is not None else None
        self.speech_in = ConsoleSpeechInput(clock=clock)
        hal.speech_in = self.speech_in
        try:
            hal.connect()
        except BaseException:
            hal.disconnect()
            raise
        hal.arm = _LatchedArm(hal.arm, self)
        hal.gripper = _LatchedGripper(hal.gripper, self)
        self.hal = hal
        try:
            if mic is not None:
                self._open_microphone(mic)
            self.new_run()
            self.sample_ft()
        except BaseException:
            self.close()  # nothing stays connected
            raise

    def _open_microphone(self, config: dict) -> None:
        try:
            mic = make_speech_input(config)
            mic.connect()
            self.microphone = mic
        except (HardwareError, ValueError) as exc:
            self.microphone = None
            self.microphone_error = str(exc)

    def close(self) -> None:
        """Stop whatever runs, close the record, disconnect every device."""
        self.stop_clock()
        if self.runner is not None:
            with contextlib.suppress(HardwareError):  # closing: the rest must still close
                self.runner.shutdown()
        self._close_record()
        if self.microphone is not None:
            with contextlib.suppress(HardwareError):
                self.microphone.disconnect()
            self.microphone = None
        if self.hal is not None:
            hal, self.hal = self.hal, None
            hal.disconnect()
        self.runner = None

    def new_run(self, clear_stop: bool = False) -> None:
        """A fresh tree on the same devices and scene: a new request can begin. A latched
        emergency stop stays latched (unless ``clear_stop``), also one pressed meanwhile."""
        presses = self._estop_presses
        keep = self.estop_latched and not clear_stop
        if self.runner is not None:
            try:
                self.runner.shutdown()
            except HardwareError:
                pass
        self._close_record()
        reset_blackboard()
        self.estop_latched = False
        self.outcome = None
        self.tracker = EventTracker()
        self.run_number += 1
        if self.record_dir is not None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            name = self.scenario.path.stem if self.scenario else "table"
            path = Path(self.record_dir) / f"{stamp}-console-{name}-run{self.run_number}.jsonl"
            self.record = RunRecord(path, {"source": "console", "profile": self.profile.name,
                                           "scenario": str(self.scenario.path)
                                           if self.scenario else None,
                                           "name": self.scenario.name if self.scenario
                                           else "console", "seed": self.seed})
        hal, record, period = self.hal, self.record, self.tick_period_s
        # py_trees' setup timeout raises through a signal handler, which only the main thread
        # may install: the tree is set up there (it takes milliseconds; devices are already up)
        self.runner = self.in_main_thread(
            lambda: TreeRunner(load_tree(self.tree_file), hal, record, period))
        board = safety_board()
        if keep or self._estop_presses != presses:
            self.estop_latched = True
            board.set("/safety/estop", self._estop_reason or OPERATOR)

    def _close_record(self) -> None:
        if self.record is not None:
            self.record.close()
            self.record = None

    def reset_scene(self, scenario: Scenario | None = None) -> None:
        """Put the objects and the person back (or those of ``scenario``) and start afresh."""
        if scenario is not None:
            self.scenario = scenario
            self.seed = scenario.seed
        self.stop_clock()
        if self.runner is not None:
            self.runner.shutdown()
            self.runner = None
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
        self._events_applied = 0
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
        return self.runner is not None and self.runner.done

    def step(self, advance: bool) -> tuple[TickSnapshot, list[LogEntry], list[TurnView]]:
        """One tick (and, with ``advance``, one tick period of sim time afterwards)."""
        self._apply_scenario_events()
        snap = self.runner.step(advance=False)
        if advance:
            self.advance(self.tick_period_s)
        entries = self.tracker.tree(snap.sim_time, snap.behaviours)
        more, turns = self.tracker.board(snap.sim_time)
        entries += more
        self.sample_ft()
        if self.runner.done and self.outcome is None:
            self.outcome = self._outcome()
            o = self.outcome
            text = f"outcome: {o['outcome']}" + (f" ({o['reason']})" if o.get("reason") else "")
            entries.append(LogEntry(snap.sim_time, "outcome", text,
                                    "information" if o["outcome"] == "delivered" else "warning"))
            if self.record is not None:
                self.record.event(snap.sim_time, "outcome", **o)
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

    def _apply_scenario_events(self) -> None:
        """The scenario's person walks where the scenario says (its e-stops are the operator's
        to press, so they are not replayed here)."""
        if self.scenario is None or self.world is None:
            return
        events = [e for e in self.scenario.events if "human_to" in e]
        while self._events_applied < len(events) and \
                events[self._events_applied]["at"] <= self.hal.now():
            xy = events[self._events_applied]["human_to"]
            self.world.walk_human_to(tuple(xy))
            self._events_applied += 1

    def _outcome(self) -> dict:
        from app.scripted import _outcome

        try:
            out = _outcome(self.runner, self.hal, self.scenario, "")
        except HardwareError as exc:
            out = {"outcome": "failed", "reason": f"device fault: {exc}"}
        return out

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
        board = py_trees.blackboard.Blackboard.storage
        status = board.get("/safety/status")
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
            if human is not None:
                tm.distance_m = human.distance_to(tm.tcp)
                if tm.distance_m is not None:
                    from behaviors.safety.zones import allowed_speed

                    sep = allowed_speed(tm.distance_m, hal.profile.safety, False)
                    tm.zone, tm.allowed_speed_mps = sep.zone.value, sep.allowed_speed_mps
                    tm.zone_reason = sep.reason
        tm.estop = board.get("/safety/estop") or ""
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
        try:
            progress = self.hal.arm.motion_progress()
            speed = self.hal.arm.ee_speed()
        except HardwareError:
            return False
        return progress.status == MotionStatus.RUNNING or speed > MOVING_MPS

    # -- from the interface thread

    def estop(self, reason: str = OPERATOR) -> str | None:
        """Halt the arm now and latch the stop. Returns the error when the arm could not be
        commanded (the stop is latched all the same)."""
        self.estop_latched = True
        self._estop_presses += 1
        self._estop_reason = reason
        hal = self.hal
        if hal is None:
            return "no arm connected"
        try:
            press_estop(hal, reason)
        except HardwareError as exc:
            return str(exc)
        return None

    def reset_estop(self) -> None:
        """The deliberate reset: clear the latch; a new run starts on the same scene."""
        reset_estop()
        if self.speech_in is not None:
            self.speech_in.clear()
        self.new_run(clear_stop=True)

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
        if self.record is not None and self.hal is not None:
            self.record.event(self.hal.now(), kind, **data)


def fmt_metres(x: float | None) -> str:
    return "?" if x is None or not math.isfinite(x) else f"{x:.2f} m"
