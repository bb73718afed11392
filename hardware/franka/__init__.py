"""Franka FR3 arm and hand on franky, and franky-sim (the libfranka-protocol simulator)."""

from __future__ import annotations
