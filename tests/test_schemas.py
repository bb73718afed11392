"""The JSON Schemas in schemas/ are what the models generate, and the shipped files pass."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml
from conftest import REPO

from app.scenario import ScenarioFile
from app.schemas import KINDS, json_schema, schema_path, schema_text
from hardware.profile import ProfileFile, list_profiles


@pytest.mark.parametrize("kind", KINDS)
def test_the_committed_schema_is_what_the_models_generate(kind):
    assert schema_path(kind).read_text() == schema_text(kind), (
        f"{schema_path(kind)} is out of date: run python -m app.schemas")
    schema = json.loads(schema_path(kind).read_text())
    assert schema["$schema"].endswith("2020-12/schema") and schema["additionalProperties"] is False


@pytest.mark.parametrize("path", list_profiles(), ids=lambda p: p.stem)
def test_every_shipped_profile_round_trips_through_the_model(path):
    model = ProfileFile.model_validate(yaml.safe_load(path.read_text()))
    assert ProfileFile.model_validate(model.model_dump()) == model


@pytest.mark.parametrize("path", sorted((REPO / "scenarios").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_scenario_round_trips_through_the_model(path):
    context = {"folder": path.parent}
    model = ScenarioFile.model_validate(yaml.safe_load(path.read_text()), context=context)
    assert ScenarioFile.model_validate(model.model_dump(), context=context) == model


def test_the_schema_names_every_device_backend():
    devices = json_schema("profile")["$defs"]["Devices"]["properties"]
    assert set(devices) >= {"arm", "gripper", "ft_sensor", "camera", "human", "speech_in"}
    text = json.dumps(json_schema("profile"))
    for backend in ("mujoco", "franka", "netft", "text", "wav", "microphone", "pyttsx3"):
        assert f'"const": "{backend}"' in text


def test_handover_profiles_schema_prints_it():
    for args, kind in ((["--schema"], "profile"), (["--schema", "scenario"], "scenario")):
        result = subprocess.run([sys.executable, "-m", "app", "profiles", *args],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and result.stdout == schema_text(kind), result.stderr
