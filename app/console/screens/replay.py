"""Replay: a run record scrubbed tick by tick, with the live screen's tree, transcript and
log. The live session keeps running underneath, and F1 still stops its arm."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from rich.text import Text
from textual import events, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widget import Widget
from textual.widgets import Footer

from app.console.replay import RecordError, Recording, load_recording
from app.console.widgets.panels import EventLog, StatusBar, Transcript
from app.console.widgets.tree_view import BehaviourTreeView

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


class Scrubber(Widget):
    """Where in the record we are; events marked; a click jumps there."""

    DEFAULT_CSS = "Scrubber { height: 2; }"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.count = 0
        self.index = 0
        self.marks: list[int] = []
        self.label = ""

    def set(self, index: int, count: int, marks: list[int], label: str) -> None:
        self.index, self.count, self.marks, self.label = index, count, marks, label
        self.refresh()

    def render(self) -> Text:
        w = max(10, self.size.width)
        text = Text(no_wrap=True, overflow="crop")
        text.append(self.label[:w] + "\n", style="bold")
        if self.count <= 1:
            text.append("━" * w, style="dim")
            return text
        pos = round(self.index / (self.count - 1) * (w - 1))
        marked = {round(m / (self.count - 1) * (w - 1)) for m in self.marks}
        for x in range(w):
            if x == pos:
                text.append("●", style="bold yellow")
            elif x in marked:
                text.append("┃", style="magenta" if x > pos else "dim magenta")
            else:
                text.append("━", style="cyan" if x < pos else "grey35")
        return text

    def on_click(self, event: events.Click) -> None:
        if self.count > 1:
            w = max(10, self.size.width)
            index = round(min(w - 1, max(0, event.x)) / (w - 1) * (self.count - 1))
            self.screen.seek(index)


class ReplayScreen(Screen):
    HORIZONTAL_BREAKPOINTS: ClassVar[list] = [(0, "-narrow"), (140, "-wide")]
    BINDINGS: ClassVar[list] = [
        Binding("escape,q", "close", "Back", key_display="esc", priority=True),
        Binding("left", "move(-1)", "-tick", key_display="←", priority=True),
        Binding("right", "move(1)", "+tick", key_display="→", priority=True),
        Binding("pageup", "seconds(-1)", "-1s", key_display="PgUp", priority=True),
        Binding("pagedown", "seconds(1)", "+1s", key_display="PgDn", priority=True),
        Binding("home", "jump(0)", "Start", show=False, priority=True),
        Binding("end", "jump(-1)", "End", show=False, priority=True),
        Binding("p", "event(-1)", "Prev", priority=True),
        Binding("n", "event(1)", "Next", priority=True),
        Binding("space", "play", "Play", priority=True),
        Binding("plus,equals_sign", "speed(1)", "Faster", show=False),
        Binding("minus", "speed(-1)", "Slower", show=False),
    ]

    def __init__(self, path: str | Path) -> None:
        super().__init__()
        self.path = Path(path)
        self.rec: Recording | None = None
        self.index = 0
        self.playing = False
        self.speed = 1.0
        self._timer = None
        self._shown_entries = -1
        self._shown_turns = -1
        self.marks: list[int] = []

    def compose(self) -> ComposeResult:
        yield StatusBar(id="status")
        with Horizontal(id="replay-body"):
            tree = BehaviourTreeView(id="replay-tree")
            tree.border_title = "Tree (replay)"
            yield tree
            with Vertical(id="replay-side"):
                t = Transcript(id="replay-dialogue")
                t.border_title = "Dialogue"
                yield t
                log = EventLog(id="replay-log")
                log.border_title = "Events"
                yield log
        yield Scrubber(id="scrubber")
        yield Footer(compact=True)

    def on_mount(self) -> None:
        self.query_one(StatusBar).set("replay", f"loading {self.path.name}…")
        self._load()

    @work(thread=True, exclusive=True, group="replay-load")
    def _load(self) -> None:
        try:
            rec = load_recording(self.path)
        except RecordError as exc:
            self.app.call_from_thread(self._failed, str(exc))
            return
        self.app.call_from_thread(self._loaded, rec)

    def _failed(self, message: str) -> None:
        self.app.notify(message, severity="error", timeout=8)
        self.dismiss(None)

    def _loaded(self, rec: Recording) -> None:
        self.rec = rec
        outcome = rec.outcome.get("outcome") if rec.outcome else "no outcome (cut short?)"
        self.query_one(StatusBar).set("replay", "", profile=rec.title,
                                      scenario=f"outcome {outcome}")
        self.marks = rec.event_ticks()
        self.seek(0)
        self.query_one(BehaviourTreeView).focus()

    # -- moving

    def seek(self, index: int) -> None:
        rec = self.rec
        if rec is None or not len(rec):
            return
        index = max(0, min(len(rec) - 1, index))
        backwards = index < self.index
        self.index = index
        tree = self.query_one(BehaviourTreeView)
        tree.show(rec.trees[index], reset_times=backwards)
        tree.border_title = tree.title_for("Tree (replay)")
        entries = rec.entries_until(index)
        turns = rec.turns_until(index)
        log = self.query_one(EventLog)
        if backwards or len(entries) < self._shown_entries or self._shown_entries < 0:
            log.set_all(entries)
        else:
            log.add(entries[self._shown_entries:])
        self._shown_entries = len(entries)
        transcript = self.query_one(Transcript)
        if backwards or len(turns) < self._shown_turns or self._shown_turns < 0:
            transcript.set_all(turns)
        else:
            transcript.add(turns[self._shown_turns:])
        self._shown_turns = len(turns)
        play = f"  ▶ {self.speed:g}x" if self.playing else ""
        label = (f"tick {rec.numbers[index]} ({index + 1}/{len(rec)})  "
                 f"t {rec.times[index]:.2f} s{play}")
        self.query_one(Scrubber).set(index, len(rec), self.marks, label)

    def action_move(self, delta: int) -> None:
        self.seek(self.index + delta)

    def action_seconds(self, delta: float) -> None:
        if self.rec is not None:
            self.seek(self.rec.index_at(self.rec.times[self.index] + delta + 1e-6)
                      if delta > 0 else self.rec.index_at(self.rec.times[self.index] + delta))

    def action_jump(self, where: int) -> None:
        if self.rec is not None:
            self.seek(len(self.rec) - 1 if where < 0 else where)

    def action_event(self, direction: int) -> None:
        if self.rec is None:
            return
        if direction > 0:
            later = [m for m in self.marks if m > self.index]
            if later:
                self.seek(later[0])
        else:
            earlier = [m for m in self.marks if m < self.index]
            if earlier:
                self.seek(earlier[-1])

    def action_play(self) -> None:
        self.playing = not self.playing
        if self.playing and self._timer is None:
            self._timer = self.set_interval(0.1, self._advance)
        elif not self.playing and self._timer is not None:
            self._timer.stop()
            self._timer = None
        self.seek(self.index)

    def action_speed(self, direction: int) -> None:
        i = SPEEDS.index(self.speed) if self.speed in SPEEDS else 2
        self.speed = SPEEDS[max(0, min(len(SPEEDS) - 1, i + direction))]
        self.seek(self.index)

    def _advance(self) -> None:
        rec = self.rec
        if rec is None:
            return
        if self.index >= len(rec) - 1:
            self.action_play()
            return
        target = rec.times[self.index] + 0.1 * self.speed
        nxt = max(self.index + 1, rec.index_at(target + 1e-9))
        self.seek(nxt)

    def action_close(self) -> None:
        if self._timer is not None:
            self._timer.stop()
        self.dismiss(None)
