"""The person seen by the camera (``human: {backend: camera}``, profile ``sim_seen``): where a
person stands, how tall they are and where their hand is, from person_cam's frames alone;
nobody in view is nobody (no stale position); a bad tracker config is one clear line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import SHARED

from app.scenario import load_scenario
from app.scripted import run_scenario
from hardware.config import ConfigError
from hardware.hal import build_hal
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.scene import DEMO_SCENE, SceneSpec
from hardware.profile import PROFILES_DIR, load_profile


def seen_hal(xy, height_m=1.75):
    scene = SceneSpec(objects=DEMO_SCENE.objects, human_xy=xy, human_height_m=height_m)
    hal = build_hal(load_profile("sim_seen"), scene=scene,
                    human=HumanConfig(position=xy, height_m=height_m))
    hal.connect()
    return hal


@pytest.mark.parametrize("xy, height_m", [((0.35, 0.75), 1.75), ((1.30, -0.30), 1.60),
                                          ((0.50, -0.95), 1.92)])
def test_a_person_standing_is_found_where_they_stand(xy, height_m):
    hal = seen_hal(xy, height_m)
    try:
        hal.advance(0.2)
        seen = hal.human.human_state()
        body, hand, *_ = hal.world.human_snapshot()
    finally:
        hal.disconnect()
    assert np.linalg.norm(seen.body_position[:2] - np.array(xy)) < 0.03
    assert abs(seen.height_m - height_m) < 0.02
    assert np.linalg.norm(seen.hand_position - hand) < 0.05  # the hand at rest, in front
    assert not seen.hand_closed  # not estimated: the tree does not read it


def test_a_person_who_leaves_the_view_is_unknown_not_where_they_were():
    hal = seen_hal((0.35, 0.75))
    try:
        hal.advance(0.1)
        before = hal.human.human_state()
        assert before.body_position is not None
        hal.world.walk_human_to((-2.5, 1.5))  # behind the camera
        hal.advance(3.5)
        gone = hal.human.human_state()
    finally:
        hal.disconnect()
    assert gone.stamp_s > before.stamp_s + 3.0  # a new frame, not the last one kept
    assert gone.body_position is None and gone.hand_position is None and gone.height_m is None


def test_the_camera_profile_validates_and_a_bad_tracker_config_is_one_line(tmp_path):
    human = load_profile("sim_seen").device_configs().human
    assert human.backend == "camera" and human.person_camera.name == "person_cam"
    data = yaml.safe_load((PROFILES_DIR / "sim_seen.yaml").read_text())
    data["devices"]["human"]["rate_hz"] = 0
    bad = tmp_path / "bad_rate.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="devices.human.rate_hz"):
        load_profile(str(bad))
    data["devices"]["human"]["rate_hz"] = 12
    data["devices"]["human"]["table_x_m"] = [1.0, 0.1]
    bad.write_text(yaml.safe_dump(data))
    result = subprocess.run([sys.executable, "-m", "app", "hw", "check", "--profile", str(bad)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "devices.human.table_x_m" in lines[0] and "low < high" in lines[0]


def test_an_acceptance_scenario_passes_on_sim_seen(tmp_path):
    """The person steps close while the object is carried: the tracked person, walking, gets
    it (the whole set: handover run --profile sim_seen --scenario scenarios/)."""
    scenario = load_scenario(SHARED / "scenarios" / "human_walks_close.yaml")
    summary = run_scenario(scenario, load_profile("sim_seen"), record_dir=tmp_path)
    assert summary["outcome"] == scenario.expect_outcome == "delivered", summary.get("reason")
    assert summary["passed"] and summary["release_latency_ms"] < 100
