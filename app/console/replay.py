"""Run records read back for replay: the ticks, and the same log entries and transcript lines
the live console shows, each tagged with the tick it belongs to. No Textual here."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path

from app.console.session import (
    EventTracker,
    LogEntry,
    TurnView,
    as_snapshot,
    dialogue_entry,
    grasp_entry,
    safety_entry,
    turn_view,
)
from app.record import read_record
from app.runner import BehaviourSnapshot


class RecordError(Exception):
    """The file is not a run record (or has no tick in it)."""


@dataclass
class Recording:
    path: Path
    header: dict
    times: list[float] = field(default_factory=list)  # sim time of each tick
    numbers: list[int] = field(default_factory=list)
    trees: list[list[BehaviourSnapshot]] = field(default_factory=list)
    entries: list[tuple[int, LogEntry]] = field(default_factory=list)  # (tick index, entry)
    turns: list[tuple[int, TurnView]] = field(default_factory=list)
    outcome: dict | None = None

    def __len__(self) -> int:
        return len(self.trees)

    def entries_until(self, index: int) -> list[LogEntry]:
        return [e for i, e in self.entries if i <= index]

    def turns_until(self, index: int) -> list[TurnView]:
        return [t for i, t in self.turns if i <= index]

    def index_at(self, t: float) -> int:
        """The last tick at or before sim time ``t``."""
        return max(0, min(len(self.times) - 1, bisect.bisect_right(self.times, t) - 1))

    def event_ticks(self) -> list[int]:
        """Ticks where something other than the guard's routine happened."""
        return sorted({i for i, e in self.entries if e.kind != "tree" or "FAIL" in e.text})

    @property
    def title(self) -> str:
        name = self.header.get("name") or self.path.stem
        return f"{name} ({self.path.name})"


def load_recording(path: str | Path) -> Recording:
    path = Path(path)
    if not path.is_file():
        raise RecordError(f"{path}: no such file")
    rec: Recording | None = None
    tracker = EventTracker()
    try:
        for line in read_record(path):
            if not isinstance(line, dict):
                continue
            kind = line.get("type")
            if kind == "header":
                rec = Recording(path, line)
                continue
            if rec is None:
                rec = Recording(path, {})
            if kind == "tick":
                tree = [as_snapshot(b) for b in line.get("tree") or []]
                t = float(line.get("t") or 0.0)
                rec.trees.append(tree)
                rec.times.append(t)
                rec.numbers.append(int(line.get("n") or len(rec.trees)))
                index = len(rec.trees) - 1
                rec.entries += [(index, e) for e in tracker.tree(t, tree)]
            elif kind == "event":
                index = max(0, len(rec.trees) - 1)
                for entry, turn in _event(line):
                    if entry is not None:
                        rec.entries.append((index, entry))
                    if turn is not None:
                        rec.turns.append((index, turn))
                if line.get("event") == "outcome":
                    rec.outcome = line
    except (OSError, UnicodeDecodeError, KeyError, TypeError, ValueError) as exc:
        raise RecordError(f"{path}: not a run record ({exc})") from None
    if rec is None or not rec.trees:
        raise RecordError(f"{path}: no ticks in this file (is it a run record?)")
    return rec


def _event(line: dict) -> list[tuple[LogEntry | None, TurnView | None]]:
    t = float(line.get("t") or 0.0)
    kind = line.get("event")
    if kind == "dialogue":
        view = turn_view(t, line.get("data") or {})
        return [(dialogue_entry(view), view)]
    if kind == "grasp_attempt":
        return [(grasp_entry(t, line.get("data") or {}), None)]
    if kind == "safety":
        return [(safety_entry(t, line.get("what", "?"), line.get("message", "")), None)]
    if kind == "estop":
        return [(LogEntry(t, "operator", f"emergency stop pressed ({line.get('source', '?')})",
                          "error"), None)]
    if kind == "outcome":
        why = f" ({line['reason']})" if line.get("reason") else ""
        level = "information" if line.get("outcome") == "delivered" else "warning"
        return [(LogEntry(t, "outcome", f"outcome: {line.get('outcome')}{why}", level), None)]
    if kind == "typed":
        return [(LogEntry(t, "operator", f"typed: {line.get('text')!r}"), None)]
    if kind == "operator":
        return [(LogEntry(t, "operator", str(line.get("action"))), None)]
    if kind == "human_to":
        return [(LogEntry(t, "operator", f"the person walks to {line.get('position')}"), None)]
    if kind == "error":
        return [(LogEntry(t, "device", str(line.get("message")), "error"), None)]
    return [(LogEntry(t, "session", f"{kind}"), None)]


def list_records(directory: str | Path = "runs") -> list[Path]:
    """Run records, newest first."""
    d = Path(directory)
    if not d.is_dir():
        return []
    return sorted(d.glob("*.jsonl"), key=lambda p: p.stat().st_mtime, reverse=True)
