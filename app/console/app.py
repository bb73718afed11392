"""``HandoverConsole``: the Textual operator console.

Dependencies are injected: the profile to start with, an optional scenario, and a
``session_factory(profile, scenario) -> Session`` (tests hand it a lockstep sim session with a
temporary record directory). A worker thread (``Driver``) owns the session and the devices; the
interface only reads the frames it posts, queues commands, types as the person, and presses the
emergency stop directly (it must never wait for the worker).
"""

from __future__ import annotations

from collections.abc import Iterable
from contextlib import suppress
from functools import partial
from pathlib import Path
from typing import ClassVar

from textual import work
from textual.app import App, SystemCommand
from textual.binding import Binding
from textual.command import Hit, Hits, Provider
from textual.css.query import NoMatches
from textual.screen import Screen
from textual.worker import get_current_worker

from app.console.driver import Driver, SessionFactory, default_session_factory
from app.console.messages import Frame, Notice, RunState, SessionInfo
from app.console.replay import list_records
from app.console.screens.dialogs import Choice, ConfirmScreen, HelpScreen, PickScreen
from app.console.screens.live import LiveScreen
from app.console.screens.replay import ReplayScreen
from app.console.session import OPERATOR, LogEntry
from app.scenario import Scenario, load_scenario
from hardware.config import ConfigError
from hardware.profile import PROFILES_DIR, Profile, list_profiles, load_profile

REPO = Path(__file__).resolve().parents[2]
SCENARIO_DIRS = (REPO / "scenarios", REPO.parent / "shared" / "scenarios")
PEOPLE_SPOTS = {"by the table (0.45, 0.30)": (0.45, 0.30),
                "a step back (0.35, 0.75)": (0.35, 0.75),
                "far away (0.3, 2.5)": (0.3, 2.5)}


class ItemsProvider(Provider):
    """Profiles, scenarios and run records by name, for the command palette."""

    def _items(self) -> list[tuple[str, str, object]]:
        app: HandoverConsole = self.app  # type: ignore[assignment]
        items = []
        for path in list_profiles():
            items.append((f"Profile: {path.stem}", "switch the hardware profile",
                          partial(app.switch_profile, path.stem)))
        for path in app.scenario_files():
            items.append((f"Scenario: {path.stem}", f"load {path}",
                          partial(app.load_scenario, str(path))))
        for path in list_records(app.records_dir)[:30]:
            items.append((f"Replay: {path.name}", "open this run record",
                          partial(app.open_replay, str(path))))
        for label, xy in PEOPLE_SPOTS.items():
            items.append((f"Person walks {label}", "move the simulated person",
                          partial(app.driver.submit, "walk_person", xy)))
        return items

    # no discover(): the empty palette lists the actions; typing finds these by name

    async def search(self, query: str) -> Hits:
        matcher = self.matcher(query)
        for title, help_text, callback in self._items():
            score = matcher.match(title)
            if score > 0:
                yield Hit(score, matcher.highlight(title), callback, help=help_text)


class HandoverConsole(App):
    CSS_PATH = "console.tcss"
    TITLE = "handover console"
    COMMANDS = App.COMMANDS | {ItemsProvider}
    ENABLE_COMMAND_PALETTE = True

    BINDINGS: ClassVar[list] = [
        Binding("f1", "estop", "E-STOP", key_display="F1", priority=True),
        Binding("f2", "help", "Help", key_display="F2", priority=True),
        Binding("f3", "start", "Start", key_display="F3", priority=True),
        Binding("f3", "pause", "Pause", key_display="F3", priority=True),
        Binding("f4", "step", "Step", key_display="F4", show=False, priority=True),
        Binding("f5", "reset_scene", "Reset", key_display="F5", priority=True),
        Binding("f6", "pick_scenario", "Load", key_display="F6", priority=True),
        Binding("f7", "pick_profile", "Profile", key_display="F7", priority=True),
        Binding("f8", "pick_record", "Replay", key_display="F8", priority=True),
        Binding("f9", "push_to_talk", "Talk", key_display="F9", priority=True),
        Binding("ctrl+r", "reset_estop", "Clear", priority=True),
        Binding("ctrl+t", "next_pane", "Panel", show=False, priority=True),
    ]

    def __init__(self, profile: Profile, scenario: Scenario | None = None,
                 session_factory: SessionFactory | None = None,
                 records_dir: str | Path = "runs",
                 scenario_dirs: Iterable[Path] = SCENARIO_DIRS) -> None:
        super().__init__()
        self.profile = profile
        self.records_dir = Path(records_dir)
        self.scenario_dirs = tuple(Path(d) for d in scenario_dirs)
        self.driver = Driver(profile, scenario,
                             session_factory or default_session_factory(
                                 record_dir=self.records_dir),
                             self.post_message, self.call_from_thread)
        self.state = "connecting"
        self.info: SessionInfo | None = None
        self.live = LiveScreen()
        self.frames = 0
        self._started = False
        self.notices: list[Notice] = []  # the latest, for tests and the log

    # ------------------------------------------------------------ set-up

    def get_default_screen(self) -> Screen:
        return self.live

    def start_session(self) -> None:
        """Called once the live screen is up, so the worker's first messages have a home."""
        if not self._started:
            self._started = True
            self._drive()

    @work(thread=True, exclusive=True, group="session", exit_on_error=False)
    def _drive(self) -> None:
        worker = get_current_worker()
        self.driver.run(lambda: worker.is_cancelled)

    async def action_quit(self) -> None:
        self.driver.submit("quit")
        self.exit()

    def on_unmount(self) -> None:
        self.driver.submit("quit")

    # ------------------------------------------------------------ messages from the worker

    def on_frame(self, frame: Frame) -> None:
        self.frames += 1
        with suppress(NoMatches):  # a frame that arrives while the console closes
            self.live.apply_frame(frame)

    def on_run_state(self, state: RunState) -> None:
        self.state = state.state
        with suppress(NoMatches):
            self.live.apply_state(state)
            self.refresh_bindings()

    def on_session_info(self, info: SessionInfo) -> None:
        self.info = info
        with suppress(NoMatches):
            self.live.apply_info(info)
            self.refresh_bindings()

    def on_notice(self, notice: Notice) -> None:
        self.notices.append(notice)
        del self.notices[:-200]
        if notice.log:
            t = self.live.sim_time
            with suppress(NoMatches):
                self.live.add_entries([LogEntry(t, "session", notice.text, notice.severity)])
        if notice.toast:
            self.notify(notice.text, severity=notice.severity,
                        timeout=8 if notice.severity == "error" else 4)

    # ------------------------------------------------------------ bindings

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in ("estop", "quit", "command_palette"):
            return True
        if not isinstance(self.screen, LiveScreen):
            return False  # modal and replay screens have their own keys (F1 always works)
        if action in ("start", "pause", "step", "reset_scene", "push_to_talk") and \
                self.state in ("offline", "connecting"):
            return False
        if action == "start":
            return self.state not in ("running", "stopped")
        if action == "reset_estop":
            return self.state == "stopped"
        if action == "pause":
            return self.state == "running"
        if action == "push_to_talk":
            return bool(self.info and self.info.microphone) or bool(
                self.info and self.info.microphone_error)
        return True

    def action_estop(self) -> None:
        """Halts the arm from this thread, at once; the worker then shows the stop."""
        session = self.driver.session
        err = session.estop(OPERATOR) if session is not None else "no arm connected"
        self.driver.submit("estop_tick")
        t = self.live.sim_time
        self.live.add_entries([LogEntry(t, "operator", "EMERGENCY STOP pressed", "error")])
        self.live.apply_state(RunState("stopped", "EMERGENCY STOP: ctrl+r clears it"))
        self.state = "stopped"
        if err:
            self.notify(f"EMERGENCY STOP latched, but: {err}", severity="error", timeout=10)
        else:
            self.notify("EMERGENCY STOP: the arm is halted. ctrl+r clears the stop.",
                        severity="error", timeout=6)
        self.refresh_bindings()

    def action_reset_estop(self) -> None:
        def answer(yes: bool | None) -> None:
            if yes:
                self.driver.submit("reset_estop")

        self.push_screen(ConfirmScreen(
            "Reset the emergency stop?\n\nThe arm will accept motions again and a new run "
            "starts on the current table. Make sure nobody is in the arm's way.",
            yes="Reset the stop"), answer)

    def action_help(self) -> None:
        self.push_screen(HelpScreen())

    def action_start(self) -> None:
        self.driver.submit("start")

    def action_pause(self) -> None:
        self.driver.submit("pause")

    def action_step(self) -> None:
        self.driver.submit("step")

    def action_reset_scene(self) -> None:
        self.driver.submit("reset_scene")

    def action_push_to_talk(self) -> None:
        self.driver.submit("push_to_talk")

    def action_next_pane(self) -> None:
        self.live.next_pane()

    def action_pick_profile(self) -> None:
        self._list_profiles()

    @work(thread=True, exclusive=True, group="profiles")
    def _list_profiles(self) -> None:
        """Validating every profile may import a speech engine: not on the interface."""
        choices = []
        for path in list_profiles():
            try:
                p = load_profile(str(path))
                if p.is_template:
                    choices.append(Choice(path.stem, path.stem, f"template: {p.template_problem()}",
                                          enabled=False))
                else:
                    choices.append(Choice(path.stem, path.stem, p.description))
            except (ConfigError, ValueError) as exc:
                choices.append(Choice(path.stem, path.stem, f"invalid: {exc}", enabled=False))
        current = self.info.profile if self.info else None
        self.call_from_thread(
            self.push_screen, PickScreen("Switch hardware profile", choices,
                                         f"no profiles in {PROFILES_DIR}", current),
            lambda v: v and self.switch_profile(v))

    def action_pick_scenario(self) -> None:
        choices = []
        for path in self.scenario_files():
            try:
                name = load_scenario(path).name
                choices.append(Choice(str(path), path.stem, f"{name} · {path}"))
            except ConfigError as exc:
                choices.append(Choice(str(path), path.stem, f"invalid: {exc}", enabled=False))
        self.push_screen(PickScreen("Load a scenario (its objects and person)", choices,
                                    "no scenario files found"),
                         lambda v: v and self.load_scenario(v))

    def action_pick_record(self) -> None:
        choices = []
        for p in list_records(self.records_dir)[:200]:
            choices.append(Choice(str(p), p.name, f"{p.stat().st_size / 1e6:.1f} MB"))
        self.push_screen(PickScreen("Replay a run record", choices,
                                    f"no run records in {self.records_dir}/"),
                         lambda v: v and self.open_replay(v))

    # ------------------------------------------------------------ operations

    def scenario_files(self) -> list[Path]:
        files: list[Path] = []
        for d in self.scenario_dirs:
            if d.is_dir():
                files += sorted(p for p in d.iterdir() if p.suffix in (".yaml", ".yml"))
        return files

    def switch_profile(self, name: str) -> None:
        self.notify(f"switching to profile {name}…", timeout=3)
        self.driver.submit("switch_profile", name)

    def load_scenario(self, path: str) -> None:
        self.driver.submit("load_scenario", path)

    def open_replay(self, path: str) -> None:
        self.push_screen(ReplayScreen(path))

    def say_as_person(self, text: str) -> None:
        session = self.driver.session
        if session is None:
            self.notify("no session: nobody hears you", severity="warning")
            return
        session.type_line(text)
        session.set_typing(False)
        self.driver.submit("typed", text)
        self.live.add_entries([LogEntry(self.live.sim_time, "operator", f"typed: {text!r}")])

    def set_typing(self, typing: bool) -> None:
        session = self.driver.session
        if session is not None:
            session.set_typing(typing)

    # ------------------------------------------------------------ command palette

    def get_system_commands(self, screen: Screen) -> Iterable[SystemCommand]:
        yield SystemCommand("EMERGENCY STOP", "halt the arm now (F1)", self.action_estop)
        yield SystemCommand("Reset emergency stop", "after a stop: confirm, then a new run "
                            "(ctrl+r)", self.action_reset_estop)
        yield SystemCommand("Start", "run the tree (F3)", self.action_start)
        yield SystemCommand("Pause", "pause the tree and the simulated world (F3)",
                            self.action_pause)
        yield SystemCommand("Step one tick", "single step (F4)", self.action_step)
        yield SystemCommand("Reset the scene", "objects and person back in place (F5)",
                            self.action_reset_scene)
        yield SystemCommand("Load a scenario…", "choose a scenario file (F6)",
                            self.action_pick_scenario)
        yield SystemCommand("Switch profile…", "choose a hardware profile (F7)",
                            self.action_pick_profile)
        yield SystemCommand("Replay a run…", "open a run record (F8)", self.action_pick_record)
        yield SystemCommand("Push-to-talk", "listen on the microphone once (F9)",
                            self.action_push_to_talk)
        yield SystemCommand("Next panel", "dialogue, robot, blackboard, log (ctrl+t)",
                            self.action_next_pane)
        yield SystemCommand("Help", "keys and symbols (F2)", self.action_help)
        yield from super().get_system_commands(screen)
