"""Speed and separation monitoring after ISO/TS 15066: the TCP speed the arm may have for a
given separation from the person. No py_trees here: the guard behaviour calls it."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol


class SeparationLimits(Protocol):
    """What the monitor needs of a profile's safety limits (``hardware.profile.SafetyLimits``
    has it; this module depends on no layer)."""

    max_tcp_speed_mps: float
    reduced_tcp_speed_mps: float
    intimate_m: float
    personal_m: float
    social_m: float


class Zone(str, enum.Enum):
    BEYOND = "beyond social"
    SOCIAL = "social"
    PERSONAL = "personal"
    INTIMATE = "intimate"
    UNKNOWN = "unknown"


@dataclass(frozen=True)
class Separation:
    zone: Zone
    distance_m: float | None
    allowed_speed_mps: float
    reason: str


def allowed_speed(distance_m: float | None, limits: SeparationLimits,
                  presenting: bool) -> Separation:
    """Full speed beyond the social zone, falling linearly to the reduced speed at the edge of
    the personal zone, reduced speed in it, and a protective stop (0) in the intimate zone
    unless the arm is presenting an object for the person to take."""
    full, reduced = limits.max_tcp_speed_mps, limits.reduced_tcp_speed_mps
    if distance_m is None:  # nobody seen: a person may be anywhere, so stay slow
        return Separation(Zone.UNKNOWN, None, reduced, "person not tracked: reduced speed")
    d = distance_m
    if d >= limits.social_m:
        return Separation(Zone.BEYOND, d, full, "full speed")
    if d >= limits.personal_m:
        u = (d - limits.personal_m) / (limits.social_m - limits.personal_m)
        v = reduced + u * (full - reduced)
        return Separation(Zone.SOCIAL, d, v, f"social zone: {v:.2f} m/s")
    if d >= limits.intimate_m:
        return Separation(Zone.PERSONAL, d, reduced, f"personal zone: {reduced:.2f} m/s")
    if presenting:
        return Separation(Zone.INTIMATE, d, min(reduced, 0.1),
                          "intimate zone while presenting: 0.10 m/s")
    return Separation(Zone.INTIMATE, d, 0.0, "intimate zone: protective stop")
