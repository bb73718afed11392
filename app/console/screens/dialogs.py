"""Modal screens: help, a confirmation, and a list to choose from. Each carries the
emergency-stop button, so a click stops the arm whatever is open."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from rich.table import Table
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Label, OptionList, Static
from textual.widgets.option_list import Option

from app.console.widgets.panels import EStopButton

KEYS = [
    ("F1", "EMERGENCY STOP: halts the arm now, from every screen (or click the red button)"),
    ("ctrl+r", "reset the emergency stop (asks first); a new run starts on the same table"),
    ("F2", "this help"),
    ("F3", "start the run / pause it (in sim, pausing freezes the world too)"),
    ("F4", "single step: one tick (and 20 ms of sim time)"),
    ("F5", "reset the scene: objects and person back in place, a fresh tree"),
    ("F6", "load a scenario: its objects and person (you type what the person says)"),
    ("F7", "switch hardware profile (refused while the arm moves)"),
    ("F8", "replay a run record (runs/*.jsonl)"),
    ("F9", "push-to-talk, when the profile has a microphone"),
    ("Enter", "in the input line: the person says what you typed"),
    ("ctrl+t", "next panel (dialogue, robot, blackboard, log) in a small terminal"),
    ("f / e / c", "in the tree: follow the running branch on/off, expand all, collapse all"),
    ("ctrl+p", "command palette: every action, profiles, scenarios and records by name"),
    ("ctrl+q", "quit (stops whatever moves, disconnects the devices)"),
]

REPLAY_KEYS = [
    ("← / →", "one tick back / forward"),
    ("PgUp / PgDn", "one second back / forward"),
    ("Home / End", "first / last tick"),
    ("p / n", "previous / next event"),
    ("space", "play / pause at recorded speed; + / - change the speed"),
    ("Esc / q", "back to the live console (which kept running)"),
]


def keys_table(rows: list[tuple[str, str]]) -> Table:
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    for key, what in rows:
        table.add_row(key, what)
    return table


class _Modal(ModalScreen):
    def compose_estop(self) -> ComposeResult:
        with Horizontal(classes="modal-estop"):
            yield EStopButton()


class HelpScreen(_Modal):
    """Keys, and what the console is for."""

    BINDINGS: ClassVar[list] = [Binding("escape,q,f2", "dismiss", "Close")]

    def compose(self) -> ComposeResult:
        yield from self.compose_estop()
        with VerticalScroll(id="help-box", classes="dialog"):
            yield Static(Text("handover console", style="bold"), classes="dialog-title")
            yield Static(
                "You operate a Franka arm that hands a person the object they ask for. Type "
                "as the person in the input line at the bottom; the tree on the left shows what "
                "the robot does, the panels what it hears, says, senses and stores.\n",
                classes="help-text")
            yield Static(keys_table(KEYS))
            yield Static(Text("\nReplay", style="bold"))
            yield Static(keys_table(REPLAY_KEYS))
            yield Static(Text(
                "\nTree symbols: ▶ running  ✔ success  ✘ failure  · not run;  → sequence, "
                "? selector. The time after a name is how long it has been running (or took).",
                style="dim"))
            yield Static(Text("\nEsc closes this help.", style="dim"))


class ConfirmScreen(_Modal):
    """A question with a deliberate yes; dismisses with True or False."""

    BINDINGS: ClassVar[list] = [Binding("escape,n", "no", "Cancel"), Binding("y", "yes", "Yes")]

    def __init__(self, question: str, yes: str = "Yes", no: str = "Cancel") -> None:
        super().__init__()
        self.question = question
        self.yes_label, self.no_label = yes, no

    def compose(self) -> ComposeResult:
        yield from self.compose_estop()
        with Vertical(classes="dialog", id="confirm-box"):
            yield Static(self.question, classes="dialog-text")
            with Horizontal(classes="dialog-buttons"):
                yield Button(f"{self.yes_label} (y)", variant="warning", id="yes")
                yield Button(f"{self.no_label} (n)", id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        self.dismiss(event.button.id == "yes")

    def action_yes(self) -> None:
        self.dismiss(True)

    def action_no(self) -> None:
        self.dismiss(False)


@dataclass
class Choice:
    value: str
    label: str
    detail: str = ""
    enabled: bool = True


class PickScreen(_Modal):
    """Choose one of a list; dismisses with the chosen value or None."""

    BINDINGS: ClassVar[list] = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, title: str, choices: list[Choice], empty: str = "nothing to choose",
                 current: str | None = None) -> None:
        super().__init__()
        self.title_text = title
        self.choices = choices
        self.empty = empty
        self.current = current

    def compose(self) -> ComposeResult:
        yield from self.compose_estop()
        with Vertical(classes="dialog", id="pick-box"):
            yield Static(Text(self.title_text, style="bold"), classes="dialog-title")
            if not self.choices:
                yield Label(self.empty)
            options = []
            for c in self.choices:
                text = Text(c.label, style="bold" if c.enabled else "dim")
                if c.value == self.current:
                    text.append("  (current)", style="cyan")
                if c.detail:
                    text.append(f"\n  {c.detail}", style="dim" if c.enabled else "red")
                options.append(Option(text, id=c.value, disabled=not c.enabled))
            yield OptionList(*options, id="pick-list")
            yield Static(Text("Enter to choose, Esc to cancel", style="dim"))

    def on_mount(self) -> None:
        self.query_one(OptionList).focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        self.dismiss(event.option.id)

    def action_cancel(self) -> None:
        self.dismiss(None)
