"""The safety layer's speed rule and the release rule, on numbers with known answers; the
emergency-stop latch, on its own and at the end of a run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SHARED

from app.record import read_record
from app.runner import board, reset_blackboard
from app.scenario import load_scenario
from app.scripted import run_scenario
from behaviors.handover.pose import choose_handover_position
from behaviors.handover.release import PullDetector
from behaviors.safety.behaviour import (
    apply_latch,
    clear_estop,
    estop_latch,
    latch_motion,
    press_estop,
)
from behaviors.safety.zones import Zone, allowed_speed
from hardware.interfaces import CommandRejected, DeviceFault, MotionProgress, MotionStatus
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


def _with_estop(scenario, at: float):
    return dataclasses.replace(scenario, events=({"at": at, "estop": True},))


def test_an_estop_until_the_run_ends_is_recorded_and_aborts(tmp_path):
    """The defect: pressed during the final report (or the settling after it), the stop was
    neither latched nor logged and the run reported delivered."""
    scenario = load_scenario(SHARED / "scenarios" / "delivered_red_cup.yaml")
    plain = run_scenario(scenario, load_profile("sim"), record_dir=tmp_path / "plain")
    assert plain["outcome"] == "delivered"
    report = next(line["t"] for line in read_record(plain["record"])
                  if line.get("event") == "dialogue" and line["data"]["stage"] == "Report")
    for at in (report + 0.1, plain["sim_time_s"] - 0.2):
        summary = run_scenario(_with_estop(scenario, round(at, 2)), load_profile("sim"),
                               record_dir=tmp_path / f"at{at:.2f}")
        assert summary["outcome"] == "aborted", (at, summary)
        assert summary["reason"] == "emergency stop: operator (scenario event)"
        events = [line for line in read_record(summary["record"]) if line["type"] == "event"]
        kinds = [(e["event"], e.get("what") or e.get("source")) for e in events]
        assert ("safety", "estop") in kinds and ("estop", "scenario") in kinds, at
        assert events[-1]["event"] == "outcome" and events[-1]["outcome"] == "aborted"


def test_a_person_out_of_reach_is_presented_to_within_the_arms_comfortable_reach():
    """Someone who walked away to a far corner: the object goes toward them, but not to the
    workspace corner at the edge of the FR3's reach (issue 20)."""
    from behaviors.handover.pose import MAX_PRESENT_RADIUS_M

    for body in ([1.08, 2.62], [1.2, -2.9], [3.0, 0.0]):
        p = choose_handover_position(np.array(body + [0.0]), LIMITS.intimate_m)
        assert np.linalg.norm(p[:2]) <= MAX_PRESENT_RADIUS_M + 1e-9, body
        assert np.linalg.norm(p[:2]) > MAX_PRESENT_RADIUS_M - 0.05, body  # still toward them
        assert np.sign(p[1]) == np.sign(body[1]) or body[1] == 0, body
