"""The live screen: the tree, the conversation, the robot, the blackboard and the log, and the
line where the operator types as the person.

In a small terminal the four panels share the right-hand side as tabs (ctrl+t); from 140x40
on they are all on screen at once."""

from __future__ import annotations

from typing import ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Container, Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Footer, Input, Static, Tab, Tabs

from app.console.messages import Frame, RunState, SessionInfo
from app.console.session import LogEntry, TurnView
from app.console.widgets.panels import BoardPanel, EventLog, StatusBar, Transcript
from app.console.widgets.robot import RobotPanel
from app.console.widgets.tree_view import BehaviourTreeView

PANES = (("dialogue", "Dialogue"), ("robot", "Robot"), ("board", "Blackboard"), ("log", "Log"))


class LiveScreen(Screen):
    HORIZONTAL_BREAKPOINTS: ClassVar[list] = [(0, "-narrow"), (140, "-wide")]
    VERTICAL_BREAKPOINTS: ClassVar[list] = [(0, "-short"), (36, "-tall")]

    def __init__(self) -> None:
        super().__init__()
        self.current_pane = "dialogue"
        self.last_robot_line = ""
        self.sim_time = 0.0
        self.tick = 0

    def compose(self) -> ComposeResult:
        yield StatusBar(id="status")
        with Horizontal(id="body"):
            tree = BehaviourTreeView(id="tree")
            tree.border_title = "Tree"
            yield tree
            with Vertical(id="side"):
                yield Tabs(*(Tab(label, id=f"tab-{key}") for key, label in PANES),
                           id="pane-tabs")
                with Container(id="panes"):
                    t = Transcript(id="pane-dialogue", classes="pane -current")
                    t.border_title = "Dialogue"
                    yield t
                    r = RobotPanel(id="pane-robot", classes="pane")
                    r.border_title = "Robot"
                    yield r
                    log = EventLog(id="pane-log", classes="pane")
                    log.border_title = "Events"
                    yield log
                    b = BoardPanel(id="pane-board", classes="pane")
                    b.border_title = "Blackboard"
                    yield b
        with Vertical(id="say-bar"):
            yield Static("", id="robot-says")
            with Horizontal(id="say-row"):
                yield Static(Text("person ›", style="bold magenta"), id="say-label")
                yield Input(placeholder="type what the person says, then Enter",
                            id="say", compact=True)
                yield Static("", id="say-hint")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        self.query_one("#say", Input).focus()
        self.app.start_session()

    # -- panes

    def on_tabs_tab_activated(self, event: Tabs.TabActivated) -> None:
        event.stop()
        key = (event.tab.id or "tab-dialogue").removeprefix("tab-")
        self.show_pane(key)

    @property
    def robot_pinned(self) -> bool:
        """Tall but not wide: the robot panel is always shown, below the others."""
        return self.has_class("-tall") and self.has_class("-narrow")

    def on_resize(self) -> None:
        self.call_after_refresh(self._check_pane)

    def _check_pane(self) -> None:
        if self.robot_pinned and self.current_pane == "robot":
            self.show_pane("dialogue")

    def show_pane(self, key: str) -> None:
        if key == "robot" and self.robot_pinned:
            key = "dialogue"
        self.current_pane = key
        for k, _ in PANES:
            self.query_one(f"#pane-{k}").set_class(k == key, "-current")
        tabs = self.query_one("#pane-tabs", Tabs)
        if tabs.active != f"tab-{key}":
            tabs.active = f"tab-{key}"

    def next_pane(self) -> None:
        keys = [k for k, _ in PANES if not (k == "robot" and self.robot_pinned)]
        self.show_pane(keys[(keys.index(self.current_pane) + 1) % len(keys)])

    # -- typing

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "say":
            self.app.set_typing(bool(event.value.strip()))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id != "say":
            return
        text = event.value.strip()
        event.input.value = ""
        if text:
            self.app.say_as_person(text)

    # -- updates from the worker

    def apply_info(self, info: SessionInfo) -> None:
        self.query_one(StatusBar).set(profile=f"profile {info.profile}",
                                      scenario=info.scenario)
        self.query_one("#say-label", Static).update(
            Text("person ›", style="bold magenta") if not info.microphone else
            Text("person (F9 talk) ›", style="bold magenta"))

    def apply_state(self, state: RunState) -> None:
        self.query_one(StatusBar).set(state.state, state.detail)

    def add_entries(self, entries: list[LogEntry]) -> None:
        if entries:
            self.query_one(EventLog).add(entries)

    def apply_frame(self, frame: Frame) -> None:
        tree = self.query_one(BehaviourTreeView)
        transcript = self.query_one(Transcript)
        log = self.query_one(EventLog)
        if frame.new_run:
            tree.show([], reset_times=True)
            transcript.rule("new run")
            log.add([LogEntry(frame.snapshot.sim_time if frame.snapshot else 0.0, "session",
                              "── new run ──")])
            self.last_robot_line = ""
        if frame.snapshot is not None:
            tree.show(frame.snapshot.behaviours)
            self.sim_time = frame.snapshot.sim_time
            self.tick = frame.snapshot.number
            tree.border_title = tree.title_for("Tree")
        transcript.add(frame.turns)
        log.add(frame.entries)
        for turn in frame.turns:
            if turn.speaker == "robot" and turn.text:
                self.last_robot_line = turn.text
        self._robot_says(frame)
        tm = frame.telemetry
        if tm is not None:
            self.query_one(RobotPanel).show(tm, frame.ft)
            zone = ""
            if tm.distance_m is not None:
                zone = f"person {tm.distance_m:.2f} m {tm.zone}"
                if tm.allowed_speed_mps is not None:
                    zone += f" → {tm.allowed_speed_mps:.2f} m/s"
            rate = f"  {frame.ticks_per_s:.0f} Hz" if frame.ticks_per_s else ""
            self.query_one(StatusBar).set(time=f"t {tm.t:6.1f} s  tick {self.tick}{rate}",
                                          zone=zone)
        if frame.board is not None:
            self.query_one(BoardPanel).show(frame.board)

    def _robot_says(self, frame: Frame) -> None:
        tm = frame.telemetry
        text = Text(no_wrap=True, overflow="ellipsis")
        text.append("robot  › ", style="bold cyan")
        text.append(self.last_robot_line or "…", style="" if self.last_robot_line else "dim")
        self.query_one("#robot-says", Static).update(text)
        hint = Text(no_wrap=True)
        if tm is not None:
            if tm.queued:
                hint.append(f"{tm.queued} queued ", style="yellow")
            if tm.listening:
                left = f" {tm.listen_left_s:.0f}s" if tm.listen_left_s is not None else ""
                hint.append(f"● listening{left}", style="bold green")
        self.query_one("#say-hint", Static).update(hint)

    def add_turns(self, turns: list[TurnView]) -> None:
        self.query_one(Transcript).add(turns)
