"""Profiles are validated before anything connects: one clear message, exit status 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from hardware.config import ConfigError
from hardware.profile import PROFILES_DIR, list_profiles, load_profile

SIM = yaml.safe_load((PROFILES_DIR / "sim.yaml").read_text())


def write(tmp_path: Path, data, name="broken.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def variant(**changes):
    """sim.yaml with dotted-path changes; a value of ... deletes the key."""
    import copy

    data = copy.deepcopy(SIM)
    for dotted, value in changes.items():
        *parents, last = dotted.split("__")
        node = data
        for key in parents:
            node = node[key]
        if value is ...:
            del node[last]
        else:
            node[last] = value
    return data


def handover(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                          timeout=120)


def test_every_shipped_profile_validates():
    assert list_profiles(), "profiles/ is empty"
    for path in list_profiles():
        assert load_profile(str(path)).name == path.stem


@pytest.mark.parametrize("changes, field, words", [
    ({"devices__arm__backend": "warp_drive"}, "devices.arm", "unknown backend 'warp_drive'"),
    ({"safety__max_contact_force_n": ...}, "safety.max_contact_force_n", "missing"),
    ({"devices__camera__zoom": 3}, "devices.camera", "unknown key 'zoom'"),
    ({"safety__max_tcp_speed_mps": "fast"}, "safety.max_tcp_speed_mps", "expected a number"),
    ({"safety__max_contact_force_n": 150}, "safety.max_contact_force_n", "140"),
    ({"devices__camera__width": 0}, "devices.camera.width", "below the minimum"),
    ({"safety__zones_m__personal": 0.3}, "safety.zones_m", "intimate < personal"),
    ({"devices__gripper": ...}, "devices.gripper", "missing"),
    ({"colour": "red"}, "top level", "unknown key 'colour'"),
])
def test_bad_profile_gets_one_message_naming_file_and_field(tmp_path, changes, field, words):
    path = write(tmp_path, variant(**changes))
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    message = str(err.value)
    assert str(path) in message and field in message and words in message


def test_above_iso_limit_is_refused_on_the_command_line_with_exit_2(tmp_path):
    path = write(tmp_path, variant(safety__max_contact_force_n=150))
    result = handover("hw", "check", "--profile", str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "max_contact_force_n" in lines[0] and "140" in lines[0]
    assert result.stdout == ""  # nothing connected, nothing reported


@pytest.mark.parametrize("content, words", [
    ("name: [unclosed", "invalid YAML"),
    ("", "expected a mapping"),
    ("- just\n- a list\n", "expected a mapping"),
])
def test_unreadable_profiles_exit_2(tmp_path, content, words):
    path = write(tmp_path, content)
    result = handover("hw", "check", "--profile", str(path))
    assert result.returncode == 2 and words in result.stderr and "Traceback" not in result.stderr


def test_unknown_profile_name_lists_the_known_ones():
    result = handover("hw", "check", "--profile", "moon_base")
    assert result.returncode == 2
    assert "unknown profile 'moon_base'" in result.stderr and "sim" in result.stderr


def test_missing_profile_file(tmp_path):
    result = handover("hw", "check", "--profile", str(tmp_path / "nope.yaml"))
    assert result.returncode == 2 and "no such file" in result.stderr


def test_profiles_command_marks_each_profile(tmp_path):
    result = handover("profiles")
    assert result.returncode == 0
    assert any(line.startswith("ok") and " sim (default)" in line
               for line in result.stdout.splitlines())
