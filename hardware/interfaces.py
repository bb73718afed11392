"""The hardware abstraction layer: one abstract base class per device kind.

Behaviours talk only to these interfaces, so the same tree drives the MuJoCo world or real
devices. Contract shared by every device:

- ``connect()`` / ``disconnect()`` / ``is_connected``; a device is also a context manager.
- Calls on a device that is not connected raise ``DeviceNotConnected``.
- A device that stops answering raises ``DeviceFault`` within a bounded time
  (``timeout_s``); no call blocks forever.
- Drivers raise only the errors below, never vendor exceptions.
- Units: metres, radians, seconds, newtons, newton-metres; poses are 4x4 homogeneous
  transforms (numpy float64) in the robot base frame unless a name says otherwise.
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

# ---------------------------------------------------------------- errors


class HardwareError(Exception):
    """Base of every error a driver raises."""


class DeviceNotConnected(HardwareError):
    """A call was made on a device that is not connected."""


class DeviceFault(HardwareError):
    """The device stopped answering or reported a fault."""


class ConnectionFailed(HardwareError):
    """``connect()`` could not reach or set up the device."""


class CommandRejected(HardwareError):
    """The device refused a command (out of range, wrong state)."""


# ---------------------------------------------------------------- data


@dataclass(frozen=True)
class JointState:
    """Joint positions (rad), velocities (rad/s) and measured torques (N·m)."""

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    stamp_s: float


@dataclass(frozen=True)
class Wrench:
    """Force (N) and torque (N·m) expressed in ``frame``, sampled at ``stamp_s``."""

    force: np.ndarray
    torque: np.ndarray
    frame: str
    stamp_s: float

    @property
    def force_norm(self) -> float:
        return float(np.linalg.norm(self.force))


class MotionStatus(str, enum.Enum):
    """Where a motion started with ``move_*`` stands."""

    IDLE = "idle"  # no motion was ever started
    RUNNING = "running"
    REACHED = "reached"
    FAILED = "failed"  # could not reach: limit, timeout, contact force
    STOPPED = "stopped"  # ended by ``stop()``


@dataclass(frozen=True)
class MotionProgress:
    status: MotionStatus
    message: str = ""
    position_error_m: float = 0.0
    orientation_error_rad: float = 0.0


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float


@dataclass(frozen=True)
class RGBDFrame:
    """One colour image (HxWx3 uint8), metric depth (HxW float32, metres along the optical
    axis; 0 where unknown) and the camera pose in the base frame (OpenCV convention:
    x right, y down, z forward)."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    camera_pose: np.ndarray
    stamp_s: float


@dataclass(frozen=True)
class HumanState:
    """What the backend knows of the person: body and hand positions (m, base frame) and their
    standing height (m), ``None`` where unknown."""

    body_position: np.ndarray | None
    hand_position: np.ndarray | None
    hand_closed: bool
    stamp_s: float
    height_m: float | None = None

    def distance_to(self, point: np.ndarray) -> float | None:
        """Horizontal distance (m) from the person's body to ``point``."""
        if self.body_position is None:
            return None
        return float(np.linalg.norm(self.body_position[:2] - np.asarray(point)[:2]))


@dataclass(frozen=True)
class Heard:
    """One recognised utterance: text, a 0..1 confidence and how long decoding took."""

    text: str
    confidence: float
    decode_s: float = 0.0
    source: str = ""


@dataclass
class SpeechProgress:
    done: bool
    interrupted: bool = False
    text: str = ""
    errors: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- base


class Device(abc.ABC):
    """Lifecycle shared by every device."""

    name: str = "device"
    timeout_s: float = 1.0

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the device; raise ``ConnectionFailed`` when it cannot be reached."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Release the device; safe to call twice."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def read(self) -> dict:
        """One reading of everything the device reports, JSON-ready (``hw check``)."""
        return {}


# ---------------------------------------------------------------- devices


class Arm(Device):
    """A torque- or impedance-controlled arm. Motions start and return at once; poll
    ``motion_progress()``. ``stop()`` halts within one control period."""

    @abc.abstractmethod
    def joint_state(self) -> JointState: ...

    @abc.abstractmethod
    def ee_pose(self) -> np.ndarray:
        """Tool-centre-point pose (4x4) in the base frame."""

    @abc.abstractmethod
    def ee_speed(self) -> float:
        """Current TCP linear speed (m/s)."""

    @abc.abstractmethod
    def move_to_pose(self, pose: np.ndarray, speed_mps: float | None = None) -> None:
        """Start a Cartesian motion of the TCP to ``pose``; ``speed_mps`` caps the TCP speed."""

    @abc.abstractmethod
    def move_to_joints(self, q: np.ndarray, speed_scale: float = 0.5,
                       max_tcp_mps: float | None = None) -> None:
        """Start a joint-space motion; ``speed_scale`` is a fraction of the joint speed limits,
        and ``max_tcp_mps`` caps the TCP's speed along the way (as the safety cap does)."""

    @abc.abstractmethod
    def motion_progress(self) -> MotionProgress: ...

    @abc.abstractmethod
    def stop(self) -> None:
        """Halt now and hold position; the current motion ends as STOPPED."""

    @abc.abstractmethod
    def set_stiffness(self, translational_n_per_m: float, rotational_nm_per_rad: float) -> None:
        """Cartesian impedance; lower is more compliant."""

    @abc.abstractmethod
    def set_speed_limit(self, max_tcp_speed_mps: float) -> None:
        """A cap on the TCP speed that applies to the running motion too (safety)."""

    def external_wrench(self) -> Wrench | None:
        """Estimated external wrench at the TCP, or ``None`` where the device has none."""
        return None

    @property
    def home_joints(self) -> np.ndarray:
        raise NotImplementedError


class Gripper(Device):
    """A parallel gripper; widths in metres between the fingers."""

    max_width_m: float = 0.08

    @abc.abstractmethod
    def open(self, width_m: float | None = None, speed_mps: float = 0.1) -> None:
        """Start opening to ``width_m`` (default fully)."""

    @abc.abstractmethod
    def grasp(self, width_m: float, speed_mps: float = 0.05, force_n: float = 40.0) -> None:
        """Start closing towards ``width_m`` and squeeze with ``force_n``."""

    @abc.abstractmethod
    def width(self) -> float: ...

    @abc.abstractmethod
    def is_grasped(self) -> bool:
        """True when closed on something: width stalled between zero and fully open."""

    @abc.abstractmethod
    def is_moving(self) -> bool: ...


class ForceTorqueSensor(Device):
    """A six-axis force/torque sensor."""

    frame: str = "ft_sensor"

    @abc.abstractmethod
    def wrench(self) -> Wrench:
        """The newest sample, bias removed."""

    @abc.abstractmethod
    def tare(self) -> None:
        """Take the current reading as the new zero (bias)."""

    def history(self, since_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Samples newer than ``since_s``, bias removed: times (N,) and forces (N, 3).
        Streaming sensors keep a short buffer so that a behaviour polling at tick rate still
        sees when a force first crossed a threshold; the default is the newest sample."""
        w = self.wrench()
        if w.stamp_s <= since_s:
            return np.zeros(0), np.zeros((0, 3))
        return np.array([w.stamp_s]), w.force[None, :].copy()


class Camera(Device):
    """An RGB-D camera."""

    @abc.abstractmethod
    def intrinsics(self) -> Intrinsics: ...

    @abc.abstractmethod
    def pose(self) -> np.ndarray:
        """Camera pose (4x4, OpenCV optical frame) in the base frame."""

    @abc.abstractmethod
    def capture(self) -> RGBDFrame: ...


class HumanSensor(Device):
    """Where the person is, as far as the backend knows."""

    @abc.abstractmethod
    def human_state(self) -> HumanState: ...


class SpeechInput(Device):
    """Hears the person. ``listen()`` starts listening and returns at once; ``poll()``
    returns the utterance once one was heard, else ``None``."""

    @abc.abstractmethod
    def listen(self, timeout_s: float) -> None: ...

    @abc.abstractmethod
    def poll(self) -> Heard | None: ...

    @abc.abstractmethod
    def cancel(self) -> None: ...

    def set_vocabulary(self, words: list[str]) -> None:
        """Words the recogniser should expect (objects on the table); optional."""

    def on_stop(self, callback: Callable[[Heard], None]) -> None:
        """Call ``callback(heard)`` whenever the stop spotter hears "stop": beside every
        listen, and in what the person says between listens or over the robot's voice."""

    def interject(self, entry) -> bool:
        """The person says ``entry`` (text, ``{"say": ...}``, ``{"audio": path}``) out of
        turn: it answers no listen, but the stop spotter hears it. True when it was a stop."""
        return False

    def set_context(self, expecting: str | None) -> None:
        """What the dialogue just asked for, so the recogniser can expect those sentences:
        ``request`` (what to bring), ``answer`` (a yes/no question), ``clarify`` (which one),
        None (anything); optional."""


class SpeechOutput(Device):
    """Speaks to the person. ``say()`` starts speaking and returns at once."""

    @abc.abstractmethod
    def say(self, text: str) -> None: ...

    @abc.abstractmethod
    def progress(self) -> SpeechProgress: ...

    @abc.abstractmethod
    def interrupt(self) -> None: ...
