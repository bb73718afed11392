"""The smaller panels: emergency-stop bar, transcript, event log, blackboard table."""

from __future__ import annotations

from collections.abc import Iterable

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, DataTable, RichLog, Static

from app.console.session import BoardRow, LogEntry, TurnView

STATE_STYLE = {
    "connecting": "black on grey70", "ready": "black on cyan", "running": "black on green",
    "paused": "black on yellow", "finished": "black on dodger_blue1",
    "stopped": "bold white on red", "offline": "bold white on grey35", "replay": "black on cyan",
}
KIND_STYLE = {"tree": "cyan", "dialogue": "magenta", "safety": "yellow", "grasp": "blue",
              "outcome": "bold green", "operator": "bold", "device": "red", "session": "dim"}
KIND_LABEL = {"dialogue": "talk", "operator": "you", "session": "console"}
SEVERITY_STYLE = {"warning": "yellow", "error": "bold red"}


class EStopButton(Button):
    """Always on screen: a click (or F1, anywhere) halts the arm at once."""

    def __init__(self, **kwargs) -> None:
        super().__init__("■ EMERGENCY STOP  F1", variant="error", action="app.estop",
                         compact=True, **kwargs)
        self.can_focus = False


class StatusBar(Horizontal):
    """The top line: what runs, where, and the stop button."""

    DEFAULT_CSS = """
    StatusBar { height: 1; dock: top; background: $panel; }
    StatusBar > #status-text { width: 1fr; height: 1; }
    StatusBar > EStopButton { width: auto; min-width: 22; height: 1; text-style: bold; }
    StatusBar.-stopped { background: $error-darken-2; }
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.state = "connecting"
        self.detail = ""
        self.parts: dict[str, str] = {}

    def compose(self) -> ComposeResult:
        yield Static("", id="status-text")
        yield EStopButton(id="estop")

    def set(self, state: str | None = None, detail: str | None = None, **parts: str) -> None:
        if state is not None:
            self.state = state
        if detail is not None:
            self.detail = detail
        self.parts.update(parts)
        self.set_class(self.state == "stopped", "-stopped")
        text = Text(no_wrap=True, overflow="ellipsis")
        text.append(f" {self.state.upper()} ", style=STATE_STYLE.get(self.state, "reverse"))
        if self.detail:
            text.append(f" {self.detail}", style="bold" if self.state == "stopped" else "italic")
        for key in ("time", "profile", "scenario", "zone"):
            value = self.parts.get(key)
            if value:
                text.append("  │ ", style="dim")
                text.append(value, style="bold" if key == "profile" else "")
        self.query_one("#status-text", Static).update(text)


class _ItemLog(RichLog):
    """A RichLog that keeps its items, so that it can wrap them again when resized."""

    MAX_ITEMS = 2000

    def __init__(self, **kwargs) -> None:
        super().__init__(wrap=True, markup=False, highlight=False, min_width=10,
                         max_lines=self.MAX_ITEMS * 3, **kwargs)
        self.items: list = []
        self._width = 0

    def render_item(self, item) -> Text | Table:
        raise NotImplementedError

    def add(self, items: Iterable) -> None:
        for item in items:
            self.items.append(item)
            self.write(self.render_item(item))
        if len(self.items) > self.MAX_ITEMS:
            del self.items[: len(self.items) - self.MAX_ITEMS]

    def set_all(self, items: Iterable) -> None:
        self.items = []
        self.clear()
        self.add(items)

    def on_resize(self) -> None:
        width = self.scrollable_content_region.width
        if width != self._width:
            self._width = width
            if self.items:
                items, self.items = self.items, []
                self.clear()
                self.add(items)
                self.scroll_end(animate=False, immediate=False)


class Transcript(_ItemLog):
    """What the person said (with confidence) and what the robot replied."""

    def render_item(self, item) -> Text | Table:
        if isinstance(item, str):
            return Text(f"── {item} ──", style="dim")
        return turn_text(item)

    def rule(self, text: str) -> None:
        if not self.items or self.items[-1] != text:
            self.add([text])


def turn_text(turn: TurnView) -> Table:
    """time | speaker | words (wrapped under the words, not under the time)."""
    words = Text()
    if turn.speaker == "robot":
        who = Text("robot", style="bold cyan")
        words.append(turn.text)
    else:
        who = Text("person", style="bold magenta")
        if turn.text:
            words.append(f"“{turn.text}”")
        else:
            words.append("(silence)", style="dim italic")
        extra = []
        if turn.confidence is not None and turn.text:
            extra.append(f"conf {turn.confidence:.2f}")
        if turn.intent:
            extra.append(turn.intent)
        if extra:
            low = turn.confidence is not None and turn.confidence < 0.5 and turn.text
            words.append(f"  {' · '.join(extra)}", style="yellow" if low else "dim")
    return _row(Text(f"{turn.t:6.1f}", style="dim"), who, words, 6)


def _row(first: Text, second: Text, rest: Text, second_width: int) -> Table:
    grid = Table.grid(padding=(0, 1), expand=True)
    grid.add_column(width=len(first.plain), no_wrap=True)
    grid.add_column(width=second_width, no_wrap=True)
    grid.add_column(ratio=1, overflow="fold")
    grid.add_row(first, second, rest)
    return grid


class EventLog(_ItemLog):
    """Every event in sim time: tree, dialogue, safety, grasp, operator, devices."""

    def render_item(self, item) -> Table:
        return entry_text(item)


def entry_text(entry: LogEntry) -> Table:
    return _row(Text(f"{entry.t:7.2f}", style="dim"),
                Text(KIND_LABEL.get(entry.kind, entry.kind)[:8],
                     style=KIND_STYLE.get(entry.kind, "")),
                Text(entry.text, style=SEVERITY_STYLE.get(entry.severity, "")), 7)


class BoardTable(DataTable):
    """Blackboard keys, their values, and the behaviours that read and write each. The
    columns share the width the table has (rebuilt when it changes)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(zebra_stripes=True, cursor_type="row", **kwargs)
        self.rows_by_key: dict[str, BoardRow] = {}
        self._widths: tuple[int, ...] = ()

    def on_mount(self) -> None:
        self._columns()

    def on_resize(self) -> None:
        if self._column_widths() != self._widths:
            self._columns()
            self._fill(list(self.rows_by_key.values()))

    def _column_widths(self) -> tuple[int, ...]:
        """key and value; read by and written by too when there is room (below the table
        the highlighted key shows them all the same)."""
        width = self.scrollable_content_region.width or 60
        key_w = max([len(k) for k in self.rows_by_key] + [22])
        if width < 72:
            return key_w, max(12, width - key_w - 5)
        rest = width - key_w - 9
        value_w = rest // 2
        readers_w = rest // 4
        return key_w, value_w, readers_w, rest - value_w - readers_w

    def _columns(self) -> None:
        self._widths = self._column_widths()
        self.clear(columns=True)
        for (label, key), w in zip((("key", "key"), ("value", "value"), ("read by", "readers"),
                                   ("written by", "writers")), self._widths):
            self.add_column(label, key=key, width=w)

    def _fill(self, rows: list[BoardRow]) -> None:
        cursor = self.cursor_row
        self.clear()
        self.rows_by_key = {}
        for r in rows:
            cells = (Text(r.key, style="bold"), r.value, r.readers, r.writers)
            self.add_row(*cells[: len(self._widths)], key=r.key)
            self.rows_by_key[r.key] = r
        if 0 <= cursor < len(rows):
            self.move_cursor(row=cursor, animate=False)

    def show(self, rows: list[BoardRow]) -> None:
        if {r.key for r in rows} != set(self.rows_by_key):
            self._fill(rows)
            if self._column_widths() != self._widths:
                self._columns()
                self._fill(rows)
            return
        for r in rows:
            old = self.rows_by_key.get(r.key)
            if old != r:
                self.update_cell(r.key, "value", r.value)
                if len(self._widths) > 2:
                    self.update_cell(r.key, "readers", r.readers)
                    self.update_cell(r.key, "writers", r.writers)
                self.rows_by_key[r.key] = r


class BoardPanel(Vertical):
    """The table, and below it all of the highlighted key: value, readers, writers."""

    DEFAULT_CSS = """
    BoardPanel > BoardTable { height: 1fr; }
    BoardPanel > #board-detail { height: auto; max-height: 5; color: $text-muted; }
    """

    def compose(self) -> ComposeResult:
        yield BoardTable(id="board-table")
        yield Static("", id="board-detail")

    def show(self, rows: list[BoardRow]) -> None:
        table = self.query_one(BoardTable)
        table.show(rows)
        self._detail()

    def on_data_table_row_highlighted(self, event: DataTable.RowHighlighted) -> None:
        self._detail()

    def _detail(self) -> None:
        table = self.query_one(BoardTable)
        if not table.rows_by_key or table.cursor_row < 0:
            return
        try:
            key = table.coordinate_to_cell_key((table.cursor_row, 0)).row_key.value
        except Exception:  # noqa: BLE001 - no row under the cursor yet
            return
        row = table.rows_by_key.get(key)
        if row is None:
            return
        text = Text()
        text.append(f"{row.key} ", style="bold")
        text.append(f"= {row.value}\n")
        text.append("read by ", style="dim")
        text.append(f"{row.readers or '—'}\n")
        text.append("written by ", style="dim")
        text.append(row.writers or "—")
        self.query_one("#board-detail", Static).update(text)
