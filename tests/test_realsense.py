"""The RealSense driver, through librealsense itself: its twin is a ``software_device`` fed
with MuJoCo renders, streamed through a real syncer, align and recorder. The HAL camera
contract (the checks test_hal_conformance makes of the MuJoCo camera), the device's
intrinsics, depth scale, modes, serial number and emitter, a cable pulled and plugged back,
a session recorded and played back, ``handover record camera`` on bad input; and the UVC
camera (OpenCV) on a video file."""

from __future__ import annotations

import time

import numpy as np
import pytest
import yaml
from test_hal_conformance import assert_depth_matches_the_table

from hardware.config import ConfigError, validate
from hardware.devices_config import BuildContext, Devices
from hardware.interfaces import ConnectionFailed, DeviceFault, DeviceNotConnected
from hardware.mujoco.scene import ObjectPlacement
from hardware.profile import PROFILES_DIR

BOX = ObjectPlacement("box", "green", 0.55, -0.05, 0.6)


def profile_with(directory, camera: dict, name: str = "rs_sim") -> str:
    """profiles/sim.yaml with its table camera replaced by ``camera``."""
    data = yaml.safe_load((PROFILES_DIR / "sim.yaml").read_text())
    data["devices"]["camera"] = camera
    path = directory / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def make_camera(hal, kind: str = "camera", **fields):
    """A camera of the given config fields, made the way build_hal makes one."""
    devices = {"arm": {"backend": "mujoco"}, "gripper": {"backend": "mujoco"},
               "ft_sensor": {"backend": "mujoco"}, "human": {"backend": "mujoco"},
               "camera": {"backend": "mujoco"}, kind: fields}
    config = getattr(validate(Devices, devices, None), kind)
    ctx = BuildContext(world=hal.world, clock=hal.now, built={"arm": hal.arm})
    return config.make(ctx)


@pytest.fixture(scope="module")
def hal(tmp_path_factory):
    """The sim profile with its table camera a RealSense twin (640x480 at 30 Hz)."""
    from hardware.hal import build_hal
    from hardware.mujoco.scene import SceneSpec
    from hardware.profile import load_profile

    path = profile_with(tmp_path_factory.mktemp("profiles"),
                        {"backend": "realsense", "simulator": "mujoco", "timeout_s": 0.5})
    hal = build_hal(load_profile(path), scene=SceneSpec(objects=(BOX,)))
    hal.connect()
    yield hal
    hal.disconnect()


@pytest.fixture
def camera(hal):
    yield hal.camera
    hal.world.clear_faults()
    if not hal.camera.source.twin.plugged:
        hal.camera.source.twin.replug()
    if not hal.camera.is_connected:
        hal.camera.connect()


# ---------------------------------------------------------------- the HAL contract


def test_depth_aligned_to_colour_matches_the_table_within_5_mm(hal, camera):
    frame = camera.capture()
    assert_depth_matches_the_table(frame, BOX)
    k = frame.intrinsics
    # what the twin streams is what the world's camera sees, pixel for pixel
    rgb, _ = hal.world.render("table_cam", k.width, k.height)
    assert np.array_equal(frame.rgb, rgb)
    assert np.allclose(frame.camera_pose, hal.world.camera_pose_cv("table_cam"))


def test_intrinsics_and_depth_scale_come_from_the_device(hal, camera):
    import pyrealsense2 as rs

    k = camera.intrinsics()
    assert (k.width, k.height) == (640, 480) and k.fx == pytest.approx(k.fy)
    assert (k.cx, k.cy) == (319.5, 239.5)
    assert camera.depth_scale() == pytest.approx(0.001)  # a D400's default depth unit
    device = camera.source.twin.device
    colour = device.query_sensors()[1].get_active_streams()[0].as_video_stream_profile()
    assert colour.get_intrinsics().fx == pytest.approx(k.fx)
    assert colour.format() == rs.format.rgb8 and colour.fps() == 30
    assert camera.read()["pose"] == "simulated world"


def test_frames_are_stamped_on_the_hal_clock(hal, camera):
    hal.advance(0.3)
    now = hal.now()
    stamp = camera.capture().stamp_s
    assert now - 0.1 <= stamp <= hal.now() + 0.01


def test_a_camera_that_stops_answering_raises_device_fault_in_bounded_time(hal, camera):
    camera.capture()
    hal.world.inject_fault("camera", "silent")  # the twin sends no more frames
    t0 = time.monotonic()
    with pytest.raises(DeviceFault, match="no answer"):
        camera.capture()
    assert time.monotonic() - t0 < camera.timeout_s + 0.5
    hal.world.inject_fault("camera", "reported an error")
    with pytest.raises(DeviceFault, match="reported an error"):
        camera.capture()
    hal.world.clear_faults()
    assert camera.capture().depth.max() > 0  # and it streams again


def test_calls_on_a_disconnected_camera_raise_device_not_connected(camera):
    camera.disconnect()
    assert not camera.is_connected
    for call in (camera.capture, camera.intrinsics, camera.pose):
        with pytest.raises(DeviceNotConnected):
            call()
    with camera as c:  # a context manager connects again
        assert c.is_connected and c.capture().rgb.any()


def test_a_camera_unplugged_faults_and_the_next_capture_after_replugging_recovers(camera):
    twin = camera.source.twin
    camera.capture()
    twin.unplug()
    t0 = time.monotonic()
    with pytest.raises(DeviceFault, match="no answer"):  # streaming stops: a timeout
        camera.capture()
    assert time.monotonic() - t0 < camera.timeout_s + 0.5
    with pytest.raises(DeviceFault, match="no RealSense camera found"):  # gone from the bus
        camera.capture()
    twin.replug()  # a new device enumerates, as after a real replug
    frame = camera.capture()
    assert frame.depth.max() > 0 and camera.is_connected


# ---------------------------------------------------------------- the device's settings


def test_a_serial_that_is_not_plugged_in_fails_to_connect_naming_what_is(hal):
    cam = make_camera(hal, backend="realsense", simulator="mujoco", serial="211122061234")
    with pytest.raises(ConnectionFailed, match="no RealSense camera with serial 211122061234 "
                                               r"\(found: sim-camera\)"):
        cam.connect()
    ok = make_camera(hal, backend="realsense", simulator="mujoco", serial="sim-camera")
    with ok:
        assert ok.capture().rgb.any()


def test_resolution_rate_and_emitter_are_set_on_the_device(hal):
    cam = make_camera(hal, backend="realsense", simulator="mujoco", width=424, height=240,
                      fps=15, depth_width=640, depth_height=480, emitter=False)
    with cam:
        frame = cam.capture()  # depth 640x480 aligned onto colour 424x240
        assert frame.rgb.shape == (240, 424, 3) and frame.depth.shape == (240, 424)
        # the same vertical field of view: the 4:3 depth image covers the middle 3/4 of the
        # 16:9 colour one, as a D435's narrower depth does
        valid = frame.depth > 0
        assert valid[:, 60:-60].mean() > 0.95 and valid[:, :45].mean() < 0.05
        assert cam.emitter_enabled() is False
        depth = cam.source.twin.depth_sensor.get_active_streams()[0].as_video_stream_profile()
        assert (depth.width(), depth.height(), depth.fps()) == (640, 480, 15)
    odd = make_camera(hal, backend="realsense", simulator="mujoco", width=500, height=400)
    with pytest.raises(ConnectionFailed, match=r"no depth 500x400 at 30 Hz \(it offers "
                                               r"320x240@15, 320x240@30, 424x240@15"):
        odd.connect()


def test_an_eye_in_hand_calibration_puts_the_camera_on_the_moving_hand(hal, tmp_path):
    from hardware.camera_calibration import CameraCalibration, save

    transform = np.eye(4)
    transform[:3, 3] = (0.05, 0.0, 0.02)
    path = save(CameraCalibration("wrist_camera", "eye_in_hand", transform), tmp_path / "c.json")
    cam = make_camera(hal, "wrist_camera", backend="realsense", simulator="mujoco",
                      width=320, height=240, calibration=str(path))
    with cam:
        assert np.allclose(cam.pose(), hal.arm.ee_pose() @ transform)
        assert np.allclose(cam.capture().camera_pose, hal.arm.ee_pose() @ transform)
    with pytest.raises(ConfigError, match="calibrates the wrist_camera, not the camera"):
        make_camera(hal, backend="realsense", simulator="mujoco", calibration=str(path))


def test_a_lab_camera_that_is_not_there_fails_to_connect_in_one_clear_line(hal):
    cam = make_camera(hal, backend="realsense")  # USB: nothing plugged in on this machine
    with pytest.raises(ConnectionFailed, match="no RealSense camera found"):
        cam.connect()


# ---------------------------------------------------------------- recorded sessions


def test_a_recorded_session_plays_back_frame_for_frame_and_again(hal, tmp_path):
    cam = make_camera(hal, backend="realsense", simulator="mujoco", width=320, height=240)
    cam.record_to = tmp_path / "session.db3"
    recorded = []
    with cam:
        for _ in range(6):
            recorded.append(cam.capture())
            hal.advance(1 / 30)
    assert (tmp_path / "session.db3").stat().st_size > 100_000

    def play(n):
        player = make_camera(hal, backend="realsense", playback=str(tmp_path / "session.db3"))
        with player:
            frames = [player.capture_unposed() for _ in range(n)]
            with pytest.raises(DeviceFault, match="no calibration"):
                player.pose()  # a recording alone does not know where the camera was
        return frames

    played = play(8)  # six frames, then from the start again
    for live, back in zip(recorded, played):
        assert np.array_equal(live.depth, back.depth) and np.array_equal(live.rgb, back.rgb)
    assert back.intrinsics == live.intrinsics and np.isnan(back.camera_pose).all()
    assert np.array_equal(played[6].depth, played[0].depth)  # at its end: from the start
    again = play(3)
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(again, played))


def test_record_camera_writes_a_session_and_says_how_it_went(tmp_path, capsys, hal):
    from app.cli import main

    profile = profile_with(tmp_path, {"backend": "realsense", "simulator": "mujoco",
                                      "width": 320, "height": 240})
    out = tmp_path / "s.db3"
    assert main(["record", "camera", "--profile", profile, "--seconds", "1",
                 "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith(f"recorded 30 frames (1 s) of RealSense sim-camera "
                                   f"(MuJoCo twin) to {out}")
    assert "recording RealSense sim-camera (MuJoCo twin): 1/1 s, 30 frames" in captured.err
    played = make_camera(hal, backend="realsense", playback=str(out))
    with played:
        assert played.capture().rgb.shape == (240, 320, 3)


@pytest.mark.parametrize("args, line", [
    (["--seconds", "0", "--out", "{d}/a.db3"], "--seconds must be above 0 and at most 3600, "
                                               "got 0"),
    (["--seconds", "2", "--out", "{d}/a.bag"], "--out {d}/a.bag: librealsense 2.59 records "
                                               "ROS 2 bags: name it a.db3"),
    (["--seconds", "2", "--out", "{d}/none/a.db3"], "--out {d}/none/a.db3: no folder {d}/none"),
    (["--seconds", "2", "--out", "{d}/old.db3"], "--out {d}/old.db3: already exists"),
    (["--profile", "sim", "--seconds", "2", "--out", "{d}/a.db3"],
     "devices.camera has backend mujoco; record camera records a realsense camera"),
    (["--camera", "eye", "--seconds", "2", "--out", "{d}/a.db3"], "argument --camera: invalid "
                                                                  "choice: 'eye'"),
])
def test_record_camera_refuses_bad_input_in_one_line(tmp_path, capsys, args, line):
    from app.cli import main

    (tmp_path / "old.db3").write_bytes(b"")
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    assert main(["record", "camera", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("handover record camera: ") and err.count("\n") == 1
    assert line.replace("{d}", str(tmp_path)) in err


def test_a_missing_or_corrupt_recording_is_one_clear_line(tmp_path, hal, capsys):
    from app.cli import main

    profile = profile_with(tmp_path, {"backend": "realsense", "playback": str(tmp_path / "x.db3")})
    assert main(["hw", "check", "--profile", profile]) == 2
    err = capsys.readouterr().err
    assert err == (f"handover: {profile}: devices.camera.playback: no such recording "
                   f"{tmp_path / 'x.db3'} (make one with 'handover record camera')\n")
    (tmp_path / "x.db3").write_bytes(b"not a bag" * 100)
    with pytest.raises(ConfigError, match=r"devices.camera.playback: .*x.db3: not a RealSense "
                                          "recording"):
        make_camera(hal, backend="realsense", playback=str(tmp_path / "x.db3"))


# ---------------------------------------------------------------- a UVC camera (OpenCV)


def write_video(path, frames: int = 8, size=(160, 120), fps: float = 30.0):
    """A red-on-blue video whose red band widens frame by frame (cv2.VideoWriter, MJPG)."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(frames):
        bgr = np.zeros((size[1], size[0], 3), np.uint8)
        bgr[:, :, 0] = 200  # blue
        bgr[:, : 16 * (i + 1), :] = (0, 0, 220)  # red
        writer.write(bgr)
    writer.release()


def test_a_uvc_camera_gives_colour_with_unknown_depth_and_faults_when_it_stops(tmp_path, hal):
    write_video(tmp_path / "v.avi")
    cam = make_camera(hal, backend="opencv", device=str(tmp_path / "v.avi"), timeout_s=0.3)
    with cam:
        frame = cam.capture()
        assert frame.rgb.shape == (120, 160, 3) and frame.rgb.dtype == np.uint8
        assert np.allclose(frame.rgb[60, 4], (220, 0, 0), atol=30)  # red, in RGB order
        assert np.allclose(frame.rgb[60, 150], (0, 0, 200), atol=30)
        assert not frame.depth.any() and frame.depth.dtype == np.float32  # unknown everywhere
        assert frame.intrinsics.width == 160 and frame.intrinsics.cx == 79.5
        assert np.isnan(frame.camera_pose).all() and hal.now() - 0.1 <= frame.stamp_s
        widths = [frame] + [cam.capture() for _ in range(7)]  # every frame, once, in order
        red = [(f.rgb[60, :, 0] > 150).sum() for f in widths]
        assert red == sorted(red) and red[-1] > red[0]
        t0 = time.monotonic()
        with pytest.raises(DeviceFault, match="no answer|stopped sending"):  # the video ended
            cam.capture()
        assert time.monotonic() - t0 < cam.timeout_s + 0.2
        assert cam.capture().rgb.shape == (120, 160, 3)  # opened again: a camera plugged back
    with pytest.raises(ConnectionFailed, match="no such camera or video file"):
        make_camera(hal, backend="opencv", device=str(tmp_path / "none.avi")).connect()


def test_a_uvc_camera_is_never_a_network_stream():
    devices = {"arm": {"backend": "mujoco"}, "gripper": {"backend": "mujoco"},
               "ft_sensor": {"backend": "mujoco"}, "human": {"backend": "mujoco"},
               "camera": {"backend": "opencv", "device": "rtsp://10.0.0.5/stream"}}
    with pytest.raises(ConfigError, match="devices.camera.device: expected a local camera or "
                                          "video file, got 'rtsp://10.0.0.5/stream'"):
        validate(Devices, devices, None, ("devices",))
