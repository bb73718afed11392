"""A plain UVC camera (a webcam) through OpenCV's ``cv2.VideoCapture``: colour only.

It watches where no depth camera looks (the person, say). ``RGBDFrame``'s depth is all zeros,
which its contract reads as unknown. A reader thread takes every frame the camera sends, so
``capture()`` returns the newest one and never waits on the camera itself: a camera that
stops sending raises ``DeviceFault`` within ``timeout_s``, and the next ``capture()`` or
``connect()`` opens it again. A video file stands in for a camera (tests, replays): it is
read at its own frame rate, and ends as a camera that stops.

Intrinsics come from ``horizontal_fov_deg`` (UVC cameras do not report theirs) with the
principal point at the centre; the pose from a calibration, as for the RealSense.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hardware.interfaces import (
    Camera,
    ConnectionFailed,
    DeviceFault,
    DeviceNotConnected,
    Intrinsics,
    RGBDFrame,
)

UNKNOWN_POSE = np.full((4, 4), np.nan)


class UvcCamera(Camera):
    """A colour camera by V4L2 device index (``0`` is /dev/video0) or path (a /dev/video*
    node or a video file)."""

    def __init__(self, device: int | str = 0, *, name: str = "camera",
                 width: int | None = None, height: int | None = None, fps: float | None = None,
                 horizontal_fov_deg: float = 70.0, timeout_s: float = 1.0,
                 clock: Callable[[], float] | None = None,
                 pose: Callable[[], np.ndarray] | None = None) -> None:
        self.device = device
        self.name = name
        self.size = (width, height)
        self.fps = fps
        self.horizontal_fov_deg = horizontal_fov_deg
        self.timeout_s = timeout_s
        self._clock = clock or time.monotonic
        self._pose = pose
        self._lock = threading.Lock()
        self._new_frame = threading.Condition()
        self._capture = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._frame: np.ndarray | None = None
        self._frame_stamp = 0.0
        self._frame_count = 0
        self._taken = 0  # the count of the frame capture() returned last
        self._connected = False
        self._is_file = isinstance(device, str) and Path(device).is_file()

    @property
    def description(self) -> str:
        return f"video file {self.device}" if self._is_file else f"UVC camera {self.device}"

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
        if self._thread is not None:
            return
        import cv2

        # the driver says what failed, in one line: OpenCV's own warnings would come first
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        if isinstance(self.device, str) and not self._is_file and not Path(self.device).exists():
            raise ConnectionFailed(f"{self.name}: no such camera or video file {self.device}")
        capture = cv2.VideoCapture(self.device)
        if not capture.isOpened():
            capture.release()
            raise ConnectionFailed(f"{self.name}: {self.description} cannot be opened")
        width, height = self.size
        if width and height and not self._is_file:
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        if self.fps and not self._is_file:
            capture.set(cv2.CAP_PROP_FPS, self.fps)
        period = 0.0
        if self._is_file:  # a file is read as fast as it decodes: pace it like a camera
            period = 1.0 / (self.fps or capture.get(cv2.CAP_PROP_FPS) or 30.0)
        self._capture, self._frame, self._frame_count, self._taken = capture, None, 0, 0
        self._stop.clear()
        self._thread = threading.Thread(target=self._read, args=(capture, period),
                                        name=f"{self.name} reader", daemon=True)
        self._thread.start()

    def _close(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=self.timeout_s)
        if self._capture is not None and (thread is None or not thread.is_alive()):
            self._capture.release()  # a reader stuck in read() keeps it until read returns
        self._capture = None

    def _read(self, capture, period: float) -> None:
        """The reader thread: every frame the camera sends, converted to RGB."""
        import cv2

        next_at = time.monotonic()
        while not self._stop.is_set():
            ok, bgr = capture.read()
            if not ok or bgr is None:
                break  # the camera stopped sending (or the file ended)
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if bgr.ndim == 3 else \
                cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB)
            with self._new_frame:
                self._frame, self._frame_stamp = rgb, self._clock()
                self._frame_count += 1
                self._new_frame.notify_all()
            if period:
                next_at += period
                self._stop.wait(max(0.0, next_at - time.monotonic()))

    # ------------------------------------------------------------ readings

    def intrinsics(self) -> Intrinsics:
        frame = self._newest()[0]
        return self._intrinsics_of(frame)

    def _intrinsics_of(self, frame: np.ndarray) -> Intrinsics:
        height, width = frame.shape[:2]
        f = (width / 2) / math.tan(math.radians(self.horizontal_fov_deg) / 2)
        return Intrinsics(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    def pose(self) -> np.ndarray:
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        if self._pose is None:
            raise DeviceFault(f"{self.name}: no calibration: its pose in the base frame is "
                              "unknown (set calibration: FILE, made by 'handover calibrate "
                              "camera')")
        return np.asarray(self._pose(), dtype=float)

    def _newest(self, fresh: bool = False) -> tuple[np.ndarray, float]:
        """The newest frame (one capture() has not returned yet, with ``fresh``), waiting at
        most ``timeout_s``."""
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        with self._lock:
            if self._thread is None:  # closed after a fault: open it again
                try:
                    self._open()
                except ConnectionFailed as exc:
                    raise DeviceFault(str(exc)) from None
            elif not self._thread.is_alive() and (self._frame is None or fresh and
                                                  self._frame_count <= self._taken):
                self._close()  # the next call opens it again (a camera plugged back in)
                raise DeviceFault(f"{self.name}: {self.description} stopped sending frames")
        deadline = time.monotonic() + self.timeout_s
        with self._new_frame:
            while self._frame is None or (fresh and self._frame_count <= self._taken):
                left = deadline - time.monotonic()
                if left <= 0:
                    if not self._thread.is_alive():
                        self._close()  # it ended: the next call opens it again
                    raise DeviceFault(f"{self.name}: no answer within {self.timeout_s:.1f} s "
                                      f"(no frames from {self.description})")
                self._new_frame.wait(left)
            if fresh:
                self._taken = self._frame_count
            return self._frame, self._frame_stamp

    def capture(self) -> RGBDFrame:
        rgb, stamp = self._newest(fresh=True)
        depth = np.zeros(rgb.shape[:2], dtype=np.float32)  # unknown everywhere: no depth
        pose = UNKNOWN_POSE.copy() if self._pose is None else self.pose()
        return RGBDFrame(rgb.copy(), depth, self._intrinsics_of(rgb), pose, stamp)

    def read(self) -> dict:
        frame = self.capture()
        return {"source": self.description, "width": frame.intrinsics.width,
                "height": frame.intrinsics.height, "rgb_mean": round(float(frame.rgb.mean()), 1),
                "pose": "calibration" if self._pose is not None else "unknown"}
