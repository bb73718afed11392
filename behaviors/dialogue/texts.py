"""What the robot says when a task ends, composed from the blackboard and chosen by name, so a
tree file can pick one (``<Say compose="report"/>``). Plain functions, no py_trees: each takes
``get(key)``, the value at a blackboard key (None when it is not set)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

OUTCOME_KEY = "/task/outcome"
ATTEMPTS_KEY = "/grasp/attempts"

REPORTS = {
    "delivered": "There you are. Enjoy!",
    "not_taken": "You didn't take it, so I put it back on the table.",
}

Get = Callable[[str], Any]


def report(get: Get) -> str:
    """The closing sentence of a task that succeeded (delivered, or put back when not taken)."""
    return REPORTS.get(get(OUTCOME_KEY), REPORTS["delivered"])


def explanation(get: Get) -> str:
    """What went wrong, in a sentence (the dialogue already spoke for declined/not found)."""
    outcome = get(OUTCOME_KEY)
    if outcome in ("declined", "not_found"):
        return ""
    if outcome == "not_taken":
        return "You didn't take it, so I am putting it back on the table."
    attempts = get(ATTEMPTS_KEY)
    if attempts and attempts[-1].outcome == "failed":
        return f"Sorry, I could not pick it up: {attempts[-1].reason}."
    return "Sorry, something went wrong and I had to give up."


@dataclass(frozen=True)
class Composer:
    compose: Callable[[Get], str]
    reads: tuple[str, ...]  # the blackboard keys it reads
    doc: str


COMPOSERS = {
    "report": Composer(report, (OUTCOME_KEY,), "the task's closing sentence, by /task/outcome"),
    "explanation": Composer(explanation, (OUTCOME_KEY, ATTEMPTS_KEY),
                            "why the task failed, from /task/outcome and /grasp/attempts"),
}
