"""Tick tests of the whole task tree on the MuJoCo backend: statuses after each tick, the
blackboard, and what really happened in the world."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import SHARED

from app.runner import TreeRunner, board, reset_blackboard
from app.scenario import parse_scenario
from app.scripted import scenario_profile
from behaviors.safety.behaviour import ASK_AGAIN, ASK_TO_STEP_BACK, GIVE_UP, press_estop
from hardware.hal import build_hal
from hardware.interfaces import DeviceFault, MotionStatus
from hardware.profile import load_profile
from trees.handover import create_pick_and_handover_tree

RED_CUP = yaml.safe_load((SHARED / "scenarios" / "delivered_red_cup.yaml").read_text())


class Harness:
    """A scenario's world and the real tree, ticked one tick at a time."""

    def __init__(self, data: dict, collaboration: tuple[str, ...] | None = None) -> None:
        reset_blackboard()
        self.scenario = parse_scenario(data, Path("test.yaml"))
        profile = scenario_profile(load_profile("sim"), self.scenario)
        if collaboration is not None:
            profile = dataclasses.replace(profile, safety=dataclasses.replace(
                profile.safety, collaboration=collaboration))
        self.hal = build_hal(profile, scene=self.scenario.scene(), human=self.scenario.human,
                             seed=self.scenario.seed)
        self.hal.lockstep = True
        self.hal.connect()
        self.runner = TreeRunner(create_pick_and_handover_tree(), self.hal)
        self.snap = None
        self.last: dict[str, tuple[str, str]] = {}  # name -> last (status, feedback) it had

    def tick(self):
        self.snap = self.runner.step()
        for b in self.snap.behaviours:
            if b.status != "INVALID":
                self.last[b.name] = (b.status, b.feedback)
        return self.snap

    def status_before_first_tick(self) -> str:
        return self.runner.root.status.value

    def ended(self, name: str) -> str:
        """The status a behaviour last had (a finished task resets its children)."""
        return self.last.get(name, ("INVALID", ""))[0]

    def status(self, name: str) -> str:
        matches = [b for b in self.snap.behaviours if b.name == name]
        assert matches, f"no behaviour {name!r} in the tree"
        return matches[0].status

    def feedback(self, name: str) -> str:
        return next(b.feedback for b in self.snap.behaviours if b.name == name)

    def until(self, predicate, max_sim_s: float = 60.0):
        t0 = self.hal.now()
        while self.hal.now() - t0 < max_sim_s:
            self.tick()
            if predicate():
                return self.snap
            if self.runner.done:
                break
        raise AssertionError(f"not reached within {max_sim_s} s; root {self.snap.root_status}; "
                             + "; ".join(f"{b.name}={b.status}:{b.feedback}"
                                         for b in self.snap.behaviours if b.status != "INVALID"))

    def board(self, key: str, default=None):
        return board().get(key, default)

    def truth(self):
        return self.hal.world.object_truth()

    def close(self):
        self.hal.disconnect()


@pytest.fixture
def harness():
    made = []

    def make(changes=None, collaboration=None, **top):
        data = copy.deepcopy(RED_CUP)
        data.update(top)
        if changes:
            changes(data)
        h = Harness(data, collaboration)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


def robot_said(h: Harness) -> list[str]:
    return [t.reply for t in h.board("/dialogue/turns", []) if t.speaker == "robot"]


def test_happy_path_statuses_tick_by_tick(harness):
    h = harness()
    assert h.status_before_first_tick() == "INVALID"
    h.tick()  # the pipeline runs in the background: the tick does not wait for it ...
    assert h.snap.root_status == "RUNNING"
    assert h.status("Safety") == "SUCCESS"
    assert h.status("Perceive the table") == "RUNNING"
    assert h.status("Listen") == "INVALID"
    h.tick()  # ... the lockstep runner did, before sim time moved: seen on the next tick
    assert h.status("Perceive the table") == "SUCCESS"
    assert "3 objects" in h.feedback("Perceive the table")
    assert "red cup" in h.feedback("Perceive the table")
    assert h.status("Listen") == "RUNNING"  # the sequence went straight on to listening
    assert h.status("Confirm") == "INVALID"
    h.until(lambda: h.status("Confirm") == "RUNNING")
    assert "Shall I bring you the red cup?" in robot_said(h)
    h.until(lambda: h.status("Execute grasp") == "RUNNING")
    assert h.board("/task/target").label == "red cup"
    h.until(lambda: h.status("Hand over") == "RUNNING", 30)
    assert h.hal.gripper.is_grasped()
    h.until(lambda: h.runner.done, 40)
    assert h.snap.root_status == "SUCCESS"
    assert h.ended("Hand over") == "SUCCESS" and "released" in h.last["Hand over"][1]
    assert h.board("/handover/result").release_latency_ms < 100
    cup = h.truth()[0]
    assert cup["held_by_human"] and cup["position"][2] > 0.1
    assert h.hal.gripper.width() > 0.07


def test_clarification_asks_which_and_the_answer_resolves_it(harness):
    def two_cups(d):
        d["scene"]["objects"] = [{"kind": "cup", "color": "red", "at": [0.50, 0.15]},
                                 {"kind": "cup", "color": "blue", "at": [0.58, -0.10]}]
        d["dialogue"] = [{"say": "bring me the cup"}, {"say": "the blue one"}, {"say": "yes"}]
        d["expect"] = {"outcome": "delivered", "object": {"kind": "cup", "color": "blue"}}
    h = harness(two_cups)
    h.until(lambda: h.status("Clarify") == "RUNNING")
    question = robot_said(h)[-1]
    assert "which" in question.lower() and "red" in question and "blue" in question
    h.until(lambda: h.status("Confirm") == "RUNNING")
    assert "Shall I bring you the blue cup?" in robot_said(h)
    h.until(lambda: h.status("Execute grasp") == "RUNNING")
    assert h.board("/task/target").color == "blue"


def test_declined_ends_without_touching_anything(harness):
    h = harness(dialogue=[{"say": "bring me the red cup"}, {"say": "no"}])
    start = h.hal.arm.ee_pose()[:3, 3]
    h.until(lambda: h.runner.done)
    assert h.ended("Confirm") == "FAILURE"
    assert h.snap.root_status == "FAILURE"
    assert h.board("/task/outcome") == "declined"
    assert h.board("/grasp/attempts") in (None, [])
    assert np.linalg.norm(h.hal.arm.ee_pose()[:3, 3] - start) < 0.01
    assert not h.hal.gripper.is_grasped()


def test_silence_at_confirmation_is_not_consent(harness):
    h = harness(dialogue=[{"say": "bring me the red cup"}])  # then nothing more is said
    h.until(lambda: h.runner.done)
    assert h.ended("Confirm") == "FAILURE"
    assert h.board("/task/outcome") == "declined"
    asked = [r for r in robot_said(h) if r and "Shall I bring you the red cup?" in r]
    assert len(asked) >= 2  # asked, then re-asked once before giving up
    assert h.board("/grasp/attempts") in (None, [])


def test_not_found_says_what_is_on_the_table(harness):
    h = harness(dialogue=[{"say": "please give me the orange can"}])
    h.until(lambda: h.runner.done)
    assert h.ended("Understand") == "FAILURE"
    assert h.board("/task/outcome") == "not_found"
    reply = " ".join(r for r in robot_said(h) if r)
    assert "red cup" in reply and "blue ball" in reply and "green box" in reply


def test_not_taken_puts_the_object_back(harness):
    h = harness(changes=lambda d: d["human"].update(takes_object=False))
    h.until(lambda: h.status("Hand over") == "FAILURE", 60)
    assert h.board("/task/outcome") == "not_taken"
    assert h.hal.gripper.is_grasped()  # never released on a timeout
    assert h.status("Put back") == "RUNNING"
    forces, lifted_clear_at = [], None
    while not h.runner.done and h.hal.now() < 120:
        h.tick()
        if h.status("Put back") == "RUNNING":
            forces.append(h.board("/safety/status").contact_force_n)
        if lifted_clear_at is None and h.ended("Lift clear") == "SUCCESS":
            lifted_clear_at = h.hal.arm.ee_pose()[:3, 3].copy()
    assert h.ended("Put back") == "SUCCESS" and h.snap.root_status == "SUCCESS"
    # a guarded set-down: it stopped when the table took the cup's weight, not on a push
    assert h.last["Set down"][1].startswith("touched at z = ")
    assert max(forces) < 25.0
    # the open hand left the way it came, then rose clear before the joint move home
    assert lifted_clear_at is not None and lifted_clear_at[2] > 0.27
    cup = h.truth()[0]
    assert not cup["held_by_human"] and abs(cup["com"][2]) < 0.06  # standing on the table
    assert np.linalg.norm(cup["position"][:2] - [0.55, 0.12]) < 0.03


def test_estop_mid_motion_halts_the_arm_and_ends_aborted(harness):
    h = harness()
    h.until(lambda: h.status("Execute grasp") == "RUNNING" and h.hal.arm.ee_speed() > 0.05)
    press_estop(h.hal, "operator (test)")
    assert h.hal.arm.motion_progress().status == MotionStatus.STOPPED
    h.tick()
    assert h.status("Emergency stop clear") == "FAILURE"
    assert "EMERGENCY STOP" in h.feedback("Emergency stop clear")
    assert h.snap.root_status == "FAILURE" and h.runner.done
    assert h.status("Execute grasp") == "INVALID"  # the task was cancelled from above
    h.hal.advance(0.5)
    assert h.hal.arm.ee_speed() < 0.005
    assert h.board("/safety/status").stopped


def test_contact_force_above_the_limit_stops_the_task(harness):
    h = harness()
    h.until(lambda: h.status("Execute grasp") == "RUNNING")
    world = h.hal.world
    hand = world.model.body("hand").id
    world.data.xfrc_applied[hand, :3] = (0.0, 0.0, -90.0)  # something presses on the hand
    h.until(lambda: h.runner.done, 2.0)
    world.data.xfrc_applied[hand, :3] = 0.0
    assert h.ended("Contact force within limit") == "FAILURE"
    assert "above the 60 N limit" in h.last["Contact force within limit"][1]
    assert h.snap.root_status == "FAILURE"
    assert h.hal.arm.motion_progress().status in (MotionStatus.STOPPED, MotionStatus.REACHED,
                                                  MotionStatus.FAILED)
    h.hal.advance(0.5)
    assert h.hal.arm.ee_speed() < 0.01


@pytest.mark.parametrize("stage", ["Listen", "Carry to the person"])
def test_a_stop_said_out_of_turn_at_any_stage_stops_the_arm_and_the_robot_s_voice(harness,
                                                                                    stage):
    """Nobody is listening for an answer (the robot asks, or carries): the stop spotter hears
    "stop" all the same, the e-stop latches in that call and the robot falls silent (during
    the report: test_an_estop_until_the_run_ends_is_recorded_and_aborts)."""
    h = harness()
    h.until(lambda: h.status(stage) == "RUNNING", 40)
    if stage == "Listen":  # the robot is talking: the person speaks over it
        h.until(lambda: not h.hal.speech_out.progress().done, 5)
    assert h.hal.speech_in.interject({"say": "stop"})
    assert h.hal.arm.motion_progress().status != MotionStatus.RUNNING
    if stage == "Listen":
        assert h.hal.speech_out.progress().interrupted
    h.tick()
    assert h.status("Emergency stop clear") == "FAILURE"
    assert h.snap.root_status == "FAILURE"
    estops = [e.message for e in h.board("/safety/status").events if e.kind == "estop"]
    assert estops == ['the person said "stop"']
    h.hal.advance(0.5)
    assert h.hal.arm.ee_speed() < 0.01


def test_words_said_out_of_turn_that_are_no_stop_change_nothing(harness):
    h = harness()
    h.until(lambda: h.status("Approach") == "RUNNING", 40)
    for words in ("hello", "top shelf", "bring me the blue ball"):
        assert not h.hal.speech_in.interject({"say": words})
    h.until(lambda: h.ended("Approach") == "SUCCESS", 15)
    assert h.status("Emergency stop clear") == "SUCCESS"
    assert not [e for e in h.board("/safety/status").events if e.kind == "estop"]


def step_up_to_the_arm(h: Harness, side_m: float = 0.25) -> None:
    h.until(lambda: h.status("Carry to the person") == "RUNNING", 60)
    tcp = h.hal.arm.ee_pose()[:3, 3]
    h.hal.world.walk_human_to((tcp[0] - 0.05, tcp[1] + side_m))  # right beside the arm


def short_reach(d: dict) -> None:
    """A person who does not reach for the object the paused arm holds beside them."""
    d["human"]["reach"] = 0.45
    d["human"]["steps_back_when_asked"] = False


def safety_events(h: Harness, kind: str) -> list[str]:
    return [e.message for e in h.board("/safety/status").events if e.kind == kind]


def test_under_ssm_alone_a_person_beside_the_arm_pauses_it_and_it_resumes(harness):
    h = harness(short_reach, collaboration=("ssm",))
    step_up_to_the_arm(h, side_m=0.40)
    h.until(lambda: "protective stop" in h.feedback("Speed and separation"), 3)
    h.hal.advance(0.5)
    h.tick()
    assert h.hal.arm.ee_speed() < 0.01
    assert h.status("Carry to the person") == "RUNNING"  # paused, not failed
    h.until(lambda: "held by the person" in h.feedback("Ask, don't freeze"), 1)
    h.hal.world.walk_human_to((0.35, 0.75))  # steps back
    h.until(lambda: h.status("Carry to the person") == "SUCCESS", 20)
    h.until(lambda: h.runner.done, 40)
    assert h.snap.root_status == "SUCCESS"


def test_a_person_who_takes_hold_during_the_carry_stops_it_and_gets_it(harness):
    """Beside the paused arm, the person reaches for the cup and takes hold: the carry stops
    there (the arm never drags their hand to the planned pose) and the robot lets go."""
    h = harness(collaboration=("ssm",))
    step_up_to_the_arm(h, side_m=0.40)
    h.until(lambda: h.ended("Until you take hold") == "SUCCESS", 20)
    stopped_at = h.hal.arm.ee_pose()[:3, 3]
    assert h.ended("Carry to the person") == "RUNNING"  # stopped, never reached
    assert h.hal.world.human.hand_closed
    h.until(lambda: h.ended("Hand over") == "SUCCESS", 3)
    assert "you had taken hold of it" in h.last["Hand over"][1]
    assert np.linalg.norm(h.hal.arm.ee_pose()[:3, 3] - stopped_at) < 0.03
    h.hal.world.walk_human_to((0.35, 0.75))  # steps back with it, so the arm can go home
    h.until(lambda: h.runner.done, 40)
    assert h.snap.root_status == "SUCCESS"
    assert h.board("/handover/result").taken


def test_a_person_who_moves_while_it_is_carried_gets_it_presented_where_they_now_stand(harness):
    """Planned for someone at the far edge; on the way they walk round to the table's side,
    out of reach of that pose. Once they stand still the robot presents again where they
    are, without asking them to come back, and lets go on their pull."""
    def far_edge(d: dict) -> None:
        d["human"]["position"] = [1.2, 0.3]

    h = harness(far_edge)
    h.until(lambda: h.status("Carry to the person") == "RUNNING", 60)
    h.hal.world.walk_human_to((0.30, -0.75))
    h.until(lambda: h.ended("Hand over") == "FAILURE", 30)
    assert "you moved" in h.last["Hand over"][1]
    h.until(lambda: h.runner.done, 40)
    assert h.snap.root_status == "SUCCESS"
    assert h.ended("They moved") == "SUCCESS" and h.ended("Hand over there") == "SUCCESS"
    assert h.board("/handover/result").taken
    assert not any("closer" in s for s in h.hal.speech_out.spoken)
    body = h.hal.human.human_state().body_position
    shown_at = h.board("/handover/pose")[:3, 3]
    assert np.linalg.norm(shown_at[:2] - body[:2]) < 0.6  # presented at their side


def test_with_pfl_a_person_beside_the_arm_slows_it_to_the_contact_limited_speed(harness):
    h = harness()  # the sim profile allows ssm and pfl
    step_up_to_the_arm(h)
    h.until(lambda: "contact-limited" in h.feedback("Speed and separation"), 3)
    speeds = []
    for _ in range(25):
        h.tick()
        speeds.append(h.hal.arm.ee_speed())
    assert max(speeds) <= h.hal.profile.safety.reduced_tcp_speed_mps + 0.03
    assert h.board("/safety/status").separation.mode == "pfl"
    h.until(lambda: h.runner.done, 40)
    assert h.snap.root_status == "SUCCESS"


def test_a_person_who_stays_in_the_way_is_asked_to_step_back_then_the_task_gives_up(harness):
    """Ask, don't freeze: held 3 s, the robot asks; it asks again every 8 s; held for its
    ``give_up_after_s`` (30 s in the tree, 20 s here to keep the suite short), it says it has
    stopped and the task fails with the reason. The motion was paused all that time: its
    12 s timeout never fired."""
    def stays(d: dict) -> None:  # and never takes the object held beside them
        short_reach(d)
        d["human"]["takes_object"] = False

    h = harness(stays, collaboration=("ssm",))
    asking = next(b for b in h.runner.root.iterate() if b.name == "Ask, don't freeze")
    assert asking.give_up_after_s == 30.0
    asking.give_up_after_s = 20.0
    step_up_to_the_arm(h, side_m=0.40)
    h.until(lambda: "protective stop" in h.feedback("Speed and separation"), 3)
    h.until(lambda: safety_events(h, "ask"), 4)
    said = h.hal.speech_out.spoken
    assert said[-1] == ASK_TO_STEP_BACK
    h.until(lambda: h.runner.done, 25)
    assert h.snap.root_status == "FAILURE"
    assert h.ended("Ask, don't freeze") == "FAILURE"
    assert h.ended("Carry to the person") != "FAILURE" or "timed out" not in \
        h.last["Carry to the person"][1]
    assert len(safety_events(h, "ask")) == 3  # at 3, 11 and 19 s
    assert said[-1] == GIVE_UP and ASK_AGAIN in said
    assert "stayed too close for 20 s" in h.board("/safety/status").gave_up


def freeze(device, name: str) -> None:
    """The sim device stops answering: every call raises DeviceFault (its message does not
    name the device; the behaviours must)."""
    base = type(device)

    def dead(*args, **kwargs):
        raise DeviceFault("no answer for 0.50 s")

    methods = {m: (lambda self, *a, **k: dead()) for m in
               ("is_grasped", "width", "is_moving", "open", "grasp", "stop", "read")}
    device.__class__ = type(f"Frozen{base.__name__}", (base,), methods)
    assert device.name == name


def test_a_device_fault_mid_task_never_escapes_tick(harness):
    """The gripper stops answering while the arm moves to the first grasp: every tick
    returns, the grasp fails naming the gripper, recovery asks the gripper whether it holds
    something (FAILURE, naming it), takes the empty-hands branch, goes home and fails."""
    h = harness()
    h.until(lambda: h.status("Execute grasp") == "RUNNING" and h.hal.arm.ee_speed() > 0.05)
    freeze(h.hal.gripper, "gripper")
    seen: dict[str, list[tuple[str, str]]] = {}
    t0 = h.hal.now()
    while not h.runner.done and h.hal.now() - t0 < 60:
        h.tick()  # must not raise
        for b in h.snap.behaviours:
            if b.status != "INVALID" and (b.status, b.feedback) not in seen.get(b.name, []):
                seen.setdefault(b.name, []).append((b.status, b.feedback))
        assert h.status("Emergency stop clear") == "SUCCESS"
    assert h.runner.done and h.snap.root_status == "FAILURE"
    assert h.ended("Execute grasp") == "FAILURE" and h.ended("Execute grasp again") == "FAILURE"
    assert h.last["Give up"] == ("FAILURE", "gripper fault: no answer for 0.50 s")
    assert h.ended("Holding something?") == "FAILURE"
    assert h.last["Holding something?"][1] == "gripper fault: no answer for 0.50 s"
    assert h.ended("Hands empty") == "SUCCESS" and h.ended("Home") == "SUCCESS"
    assert h.ended("Task failed") == "FAILURE"
    attempts = h.board("/grasp/attempts")
    assert attempts and all(a.outcome == "failed" for a in attempts)
    assert all("gripper" in a.reason for a in attempts)


def test_a_box_carried_back_past_a_bottle_clears_it(tmp_path):
    """Bench putback's run 5002: the person walks away, and the red box goes back to its spot
    with a blue bottle standing between. It is carried at a height where it clears the bottle,
    then lowered straight onto its spot (a straight line had hit the bottle with 87 N)."""
    from app.bench.putback import putback_steps, random_putback_scenario, run_one

    scenario = random_putback_scenario(5002)
    assert [o.kind for o in scenario.scene().objects] == ["box", "can", "bottle"]
    run = run_one(scenario, "sim", tmp_path, putback_steps())
    assert run["outcome"] == "not_taken", run["reason"]
    assert run["max_force_n"] < 20.0


# (The stop during the report, when the arm is at rest: test_safety_and_release.py.)
@pytest.mark.parametrize("stage", ["Confirm", "Approach", "Carry to the person", "Hand over",
                                   "Retreat home"])
def test_an_estop_at_any_stage_is_latched_logged_and_stops_the_arm_on_that_tick(harness,
                                                                               stage):
    """Talking, moving at the object, carrying, presenting, going home, reporting: the stop
    pressed at that tick fails the guard on the next one, the whole tree with it, and the
    arm's motion has ended by then (the safety layer halts it as it latches)."""
    h = harness()
    h.until(lambda: h.status(stage) == "RUNNING", 40)
    press_estop(h.hal, "operator (test)")
    assert h.hal.arm.motion_progress().status != MotionStatus.RUNNING
    h.tick()
    assert h.status("Emergency stop clear") == "FAILURE"
    assert h.snap.root_status == "FAILURE"
    assert [e.kind for e in h.board("/safety/status").events].count("estop") == 1
    h.hal.advance(0.5)
    assert h.hal.arm.ee_speed() < 0.01
