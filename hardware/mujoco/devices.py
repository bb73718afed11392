"""HAL drivers of the MuJoCo backend: thin views onto one shared ``MujocoWorld``.

Each call goes through ``world.access(name)``, so a device that stops answering (an
injected fault, or a world that no longer steps) raises ``DeviceFault`` in bounded time.
"""

from __future__ import annotations

import math

import numpy as np

from hardware.fr3 import GRIPPER_MAX_WIDTH_M, HOME_Q
from hardware.interfaces import (
    Arm,
    Camera,
    CommandRejected,
    DeviceNotConnected,
    ForceTorqueSensor,
    Gripper,
    HumanSensor,
    HumanState,
    Intrinsics,
    JointState,
    MotionProgress,
    RGBDFrame,
    Wrench,
)
from hardware.mujoco.world import GRIPPER_MAX_FORCE_N, MujocoWorld


class _MujocoDevice:
    """Connection bookkeeping shared by the MuJoCo drivers."""

    def __init__(self, world: MujocoWorld, name: str) -> None:
        self.world = world
        self.name = name
        self._connected = False
        self.timeout_s = world.config.access_timeout_s

    def connect(self) -> None:
        with self.world.access(self.name):
            self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _access(self):
        if not self._connected:
            raise DeviceNotConnected(f"{self.name}: not connected")
        return self.world.access(self.name)


def _vec(a: np.ndarray, digits: int = 4) -> list[float]:
    return [round(float(x), digits) for x in a]


class MujocoArm(_MujocoDevice, Arm):
    def __init__(self, world: MujocoWorld, stiffness_n_per_m: float = 2000.0,
                 rotational_stiffness_nm_per_rad: float = 120.0) -> None:
        super().__init__(world, "arm")
        self._stiffness = (stiffness_n_per_m, rotational_stiffness_nm_per_rad)

    def connect(self) -> None:
        super().connect()
        with self._access():
            self.world.stiffness = self._stiffness

    def disconnect(self) -> None:
        if self._connected:
            with self.world.access(self.name):
                self.world.stop_arm("disconnected")
        super().disconnect()

    @property
    def home_joints(self) -> np.ndarray:
        return np.array(HOME_Q)

    def joint_state(self) -> JointState:
        with self._access():
            d, w = self.world.data, self.world
            return JointState(d.qpos[w.arm_qadr].copy(), d.qvel[w.arm_dadr].copy(),
                              d.actuator_force[:7].copy(), w.time)

    def ee_pose(self) -> np.ndarray:
        with self._access():
            return self.world.controller.pose

    def ee_speed(self) -> float:
        with self._access():
            return float(np.linalg.norm(self.world.controller.tcp_velocity[:3]))

    def move_to_pose(self, pose: np.ndarray, speed_mps: float | None = None) -> None:
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise CommandRejected("arm: a target pose must be a finite 4x4 transform")
        if speed_mps is not None and not speed_mps > 0:
            raise CommandRejected(f"arm: speed must be positive, got {speed_mps}")
        with self._access():
            self.world.move_to_pose(pose, speed_mps)

    def move_to_joints(self, q: np.ndarray, speed_scale: float = 0.5,
                       max_tcp_mps: float | None = None) -> None:
        q = np.asarray(q, dtype=float)
        w = self.world
        lower = w.controller.lower
        upper = w.controller.upper
        if q.shape != (7,) or np.any(q < lower) or np.any(q > upper):
            raise CommandRejected("arm: joint target outside the joint limits")
        if not 0 < speed_scale <= 1:
            raise CommandRejected(f"arm: speed_scale must be in (0, 1], got {speed_scale}")
        if max_tcp_mps is not None and not max_tcp_mps > 0:
            raise CommandRejected(f"arm: max_tcp_mps must be positive, got {max_tcp_mps}")
        with self._access():
            w.move_to_joints(q, speed_scale, max_tcp_mps)

    def motion_progress(self) -> MotionProgress:
        with self._access():
            m = self.world.motion
            return MotionProgress(m.status, m.message, m.position_error_m,
                                  m.orientation_error_rad)

    def stop(self) -> None:
        with self._access():
            self.world.stop_arm()

    def set_stiffness(self, translational_n_per_m: float, rotational_nm_per_rad: float) -> None:
        if not (0 < translational_n_per_m <= 5000 and 0 < rotational_nm_per_rad <= 300):
            raise CommandRejected("arm: stiffness out of range (0..5000 N/m, 0..300 N·m/rad)")
        with self._access():
            self._stiffness = (translational_n_per_m, rotational_nm_per_rad)
            self.world.stiffness = self._stiffness

    def set_speed_limit(self, max_tcp_speed_mps: float) -> None:
        with self._access():
            self.world.set_safety_speed(max_tcp_speed_mps)

    def external_wrench(self) -> Wrench:
        with self._access():
            return Wrench(self.world.external_force.copy(), np.zeros(3), "base", self.world.time)

    def read(self) -> dict:
        js, pose = self.joint_state(), self.ee_pose()
        return {"joint_positions_rad": _vec(js.position), "tcp_position_m": _vec(pose[:3, 3]),
                "motion": self.motion_progress().status.value}


class MujocoGripper(_MujocoDevice, Gripper):
    max_width_m = GRIPPER_MAX_WIDTH_M

    def __init__(self, world: MujocoWorld) -> None:
        super().__init__(world, "gripper")

    def open(self, width_m: float | None = None, speed_mps: float = 0.1) -> None:
        width = self.max_width_m if width_m is None else width_m
        if not 0 <= width <= self.max_width_m or not 0 < speed_mps <= 0.2:
            raise CommandRejected(f"gripper: width must be 0..{self.max_width_m} m and speed "
                                  "0..0.2 m/s")
        with self._access():
            self.world.gripper_move(width, speed_mps)

    def grasp(self, width_m: float, speed_mps: float = 0.05, force_n: float = 40.0) -> None:
        if not 0 <= width_m <= self.max_width_m or not 0 < force_n <= GRIPPER_MAX_FORCE_N:
            raise CommandRejected(f"gripper: width 0..{self.max_width_m} m, force "
                                  f"0..{GRIPPER_MAX_FORCE_N:.0f} N")
        with self._access():
            self.world.gripper_grasp(width_m, speed_mps, force_n)

    def width(self) -> float:
        with self._access():
            return self.world.gripper_width()

    def is_grasped(self) -> bool:
        with self._access():
            return self.world.gripper_is_grasped()

    def is_moving(self) -> bool:
        with self._access():
            return self.world.gripper.moving

    def read(self) -> dict:
        return {"width_m": round(self.width(), 4), "grasped": self.is_grasped()}


class MujocoForceTorque(_MujocoDevice, ForceTorqueSensor):
    frame = "ft_sensor"

    def __init__(self, world: MujocoWorld) -> None:
        super().__init__(world, "ft_sensor")
        self._bias = np.zeros(6)

    def wrench(self) -> Wrench:
        with self._access():
            raw = self.world.ft_raw() - self._bias
            return Wrench(raw[:3], raw[3:], self.frame, self.world.time)

    def tare(self) -> None:
        with self._access():
            recent = self.world.ft_history(self.world.time - 0.02)  # the last 20 samples
            self._bias = recent[:, 1:].mean(axis=0) if len(recent) else self.world.ft_raw()

    def history(self, since_s: float) -> tuple[np.ndarray, np.ndarray]:
        with self._access():
            rows = self.world.ft_history(since_s)
        return rows[:, 0], rows[:, 1:4] - self._bias[:3]

    def read(self) -> dict:
        w = self.wrench()
        return {"frame": w.frame, "force_n": _vec(w.force, 3), "torque_nm": _vec(w.torque, 4),
                "stamp_s": round(w.stamp_s, 4)}


class MujocoCamera(_MujocoDevice, Camera):
    def __init__(self, world: MujocoWorld, name: str = "table_cam", width: int = 640,
                 height: int = 480, device_name: str = "camera") -> None:
        super().__init__(world, device_name)
        self.camera_name, self.width, self.height = name, width, height

    def intrinsics(self) -> Intrinsics:
        fovy = math.radians(self.world.camera_fovy_deg(self.camera_name))
        f = (self.height / 2) / math.tan(fovy / 2)
        return Intrinsics(self.width, self.height, f, f, (self.width - 1) / 2,
                          (self.height - 1) / 2)

    def pose(self) -> np.ndarray:
        with self._access():
            return self.world.camera_pose_cv(self.camera_name)

    def capture(self) -> RGBDFrame:
        with self._access():
            rgb, depth, pose, t = self.world.capture(self.camera_name, self.width, self.height)
        return RGBDFrame(rgb, depth, self.intrinsics(), pose, t)

    def read(self) -> dict:
        frame = self.capture()
        valid = frame.depth[frame.depth > 0]
        return {"camera": self.camera_name, "width": self.width, "height": self.height,
                "depth_min_m": round(float(valid.min()), 3) if valid.size else None,
                "depth_max_m": round(float(valid.max()), 3) if valid.size else None,
                "rgb_mean": round(float(frame.rgb.mean()), 1)}


class MujocoHumanSensor(_MujocoDevice, HumanSensor):
    def __init__(self, world: MujocoWorld) -> None:
        super().__init__(world, "human")

    def human_state(self) -> HumanState:
        with self._access():
            return HumanState(*self.world.human_snapshot())

    def read(self) -> dict:
        s = self.human_state()
        return {"body_position_m": _vec(s.body_position, 3),
                "hand_position_m": _vec(s.hand_position, 3), "hand_closed": s.hand_closed}
