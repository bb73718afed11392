"""``handover calibrate camera``: the table camera found from a few poses of the board on the
simulated hand, written to the file the camera's ``calibration:`` names (and loadable), a
board that nobody sees refused in one line, bad arguments refused before the arm moves, and
the board only in a calibration's world. (The 15-pose goal run is in the report: ``handover
calibrate camera --poses 15 --json``.)"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import yaml
from conftest import REPO

import app.cli
import app.commands.calibrate as command
from app.camera_calibration import (
    PoseSample,
    calibration_scene,
    inverse,
    pose_difference,
    refine,
    rigid,
    solve,
)
from hardware.camera_calibration import BOARDS, load
from hardware.hal import build_hal
from hardware.mujoco.scene import DEMO_SCENE, world_mjcf
from hardware.profile import load_profile

SIM = REPO / "profiles" / "sim.yaml"


def sim_profile(tmp_path, devices: dict | None = None) -> str:
    """A copy of the sim profile with ``devices`` replaced."""
    data = yaml.safe_load(SIM.read_text())
    data["devices"].update(devices or {})
    path = tmp_path / "sim_calibrated.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_four_poses_find_the_table_camera_and_the_profile_then_knows_where_it_is(
        tmp_path, capsys):
    """On a RealSense (the twin: librealsense fed with the simulated camera's frames) whose
    calibration file is not there yet; afterwards its pose comes from that file."""
    target = tmp_path / "table_cam.json"
    profile = sim_profile(tmp_path, {"camera": {"backend": "realsense", "simulator": "mujoco",
                                                "calibration": str(target)}})
    before = (tmp_path / "sim_calibrated.yaml").read_text()
    status = app.cli.main(["calibrate", "camera", "--profile", profile, "--poses", "4",
                           "--seed", "0", "--json"])
    out = capsys.readouterr()
    assert status == 0, out.err
    result = json.loads(out.out)  # stdout: the one JSON object; progress went to stderr
    assert "pose 1/4: board seen, " in out.err and "pose 4/4: " in out.err
    assert result["poses_used"] == 4 and result["out"] == str(target)
    # what the user is promised with 15 poses already holds with 4 here
    assert result["truth_translation_error_mm"] < 3.0
    assert result["truth_rotation_error_deg"] < 0.3
    assert result["reprojection_rms_px"] < 0.5
    assert (tmp_path / "sim_calibrated.yaml").read_text() == before  # never into the profile
    calibration = load(target)
    assert calibration.mount == "eye_to_hand" and calibration.poses_used == 4
    hal = build_hal(load_profile(profile))
    hal.connect()
    try:
        assert hal.camera.pose_from == "calibration"
        mm, deg = pose_difference(hal.camera.pose(), hal.world.camera_pose_cv("table_cam"))
    finally:
        hal.disconnect()
    assert mm < 3.0 and deg < 0.3


def test_a_board_nobody_sees_is_refused_in_one_line_and_nothing_is_written(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(command, "calibration_scene",
                        lambda camera: dataclasses.replace(DEMO_SCENE, objects=()))  # no board
    target = tmp_path / "cal.json"
    status = app.cli.main(["calibrate", "camera", "--poses", "4", "--out", str(target)])
    out = capsys.readouterr()
    assert status == 1
    assert out.err == ("handover calibrate camera: the board was seen in 0 of 4 poses; at least "
                       "4 are needed (is the board on the hand and in the camera's view?)\n")
    assert "pose 4/4: board not seen (0 corners, 8 needed)" in out.out.splitlines()
    assert not target.exists()


@pytest.mark.parametrize("args, message", [
    (["--poses", "3", "--out", "x.json"], "argument --poses: at least 4 poses are needed, got 3"),
    (["--camera", "eye"], "argument --camera: invalid choice: 'eye'"),
    (["--out", "/nowhere/cal.json"], "/nowhere/cal.json: directory /nowhere does not exist"),
    ([], "devices.camera names no calibration file: give --out FILE (a mujoco camera has no "
         "calibration: field)"),
    (["--real-arm", "--out", "x.json"],
     "camera is a MuJoCo stand-in, which does not see the real arm"),
    (["--profile", "lab_franka_netft"], "lab_franka_netft.yaml is a template: copy it"),
])
def test_bad_arguments_are_one_line_and_exit_2(args, message, tmp_path, capsys):
    if args[:1] == ["--real-arm"]:  # a real FR3 (never contacted: refused before connecting)
        real = {"arm": {"backend": "franka", "host": "127.0.0.2"},
                "gripper": {"backend": "franka"},
                "ft_sensor": {"backend": "netft", "address": "127.0.0.3",
                              "counts_per_force": 1e6, "counts_per_torque": 1e6}}
        args = ["--profile", sim_profile(tmp_path, real), *args[1:]]
    status = app.cli.main(["calibrate", "camera", *args])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("handover calibrate camera: ")
    assert message in err


def test_the_board_is_in_the_world_only_when_calibrating():
    plain = world_mjcf(DEMO_SCENE)
    assert "calibration_board" not in plain and "charuco" not in plain
    assert world_mjcf(dataclasses.replace(DEMO_SCENE, board=None)) == plain
    for camera in ("camera", "wrist_camera"):
        assert world_mjcf(calibration_scene(camera)).count('name="calibration_board"') == 1
    hal = build_hal(load_profile("sim"), scene=calibration_scene("camera"))
    try:
        model = hal.world.model
        geom = model.geom("calibration_board")
        assert model.body(geom.bodyid[0]).name == "hand"
        assert geom.contype[0] == 0 and geom.conaffinity[0] == 0  # nothing touches it
        assert np.allclose(2 * geom.size[:2], BOARDS["hand"].size_m)
    finally:
        hal.disconnect()


def test_eye_in_hand_solver_finds_the_camera_on_the_hand():
    """The wrist camera's solve (cv2.calibrateHandEye, then the refinement) on exact views of
    the table's board from known TCP poses: the camera's place on the hand comes back. (The
    simulated wrist camera looks back at the flange, so it cannot see the board itself.)"""
    rng = np.random.default_rng(3)
    board = BOARDS["table"].board()
    points = np.asarray(board.getChessboardCorners(), dtype=float)
    k = np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]])
    tcp_t_cam = rigid(_rot([0.1, -0.05, 1.6]), [0.05, 0.01, -0.08])
    base_t_board = rigid(np.diag([1.0, -1.0, -1.0]), [0.32, 0.14, 0.0])
    samples = []
    for i in range(6):
        tcp = rigid(_rot(rng.normal(0, 0.25, 3)) @ np.diag([1.0, -1.0, -1.0]),
                    [0.45 + rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.45])
        cam_t_board = inverse(tcp @ tcp_t_cam) @ base_t_board
        cam = points @ cam_t_board[:3, :3].T + cam_t_board[:3, 3]
        uv = cam @ k.T
        corners = uv[:, :2] / uv[:, 2:] + rng.normal(0, 0.1, (len(points), 2))
        samples.append(PoseSample(i, tcp, corners, np.arange(len(points)), cam_t_board))
    left, right = solve("eye_in_hand", samples)
    left, right, rms = refine("eye_in_hand", samples, points, k, left, right)
    mm, deg = pose_difference(inverse(left), tcp_t_cam)
    assert mm < 1.0 and deg < 0.1 and rms < 0.2


def _rot(v) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(v, dtype=float).reshape(3, 1))[0]
