"""The guard's measurement of the person against the arm on each tick: the person as capsules
by body region (from the tracked body and hand), the arm as capsules per link at its joint
angles with the held object, the smallest gap between them, and the speed ISO/TS 15066
allows for it (``ssm.allowed_speed``) under the profile's collaboration modes."""

from __future__ import annotations

import numpy as np

from behaviors.safety.ssm import (
    Capsule,
    SsmParams,
    Stopping,
    allowed_speed,
    closest_part,
    person_capsules,
)
from behaviors.safety.zones import Separation, zone_of
from hardware.fr3 import link_capsules, moving_mass_kg
from hardware.interfaces import HumanState

HELD_RADIUS_M = 0.06  # a held object, as a ball at the TCP: the table's objects are smaller


def ssm_params(limits, tick_period_s: float) -> SsmParams:
    """The profile's separation figures; T_r is the arm's measured reaction plus one tick
    (the person is seen, and the speed cap set, once per tick)."""
    sep = limits.separation
    stop = sep.stopping
    return SsmParams(
        Stopping(stop.reaction_s + tick_period_s, tuple(stop.speeds_mps), tuple(stop.times_s),
                 tuple(stop.distances_m)),
        intrusion_m=sep.intrusion_m, person_uncertainty_m=sep.person_uncertainty_m,
        robot_uncertainty_m=sep.robot_uncertainty_m, person_speed_mps=sep.person_speed_mps)


class SeparationMonitor:
    """One per guard: it remembers the person's last position to measure their speed."""

    def __init__(self, limits, tick_period_s: float) -> None:
        self.limits = limits
        self.params = ssm_params(limits, tick_period_s)
        # ISO/TS 15066 A.6: the robot's effective mass is half its moving mass plus the payload
        self.robot_mass_kg = moving_mass_kg() / 2 + limits.separation.payload_kg
        self._last: tuple[float, np.ndarray] | None = None

    def person_speed(self, human: HumanState) -> float:
        """The body's measured speed (m/s) since the previous reading; 0 on the first."""
        body = np.asarray(human.body_position, dtype=float)
        last, self._last = self._last, (human.stamp_s, body)
        if last is None or human.stamp_s <= last[0]:
            return 0.0
        return float(np.linalg.norm(body[:2] - last[1][:2]) / (human.stamp_s - last[0]))

    def measure(self, human: HumanState | None, q: np.ndarray | None,
                holding: bool) -> Separation:
        limits = self.limits
        if human is None or human.body_position is None or q is None:
            rule = allowed_speed(None, 0.0, self.params, limits.max_tcp_speed_mps,
                                 limits.reduced_tcp_speed_mps, limits.pfl, self.robot_mass_kg)
            return Separation(zone_of(None, limits), None, rule.speed_mps, rule.reason,
                              rule.mode)
        robot = [Capsule(a, b, r) for a, b, r in
                 link_capsules(q, HELD_RADIUS_M if holding else 0.0)]
        person = person_capsules(human.body_position, human.hand_position,
                                 limits.separation.person_height_m,
                                 limits.separation.floor_z_m)
        closest = closest_part(robot, person)
        rule = allowed_speed(closest, self.person_speed(human), self.params,
                             limits.max_tcp_speed_mps, limits.reduced_tcp_speed_mps,
                             limits.pfl, self.robot_mass_kg)
        return Separation(zone_of(closest.distance_m, limits), closest.distance_m,
                          rule.speed_mps, rule.reason, rule.mode, rule.region,
                          rule.protective_m)
