"""The speed rule of ISO/TS 15066: the protective separation distance S_p, the speed that keeps
it, power and force limiting by body region, and the separation from the person's body, arm
and hand to every link of the arm (behaviors/safety/ssm.py)."""

from __future__ import annotations

import numpy as np
import pytest

from behaviors.safety.ssm import (
    REGIONS,
    Capsule,
    Closest,
    SsmParams,
    Stopping,
    allowed_speed,
    closest_part,
    person_capsules,
    protective_distance,
    segment_distances,
    ssm_speed,
    transient_contact_speed,
)
from hardware.fr3 import HOME_Q, link_capsules, moving_mass_kg

STOPPING = Stopping(reaction_s=0.1, speeds_mps=(0.25, 0.5, 1.0), times_s=(0.2, 0.3, 0.45),
                    distances_m=(0.025, 0.075, 0.23))
PARAMS = SsmParams(STOPPING, intrusion_m=0.0, person_uncertainty_m=0.05,
                   robot_uncertainty_m=0.01)
ROBOT_KG = moving_mass_kg() / 2  # ISO/TS 15066 A.6: half the moving mass, no payload


def test_protective_distance_is_the_sum_of_its_terms():
    # v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r at 0.5 m/s and the person at 1.6 m/s
    expected = 1.6 * (0.1 + 0.3) + 0.5 * 0.1 + 0.075 + 0.0 + 0.05 + 0.01
    assert protective_distance(0.5, 1.6, PARAMS) == pytest.approx(expected)
    # standing still, only the person's approach during the reaction and the margins remain
    assert protective_distance(0.0, 1.6, PARAMS) == pytest.approx(1.6 * 0.1 + 0.06)


def test_stopping_beyond_the_measured_speeds_grows_with_the_speed():
    assert STOPPING.time_s(0.375) == pytest.approx(0.25)  # between two measurements
    assert STOPPING.time_s(2.0) == pytest.approx(0.9)
    assert STOPPING.distance_m(2.0) == pytest.approx(0.92)


@pytest.mark.parametrize("separation", [0.3, 0.5, 0.8, 1.2, 2.0])
def test_the_allowed_speed_is_the_fastest_that_keeps_s_p(separation):
    v = ssm_speed(separation, 1.6, PARAMS, top_mps=1.0)
    if v == 0.0:
        assert protective_distance(0.0, 1.6, PARAMS) > separation
    elif v < 1.0:
        assert protective_distance(v, 1.6, PARAMS) == pytest.approx(separation, abs=1e-6)
    else:
        assert protective_distance(1.0, 1.6, PARAMS) <= separation


def test_speed_rises_with_separation_and_falls_with_the_persons_speed():
    speeds = [ssm_speed(d, 1.6, PARAMS, 1.0) for d in np.linspace(0.2, 2.0, 19)]
    assert speeds == sorted(speeds) and speeds[0] == 0.0 and speeds[-1] == 1.0
    assert ssm_speed(0.9, 2.5, PARAMS, 1.0) < ssm_speed(0.9, 1.6, PARAMS, 1.0)


def test_transient_contact_speeds_follow_annex_a():
    # F / sqrt(mu k) with F twice the quasi-static limit: the hand takes the fastest contact,
    # the chest and abdomen far less, the head none at all
    hand = transient_contact_speed(REGIONS["hand and fingers"], ROBOT_KG)
    mu = 1 / (1 / 0.6 + 1 / ROBOT_KG)
    assert hand == pytest.approx(280.0 / np.sqrt(mu * 75e3))
    chest = transient_contact_speed(REGIONS["chest"], ROBOT_KG)
    assert chest < transient_contact_speed(REGIONS["lower arm and wrist"], ROBOT_KG) < hand
    assert transient_contact_speed(REGIONS["skull and forehead"], ROBOT_KG) == 0.0
    assert transient_contact_speed(REGIONS["face"], ROBOT_KG) == 0.0


def rule(distance, region, pfl=True, v_h=1.6):
    return allowed_speed(Closest(distance, REGIONS[region]), v_h, PARAMS, top_mps=1.0,
                         pfl_top_mps=0.25, pfl=pfl, robot_mass_kg=ROBOT_KG)


def test_close_to_a_hand_pfl_moves_on_where_ssm_alone_stops():
    assert rule(0.1, "hand and fingers", pfl=False).mode == "stop"
    near = rule(0.1, "hand and fingers")
    assert near.mode == "pfl" and near.speed_mps == pytest.approx(0.25)
    assert "contact-limited" in near.reason


def test_close_to_the_head_it_stops_even_with_pfl():
    near = rule(0.1, "skull and forehead")
    assert near.mode == "stop" and near.speed_mps == 0.0
    assert near.reason.endswith("no contact allowed with the skull and forehead")


def test_far_away_ssm_gives_more_than_pfl():
    far = rule(1.5, "chest")
    assert far.mode == "ssm" and far.speed_mps > 0.25
    assert far.protective_m <= 1.5 + 1e-9


def test_nobody_tracked_is_contact_limited_or_a_stop():
    lost = allowed_speed(None, 1.6, PARAMS, 1.0, 0.25, pfl=True, robot_mass_kg=ROBOT_KG)
    assert lost.mode == "pfl" and lost.speed_mps == pytest.approx(0.25)
    lost = allowed_speed(None, 1.6, PARAMS, 1.0, 0.25, pfl=False, robot_mass_kg=ROBOT_KG)
    assert lost.mode == "stop" and lost.speed_mps == 0.0


def test_segment_distances_match_the_obvious_cases():
    p = np.array
    cases = [  # (segment one, segment two, distance)
        ((p([0, 0, 0.]), p([1, 0, 0.])), (p([0, 1, 0.]), p([1, 1, 0.])), 1.0),  # parallel
        ((p([0, 0, 0.]), p([1, 0, 0.])), (p([0.5, -1, 1.]), p([0.5, 1, 1.])), 1.0),  # crossed
        ((p([0, 0, 0.]), p([1, 0, 0.])), (p([2, 0, 0.]), p([3, 0, 0.])), 1.0),  # in line
        ((p([0, 0, 0.]), p([0, 0, 0.])), (p([1, 1, 0.]), p([1, 1, 0.])), np.sqrt(2)),  # points
        ((p([0, 0, 0.]), p([1, 0, 0.])), (p([0.5, 0.5, 0.]), p([0.5, 0.5, 0.])), 0.5),
    ]
    for (a1, b1), (a2, b2), d in cases:
        assert segment_distances(a1, b1, a2, b2) == pytest.approx(d)
        assert segment_distances(a2, b2, a1, b1) == pytest.approx(d)


def test_segment_distances_never_exceed_a_sampled_distance():
    rng = np.random.default_rng(7)
    a1, b1, a2, b2 = (rng.uniform(-1, 1, (200, 3)) for _ in range(4))
    exact = segment_distances(a1, b1, a2, b2)
    s = np.linspace(0, 1, 101)[:, None, None]
    one = a1[None] + s * (b1 - a1)[None]  # 101 x 200 x 3
    two = a2[None] + s * (b2 - a2)[None]
    sampled = np.min(np.linalg.norm(one[:, None] - two[None], axis=-1), axis=(0, 1))
    assert np.all(exact <= sampled + 1e-9)
    assert np.all(exact >= sampled - 0.03)  # the samples' spacing bounds the gap


def capsules(parts):
    return [Capsule(a, b, r) for a, b, r in parts]


def at_side(body) -> np.ndarray:
    """A hand hanging at the side of a 1.75 m person standing at ``body`` (floor at -0.75)."""
    return np.asarray(body, dtype=float) + [0.0, 0.25, 0.06]


def test_the_nearest_body_region_is_where_the_arm_comes_closest():
    robot = capsules(link_capsules(np.array(HOME_Q)))
    # a person standing 0.8 m in front of the arm, hand at their side: the trunk is nearest
    person = person_capsules(np.array([1.1, 0.0, 0.0]), at_side([1.1, 0.0, 0.0]),
                             height_m=1.75, floor_z=-0.75)
    near = closest_part(robot, person)
    assert near.region.name in ("pelvis", "abdomen", "chest")
    assert 0.5 < near.distance_m < 0.7
    # the hand reached out toward the TCP: now the hand is nearest, and nearer
    person = person_capsules(np.array([1.1, 0.0, 0.0]), np.array([0.5, 0.0, 0.45]),
                             height_m=1.75, floor_z=-0.75)
    reached = closest_part(robot, person)
    assert reached.region.name == "hand and fingers"
    assert reached.distance_m < near.distance_m
    # a hand the camera does not see may be anywhere within reach: nearer than either
    hidden = closest_part(robot, person_capsules(np.array([1.1, 0.0, 0.0]), None, 1.75, -0.75))
    assert hidden.region.name == "hand and fingers"
    assert hidden.distance_m < reached.distance_m


def test_the_arms_links_count_not_only_the_tcp():
    """A person beside the shoulder is close to the arm though far from the TCP."""
    q = np.array(HOME_Q)
    robot = capsules(link_capsules(q))
    beside = person_capsules(np.array([-0.2, 0.45, 0.0]), at_side([-0.2, 0.45, 0.0]), 1.75,
                             -0.75)
    tcp = link_capsules(q)[-1][1]
    tcp_only = closest_part([Capsule(tcp, tcp, 0.0)], beside)
    assert closest_part(robot, beside).distance_m < tcp_only.distance_m - 0.1


def test_a_held_object_extends_the_arm():
    q = np.array(HOME_Q)
    person = person_capsules(np.array([0.75, 0.0, 0.0]), at_side([0.75, 0.0, 0.0]), 1.75, -0.75)
    bare = closest_part(capsules(link_capsules(q)), person).distance_m
    held = closest_part(capsules(link_capsules(q, held_radius_m=0.06)), person).distance_m
    assert held <= bare
