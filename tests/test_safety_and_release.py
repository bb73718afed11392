"""The safety layer's speed rule and the release rule, on numbers with known answers; the
emergency-stop latch, on its own and at the end of a run."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
from conftest import SHARED

from app.record import read_record
from app.runner import board, reset_blackboard
from app.scenario import load_scenario
from app.scripted import run_scenario
from behaviors.handover.pose import (
    CHEST,
    COMFORTABLE_REACH_M,
    PRESENT_Z_M,
    WAIST,
    choose_handover_position,
    within_reach,
)
from behaviors.handover.release import PullDetector
from behaviors.safety.behaviour import (
    apply_latch,
    clear_estop,
    estop_latch,
    latch_motion,
    press_estop,
)
from behaviors.safety.separation import SeparationMonitor
from behaviors.safety.ssm import TRUNK_RADIUS_M
from behaviors.safety.zones import Zone
from hardware.fr3 import HOME_Q, link_capsules
from hardware.interfaces import (
    CommandRejected,
    DeviceFault,
    HumanState,
    MotionProgress,
    MotionStatus,
)
from hardware.profile import load_profile

LIMITS = load_profile("sim").safety


SSM_ONLY = dataclasses.replace(LIMITS, collaboration=("ssm",))
TICK_S = 0.02


def person_at(x: float, y: float, hand="at side", t: float = 0.0) -> HumanState:
    """A person standing at (x, y), their hand hanging at their side, or where ``hand`` says
    (None: not seen)."""
    if isinstance(hand, str):
        hand = (x, y + 0.25, 0.06)
    return HumanState(np.array([x, y, 0.0]), None if hand is None else np.array(hand),
                      False, t)


def guard_speed(human, limits=LIMITS, q=HOME_Q, holding=False):
    return SeparationMonitor(limits, TICK_S).measure(human, q, holding)


def test_the_arm_slows_as_the_person_comes_closer_and_is_at_full_speed_far_away():
    seps = [guard_speed(person_at(x, 0.05)) for x in (3.0, 2.2, 1.6, 1.2, 1.0)]
    speeds = [s.allowed_speed_mps for s in seps]
    assert speeds[0] == LIMITS.max_tcp_speed_mps and speeds == sorted(speeds, reverse=True)
    assert all(s.mode == "ssm" and s.region == "chest" for s in seps)
    # each speed keeps the separation at least S_p
    assert all(s.protective_m <= s.distance_m + 1e-9 for s in seps)
    assert [s.zone for s in seps[::2]] == [Zone.SOCIAL, Zone.PERSONAL, Zone.INTIMATE]


def test_close_to_the_body_pfl_moves_on_at_the_contact_limited_speed_and_ssm_alone_stops():
    near = person_at(0.75, 0.05)
    pfl = guard_speed(near)
    assert pfl.mode == "pfl" and pfl.allowed_speed_mps == LIMITS.reduced_tcp_speed_mps
    ssm = guard_speed(near, SSM_ONLY)
    assert ssm.allowed_speed_mps < 0.05 and ssm.mode in ("ssm", "stop")
    touching = guard_speed(person_at(0.55, 0.05), SSM_ONLY)
    assert touching.mode == "stop" and touching.allowed_speed_mps == 0.0
    assert touching.zone == Zone.INTIMATE


def test_a_walking_person_is_assumed_at_least_at_walking_speed_or_their_own():
    """v_h is 1.6 m/s or the measured speed, whichever is higher: a person running at the
    robot (3 m/s) lowers the speed further than one standing at the same spot."""
    monitor = SeparationMonitor(SSM_ONLY, TICK_S)
    monitor.measure(person_at(1.36, 0.05, t=0.0), HOME_Q, False)
    running = monitor.measure(person_at(1.30, 0.05, t=0.02), HOME_Q, False)
    standing = guard_speed(person_at(1.30, 0.05), SSM_ONLY)
    assert running.allowed_speed_mps < standing.allowed_speed_mps


def test_nobody_tracked_means_the_contact_limited_speed_or_a_stop_without_pfl():
    lost = guard_speed(None)
    assert lost.zone == Zone.UNKNOWN and 0 < lost.allowed_speed_mps <= LIMITS.reduced_tcp_speed_mps
    assert guard_speed(None, SSM_ONLY).allowed_speed_mps == 0.0


def test_never_a_contact_toward_the_head():
    """The person leans over the arm: their head is what is closest, and no transient contact
    is allowed there, so even with pfl the arm stops once S_p is not kept."""
    tcp = link_capsules(np.array(HOME_Q))[-1][1]
    # a person 1.2 m tall beside the TCP has their head at the hand's height
    short = dataclasses.replace(LIMITS, separation=LIMITS.separation.model_copy(
        update={"person_height_m": 1.2}))
    sep = guard_speed(person_at(tcp[0] + 0.25, tcp[1]), short)
    assert sep.region in ("skull and forehead", "neck") and sep.mode == "stop"
    assert sep.allowed_speed_mps == 0.0


FLOOR_Z = LIMITS.separation.floor_z_m
SIDES = ([0.35, 0.75], [0.60, -0.75], [1.10, 0.0], [1.05, 0.70], [0.20, -0.80])


@pytest.mark.parametrize("height", [1.50, 1.75, 1.95])
def test_the_object_is_presented_between_waist_and_chest_within_comfortable_reach(height):
    """On every side of the table and for short and tall people: the held object's middle
    (here 0.05 m below the TCP) between waist and chest, within 0.6 m of the nearer
    shoulder, and clear of the body by the clearance asked for."""
    waist, chest = FLOOR_Z + WAIST * height, FLOOR_Z + CHEST * height
    for body in SIDES:
        shown = choose_handover_position(np.array(body + [0.0]), height, FLOOR_Z, 0.05, 0.20)
        middle = shown.position - [0, 0, 0.05]
        assert waist - 1e-9 <= middle[2] <= chest + 1e-9 or shown.position[2] in PRESENT_Z_M
        assert shown.comfortable and shown.reach_m <= COMFORTABLE_REACH_M, (body, shown)
        from_body = np.linalg.norm(shown.position[:2] - body)
        assert from_body >= TRUNK_RADIUS_M + 0.20 - 1e-9, body
        assert within_reach(np.array(body + [0.0]), middle, height, FLOOR_Z)


def test_a_taller_person_is_presented_higher():
    zs = [choose_handover_position(np.array([0.35, 0.75, 0.0]), h, FLOOR_Z, 0.05, 0.2)
          .position[2] for h in (1.5, 1.75, 1.95)]
    assert zs == sorted(zs) and zs[-1] - zs[0] > 0.08


def test_under_ssm_alone_the_object_is_presented_farther_out():
    body = np.array([0.35, 0.75, 0.0])
    pfl = choose_handover_position(body, 1.75, FLOOR_Z, 0.05, 0.20).position
    ssm = choose_handover_position(body, 1.75, FLOOR_Z, 0.05, 0.45).position
    assert np.linalg.norm(ssm[:2] - body[:2]) > np.linalg.norm(pfl[:2] - body[:2]) + 0.2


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


# ---------------------------------------------------------------- the emergency-stop latch


class _Arm:
    name = "arm.fake"

    def __init__(self, answers: bool = True, speed: float = 0.0) -> None:
        self.answers, self.speed, self.moves = answers, speed, 0

    def stop(self) -> None:
        if not self.answers:
            raise DeviceFault("arm.fake: no answer")

    def move_to_joints(self, q) -> None:
        self.moves += 1

    def motion_progress(self):
        return MotionProgress(MotionStatus.STOPPED)

    def ee_speed(self) -> float:
        return self.speed


class _Hal:
    def __init__(self, arm: _Arm) -> None:
        self.arm, self.gripper = arm, arm

    def now(self) -> float:
        return 1.5


def test_estop_latches_logs_and_never_raises_when_the_arm_does_not_answer():
    reset_blackboard()
    hal = _Hal(_Arm(answers=False))
    latch_motion(hal)
    assert press_estop(hal, "operator (test)") == "arm.fake: no answer"
    status = board()["/safety/status"]
    assert estop_latch(hal).latched and board()["/safety/estop"] == "operator (test)"
    assert status.stopped and [(e.t, e.kind) for e in status.events] == [(1.5, "estop")]
    with pytest.raises(CommandRejected):
        hal.arm.move_to_joints([0.0] * 7)
    reset_blackboard()  # a new run: the latch stays
    apply_latch(hal)
    assert board()["/safety/estop"] == "operator (test)"
    hal.arm.speed = 0.2
    with pytest.raises(CommandRejected, match="moving"):
        clear_estop(hal)
    assert estop_latch(hal).latched
    hal.arm.speed = 0.0
    clear_estop(hal)
    assert not estop_latch(hal).latched and board()["/safety/estop"] == ""
    hal.arm.move_to_joints([0.0] * 7)
    assert hal.arm.moves == 1


def test_an_estop_until_the_run_ends_is_recorded_and_aborts(tmp_path):
    """The defect: pressed during the final report (or the settling after it), the stop was
    neither latched nor logged and the run reported delivered. A "stop" the person says then
    (typed, or a WAV the stop spotter hears) counts the same."""
    scenario = load_scenario(SHARED / "scenarios" / "delivered_red_cup.yaml")
    plain = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "plain")
    assert plain["outcome"] == "delivered"
    report = next(line["t"] for line in read_record(plain["record"])
                  if line.get("event") == "dialogue" and line["data"]["stage"] == "Report")
    settling = plain["sim_time_s"] - 0.2
    stops = [(report + 0.1, {"estop": True})]
    if shutil.which("espeak-ng"):  # (a typed stop out of turn: the tick tests)
        from app.bench.dialogue import synthesize

        synthesize("stop", tmp_path / "stop.wav", "en-us", 160)
        stops.append((settling, {"audio": str(tmp_path / "stop.wav")}))
    else:
        stops.append((settling, {"estop": True}))
    for i, (at, stop) in enumerate(stops):
        event = {"at": round(at, 2), **stop}
        summary = run_scenario(dataclasses.replace(scenario, events=(event,)),
                               load_profile("sim"), record_dir=tmp_path / f"run{i}")
        assert summary["outcome"] == "aborted", (event, summary)
        events = [line for line in read_record(summary["record"]) if line["type"] == "event"]
        kinds = [(e["event"], e.get("what") or e.get("source")) for e in events]
        assert ("safety", "estop") in kinds, event
        if "estop" in stop:
            assert summary["reason"] == "emergency stop: operator (scenario event)"
            assert ("estop", "scenario") in kinds, event
        else:
            assert summary["reason"] == 'emergency stop: the person said "stop"'
            said = next(e for e in events if e["event"] == "interjection")
            assert said["stop"] is True, said
        assert events[-1]["event"] == "outcome" and events[-1]["outcome"] == "aborted"


def test_a_person_out_of_reach_is_presented_to_within_the_arms_comfortable_reach():
    """Someone who walked away to a far corner: the object goes toward them, but not to the
    workspace corner at the edge of the FR3's reach (issue 20)."""
    from behaviors.handover.pose import MAX_PRESENT_RADIUS_M

    for body in ([1.08, 2.62], [1.2, -2.9], [3.0, 0.0]):
        shown = choose_handover_position(np.array(body + [0.0]), 1.75, FLOOR_Z, 0.05, 0.2)
        p = shown.position
        assert not shown.comfortable, body
        assert np.linalg.norm(p[:2]) <= MAX_PRESENT_RADIUS_M + 1e-9, body
        assert np.linalg.norm(p[:2]) > MAX_PRESENT_RADIUS_M - 0.05, body  # still toward them
        assert np.sign(p[1]) == np.sign(body[1]) or body[1] == 0, body
