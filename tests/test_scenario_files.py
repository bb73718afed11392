"""Scenario files: every key understood, unknown keys and bad values refused."""

from __future__ import annotations

import copy

import pytest
import yaml
from conftest import SHARED

from app.scenario import load_scenario, scenario_files
from hardware.config import ConfigError

SCENARIOS = sorted((SHARED / "scenarios").glob("*.yaml"))
BASE = yaml.safe_load((SHARED / "scenarios" / "delivered_red_cup.yaml").read_text())


def write(tmp_path, data):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_acceptance_scenario_loads(path):
    s = load_scenario(path)
    assert s.name and s.objects and s.expect_outcome in (
        "delivered", "declined", "not_found", "not_taken", "aborted", "failed")


def test_the_red_cup_scenario_is_read_exactly():
    s = load_scenario(SHARED / "scenarios" / "delivered_red_cup.yaml")
    assert s.seed == 1 and s.expect_object == {"kind": "cup", "color": "red"}
    assert [(o.kind, o.color, o.x, o.y) for o in s.objects] == [
        ("cup", "red", 0.55, 0.12), ("ball", "blue", 0.50, -0.15), ("box", "green", 0.62, -0.02)]
    assert s.human.pull_force_n == 12.0 and s.human.reach_delay_s == 1.0
    assert s.dialogue == ({"say": "could you bring me the red cup"}, {"say": "yes"})


def test_jitter_moves_objects_reproducibly(tmp_path):
    data = copy.deepcopy(BASE)
    data["scene"]["jitter"] = 0.03
    s = load_scenario(write(tmp_path, data))
    a, b, c = s.scene(1), s.scene(1), s.scene(2)
    assert a == b and a != c
    for placed, given in zip(a.objects, s.objects):
        assert abs(placed.x - given.x) <= 0.03 and abs(placed.y - given.y) <= 0.03


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d.update(colour="red"), "unknown key 'colour'"),
    (lambda d: d["scene"]["objects"][0].update(kind="spoon"), "'spoon' is not one of"),
    (lambda d: d["scene"]["objects"][0].update(color="pink"), "'pink' is not one of"),
    (lambda d: d["scene"]["objects"][0].update(at=[0.9, 0.0]), "off the placement area"),
    (lambda d: d["scene"]["objects"][1].update(at=[0.55, 0.12]), "overlaps"),
    (lambda d: d["human"].update(pull_force="strong"), "expected a number"),
    (lambda d: d["expect"].update(outcome="success"), "'success' is not one of"),
    (lambda d: d.update(events=[{"at": 3, "teleport": True}]),
     "events[0]: unknown key 'teleport' (allowed: at, estop, human_to, say, audio)"),
    (lambda d: d.update(events=[{"at": 3}]), "events[0]: each event is {at: S, estop: true}"),
    (lambda d: d.update(events=[{"at": -1, "estop": True}]), "events[0].at: -1 is below"),
    (lambda d: d.update(dialogue=[{"shout": "hi"}]),
     "dialogue[0]: unknown key 'shout' (allowed: say, audio, silent)"),
    (lambda d: d.update(dialogue=[{"say": "hi", "silent": True}]), "dialogue[0]: each entry is"),
    (lambda d: d.update(dialogue=[{"audio": "missing.wav"}]),
     "dialogue[0].audio: no such file 'missing.wav'"),
    (lambda d: d.pop("human"), "human: missing"),
    (lambda d: d["human"].update(takes_object="yes"), "human.takes_object: expected true or false"),
    (lambda d: d["human"].update(position=[0.3]), "human.position: expected a list of 2 numbers"),
    (lambda d: d.update(seed=1.5), "seed: expected a whole number, got 1.5"),
    (lambda d: d["scene"]["objects"][0].update(yaw="0"), "scene.objects[0].yaw: expected a number"),
    (lambda d: d["scene"].update(jitter=0.1), "scene.jitter: 0.1 is above the maximum 0.05"),
    (lambda d: d.update(scene=[1]), "scene: expected a mapping with keys objects, jitter"),
])
def test_bad_scenarios_name_the_field(tmp_path, mutate, words):
    data = copy.deepcopy(BASE)
    mutate(data)
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert str(err.value).startswith(f"{path}: ") and words in str(err.value)
    assert "\n" not in str(err.value)


def test_a_null_takes_the_default(tmp_path):
    data = copy.deepcopy(BASE)
    data.update(events=None, expect=None)
    data["human"]["pull_force"] = None
    s = load_scenario(write(tmp_path, data))
    assert s.events == () and s.expect_outcome == "delivered" and s.human.pull_force_n == 12.0


def test_events_are_applied_in_time_order(tmp_path):
    data = copy.deepcopy(BASE)
    data["events"] = [{"at": 9, "estop": True}, {"at": 6, "human_to": [0.45, 0.7]}]
    s = load_scenario(write(tmp_path, data))
    assert s.events == ({"at": 6.0, "human_to": [0.45, 0.7]}, {"at": 9.0, "estop": True})


def test_invalid_yaml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_scenario(write(tmp_path, "name: [oops"))
    with pytest.raises(ConfigError, match="no such file"):
        scenario_files(tmp_path / "absent.yaml")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="no scenario files"):
        scenario_files(tmp_path / "empty")


def test_the_repo_keeps_an_exact_copy_of_the_acceptance_scenarios():
    from conftest import REPO

    for path in SCENARIOS:
        assert (REPO / "scenarios" / path.name).read_text() == path.read_text()
