"""Messages the console's worker posts to the interface (dataclass Message subclasses; posting
is thread-safe)."""

from __future__ import annotations

from dataclasses import dataclass, field

from textual.message import Message

from app.console.session import BoardRow, LogEntry, Telemetry, TurnView
from app.runner import TickSnapshot


@dataclass
class SessionInfo(Message):
    """A session is up (or none is): which profile, devices and scene."""

    profile: str
    description: str
    devices: dict[str, str]
    scenario: str
    microphone: bool
    microphone_error: str = ""
    pacing: str = "realtime"
    online: bool = True


@dataclass
class RunState(Message):
    """The run's state: connecting, ready, running, paused, finished, stopped, offline."""

    state: str
    detail: str = ""


@dataclass
class Frame(Message):
    """What changed since the last frame (about ten a second)."""

    snapshot: TickSnapshot | None
    telemetry: Telemetry | None
    ft: list[tuple[float, float, float, float]]
    entries: list[LogEntry] = field(default_factory=list)
    turns: list[TurnView] = field(default_factory=list)
    board: list[BoardRow] | None = None
    new_run: bool = False
    ticks_per_s: float = 0.0


@dataclass
class Notice(Message):
    """Something the operator should read: a refusal, a device failure, a result."""

    text: str
    severity: str = "information"  # information | warning | error
    toast: bool = True
    log: bool = True
