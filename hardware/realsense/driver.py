"""An Intel RealSense (D400 series) RGB-D camera through librealsense (``pyrealsense2``).

The camera's two sensors (stereo depth, RGB) are opened at the configured resolution and
rate and started into one ``rs.syncer``; each frameset is aligned to colour (``rs.align``),
so depth pixel (v, u) lies on colour pixel (v, u) and the colour stream's intrinsics serve
both. Depth comes out in metres by the device's own depth scale. A recording is played not in
real time and paired here, in order, by the frames' times (the syncer pairs a stream's first
frames or not depending on its threads' timing): every capture() gets the next frame, the
same ones on every replay.

Where the device comes from is a ``Source``: a USB camera by serial number (``UsbSource``),
a recorded session (``PlaybackSource``, a ``.db3``/``.bag`` file) or the simulated twin
(``hardware.realsense.twin``, a ``pyrealsense2.software_device`` fed with MuJoCo renders).
Everything past the source (sensors, syncer, align, recorder) is librealsense itself.

Contract (``hardware.interfaces``): frames are stamped on the HAL clock; a camera that sends
nothing for ``timeout_s`` raises ``DeviceFault`` (never a hang); a device unplugged raises
``DeviceFault`` and the next ``capture()`` (or ``connect()``) opens it again once it is back;
librealsense's own errors (``RuntimeError``) never escape, they become HAL errors.

The pose: from a calibration file (``hardware.camera_calibration``), from the simulated
world (the twin), or unknown: then ``pose()`` raises ``DeviceFault`` saying how to calibrate,
and ``capture()`` still delivers frames (calibration needs them) whose ``camera_pose`` is
all NaN.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hardware.interfaces import (
    Camera,
    ConnectionFailed,
    DeviceFault,
    DeviceNotConnected,
    HardwareError,
    Intrinsics,
    RGBDFrame,
)

#: librealsense may look for network (DDS) cameras; we never want it to
CONTEXT_SETTINGS = {"dds": False}
UNKNOWN_POSE = np.full((4, 4), np.nan)
_POLL_S = 0.02  # how often a waiting capture looks for a fault notification
RECORDED_QUEUE = 30  # a recording's frames kept per stream, read ahead of capture()


def rs():
    """pyrealsense2, imported when a RealSense device is made (profiles are checked
    without it)."""
    try:
        import pyrealsense2
    except ImportError as exc:  # pragma: no cover - the dependency is declared
        raise ConnectionFailed(f"pyrealsense2 is not installed ({exc})") from None
    return pyrealsense2


def new_context():
    """A librealsense context that sees USB cameras only."""
    return rs().context(json.dumps(CONTEXT_SETTINGS))


class Source:
    """Where the RealSense device comes from."""

    #: a recording is read frame by frame, in order; a live camera gives its newest frame
    sequential = False
    description = "RealSense"

    def open(self) -> Any:
        """The ``rs.device`` to stream from; ``ConnectionFailed`` when it is not there."""
        raise NotImplementedError

    def close(self) -> None:
        """The device is no longer streamed from."""

    def before_wait(self) -> None:
        """Called by ``capture()`` before it waits for a frameset (the twin renders one)."""

    def fault(self) -> str | None:
        """A fault the source itself knows of (the twin's injected ones)."""
        return None


class UsbSource(Source):
    """A camera on USB, by serial number (``None``: the only one there is)."""

    def __init__(self, serial: str | None = None) -> None:
        self.serial = serial
        self.description = f"RealSense {serial}" if serial else "RealSense"
        self._context = None

    def open(self) -> Any:
        r = rs()
        self._context = self._context or new_context()
        try:
            devices = list(self._context.query_devices())
            serials = [d.get_info(r.camera_info.serial_number) for d in devices]
        except RuntimeError as exc:
            raise ConnectionFailed(f"librealsense could not list cameras: {exc}") from None
        return pick_device(devices, serials, self.serial)


def pick_device(devices: list, serials: list[str], serial: str | None) -> Any:
    """The device of ``serial`` among ``devices``, or a ConnectionFailed that says what is
    there."""
    found = ", ".join(serials) or "none"
    if serial is None:
        if len(devices) == 1:
            return devices[0]
        if not devices:
            raise ConnectionFailed("no RealSense camera found (is it plugged in, on USB 3?)")
        raise ConnectionFailed(f"several RealSense cameras ({found}): set serial: to one")
    for device, s in zip(devices, serials):
        if s == serial:
            return device
    raise ConnectionFailed(f"no RealSense camera with serial {serial} (found: {found})")


class PlaybackSource(Source):
    """A recorded session, played frame by frame and from the start again at its end."""

    sequential = True

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.description = f"recording {self.path}"
        self._context = None

    def open(self) -> Any:
        check_recording(self.path)
        self._context = new_context()  # a file loads once per context: a fresh one each time
        try:
            device = self._context.load_device(str(self.path))
            device.as_playback().set_real_time(False)  # every frame, in order, none dropped
        except RuntimeError as exc:
            raise ConnectionFailed(f"{self.path}: not a RealSense recording ({exc})") from None
        return device

    def close(self) -> None:
        self._context = None


def check_recording(path: Path) -> None:
    """Refuse what librealsense cannot play, before it is asked to (ConnectionFailed)."""
    if not path.is_file():
        raise ConnectionFailed(f"{path}: no such recording")
    if path.suffix not in (".db3", ".bag"):
        raise ConnectionFailed(f"{path}: a RealSense recording is a .db3 (or an older .bag)")


class RealSenseCamera(Camera):
    """An RGB-D camera streamed through librealsense: see the module docstring."""

    def __init__(self, source: Source, *, name: str = "camera", width: int = 640,
                 height: int = 480, fps: int = 30, depth_width: int | None = None,
                 depth_height: int | None = None, emitter: bool | None = True,
                 timeout_s: float = 1.0, clock: Callable[[], float] | None = None,
                 pose: Callable[[], np.ndarray] | None = None, pose_from: str = "",
                 uncalibrated: str = "") -> None:
        self.source = source
        self.name = name
        self.width, self.height, self.fps = width, height, fps
        self.depth_size = (depth_width or width, depth_height or height)
        self.emitter = emitter
        self.timeout_s = timeout_s
        self._clock = clock or time.monotonic
        self._pose = pose
        self.pose_from = pose_from or ("calibration" if pose else "unknown")
        self._uncalibrated = uncalibrated or (
            f"{name}: no calibration: its pose in the base frame is unknown (set "
            "calibration: FILE, made by 'handover calibrate camera')")
        self.record_to: Path | None = None  # a .db3 to record the session to, set before connect
        self._lock = threading.RLock()
        self._connected = False
        self._streaming = False
        self._device = None
        self._recorder = None
        self._sensors: list = []
        self._syncer = None
        self._align = None
        self._intrinsics: Intrinsics | None = None
        self._depth_scale: float | None = None
        self._notified: str | None = None
        self._singles: dict = {}  # stream -> a frame the syncer let go of alone
        self._composer = self._composed = None
        self._pending: list = []  # the frames _compose was given, waiting for their pair
        # a recording's frames by stream, in order, and the condition its callbacks signal
        self._recorded: dict = {}
        self._arrived = threading.Condition()
        self._closing = False
        self._half_period_ms = 500.0 / fps
        self.frames = 0  # framesets delivered since connect

    # ------------------------------------------------------------ lifecycle

    def connect(self) -> None:
        with self._lock:
            self._open()
            self._connected = True

    def disconnect(self) -> None:
        with self._lock:
            self._connected = False
            self._close()

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _open(self) -> None:
        """Open and start the device's depth and colour sensors into one syncer."""
        if self._streaming:
            return
        r = rs()
        try:
            try:
                device = self.source.open()
            except ConnectionFailed as exc:
                raise ConnectionFailed(f"{self.name}: {exc}") from None
            if self.record_to is not None:
                self._recorder = r.recorder(str(self.record_to), device)
                device = self._recorder
            depth_sensor, colour_sensor = self._sensors_of(device)
            depth_profile = self._profile(depth_sensor, r.stream.depth, r.format.z16,
                                          *self.depth_size)
            colour_profile = self._profile(colour_sensor, r.stream.color, r.format.rgb8,
                                           self.width, self.height)
            self._set_emitter(depth_sensor)
            self._depth_scale = float(depth_sensor.get_option(r.option.depth_units))
            k = colour_profile.as_video_stream_profile().get_intrinsics()
            self._intrinsics = Intrinsics(k.width, k.height, float(k.fx), float(k.fy),
                                          float(k.ppx), float(k.ppy))
            self._notified = None
            self._syncer = r.syncer(2)
            self._align = r.align(r.stream.color)
            self._singles, self._pending = {}, []
            self._composed = r.frame_queue(2, keep_frames=True)
            self._composer = r.processing_block(self._compose)
            self._composer.start(self._composed)
            self._half_period_ms = 500.0 / colour_profile.fps()
            self._recorded = {r.stream.depth: collections.deque(),
                              r.stream.color: collections.deque()}
            self._closing = False
            playback = device.as_playback() if device.is_playback() else None
            if playback is not None:
                playback.pause()  # until both streams listen: the first frames are not lost
            for sensor, profile in ((depth_sensor, depth_profile),
                                    (colour_sensor, colour_profile)):
                sensor.set_notifications_callback(self._on_notification)
                sensor.open(profile)
                self._sensors.append(sensor)
                sensor.start(self._on_recorded_frame if self.source.sequential else self._syncer)
            if playback is not None:
                playback.resume()
            self._device = device
            self._streaming = True
        except HardwareError:
            self._close()
            raise
        except RuntimeError as exc:
            self._close()
            raise ConnectionFailed(f"{self.name}: {self.source.description}: {exc}") from None

    def _close(self) -> None:
        with self._arrived:  # a recording's callbacks waiting for room give up
            self._closing = True
            self._arrived.notify_all()
        for sensor in self._sensors:
            for step in (sensor.stop, sensor.close):
                try:
                    step()
                except RuntimeError:
                    pass  # unplugged, or never started: it is released either way
        self._sensors = []
        self._syncer = self._align = self._device = None
        self._composer = self._composed = None
        self._singles = {}
        self._recorder = None  # the recorder writes its file out when it goes
        self._streaming = False
        self.source.close()

    def _sensors_of(self, device) -> tuple[Any, Any]:
        r = rs()
        depth = colour = None
        for sensor in device.query_sensors():
            streams = {p.stream_type() for p in sensor.get_stream_profiles()}
            if depth is None and r.stream.depth in streams:
                depth = sensor
            elif colour is None and r.stream.color in streams:
                colour = sensor
        if depth is None or colour is None:
            raise ConnectionFailed(f"{self.name}: {self.source.description} has no "
                                   f"{'depth' if depth is None else 'colour'} stream")
        return depth, colour

    def _profile(self, sensor, stream, fmt, width: int, height: int):
        """The sensor's profile of ``stream`` in ``fmt`` at the resolution and rate asked
        for (a recording: whatever it holds)."""
        profiles = [p.as_video_stream_profile() for p in sensor.get_stream_profiles()
                    if p.stream_type() == stream and p.format() == fmt]
        if self.source.sequential and profiles:
            return profiles[0]
        for p in profiles:
            if (p.width(), p.height(), p.fps()) == (width, height, self.fps):
                return p
        offered = ", ".join(sorted({f"{p.width()}x{p.height()}@{p.fps()}" for p in profiles}))
        raise ConnectionFailed(f"{self.name}: {self.source.description} has no "
                               f"{stream.name} {width}x{height} at {self.fps} Hz "
                               f"(it offers {offered or 'none'})")

    def _set_emitter(self, depth_sensor) -> None:
        r = rs()
        if self.emitter is None or self.source.sequential:
            return  # leave it as it is (a recording cannot change it)
        if not depth_sensor.supports(r.option.emitter_enabled):
            if self.emitter:
                return  # a camera without a projector (D405): nothing to switch on
            raise ConnectionFailed(f"{self.name}: this camera has no emitter to switch off")
        depth_sensor.set_option(r.option.emitter_enabled, 1.0 if self.emitter else 0.0)

    def _on_notification(self, notification) -> None:
        """librealsense's own thread: a hardware error ends the next capture."""
        r = rs()
        try:
            severity = notification.get_severity()
            if severity in (r.log_severity.error, r.log_severity.fatal):
                self._notified = notification.get_description()
        except RuntimeError:
            pass

    # ------------------------------------------------------------ readings

    def emitter_enabled(self) -> bool | None:
        """Whether the depth sensor's projector is on (``None``: it has none)."""
        with self._lock:
            sensor = self._live_sensors()[0]
            r = rs()
            try:
                if not sensor.supports(r.option.emitter_enabled):
                    return None
                return sensor.get_option(r.option.emitter_enabled) > 0.5
            except RuntimeError as exc:
                raise DeviceFault(f"{self.name}: {exc}") from None

    def depth_scale(self) -> float:
        """Metres per depth unit, as the device reports it."""
        with self._lock:
            self._live_sensors()
            return self._depth_scale

    def intrinsics(self) -> Intrinsics:
        with self._lock:
            self._live_sensors()
            return self._intrinsics

    def pose(self) -> np.ndarray:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        if self._pose is None:
            raise DeviceFault(self._uncalibrated)
        return np.asarray(self._pose(), dtype=float)

    def _live_sensors(self) -> list:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        if not self._streaming:
            self._reopen()
        return self._sensors

    def _reopen(self) -> None:
        """Open the device again after a fault (unplugged and back, or a recording at its
        end); a device still gone is a DeviceFault."""
        self._close()
        try:
            self._open()
        except ConnectionFailed as exc:
            raise DeviceFault(str(exc)) from None

    def capture(self) -> RGBDFrame:
        frame = self.capture_unposed()
        if self._pose is None:
            return frame
        return RGBDFrame(frame.rgb, frame.depth, frame.intrinsics, self.pose(), frame.stamp_s)

    def capture_unposed(self) -> RGBDFrame:
        """``capture()`` without asking where the camera is (``camera_pose`` is NaN): what
        a recording or a calibration needs, with nothing else of the HAL connected."""
        with self._lock:
            self._live_sensors()
            try:
                frames = self._wait()
                aligned = self._align.process(frames)
                depth_frame, colour_frame = aligned.get_depth_frame(), aligned.get_color_frame()
                depth = np.asanyarray(depth_frame.get_data()).astype(np.float32)
                depth *= np.float32(depth_frame.get_units())
                rgb = np.array(colour_frame.get_data(), dtype=np.uint8, copy=True)
            except RuntimeError as exc:
                self._close()  # the next capture opens it again
                raise DeviceFault(f"{self.name}: {exc}") from None
            self.frames += 1
            return RGBDFrame(rgb, depth, self._intrinsics, UNKNOWN_POSE.copy(),
                             self._stamp(colour_frame))

    def _stamp(self, frame) -> float:
        """When the frame was taken, on the HAL clock: a frame stamped in the host's time
        (a D400's global time, the default) is dated back by its age; any other on arrival."""
        r = rs()
        now = self._clock()
        try:
            domain = frame.get_frame_timestamp_domain()
            if domain in (r.timestamp_domain.global_time, r.timestamp_domain.system_time):
                age = time.time() - frame.get_timestamp() / 1000.0
                if 0.0 <= age < 1.0:  # (a recording's frames are older: stamped on arrival)
                    return now - age
        except RuntimeError:
            pass
        return now

    def _wait(self):
        """The next complete frameset (depth and colour), within ``timeout_s``."""
        r = rs()
        if not self.source.sequential:  # a live camera: its newest frame, not a queued one
            while self._syncer.poll_for_frames():
                pass
            self._singles = {}
        self.source.before_wait()
        deadline = time.monotonic() + self.timeout_s
        if self.source.sequential:
            return self._next_recorded(deadline)
        while True:
            fault = self._notified or self.source.fault()
            if fault:
                self._close()
                raise DeviceFault(f"{self.name}: {fault}")
            left = deadline - time.monotonic()
            if left <= 0:
                break
            ok, frames = self._syncer.try_wait_for_frames(int(1000 * min(left, _POLL_S)) + 1)
            if ok:
                if frames.first_or_default(r.stream.depth) and \
                        frames.first_or_default(r.stream.color):
                    return frames
                paired = self._pair(frames)
                if paired is not None:
                    return paired
        self._close()  # the next capture opens the device again: it may have been unplugged
        raise DeviceFault(f"{self.name}: no answer within {self.timeout_s:.1f} s (no frames "
                          f"from {self.source.description})")

    def _on_recorded_frame(self, frame) -> None:
        """librealsense's thread, playing a recording: keep the frame in order. Waiting for
        room holds the (not real-time) playback back, so no frame is ever dropped."""
        frame.keep()
        queue = self._recorded[frame.profile.stream_type()]
        with self._arrived:
            while len(queue) >= RECORDED_QUEUE and not self._closing:
                self._arrived.wait(_POLL_S)
            if not self._closing:
                queue.append(frame)
                self._arrived.notify_all()

    def _next_recorded(self, deadline: float):
        """A recording's next depth and colour frames of the same moment, as one frameset.
        Paired here in order by their times: librealsense's syncer lets a stream's first
        frames go alone or paired depending on its threads' timing, and a replay must give
        the same frames every time."""
        r = rs()
        depth, colour = self._recorded[r.stream.depth], self._recorded[r.stream.color]
        while True:
            fault = self._notified
            if fault:
                self._close()
                raise DeviceFault(f"{self.name}: {fault}")
            with self._arrived:
                while depth and colour:
                    t_depth, t_colour = depth[0].get_timestamp(), colour[0].get_timestamp()
                    if abs(t_depth - t_colour) <= self._half_period_ms:
                        pair = depth.popleft(), colour.popleft()
                        self._arrived.notify_all()
                        break
                    (depth if t_depth < t_colour else colour).popleft()  # a frame alone
                    self._arrived.notify_all()
                else:
                    pair = None
                    if time.monotonic() < deadline:
                        self._arrived.wait(_POLL_S)
            if pair is not None:
                for frame in pair:
                    self._composer.invoke(frame)
                ok, composite = self._composed.try_wait_for_frame(int(1000 * self.timeout_s))
                if ok:
                    return composite.as_frameset()
            elif not depth and not colour and self._at_end():
                self._reopen()  # the end of a recording: from its start again
                depth = self._recorded[r.stream.depth]
                colour = self._recorded[r.stream.color]
            elif time.monotonic() >= deadline:
                self._close()
                raise DeviceFault(f"{self.name}: no answer within {self.timeout_s:.1f} s (no "
                                  f"frames from {self.source.description})")

    def _pair(self, frames):
        """A frameset of depth and colour from two the syncer let go of one by one (it does,
        racily, before it has seen both streams), if their times match: a stream's first
        frame is then not lost, so a recording plays back exactly what was captured."""
        frame = frames[0]
        frame.keep()
        stream = frame.profile.stream_type()
        other = next((f for s, f in self._singles.items() if s != stream), None)
        if other is None or abs(other.get_timestamp() - frame.get_timestamp()) > 500 / self.fps:
            self._singles = {stream: frame}
            return None
        self._singles = {}
        self._composer.invoke(frame)
        self._composer.invoke(other)
        ok, composite = self._composed.try_wait_for_frame(int(1000 * self.timeout_s))
        return composite.as_frameset() if ok else None

    def _compose(self, frame, source) -> None:
        """The processing block of ``_pair``: every second frame, the two as one frameset."""
        frame.keep()
        self._pending.append(frame)
        if len(self._pending) == 2:
            source.frame_ready(source.allocate_composite_frame(self._pending))
            self._pending = []

    def _at_end(self) -> bool:
        r = rs()
        device = self._device
        if device is None or not device.is_playback():
            return False
        return device.as_playback().current_status() == r.playback_status.stopped

    def read(self) -> dict:
        frame = self.capture()
        valid = frame.depth[frame.depth > 0]
        k = frame.intrinsics
        return {"source": self.source.description, "width": k.width, "height": k.height,
                "fx": round(k.fx, 2), "depth_scale_m": self._depth_scale,
                "depth_min_m": round(float(valid.min()), 3) if valid.size else None,
                "depth_max_m": round(float(valid.max()), 3) if valid.size else None,
                "pose": self.pose_from}
