"""The console's worker: owns the session, ticks it at 50 Hz wall time (or in lockstep), runs
the operator's commands between ticks, and posts what changed about ten times a second.

Everything that touches devices runs here, in one thread, so the interface never waits for
hardware; the only exception is the emergency stop, which the interface presses directly
(``Session.estop``) because it must not wait for anything.
"""

from __future__ import annotations

import queue
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.console.messages import Frame, Notice, RunState, SessionInfo
from app.console.session import OPERATOR, LogEntry, Session, TurnView, board_rows
from app.scenario import Scenario, load_scenario
from hardware.config import ConfigError
from hardware.interfaces import HardwareError
from hardware.profile import Profile, load_profile

SETTLE_S = 2.0  # after a run ends the world runs on this long, so the arm is seen to settle
FRAME_HZ = 10.0
IDLE_FRAME_HZ = 2.0
BOARD_HZ = 2.0

SessionFactory = Callable[[Profile, "Scenario | None"], Session]


class Driver:
    """Runs in the worker thread (``run``); the interface calls ``submit`` from its own."""

    def __init__(self, profile: Profile, scenario: Scenario | None, make_session: SessionFactory,
                 post: Callable[[Any], Any],
                 in_main_thread: Callable[[Callable[[], Any]], Any] | None = None) -> None:
        self.profile = profile
        self.in_main_thread = in_main_thread
        self.scenario = scenario
        self.make_session = make_session
        self.post = post
        self.session: Session | None = None
        self.commands: queue.Queue = queue.Queue()
        self.state = "connecting"
        self.ticks = 0
        self._entries: list[LogEntry] = []
        self._turns: list[TurnView] = []
        self._new_run = False
        self._last_frame = 0.0
        self._last_board = 0.0
        self._settle_until: float | None = None
        self._listening_mic = False
        self._tick_times: list[float] = []
        self._quit = False
        self._dirty = True

    # ------------------------------------------------------------ interface side

    def submit(self, command: str, *args: Any) -> None:
        self.commands.put((command, args))

    # ------------------------------------------------------------ worker side

    def run(self, cancelled: Callable[[], bool]) -> None:
        try:
            if not self._open(self.profile, self.scenario):
                self._set_state("offline", "no devices connected: F7 to choose a profile")
            next_tick = time.monotonic()
            while not cancelled() and not self._quit:
                self._handle_commands(block=self.state != "running" and self._settle_until is None)
                if self._quit or cancelled():
                    break
                if self.state == "running" and self.session is not None:
                    self._tick(advance=self.session.pacing == "lockstep")
                    s = self.session
                    if s is not None and (s.pacing == "realtime" or s.rate):
                        next_tick += s.tick_period_s / s.rate  # lockstep: at most rate x
                        delay = next_tick - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                        elif delay < -0.25:  # the machine fell behind: do not race to catch up
                            next_tick = time.monotonic()
                    else:
                        time.sleep(0)  # let the interface thread have the interpreter
                else:
                    next_tick = time.monotonic()
                    self._settle()
                self._poll_microphone()
                self._maybe_post_frame()
        except Exception as exc:  # noqa: BLE001 - the console must say it, not die
            self.post(Notice(f"console worker failed: {type(exc).__name__}: {exc}", "error"))
            self.post(Notice(traceback.format_exc(limit=3), "error", toast=False))
            self._set_state("offline", f"worker failed: {exc}")
        finally:
            self._close()

    # -- session lifecycle

    def _open(self, profile: Profile, scenario: Scenario | None) -> bool:
        self._set_state("connecting", f"connecting the {profile.name} devices…")
        self.post(Notice(f"connecting profile {profile.name}…", toast=False))
        try:
            session = self.make_session(profile, scenario)
            if self.in_main_thread is not None:
                session.in_main_thread = self.in_main_thread
            session.open()
        except (HardwareError, ValueError, ConfigError, OSError) as exc:
            self.post(Notice(f"profile {profile.name}: {exc}", "error"))
            return False
        except Exception as exc:  # noqa: BLE001 - a driver's own bug: still only a message
            self.post(Notice(f"profile {profile.name}: {type(exc).__name__}: {exc}", "error"))
            return False
        self.session = session
        self.profile, self.scenario = profile, scenario
        self.ticks = 0
        hal = session.hal
        self._post_info()
        if session.microphone_error:
            self.post(Notice(f"push-to-talk unavailable: {session.microphone_error}; type "
                             "instead", "warning"))
        self.post(Notice(f"profile {profile.name} connected: {', '.join(hal.connected)}",
                         toast=False))
        self._new_run = True
        self._ready("F3 starts; type as the person")
        self._post_frame(force_board=True)
        return True

    def _post_info(self) -> None:
        s = self.session
        devices = {name: cfg.get("backend", "?") for name, cfg in s.profile.devices.items()}
        self.post(SessionInfo(s.profile.name, s.profile.description, devices,
                              s.scenario.name if s.scenario else "demo table",
                              s.microphone is not None, s.microphone_error, s.pacing, True))

    def _close(self) -> None:
        if self.session is not None:
            session, self.session = self.session, None
            try:
                session.close()
            except Exception as exc:  # noqa: BLE001 - tearing down: report and go on
                self.post(Notice(f"closing {session.profile.name}: {exc}", "warning"))

    def _ready(self, detail: str) -> None:
        """Ready for a run, unless the emergency stop is (still, or again) latched."""
        if self.session is not None and self.session.estop_latched:
            self._set_state("stopped", "EMERGENCY STOP: ctrl+r clears it")
        else:
            self._set_state("ready", detail)

    def _set_state(self, state: str, detail: str = "") -> None:
        self.state = state
        self.post(RunState(state, detail))

    # -- commands

    def _handle_commands(self, block: bool) -> None:
        try:
            command, args = self.commands.get(timeout=0.05) if block else \
                self.commands.get_nowait()
        except queue.Empty:
            return
        while True:
            try:
                getattr(self, f"_cmd_{command}")(*args)
            except (HardwareError, ConfigError, ValueError, OSError) as exc:
                self.post(Notice(f"{command.replace('_', ' ')}: {exc}", "error"))
            except Exception as exc:  # noqa: BLE001 - a bug in a command: say it, keep going
                self.post(Notice(f"{command.replace('_', ' ')} failed: "
                                 f"{type(exc).__name__}: {exc}", "error"))
            self._dirty = True
            try:
                command, args = self.commands.get_nowait()
            except queue.Empty:
                return

    def _need_session(self) -> Session | None:
        if self.session is None:
            self.post(Notice("no devices connected: choose a profile (F7)", "warning"))
        return self.session

    def _cmd_start(self) -> None:
        s = self._need_session()
        if s is None:
            return
        if self.state == "running":
            return
        if self._stop_latched():
            self.post(Notice("the emergency stop is latched: reset it first (ctrl+r)", "warning"))
            return
        if s.done:
            s.new_run()
            self._new_run = True
            self.post(Notice("a new run on the same table", toast=False))
        self._settle_until = None
        s.start_clock()
        s.operator_event("start")
        self._set_state("running")

    def _cmd_pause(self) -> None:
        s = self.session
        if s is None or self.state != "running":
            return
        if not s.simulated_arm and s.arm_moving():
            self.post(Notice("the arm is moving: it cannot be paused (real hardware does not "
                             "wait); press F1 to stop it", "warning"))
            return
        s.stop_clock()
        s.operator_event("pause")
        self._set_state("paused", "F3 goes on, F4 steps")

    def _cmd_toggle(self) -> None:
        if self.state == "running":
            self._cmd_pause()
        else:
            self._cmd_start()

    def _cmd_step(self) -> None:
        s = self._need_session()
        if s is None:
            return
        if self.state == "running":
            self._cmd_pause()
            if self.state == "running":
                return
        if s.done:
            self.post(Notice("the run has ended: F3 starts a new one, F5 resets the scene",
                             "warning"))
            return
        if not s.simulated_arm:
            self.post(Notice("single steps need the simulated arm", "warning"))
            return
        self._tick(advance=True)
        if self.state not in ("finished", "stopped"):
            self._set_state("paused", f"stepped to tick {self.ticks}")

    def _cmd_estop_tick(self) -> None:
        """After the operator's stop (already pressed): record it, and tick once when the tree
        is not running, so that it reports the stop at once."""
        s = self.session
        if s is None:
            return
        s.record_event("estop", source="console", reason=OPERATOR)
        if self.state == "running" or s.done:
            return
        self._tick(advance=s.simulated_arm)

    def _cmd_typed(self, text: str) -> None:
        if self.session is not None:
            self.session.record_event("typed", text=text)

    def _cmd_reset_estop(self) -> None:
        s = self._need_session()
        if s is None:
            return
        s.operator_event("reset_estop")
        s.stop_clock()
        s.reset_estop()
        self._new_run = True
        self._settle_until = None
        self.post(Notice("emergency stop reset: a new run is ready (F3 to start)"))
        self._ready("stop cleared: F3 starts")

    def _cmd_reset_scene(self, scenario: Scenario | None = None) -> None:
        s = self._need_session()
        if s is None:
            return
        if not s.simulated_arm and s.arm_moving():
            self.post(Notice("the arm is moving: stop it before resetting", "warning"))
            return
        s.operator_event("reset_scene", scenario=str(scenario.path) if scenario else None)
        s.reset_scene(scenario)
        self.scenario = s.scenario
        self._new_run = True
        self._settle_until = None
        self._post_info()
        what = f"scenario {s.scenario.name!r}" if scenario else "the scene"
        self.post(Notice(f"{what} reset: objects and person in place; F3 starts"))
        self._ready("scene reset: F3 starts")

    def _cmd_load_scenario(self, path: str) -> None:
        scenario = load_scenario(Path(path))
        if self.session is None:
            self.scenario = scenario
            self.post(Notice(f"scenario {scenario.name!r} will be used once a profile connects"))
            return
        self._cmd_reset_scene(scenario)
        lines = [e.get("say") for e in scenario.dialogue if "say" in e]
        if lines:
            self.post(Notice("the scenario's person would say: " + " / ".join(
                repr(x) for x in lines) + " (type them)", toast=False))

    def _cmd_switch_profile(self, name: str) -> None:
        profile = load_profile(name)
        s = self.session
        if s is not None and s.arm_moving():
            self.post(Notice(f"the arm is moving: profile {profile.name} not loaded (pause or "
                             "stop first)", "warning"))
            return
        old = self.profile
        if s is not None:
            s.operator_event("switch_profile", to=profile.name)
        self._close()
        self._settle_until = None
        if self._open(profile, self.scenario):
            self.post(Notice(f"profile {profile.name} is up"))
            return
        self.post(Notice(f"could not switch to {profile.name}; back to {old.name}", "warning"))
        if not self._open(old, self.scenario):
            self._set_state("offline", "no devices connected: F7 to choose a profile")

    def _cmd_push_to_talk(self) -> None:
        s = self._need_session()
        if s is None:
            return
        if s.microphone is None:
            why = s.microphone_error or "this profile has no microphone"
            self.post(Notice(f"push-to-talk: {why}; type instead", "warning"))
            return
        if self._listening_mic:
            s.microphone.cancel()
            self._listening_mic = False
            self.post(Notice("push-to-talk cancelled", toast=False))
            return
        s.microphone.listen(8.0)
        self._listening_mic = True
        self.post(Notice("listening on the microphone… speak now", toast=False))

    def _cmd_walk_person(self, xy: tuple[float, float]) -> None:
        s = self._need_session()
        if s is None or s.world is None:
            return
        s.world.walk_human_to(tuple(xy))
        s.operator_event("walk_person", to=list(xy))
        self.post(Notice(f"the person walks to ({xy[0]:.2f}, {xy[1]:.2f})", toast=False))

    def _cmd_quit(self) -> None:
        self._quit = True

    def _stop_latched(self) -> bool:
        return self.session is not None and self.session.stop_latched

    # -- ticking

    def _tick(self, advance: bool) -> None:
        s = self.session
        try:
            _, entries, turns = s.step(advance=advance)
        except Exception as exc:  # noqa: BLE001 - a device or a bug: stop safely, say why
            what = "device fault" if isinstance(exc, HardwareError) else \
                f"tick failed ({type(exc).__name__})"
            err = s.estop(f"{what}: {exc}")
            self.post(Notice(f"{what}: {exc}" + (f"; and the arm did not answer the stop: "
                                                 f"{err}" if err else "; arm stopped"), "error"))
            self._entries.append(LogEntry(s.hal.now() if s.hal else 0.0, "device",
                                          f"{what}: {exc}", "error"))
            self._post_frame()
            s.stop_clock()
            self._set_state("stopped", f"{what}: reset the stop (ctrl+r) to go on")
            return
        self.ticks += 1
        self._tick_times.append(time.monotonic())
        if len(self._tick_times) > 100:
            del self._tick_times[:50]
        self._entries += entries
        self._turns += turns
        self._dirty = True
        if s.done:
            self._post_frame()  # what led to the end arrives before the news of it
            outcome = (s.outcome or {}).get("outcome", "?")
            self._settle_until = s.hal.now() + SETTLE_S
            if s.pacing == "realtime":
                s.start_clock()  # the world runs on while the arm settles
            if self._stop_latched() or outcome == "aborted":
                reason = s.outcome.get("reason", "") if s.outcome else ""
                self._set_state("stopped", f"{reason or 'stopped'} · ctrl+r clears it")
                if OPERATOR not in reason:  # the operator's own stop was announced already
                    self.post(Notice(f"the robot stopped: {reason or outcome}", "error",
                                     log=False))
            else:
                self._set_state("finished", f"{outcome}: F3 for a new request")
                level = "information" if outcome == "delivered" else "warning"
                self.post(Notice(f"outcome: {outcome}", level, log=False))

    def _settle(self) -> None:
        """After a run ended the world runs SETTLE_S more, then freezes."""
        s = self.session
        if s is None or self._settle_until is None:
            return
        if s.pacing == "lockstep" and s.simulated_arm:
            s.advance(s.tick_period_s)
            s.sample_ft()
            self._dirty = True
            time.sleep(0)
        else:
            time.sleep(0.02)
            s.sample_ft()
            self._dirty = True
        if s.hal is None or s.hal.now() >= self._settle_until:
            self._settle_until = None
            if self.state != "running":
                s.stop_clock()

    def _poll_microphone(self) -> None:
        s = self.session
        if not self._listening_mic or s is None or s.microphone is None:
            return
        try:
            heard = s.microphone.poll()
        except HardwareError as exc:
            self._listening_mic = False
            self.post(Notice(f"microphone: {exc}", "error"))
            return
        if heard is not None:
            self._listening_mic = False
            if heard.text.strip():
                s.hear(heard)
                self.post(Notice(f"heard on the microphone: {heard.text!r} "
                                 f"({heard.confidence:.2f})", toast=False))
            else:
                self.post(Notice("the microphone heard nothing", "warning"))

    # -- frames

    def _maybe_post_frame(self) -> None:
        now = time.monotonic()
        busy = self.state == "running" or self._settle_until is not None
        hz = FRAME_HZ if busy else IDLE_FRAME_HZ
        if now - self._last_frame < 1.0 / hz:
            return
        if not busy and not self._dirty and now - self._last_frame < 2.0:
            return
        self._post_frame()

    def _post_frame(self, force_board: bool = False) -> None:
        s = self.session
        now = time.monotonic()
        self._last_frame = now
        self._dirty = False
        if s is None or s.runner is None:
            return
        snap = s.runner.last if s.runner.last is not None and not self._new_run_pending() \
            else s.initial_snapshot()
        board = None
        if force_board or now - self._last_board >= 1.0 / BOARD_HZ:
            board = board_rows()
            self._last_board = now
        rate = 0.0
        if len(self._tick_times) >= 2 and now - self._tick_times[-1] < 0.5:
            span = self._tick_times[-1] - self._tick_times[0]
            rate = (len(self._tick_times) - 1) / span if span > 0 else 0.0
        frame = Frame(snap, s.telemetry(), s.ft_window(), self._entries, self._turns, board,
                      self._new_run, rate)
        self._entries, self._turns, self._new_run = [], [], False
        self.post(frame)

    def _new_run_pending(self) -> bool:
        s = self.session
        return s is not None and s.runner is not None and s.runner.ticks == 0


def default_session_factory(pacing: str = "realtime", rate: float | None = 1.0,
                            record_dir: Path | None = Path("runs"),
                            seed: int | None = None) -> SessionFactory:
    def make(profile: Profile, scenario: Scenario | None) -> Session:
        return Session(profile, scenario, seed=seed, pacing=pacing, rate=rate,
                       record_dir=record_dir)
    return make


__all__ = ["OPERATOR", "Driver", "default_session_factory"]
