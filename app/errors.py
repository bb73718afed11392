"""Errors the CLI turns into one clear line and exit status 2."""

from __future__ import annotations


class BadInput(Exception):
    """Bad input from the user: a missing or invalid file, unknown profile, bad flag.

    ``prog`` is the command the line names: "handover", or a sub-command's parser such as
    "handover run" for a mistake in its arguments."""

    def __init__(self, message: str, prog: str = "handover") -> None:
        super().__init__(message)
        self.prog = prog
