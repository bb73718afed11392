"""Errors the CLI turns into one clear line and exit status 2."""

from __future__ import annotations


class BadInput(Exception):
    """Bad input from the user: a missing or invalid file, unknown profile, bad flag."""
