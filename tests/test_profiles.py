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


def lab(**arm) -> dict:
    """The lab template filled in with loopback addresses, the arm's fields changed."""
    data = yaml.safe_load((PROFILES_DIR / "lab_franka_netft.yaml").read_text())
    data["devices"]["arm"].update({"host": "127.0.0.2", **arm})
    data["devices"]["ft_sensor"]["address"] = "127.0.0.3"
    return data


@pytest.mark.parametrize("data, message", [
    (variant(devices__camera__zoom=3),
     "devices.camera: unknown key 'zoom' (allowed: backend, name, width, height)"),
    (variant(devices__arm__backend="x"),
     "devices.arm: unknown backend 'x' (allowed: mujoco, franka)"),
    (variant(devices__arm={"stiffness_n_per_m": 100}),
     "devices.arm: expected a mapping with a backend (one of mujoco, franka)"),
    (variant(devices__arm="mujoco"),
     "devices.arm: expected a mapping with a backend (one of mujoco, franka)"),
    (lab(stiffness_n_per_m=4000), "devices.arm.stiffness_n_per_m: 4000 is above the maximum "
                                  "3000 (the FR3's Cartesian impedance range)"),
    (lab(stiffness_n_per_m="2000"), "devices.arm.stiffness_n_per_m: expected a number, got "
                                    "text '2000'"),
    (lab(realtime="yes"), "devices.arm.realtime: expected true or false, got 'yes'"),
    (lab(controller="torque"), "devices.arm.controller: 'torque' is not one of "
                               "cartesian_impedance, joint_impedance"),
    (lab(host="my robot"), "devices.arm.host: expected an IP address or host name"),
    (lab(simulator="franky_sim", host="fr3.lab.invalid"),
     "devices.arm: with simulator: franky_sim the host must be a loopback address"),
    (variant(devices__camera__width=640.5), "devices.camera.width: expected a whole number"),
    (variant(devices__wrist_camera__name="table_cam"),
     "devices.wrist_camera.name: 'table_cam' is not one of wrist_cam"),
    (variant(devices__gripper={"backend": "franka"}),
     "devices.gripper: the franka gripper needs the franka arm"),
    ({**lab(), "devices": {**lab()["devices"], "gripper": {"backend": "mujoco"}}},
     "devices.gripper: with the franka arm use the franka gripper and a netft sensor"),
    (variant(safety__reduced_tcp_speed_mps=0.2, safety__max_tcp_speed_mps=0.1),
     "safety.reduced_tcp_speed_mps: above max_tcp_speed_mps"),
    (variant(world__timestep_s=0.01), "world.timestep_s: 0.01 is above the maximum 0.002 (the "
                                      "arm controller runs at 1 kHz)"),
    (variant(devices__speech_in={"engine": "alexa"}),
     "devices.speech_in.engine: 'alexa' is not one of pocketsphinx, whisper, cascade, online"),
    (variant(devices__speech_in={"backend": "wav", "filez": []}),
     "devices.speech_in: unknown key 'filez' (allowed: backend, engine, "),
    (variant(devices__speech_out={"backend": "pyttsx3", "rate_wpm": 1000}),
     "devices.speech_out.rate_wpm: 1000 is above the maximum 450"),
    (variant(name="  "), "name: expected text, got text '  '"),
])
def test_each_problem_is_one_line_naming_the_field_and_what_is_allowed(tmp_path, data,
                                                                       message):
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert str(err.value).startswith(f"{path}: {message}")
    assert "\n" not in str(err.value)


def test_defaults_are_filled_in_and_speech_defaults_to_text_and_console(tmp_path):
    data = variant(devices__speech_in={}, devices__speech_out={"stream": "none"},
                   devices__camera={"backend": "mujoco"})
    del data["world"]
    profile = load_profile(str(write(tmp_path, data)))
    assert profile.devices["camera"] == {"backend": "mujoco", "name": "table_cam",
                                         "width": 640, "height": 480}
    assert profile.devices["speech_in"]["backend"] == "text"
    assert profile.devices["speech_out"] == {"backend": "console", "stream": "none",
                                             "sim_clock": False}
    assert profile.world == {"timestep_s": 0.001, "depth_noise_m": 0.0005}


def test_the_devices_round_trip_through_their_configs():
    for path in list_profiles():
        profile = load_profile(str(path))
        configs = profile.device_configs().configs()
        assert {name: c.model_dump() for name, c in configs.items()} == profile.devices
        assert all(c.kind == name for name, c in configs.items())


def test_every_registered_backend_is_a_profile_device_with_a_maker():
    from hardware.devices_config import REGISTRY, DeviceConfig, Devices

    assert set(REGISTRY) == set(Devices.model_fields)
    for kind, backends in REGISTRY.items():
        for backend, cls in backends.items():
            assert cls.kind == kind and cls.make is not DeviceConfig.make, (kind, backend)


def test_build_hal_checks_devices_changed_after_loading():
    import dataclasses

    from hardware.hal import build_hal

    profile = load_profile("sim")
    devices = {**profile.devices, "camera": {**profile.devices["camera"], "width": 10}}
    with pytest.raises(ConfigError, match=r"sim.yaml: devices.camera.width: 10 is below"):
        build_hal(dataclasses.replace(profile, devices=devices))


def test_a_template_validates_and_build_hal_refuses_it():
    from hardware.hal import build_hal

    profile = load_profile("lab_franka_netft")
    assert profile.placeholders == (
        ("devices.arm.host", "your FR3's FCI address"),
        ("devices.ft_sensor.address", "your Net F/T's address"),
        ("devices.camera.serial", "your table camera's serial number"),
        ("devices.human.person_camera.serial", "your person camera's serial number"))
    with pytest.raises(ConfigError, match="is a template: copy it"):
        build_hal(profile)
