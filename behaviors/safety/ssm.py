"""Speed and separation monitoring by ISO/TS 15066's protective separation distance (5.5.4),
with power and force limiting (5.5.5 and Annex A) where separation alone would stop the arm.
Plain numpy: the guard behaviour calls it, tests and benches call it directly.

The separation is measured from the person's body, arm and hand to every link of the arm and
to the held object, each modelled as a capsule (a segment with a radius).

    S_p(v_r) = v_h·(T_r + T_s) + v_r·T_r + S_s + C + Z_d + Z_r

v_h: the person's speed toward the robot (1.6 m/s, or the measured speed when higher); T_r:
the time from the person moving to the arm starting to brake; T_s, S_s: the arm's stopping
time and distance from v_r (both measured per backend: ``handover bench stopping``); C: the
intrusion distance; Z_d, Z_r: the person's and the robot's position uncertainty. The allowed
speed is the highest v_r for which the separation stays at least S_p(v_r).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

DEFAULT_PERSON_SPEED_MPS = 1.6  # ISO 13855's walking speed, which ISO/TS 15066 refers to


@dataclass(frozen=True)
class BodyRegion:
    """One body region of ISO/TS 15066 Annex A: the quasi-static force limit (Table A.2; a
    transient contact may have twice as much), the effective mass and the spring constant
    (Table A.3). ``transient`` is False where Annex A permits no transient contact."""

    name: str
    force_n: float
    mass_kg: float
    spring_n_per_m: float
    transient: bool = True


REGIONS = {r.name: r for r in (
    BodyRegion("skull and forehead", 130.0, 4.4, 150e3, transient=False),
    BodyRegion("face", 65.0, 4.4, 75e3, transient=False),
    BodyRegion("neck", 150.0, 1.2, 50e3, transient=False),
    BodyRegion("back and shoulders", 210.0, 40.0, 35e3),
    BodyRegion("chest", 140.0, 40.0, 25e3),
    BodyRegion("abdomen", 110.0, 40.0, 10e3),
    BodyRegion("pelvis", 180.0, 40.0, 25e3),
    BodyRegion("upper arm and elbow", 150.0, 3.0, 30e3),
    BodyRegion("lower arm and wrist", 160.0, 2.0, 40e3),
    BodyRegion("hand and fingers", 140.0, 0.6, 75e3),
    BodyRegion("thigh and knee", 220.0, 75.0, 50e3),
    BodyRegion("lower leg", 130.0, 75.0, 60e3),
)}


def transient_contact_speed(region: BodyRegion, robot_mass_kg: float) -> float:
    """Annex A (A.5-A.7): the relative speed at which a transient contact with ``region``
    transfers no more than its limit, ``F / sqrt(mu k)``, with ``F`` twice the quasi-static
    force and ``mu`` the reduced mass of the region and the robot's effective mass (half its
    moving mass plus the payload). 0 where no transient contact is permitted."""
    if not region.transient:
        return 0.0
    mu = 1.0 / (1.0 / region.mass_kg + 1.0 / robot_mass_kg)
    return 2.0 * region.force_n / float(np.sqrt(mu * region.spring_n_per_m))


@dataclass(frozen=True)
class Capsule:
    a: np.ndarray
    b: np.ndarray
    radius_m: float


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray,
                      q2: np.ndarray) -> np.ndarray:
    """The shortest distances between segments p1-q1 and p2-q2, for arrays of them (shapes
    broadcast, points on the last axis); Ericson, Real-Time Collision Detection, 5.1.9."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1)
    b, c, f = np.sum(d1 * d2, -1), np.sum(d1 * r, -1), np.sum(d2 * r, -1)
    eps = 1e-12
    a_, e_ = np.maximum(a, eps), np.maximum(e, eps)
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0, 1), 0.0)
    t = (b * s + f) / e_
    s = np.where(t < 0, np.clip(-c / a_, 0, 1), np.where(t > 1, np.clip((b - c) / a_, 0, 1), s))
    t = np.clip(t, 0, 1)
    # a segment that is a point: the other's closest point to it
    s = np.where(a <= eps, 0.0, np.where(e <= eps, np.clip(-c / a_, 0, 1), s))
    t = np.where(e <= eps, 0.0, np.where(a <= eps, np.clip(f / e_, 0, 1), t))
    gap = p1 + d1 * s[..., None] - (p2 + d2 * t[..., None])
    return np.linalg.norm(gap, axis=-1)


# The person, standing on the floor: body regions as fractions of the standing height (adult
# anthropometry, rounded), the trunk's radius, and the arm's and hand's.
BODY_SPANS = (
    (0.00, 0.28, "lower leg"),
    (0.28, 0.50, "thigh and knee"),
    (0.50, 0.58, "pelvis"),
    (0.58, 0.70, "abdomen"),
    (0.70, 0.80, "chest"),
    (0.80, 0.84, "back and shoulders"),
    (0.84, 0.87, "neck"),
    (0.87, 1.00, "skull and forehead"),
)
TRUNK_RADIUS_M = 0.17
ARM_RADIUS_M = 0.05
HAND_RADIUS_M = 0.06
SHOULDER_HEIGHT = 0.82  # of the standing height
SHOULDER_OUT_M = 0.19  # from the body's axis to a shoulder joint
ARM_REACH_M = 0.75  # shoulder to fingertips: where a hand that is not seen may be


def person_capsules(body: np.ndarray, hand: np.ndarray | None, height_m: float,
                    floor_z: float) -> list[tuple[Capsule, BodyRegion]]:
    """The person as capsules labelled with their body region: the trunk in height spans, the
    arm from the nearer shoulder to the hand, and the hand. A hand that is not known (a camera
    does not see it behind the object it reaches for) may be anywhere within reach: a ball
    of the arm's reach around the shoulders, labelled the hand (of the arm's regions, the one
    with the lowest force limit)."""
    axis = np.array([body[0], body[1], floor_z])
    parts = []
    for lo, hi, name in BODY_SPANS:
        a, b = axis + [0, 0, lo * height_m], axis + [0, 0, hi * height_m]
        parts.append((Capsule(a, b, TRUNK_RADIUS_M), REGIONS[name]))
    if hand is None:
        shoulders = axis + [0, 0, SHOULDER_HEIGHT * height_m]
        parts.append((Capsule(shoulders, shoulders, SHOULDER_OUT_M + ARM_REACH_M),
                      REGIONS["hand and fingers"]))
    else:
        hand = np.asarray(hand, dtype=float)
        side = hand[:2] - axis[:2]
        side = side / max(float(np.linalg.norm(side)), 1e-6) * SHOULDER_OUT_M
        shoulder = axis + [side[0], side[1], SHOULDER_HEIGHT * height_m]
        elbow = (shoulder + hand) / 2
        parts.append((Capsule(shoulder, elbow, ARM_RADIUS_M), REGIONS["upper arm and elbow"]))
        parts.append((Capsule(elbow, hand, ARM_RADIUS_M), REGIONS["lower arm and wrist"]))
        parts.append((Capsule(hand, hand, HAND_RADIUS_M), REGIONS["hand and fingers"]))
    return parts


@dataclass(frozen=True)
class Closest:
    distance_m: float
    region: BodyRegion


def closest_part(robot: list[Capsule], person: list[tuple[Capsule, BodyRegion]]) -> Closest:
    """The smallest surface-to-surface separation (0 when they touch) between the robot's
    capsules and the person's, and the body region it is to."""
    ra, rb = np.array([c.a for c in robot]), np.array([c.b for c in robot])
    rr = np.array([c.radius_m for c in robot])
    pa, pb = np.array([c.a for c, _ in person]), np.array([c.b for c, _ in person])
    pr = np.array([c.radius_m for c, _ in person])
    gaps = (segment_distances(ra[:, None], rb[:, None], pa[None], pb[None])
            - rr[:, None] - pr[None])
    link, part = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    return Closest(max(0.0, float(gaps[link, part])), person[part][1])


@dataclass(frozen=True)
class Stopping:
    """How the arm stops, measured on a backend (``handover bench stopping``): ``reaction_s``
    (T_r: from the person's move to the arm braking: sensing, one tick and the arm's own
    delay) and, at each measured TCP speed, the stopping time and distance."""

    reaction_s: float
    speeds_mps: tuple[float, ...]
    times_s: tuple[float, ...]
    distances_m: tuple[float, ...]

    def time_s(self, v: float) -> float:
        top = self.speeds_mps[-1]
        if v > top:  # beyond the measurements: the time grows with the speed
            return self.times_s[-1] * v / top
        return _interp(v, self.speeds_mps, self.times_s)

    def distance_m(self, v: float) -> float:
        top = self.speeds_mps[-1]
        if v > top:  # and the distance with its square
            return self.distances_m[-1] * (v / top) ** 2
        return _interp(v, self.speeds_mps, self.distances_m)


def _interp(v: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Linear between (0, 0) and the measured points (plain Python: this runs 30 times a
    tick, where numpy's call overhead is most of the cost)."""
    i = bisect.bisect_left(xs, v)
    x0, y0 = (0.0, 0.0) if i == 0 else (xs[i - 1], ys[i - 1])
    return y0 + (ys[i] - y0) * (v - x0) / (xs[i] - x0)


@dataclass(frozen=True)
class SsmParams:
    stopping: Stopping
    intrusion_m: float  # C
    person_uncertainty_m: float  # Z_d
    robot_uncertainty_m: float  # Z_r
    person_speed_mps: float = DEFAULT_PERSON_SPEED_MPS


def protective_distance(v_r: float, v_h: float, p: SsmParams) -> float:
    """S_p for the arm at ``v_r`` and the person at ``v_h`` (m/s)."""
    t_r, t_s = p.stopping.reaction_s, p.stopping.time_s(v_r)
    return (v_h * (t_r + t_s) + v_r * t_r + p.stopping.distance_m(v_r) + p.intrusion_m
            + p.person_uncertainty_m + p.robot_uncertainty_m)


def ssm_speed(separation_m: float, v_h: float, p: SsmParams, top_mps: float) -> float:
    """The highest speed up to ``top_mps`` for which ``separation_m`` is at least S_p; 0 when
    even a standing arm is too close. S_p grows with the speed, so a bisection finds it."""
    if protective_distance(top_mps, v_h, p) <= separation_m:
        return top_mps
    if protective_distance(0.0, v_h, p) > separation_m:
        return 0.0
    lo, hi = 0.0, top_mps
    for _ in range(24):  # to within top_mps / 2**24
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if protective_distance(mid, v_h, p) <= separation_m else (lo, mid)
    return lo


@dataclass(frozen=True)
class SpeedRule:
    """The speed the arm may have, and which rule gave it."""

    speed_mps: float
    mode: str  # "ssm" (separation kept), "pfl" (contact limited) or "stop"
    separation_m: float | None
    protective_m: float | None  # S_p at the allowed speed
    region: str | None
    reason: str


def allowed_speed(separation: Closest | None, v_h: float, p: SsmParams, top_mps: float,
                  pfl_top_mps: float, pfl: bool, robot_mass_kg: float) -> SpeedRule:
    """SSM's speed; where it is lower than power and force limiting allows for the body
    region closest to the arm (and the profile allows PFL), PFL's: the Annex A transient
    speed for that region, at most ``pfl_top_mps``. Nobody tracked: PFL's speed toward the
    chest if PFL is allowed, else a stop (a person may be anywhere)."""
    v_h = max(v_h, p.person_speed_mps)
    if separation is None:
        v = min(pfl_top_mps, transient_contact_speed(REGIONS["chest"], robot_mass_kg))
        if pfl:
            return SpeedRule(v, "pfl", None, None, None,
                             f"person not tracked: contact-limited {v:.2f} m/s")
        return SpeedRule(0.0, "stop", None, None, None, "person not tracked: protective stop")
    d, region = separation.distance_m, separation.region
    v = ssm_speed(d, v_h, p, top_mps)
    rule = SpeedRule(v, "ssm", d, protective_distance(v, v_h, p), region.name,
                     f"{d:.2f} m from the {region.name}: {v:.2f} m/s keeps S_p")
    if pfl:
        v_pfl = min(pfl_top_mps, transient_contact_speed(region, robot_mass_kg))
        if v_pfl > v:
            return SpeedRule(v_pfl, "pfl", d, protective_distance(v_pfl, v_h, p), region.name,
                             f"{d:.2f} m from the {region.name}: contact-limited "
                             f"{v_pfl:.2f} m/s")
    if v <= 0.0:
        why = (f"no contact allowed with the {region.name}" if pfl and not region.transient
               else "protective stop")
        return SpeedRule(0.0, "stop", d, protective_distance(0.0, v_h, p), region.name,
                         f"{d:.2f} m from the {region.name}: {why}")
    return rule
