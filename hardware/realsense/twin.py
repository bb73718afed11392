"""A RealSense twin: a ``pyrealsense2.software_device`` that looks like a D435 (a stereo
depth sensor with z16 streams, an RGB sensor with rgb8 streams, depth units, the emitter)
and streams frames the MuJoCo world renders from one of its cameras.

The RealSense driver streams from it exactly as from a camera on USB: librealsense opens
its sensors, matches depth and colour in a syncer, aligns them and records them. Only
``find`` stands in for a USB enumeration (librealsense 2.59 no longer lists a software
device added to a context). A frame is rendered when the driver waits for one
(``TwinSource.before_wait``), at the resolution the driver opened, so lockstep runs stay
repeatable and a frame shows the world at the moment of ``capture()``.

Faults the world injects for the device (``world.inject_fault(name, ...)``) act as on a real
camera: ``silent`` sends no more frames; any other is reported with that text, as a camera's
error notification is (librealsense 2.59 does not pass a software sensor's notifications on,
so ``TwinSource.fault`` tells the driver). ``unplug()`` / ``replug()`` take the device away
and bring a new one back.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hardware.interfaces import HardwareError
from hardware.realsense.driver import Source, pick_device, rs

# D435 modes (width, height) at 30 and 15 Hz; the twin offers those the world's offscreen
# framebuffer can render (640x480 by default)
DEPTH_MODES = ((848, 480), (640, 480), (424, 240), (320, 240))
COLOUR_MODES = ((1280, 720), (640, 480), (424, 240), (320, 240))
RATES = (30, 15)
DEPTH_UNITS_M = 0.001  # a D400's default


class RealSenseTwin:
    """One simulated RealSense on a world camera (``table_cam``, ``wrist_cam``)."""

    def __init__(self, world: Any, camera: str = "table_cam", serial: str = "TWIN-0001",
                 device_name: str = "camera") -> None:
        self.world = world
        self.camera = camera
        self.serial = serial
        self.device_name = device_name  # the HAL name faults are injected under
        # what the world's offscreen framebuffer can render
        visual = world.model.vis.global_
        self.fits = lambda mode: mode[0] <= visual.offwidth and mode[1] <= visual.offheight
        self.frame_number = 0
        self.plugged = False
        self.device = None
        self.replug()

    # ------------------------------------------------------------ the software device

    def replug(self) -> None:
        """A new device enumerates (as a camera plugged back in does)."""
        r = rs()
        device = r.software_device()
        device.register_info(r.camera_info.name, "Intel RealSense D435 (MuJoCo twin)")
        device.register_info(r.camera_info.serial_number, self.serial)
        device.register_info(r.camera_info.product_line, "D400")
        depth, colour = device.add_sensor("Stereo Module"), device.add_sensor("RGB Camera")
        self.profiles: dict[tuple, Any] = {}
        uid = 0
        for sensor, stream, fmt, bpp, modes in (
                (depth, r.stream.depth, r.format.z16, 2, DEPTH_MODES),
                (colour, r.stream.color, r.format.rgb8, 3, COLOUR_MODES)):
            for width, height in filter(self.fits, modes):
                for fps in RATES:
                    vs = r.video_stream()
                    vs.type, vs.index, vs.uid = stream, 0, uid
                    vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = width, height, fps, bpp, fmt
                    vs.intrinsics = self._intrinsics(width, height)
                    profile = sensor.add_video_stream(vs, uid == 0)
                    self.profiles[(stream, width, height, fps)] = profile
                    uid += 1
        depth.add_read_only_option(r.option.depth_units, DEPTH_UNITS_M)
        depth.add_option(r.option.emitter_enabled, r.option_range(0, 1, 1, 1), True)
        depth.set_option(r.option.emitter_enabled, 1)
        identity = r.extrinsics()  # one MuJoCo camera renders both: the same optical frame
        identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
        first_depth = next(p for k, p in self.profiles.items() if k[0] == r.stream.depth)
        for key, profile in self.profiles.items():
            if key[0] == r.stream.color:
                first_depth.register_extrinsics_to(profile, identity)
        device.create_matcher(r.matchers.dlr_c)
        self.device, self.depth_sensor, self.colour_sensor = device, depth, colour
        self.plugged = True

    def unplug(self) -> None:
        """The cable is pulled: no more frames, and the device is gone from the bus."""
        self.plugged = False
        self.device = None

    def find(self, serial: str | None) -> Any:
        """The twin's device as a USB enumeration would give it (ConnectionFailed if it is
        not there or ``serial`` is another)."""
        devices = [self.device] if self.plugged else []
        return pick_device(devices, [self.serial] * len(devices), serial)

    def _intrinsics(self, width: int, height: int):
        r = rs()
        fovy = math.radians(self.world.camera_fovy_deg(self.camera))
        f = (height / 2) / math.tan(fovy / 2)
        k = r.intrinsics()
        k.width, k.height, k.fx, k.fy = width, height, f, f
        k.ppx, k.ppy = (width - 1) / 2, (height - 1) / 2
        k.model, k.coeffs = r.distortion.brown_conrady, [0.0] * 5
        return k

    # ------------------------------------------------------------ frames

    def _active(self, sensor, stream) -> tuple[int, int, int] | None:
        for p in sensor.get_active_streams():
            if p.stream_type() == stream:
                v = p.as_video_stream_profile()
                return v.width(), v.height(), v.fps()
        return None

    def push(self) -> None:
        """Render the world now and send the frame to every streaming sensor."""
        if not self.plugged:
            return
        fault = self.world.faults.get(self.device_name)
        if fault == "silent":
            return
        if fault:
            return  # TwinSource.fault reports it, as a camera's error notification would
        r = rs()
        depth_mode = self._active(self.depth_sensor, r.stream.depth)
        colour_mode = self._active(self.colour_sensor, r.stream.color)
        if depth_mode is None and colour_mode is None:
            return
        self.frame_number += 1
        fps = (colour_mode or depth_mode)[2]
        stamp_ms = self.frame_number * 1000.0 / fps
        try:
            with self.world.access(f"{self.device_name} (twin)"):
                rgb = metres = None
                if colour_mode is not None and depth_mode is not None and \
                        depth_mode[:2] == colour_mode[:2]:
                    rgb, metres = self.world.render(self.camera, *colour_mode[:2])
                else:
                    if colour_mode is not None:
                        rgb, _ = self.world.render(self.camera, *colour_mode[:2])
                    if depth_mode is not None:
                        _, metres = self.world.render(self.camera, *depth_mode[:2])
        except HardwareError:
            return  # the world does not answer: neither does the camera
        depth = None if metres is None else \
            np.clip(np.round(metres / DEPTH_UNITS_M), 0, 65535).astype(np.uint16)
        for sensor, stream, mode, pixels, bpp in (
                (self.depth_sensor, r.stream.depth, depth_mode, depth, 2),
                (self.colour_sensor, r.stream.color, colour_mode, rgb, 3)):
            if mode is None:
                continue
            frame = r.software_video_frame()
            frame.pixels = np.ascontiguousarray(pixels)
            frame.stride, frame.bpp = mode[0] * bpp, bpp
            frame.timestamp, frame.domain = stamp_ms, r.timestamp_domain.hardware_clock
            frame.frame_number = self.frame_number
            frame.profile = self.profiles[(stream, *mode)].as_video_stream_profile()
            if bpp == 2:
                frame.depth_units = DEPTH_UNITS_M
            sensor.on_video_frame(frame)

    def pose(self) -> np.ndarray:
        """Where the world's camera is (the twin's pose when no calibration is named)."""
        with self.world.access(self.device_name):
            return self.world.camera_pose_cv(self.camera)


class TwinSource(Source):
    """The driver's source for a twin, with a serial number to look for like on USB."""

    def __init__(self, twin: RealSenseTwin, serial: str | None = None) -> None:
        self.twin = twin
        self.serial = serial
        self.description = f"RealSense {serial or twin.serial} (MuJoCo twin)"

    def open(self) -> Any:
        return self.twin.find(self.serial)

    def before_wait(self) -> None:
        self.twin.push()

    def fault(self) -> str | None:
        fault = self.twin.world.faults.get(self.twin.device_name)
        return fault if self.twin.plugged and fault and fault != "silent" else None

