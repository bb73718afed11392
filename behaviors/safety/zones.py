"""The zones around the person: what the console shows and the dialogue says about how close
the person is. They are not the stop rule: the arm's speed comes from ISO/TS 15066's
protective separation distance (behaviors/safety/ssm.py, applied by the guard)."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol


class ZoneLimits(Protocol):
    """The zone edges of a profile (``hardware.profile.SafetyLimits`` has them)."""

    intimate_m: float
    personal_m: float
    social_m: float


class Zone(str, enum.Enum):
    BEYOND = "beyond social"
    SOCIAL = "social"
    PERSONAL = "personal"
    INTIMATE = "intimate"
    UNKNOWN = "unknown"


def zone_of(distance_m: float | None, limits: ZoneLimits) -> Zone:
    if distance_m is None:
        return Zone.UNKNOWN
    if distance_m >= limits.social_m:
        return Zone.BEYOND
    if distance_m >= limits.personal_m:
        return Zone.SOCIAL
    if distance_m >= limits.intimate_m:
        return Zone.PERSONAL
    return Zone.INTIMATE


@dataclass(frozen=True)
class Separation:
    """The guard's view of the person on one tick: the zone they are in, the smallest gap
    between them and the arm (any link, the held object), the speed the arm may have and the
    rule that gave it (``mode``: ssm, pfl or stop), the body region nearest the arm and S_p."""

    zone: Zone
    distance_m: float | None
    allowed_speed_mps: float
    reason: str
    mode: str = "ssm"
    region: str | None = None
    protective_m: float | None = None
