"""The safety layer's speed rule and the release rule, on numbers with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from behaviors.handover.pose import choose_handover_position
from behaviors.handover.release import PullDetector
from behaviors.safety.zones import Zone, allowed_speed
from hardware.profile import load_profile

LIMITS = load_profile("sim").safety


@pytest.mark.parametrize("distance, zone, speed", [
    (5.0, Zone.BEYOND, 1.0),
    (3.6, Zone.BEYOND, 1.0),
    (1.2, Zone.SOCIAL, 0.25),
    (0.8, Zone.PERSONAL, 0.25),
    (0.45, Zone.PERSONAL, 0.25),
    (0.30, Zone.INTIMATE, 0.0),
])
def test_allowed_speed_falls_as_the_person_comes_closer(distance, zone, speed):
    sep = allowed_speed(distance, LIMITS, presenting=False)
    assert sep.zone == zone and sep.allowed_speed_mps == pytest.approx(speed)


def test_speed_grows_through_the_social_zone():
    speeds = [allowed_speed(d, LIMITS, False).allowed_speed_mps for d in np.linspace(1.2, 3.6, 9)]
    assert speeds == sorted(speeds) and speeds[0] == 0.25 and speeds[-1] == 1.0


def test_presenting_in_the_intimate_zone_is_slow_not_stopped():
    sep = allowed_speed(0.3, LIMITS, presenting=True)
    assert 0 < sep.allowed_speed_mps <= 0.1


def test_nobody_tracked_means_reduced_speed():
    assert allowed_speed(None, LIMITS, False).allowed_speed_mps == LIMITS.reduced_tcp_speed_mps


def test_handover_position_keeps_out_of_the_intimate_zone():
    for body in ([0.35, 0.75], [0.40, 0.45], [0.6, -0.7], [1.2, 0.0]):
        p = choose_handover_position(np.array(body + [0.0]), LIMITS.intimate_m)
        d = np.linalg.norm(p[:2] - np.array(body))
        assert d >= LIMITS.intimate_m + 0.05 and d < 0.8, body


def samples(profile, t0=0.0, dt=0.001):
    forces = np.array(profile, dtype=float)
    return t0 + dt * np.arange(len(forces)), forces


HELD = np.array([0.0, 0.0, -2.0])  # a 0.2 kg object hanging from the gripper


def test_a_sustained_pull_is_detected_at_its_first_sample():
    quiet = [HELD] * 100
    pull = [HELD + [0.0, 6.0, 0.0]] * 50
    t, f = samples(quiet + pull)
    assert PullDetector(HELD).first_crossing(t, f) == pytest.approx(t[100])


def test_a_bump_shorter_than_the_sustain_window_is_ignored():
    bump = [HELD] * 50 + [HELD + [0.0, 8.0, 0.0]] * 10 + [HELD] * 100
    t, f = samples(bump)
    assert PullDetector(HELD).first_crossing(t, f) is None


def test_noise_alone_never_releases():
    rng = np.random.default_rng(0)
    f = HELD + rng.normal(0.0, 0.3, (5000, 3))
    t = np.arange(5000) * 0.001
    assert PullDetector(HELD).first_crossing(t, f) is None


def test_load_taken_over_counts_as_taken():
    t, f = samples([HELD] * 100 + [HELD * 0.1] * 60)
    assert PullDetector(HELD).first_crossing(t, f) == pytest.approx(t[100])
