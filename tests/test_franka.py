"""The franky drivers against franky-sim, and what a missing robot looks like."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, franka_sim_profile, lab_profile_on_loopback, wait_for

from hardware.config import ConfigError
from hardware.franka.devices import FrankaArm
from hardware.franka.sim import free_loopback_host
from hardware.interfaces import CommandRejected, ConnectionFailed, MotionStatus


def top_down(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def sim_processes(host: str) -> list[str]:
    """franky-sim processes serving ``host`` (other test runs may have their own)."""
    out = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True, check=True)
    return [ln for ln in out.stdout.splitlines()
            if "hardware.franka.sim_server" in ln and f'"{host}"' in ln]


def test_nothing_listening_is_refused_at_once():
    arm = FrankaArm(free_loopback_host(), timeout_s=0.3)
    t0 = time.monotonic()
    with pytest.raises(ConnectionFailed, match="refused"):
        arm.connect()
    assert time.monotonic() - t0 < 0.5 and not arm.is_connected


def test_a_peer_that_accepts_but_never_answers_fails_within_the_timeout():
    host = free_loopback_host()
    mute = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    mute.bind((host, 1337))
    mute.listen(1)
    try:
        arm = FrankaArm(host, timeout_s=0.3)
        t0 = time.monotonic()
        with pytest.raises(ConnectionFailed, match="no libfranka answer within 1 s"):
            arm.connect()
        assert time.monotonic() - t0 < 1.5
    finally:
        mute.close()


def test_lab_profile_fails_quickly_naming_each_absent_device(tmp_path):
    profile = lab_profile_on_loopback(tmp_path)
    data = yaml.safe_load(Path(profile).read_text())
    arm_host, netft = data["devices"]["arm"]["host"], data["devices"]["ft_sensor"]["address"]
    t0 = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "app", "hw", "check", "--profile", profile,
                             "--json"], capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    devices = report["devices"]
    assert not report["ok"]
    for name, address in (("arm", arm_host), ("gripper", arm_host), ("ft_sensor", netft)):
        assert not devices[name]["ok"] and address in devices[name]["error"], devices[name]
        assert devices[name]["error"].startswith(name)
    for name, serial in (("camera", "000000000001"), ("human", "000000000002")):
        assert not devices[name]["ok"] and devices[name]["error"].startswith(name)
        assert f"no RealSense camera with serial {serial}" in devices[name]["error"]
    assert time.monotonic() - t0 < 30
    assert not sim_processes(arm_host)


def test_the_lab_template_is_refused_until_filled_in(tmp_path):
    for argv in (["hw", "check", "--profile", "lab_franka_netft"],
                 ["run", "--profile", "lab_franka_netft", "--scenario",
                  "scenarios/delivered_red_cup.yaml", "--record-dir", str(tmp_path)]):
        result = subprocess.run([sys.executable, "-m", "app", *argv], capture_output=True,
                                text=True, timeout=60, check=False, cwd=REPO)
        assert result.returncode == 2, result.stdout + result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
        assert "lab_franka_netft.yaml is a template: copy it" in lines[0]
        assert "set devices.arm.host to your FR3's FCI address" in lines[0]
        assert "devices.ft_sensor.address to your Net F/T's address" in lines[0]


def test_profiles_lists_the_lab_template_as_a_template():
    result = subprocess.run([sys.executable, "-m", "app", "profiles", "--json"],
                            capture_output=True, text=True, timeout=60, check=True)
    rows = {r["profile"]: r for r in map(json.loads, result.stdout.splitlines())}
    lab = rows["lab_franka_netft"]
    assert lab["valid"] and lab["template"]
    assert lab["to_fill_in"] == ["devices.arm.host", "devices.ft_sensor.address",
                                 "devices.camera.serial", "devices.human.person_camera.serial"]
    assert not rows["sim"]["template"] and not rows["franka_sim"]["template"]
    text = subprocess.run([sys.executable, "-m", "app", "profiles"], capture_output=True,
                          text=True, timeout=60, check=True).stdout
    assert any(line.startswith("template lab_franka_netft:") for line in text.splitlines())


@pytest.mark.franky_sim
def test_franka_sim_profile_hw_check_reads_arm_hand_and_netft(tmp_path):
    from app.commands.hw import check_devices
    from hardware.hal import build_hal
    from hardware.profile import load_profile

    hal = build_hal(load_profile(franka_sim_profile(tmp_path)))
    report = check_devices(hal)
    # connecting franky left this thread ordinary (libfranka had raised it to SCHED_FIFO 99)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    hal.disconnect()
    assert report["arm"]["ok"] and report["gripper"]["ok"] and report["ft_sensor"]["ok"], report
    assert report["arm"]["readings"]["joint_positions_rad"][3] == pytest.approx(-2.3562, abs=1e-3)
    assert report["gripper"]["readings"]["width_m"] == pytest.approx(0.08, abs=0.002)
    # the hand hangs below the sensor: about its 0.73 kg weight, through RDT
    assert np.linalg.norm(report["ft_sensor"]["readings"]["force_n"]) == pytest.approx(7.4, abs=0.5)
    assert not hal.arm.simulator.running and not sim_processes(hal.arm.host)


@pytest.mark.franky_sim
def test_a_paused_motion_waits_and_resumes(make_hal):
    hal = make_hal("franka")
    arm = hal.arm
    arm.move_to_pose(top_down(0.55, 0.15, 0.25), 0.4)
    time.sleep(0.3)
    arm.set_speed_limit(0.0)
    # the command brakes at once; franky-sim's arm follows it with its tracking lag, and
    # its 1 kHz loop runs slower than wall time on a loaded machine: hence the long waits
    assert wait_for(lambda: arm.commanded_tcp_speed() < 0.001, 1.0)
    assert wait_for(lambda: arm.ee_speed() < 0.003, 4.0)
    held = arm.ee_pose()[:3, 3]
    time.sleep(0.3)
    assert arm.motion_progress().status == MotionStatus.RUNNING
    assert np.linalg.norm(arm.ee_pose()[:3, 3] - held) < 0.003
    arm.set_speed_limit(0.5)
    assert wait_for(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 15.0)
    progress = arm.motion_progress()
    assert progress.status == MotionStatus.REACHED, progress.message


@pytest.mark.franky_sim
def test_cartesian_impedance_and_the_external_wrench(make_hal):
    hal = make_hal("franka")
    arm = hal.arm
    assert arm.controller == "cartesian_impedance"
    arm.set_stiffness(800.0, 60.0)  # idle: applied at once
    arm.move_to_pose(top_down(0.5, 0.0, 0.3), 0.3)
    arm.set_stiffness(400.0, 40.0)  # moving: libfranka takes it once the motion ends
    assert wait_for(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 8.0)
    assert wait_for(lambda: not arm._stiffness_pending, 1.0)
    with pytest.raises(CommandRejected, match="10..3000"):
        arm.set_stiffness(5000.0, 60.0)
    w = arm.external_wrench()
    assert w.frame == "base" and w.force.shape == (3,) and np.all(np.isfinite(w.force))
    assert arm.read()["controller"] == "cartesian_impedance"


def test_franka_profile_fields_are_checked(tmp_path):
    import yaml

    from hardware.profile import load_profile

    data = yaml.safe_load(Path(franka_sim_profile(tmp_path)).read_text())
    for change, words in (({"host": "fr3.lab.invalid"}, "must be a loopback address"),
                          ({"stiffness_n_per_m": 4000}, "Cartesian impedance range"),
                          ({"controller": "torque"}, "not one of cartesian_impedance")):
        bad = json.loads(json.dumps(data))
        bad["devices"]["arm"].update(change)
        path = tmp_path / "bad.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(ConfigError, match=words) as err:
            load_profile(str(path))
        assert str(err.value).startswith(f"{path}: devices.arm")


def freeze(pid: int, seconds: float) -> None:
    """Stop process ``pid`` for ``seconds`` (SIGSTOP, then SIGCONT from a child shell)."""
    subprocess.Popen(["sh", "-c", f"kill -STOP {pid}; sleep {seconds}; kill -CONT {pid}"])


@pytest.mark.franky_sim
def test_a_control_loop_that_misses_its_deadlines_stops_the_arm_like_an_fr3(make_hal):
    """Our process (franky's 1 kHz loop) stalls 100 ms mid-motion: franky-sim aborts the
    motion with libfranka's communication_constraints_violation, as an FR3 does after 20
    missed cycles, instead of jumping to the late command (issue 20: a yanked hand); the next
    motion runs. A stalled simulator only pauses sim time: the motion goes on."""
    import os

    hal = make_hal("franka")
    arm = hal.arm
    arm.move_to_pose(top_down(0.45, 0.30, 0.30), 0.5)
    assert wait_for(lambda: arm.ee_speed() > 0.1, 3.0)
    freeze(os.getpid(), 0.1)
    time.sleep(0.05)  # the stop lands while we sleep
    assert wait_for(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 5.0)
    progress = arm.motion_progress()
    assert progress.status == MotionStatus.FAILED
    assert "missed its 1 ms deadlines (communication_constraints_violation)" in progress.message
    assert wait_for(lambda: arm.ee_speed() < 0.01, 2.0)  # held where it stopped
    np.testing.assert_array_less(np.abs(hal.ft_sensor.wrench().force), 10.0)  # not yanked
    arm.move_to_pose(top_down(0.55, -0.10, 0.30), 0.5)
    assert wait_for(lambda: arm.ee_speed() > 0.05, 3.0)
    freeze(arm.simulator.pid, 0.1)
    assert wait_for(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 10.0)
    assert arm.motion_progress().status == MotionStatus.REACHED, arm.motion_progress().message
