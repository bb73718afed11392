"""People standing where people stand (issue 13): scenarios with the person at the table's far
edge and sides, of other heights, who step back when asked or never do, on profiles that allow
power and force limiting and on one that allows speed and separation monitoring alone."""

from __future__ import annotations

import math
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from app.record import read_record
from app.scenario import load_scenario
from app.scripted import run_scenario
from hardware.profile import PROFILES_DIR, load_profile

SAY_YES = [{"say": "could you bring me the green can"}, {"say": "yes"}]


def scenario_file(tmp_path: Path, human: dict, objects=None, events=(), dialogue=SAY_YES,
                  expect="delivered", name="person") -> Path:
    data = {"name": name, "seed": 11,
            "scene": {"objects": objects or [
                {"kind": "can", "color": "green", "at": [0.66, 0.05]},
                {"kind": "cup", "color": "red", "at": [0.45, -0.20]}]},
            "human": human, "dialogue": list(dialogue), "events": list(events),
            "expect": {"outcome": expect}}
    path = tmp_path / f"{name.replace(' ', '_')}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def ssm_only_profile(tmp_path: Path) -> Path:
    """The sim profile with the conservative mode alone, as lab profiles start."""
    text = (PROFILES_DIR / "sim.yaml").read_text()
    assert "collaboration: [ssm, pfl]" in text
    path = tmp_path / "sim_ssm_only.yaml"
    path.write_text(text.replace("collaboration: [ssm, pfl]", "collaboration: [ssm]")
                    .replace("name: sim", "name: sim_ssm_only"))
    return path


def said(summary: dict) -> list[str]:
    lines = read_record(summary["record"])
    out = []
    for line in lines:
        if line.get("event") == "safety" and 'said "' in line.get("message", ""):
            out.append(line["message"].split('said "', 1)[1].rstrip('"'))
    return out


@pytest.mark.parametrize("field, at", [("position", [0.55, 0.30]), ("human_to", [0.40, 0.45])])
def test_a_person_inside_the_tables_footprint_is_refused_with_exit_2(tmp_path, field, at):
    human = {"position": at} if field == "position" else {"position": [0.35, 0.75]}
    events = [{"at": 3.0, "human_to": at}] if field == "human_to" else []
    path = scenario_file(tmp_path, human, events=events)
    run = subprocess.run([sys.executable, "-m", "app", "run", "--scenario", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    where = "human.position" if field == "position" else "events[0].human_to"
    assert where in run.stderr and "inside the table's footprint" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_a_person_at_the_far_edge_behind_the_object_gets_it(tmp_path):
    """The deadlock of the issue: waiting 0.35 m behind the can they asked for. Power and
    force limiting lets the arm reach past them at the contact-limited speed."""
    path = scenario_file(tmp_path, {"position": [1.02, 0.05]}, name="far edge")
    summary = run_scenario(load_scenario(path), load_profile("sim"), record_dir=tmp_path)
    assert summary["outcome"] == "delivered", summary.get("reason")
    assert summary["min_human_distance_m"] < 0.45  # it did come close, and went on


def test_under_ssm_alone_the_robot_asks_the_person_to_step_back_and_they_do(tmp_path):
    path = scenario_file(tmp_path, {"position": [1.02, 0.05]}, name="far edge ssm")
    summary = run_scenario(load_scenario(path), load_profile(str(ssm_only_profile(tmp_path))),
                           record_dir=tmp_path)
    assert summary["outcome"] == "delivered", summary.get("reason")
    assert said(summary)[0].startswith("Could you step back a little?")


def test_a_tall_bottle_is_handed_to_a_person_at_the_side_at_their_height(tmp_path):
    """Presented at a fixed 0.30 m, the bottle's middle was below what this person reaches
    for; now it is between their waist and chest."""
    objects = [{"kind": "bottle", "color": "yellow", "at": [0.55, -0.15]},
               {"kind": "ball", "color": "blue", "at": [0.45, 0.20]}]
    path = scenario_file(tmp_path, {"position": [0.62, -0.80], "height": 1.92}, objects,
                         dialogue=[{"say": "could you bring me the yellow bottle"},
                                   {"say": "yes"}], name="tall bottle")
    summary = run_scenario(load_scenario(path), load_profile("sim"), record_dir=tmp_path)
    assert summary["outcome"] == "delivered", summary.get("reason")
    assert summary["object"] == {"kind": "bottle", "color": "yellow"}


def test_bench_people_generates_people_outside_the_table_near_enough_and_of_every_kind():
    """``handover bench people``'s generator: valid scenarios (the footprint checked by the
    scenario parser), the person 0.2 to 2 m from the objects while they wait, every
    behaviour drawn, the same scenario for the same seed."""
    from app.bench.people import random_people_scenario

    seen = set()
    for seed in range(7000, 7060):  # the tuning half's seeds
        scenario, behaviour = random_people_scenario(seed)
        seen.add(behaviour)
        waits_at = scenario.events[0]["human_to"] if behaviour == "walks_up" else \
            scenario.human.position
        nearest = min(math.dist(waits_at, (o.x, o.y)) for o in scenario.objects)
        assert 0.2 <= nearest <= 2.0, (seed, behaviour, waits_at)
        assert 1.5 <= scenario.human.height_m <= 1.95
        assert scenario.expect_outcome == ("not_taken" if behaviour in
                                           ("walks_away", "never_takes") else "delivered")
    assert seen == {"still", "walks_up", "crosses", "walks_away", "never_takes",
                    "beside_arm", "stays"}
    assert random_people_scenario(7003)[0] == random_people_scenario(7003)[0]


def test_bench_people_baseline_is_the_zone_rule_the_guard_had_before_iso_15066():
    """The baseline's speeds by the person's distance to the TCP: full beyond the social
    zone, reduced in the personal one, a stop in the intimate one unless presenting; the gap
    it reports stays the SSM monitor's (every link and the held object)."""
    from app.bench.people import ZoneRule
    from behaviors.safety.separation import SeparationMonitor
    from hardware.interfaces import HumanState

    limits = load_profile("sim").safety
    tcp = np.eye(4)
    tcp[:3, 3] = [0.5, 0.0, 0.3]
    arm = types.SimpleNamespace(ee_pose=lambda: tcp)
    presenting = [False]
    rule = ZoneRule(SeparationMonitor(limits, 0.02), types.SimpleNamespace(arm=arm),
                    lambda: presenting[0])
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])

    def speed(x: float) -> float:
        human = HumanState(np.array([x, 0.0, 0.0]), None, False, 0.0, 1.75)
        sep = rule.measure(human, q, True)
        assert sep.mode == "zones" and sep.protective_m is not None
        return sep.allowed_speed_mps

    assert speed(0.5 + limits.social_m + 0.1) == limits.max_tcp_speed_mps
    assert speed(0.5 + limits.personal_m - 0.05) == limits.reduced_tcp_speed_mps
    assert speed(0.5 + limits.intimate_m - 0.05) == 0.0
    presenting[0] = True
    assert speed(0.5 + limits.intimate_m - 0.05) == pytest.approx(0.1)


@pytest.mark.parametrize("comes", [True, False])
def test_a_person_out_of_reach_is_asked_to_come_closer(tmp_path, comes):
    """Far beyond the table's far edge: the object is presented as near as the arm reaches,
    out of this person's reach; the robot asks them to come closer. Who does takes it; who
    does not gets it put back."""
    path = scenario_file(tmp_path, {"position": [1.75, 0.0], "steps_back_when_asked": comes},
                         expect="delivered" if comes else "not_taken", name=f"far {comes}")
    summary = run_scenario(load_scenario(path), load_profile("sim"), record_dir=tmp_path)
    assert summary["outcome"] == ("delivered" if comes else "not_taken"), summary.get("reason")
    ticks = [line for line in read_record(summary["record"]) if line["type"] == "tick"]
    assert any("asked you to come closer" in b["feedback"] for t in ticks for b in t["tree"])
