"""One simulated world behind every HAL interface of the MuJoCo backend.

The world owns the MuJoCo model, the 1 kHz arm and gripper controllers, the simulated
person and the renderers. It is stepped either in lockstep (``advance``: sim time runs as
fast as the CPU allows, deterministic for a seed) or in real-time pacing (``start_realtime``,
for the console). Every access goes through ``access()``, which bounds how long a caller can
wait and turns an injected fault into ``DeviceFault``.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco

from hardware.fr3 import ARM_JOINTS, FINGER_JOINTS, GRIPPER_MAX_WIDTH_M, HOME_Q
from hardware.interfaces import DeviceFault, MotionStatus
from hardware.mujoco.controller import (
    REACHED_POS_M,
    REACHED_ROT_RAD,
    REACHED_SPEED_MPS,
    ArmController,
    CartesianPath,
    ControlGains,
    JointPath,
    MotionState,
    pose_error,
)
from hardware.mujoco.human import HumanConfig, SimulatedHuman
from hardware.mujoco.objects import SPECS
from hardware.mujoco.scene import (
    PERSON_CAMERA,
    PERSON_SEGMENTS,
    SceneSpec,
    scene_assets,
    world_mjcf,
)

FT_HISTORY = 2048  # samples (about 2 s at 1 kHz) kept for ForceTorqueSensor.history
GRIPPER_MAX_FORCE_N = 70.0
JOINT_SPEED_RAD_S = 2.0
MOTION_TIMEOUT_MARGIN_S = 3.0


@dataclass(frozen=True)
class WorldConfig:
    timestep_s: float = 0.001
    seed: int = 0
    max_tcp_speed_mps: float = 1.0
    max_contact_force_n: float = 60.0
    ft_noise_n: float = 0.05
    depth_noise_m: float = 0.0005
    gains: ControlGains = field(default_factory=ControlGains)
    access_timeout_s: float = 1.0
    # The arm's joint torques come from outside (franky-sim's robot model writes them to
    # qfrc_applied); our arm controller then only settles the start pose.
    external_arm: bool = False


@dataclass
class GripperState:
    mode: str = "move"  # move | grasp
    target_width: float = GRIPPER_MAX_WIDTH_M
    speed: float = 0.1
    force: float = 0.0
    ref_width: float = GRIPPER_MAX_WIDTH_M
    moving: bool = False
    contact: bool = False
    stall_time: float = 0.0


class MujocoWorld:
    def __init__(self, config: WorldConfig, scene: SceneSpec, human: HumanConfig) -> None:
        self.config = config
        self.lock = threading.RLock()
        # device calls waiting for the lock: the real-time stepper lets them in between two
        # batches of steps (a lock is not fair: a stepper that is behind would re-take it at
        # once, and a call on a loaded machine timed out as if the simulation had stopped)
        self._waiting = 0
        self._waiting_lock = threading.Lock()
        self.faults: dict[str, str] = {}  # device name -> "error" | "silent"
        self._rt_thread: threading.Thread | None = None
        self._rt_stop = threading.Event()
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.load(scene, human)

    # ------------------------------------------------------------ set-up

    def load(self, scene: SceneSpec, human: HumanConfig) -> None:
        with self.lock:
            self.scene = scene
            self.model = mujoco.MjModel.from_xml_string(world_mjcf(scene, self.config.timestep_s),
                                                        scene_assets(scene))
            self.data = mujoco.MjData(self.model)
            self._close_renderers()
            m = self.model
            self.arm_qadr = np.array([m.joint(j).qposadr[0] for j in ARM_JOINTS])
            self.arm_dadr = np.array([m.joint(j).dofadr[0] for j in ARM_JOINTS])
            self.finger_qadr = np.array([m.joint(j).qposadr[0] for j in FINGER_JOINTS])
            self.finger_dadr = np.array([m.joint(j).dofadr[0] for j in FINGER_JOINTS])
            if list(self.arm_qadr) + list(self.finger_qadr) != list(range(9)) or \
                    list(self.arm_dadr) + list(self.finger_dadr) != list(range(9)):
                raise RuntimeError("the arm's joints must come first in the world model")
            self._zero3 = np.zeros(3)
            lower = np.array([m.joint(j).range[0] for j in ARM_JOINTS])
            upper = np.array([m.joint(j).range[1] for j in ARM_JOINTS])
            self.controller = ArmController(lower, upper, np.array(HOME_Q), self.config.gains)
            self.tcp_site = m.site("tcp").id
            self.ft_force_adr = m.sensor("ft_force").adr[0]
            self.ft_torque_adr = m.sensor("ft_torque").adr[0]
            if (self.ft_force_adr, self.ft_torque_adr) != (0, 3):
                raise RuntimeError("the F/T sensor must be the world's first sensor")
            self.hand_act = m.actuator("hand").id
            self.human_body_mocap = m.body("human_body").mocapid[0]
            self.human_hand_mocap = m.body("human_hand").mocapid[0]
            self.segment_mocap = [m.body(n).mocapid[0] for n, *_ in PERSON_SEGMENTS]
            self.segment_geom = [m.geom(n).id for n, *_ in PERSON_SEGMENTS]
            self._synced: tuple[np.ndarray, np.ndarray] | None = None
            self._segments_posed = False
            self._mat = np.zeros(9)
            self.object_bodies = [m.body(f"obj{i}").id for i in range(len(scene.objects))]
            self.object_masses = [float(m.body_subtreemass[b]) for b in self.object_bodies]
            robot_root = m.body("fr3_link0").id
            self.robot_geom = np.array([self._descends(m.geom_bodyid[g], robot_root)
                                        for g in range(m.ngeom)])
            self.table_geom = m.geom("table").id
            self.rng = np.random.default_rng(self.config.seed)
            self.data.qpos[self.arm_qadr] = HOME_Q
            self.data.qpos[self.finger_qadr] = GRIPPER_MAX_WIDTH_M / 2
            mujoco.mj_forward(m, self.data)
            self.human = SimulatedHuman(human)
            self._sync_human()
            self._read_robot()
            self.hold_pose = self.controller.pose.copy()
            self.path: CartesianPath | JointPath | None = None
            self.motion = MotionState()
            self.motion_deadline = 0.0
            self.motion_speed = self.config.max_tcp_speed_mps
            self.safety_speed = self.config.max_tcp_speed_mps
            self.stiffness = (self.config.gains.translational, self.config.gains.rotational)
            self.gripper = GripperState()
            self.contact_force = 0.0
            self.max_contact_force = 0.0
            self.external_force = np.zeros(3)
            self.steps = 0
            self.ft_ring = np.zeros((FT_HISTORY, 7))  # sim time, then the noise-free wrench
            self.grip_applied: np.ndarray | None = None
            self.external_arm = False
            for _ in range(100):  # settle under control so the first readings are steady
                self._step()
            self.external_arm = self.config.external_arm

    @property
    def hold_pose(self) -> np.ndarray:
        return self._hold_pose

    @hold_pose.setter
    def hold_pose(self, pose: np.ndarray) -> None:
        self._hold_pose = pose
        self._hold_pos = np.ascontiguousarray(pose[:3, 3])
        self._hold_rot = np.ascontiguousarray(pose[:3, :3])

    def _descends(self, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = self.model.body_parentid[body]
        return False

    # ------------------------------------------------------------ access

    @contextlib.contextmanager
    def access(self, device: str):
        """Hold the world for one device call, or raise ``DeviceFault`` in bounded time."""
        fault = self.faults.get(device)
        if fault == "silent":
            time.sleep(self.config.access_timeout_s)
            raise DeviceFault(f"{device}: no answer within {self.config.access_timeout_s:.1f} s")
        if fault:
            raise DeviceFault(f"{device}: {fault}")
        with self._waiting_lock:
            self._waiting += 1
        try:
            got = self.lock.acquire(timeout=self.config.access_timeout_s)
        finally:
            with self._waiting_lock:
                self._waiting -= 1
        if not got:
            raise DeviceFault(f"{device}: no answer within {self.config.access_timeout_s:.1f} s "
                              "(the simulation is not stepping)")
        try:
            yield
        finally:
            self.lock.release()

    def inject_fault(self, device: str, mode: str = "silent") -> None:
        """Test hook: ``silent`` makes the device stop answering, anything else is an error."""
        self.faults[device] = mode

    def clear_faults(self) -> None:
        self.faults.clear()

    @property
    def time(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------ stepping

    def advance(self, seconds: float) -> None:
        """Lockstep: run ``seconds`` of sim time now."""
        n = max(1, round(seconds / self.config.timestep_s))
        with self.lock:
            for _ in range(n):
                self._step()

    def start_realtime(self, rate: float = 1.0) -> None:
        """Step in a background thread, keeping sim time at ``rate`` x wall time."""
        if self._rt_thread is not None:
            return
        self._rt_stop.clear()

        def run() -> None:
            wall0, sim0 = time.monotonic(), self.time
            while not self._rt_stop.is_set():
                behind = sim0 + (time.monotonic() - wall0) * rate - self.time
                if behind <= 0:
                    time.sleep(0.002)
                    continue
                n = min(int(behind / self.config.timestep_s) + 1, 20)
                with self.lock:
                    for _ in range(n):
                        self._step()
                while self._waiting and not self._rt_stop.is_set():
                    time.sleep(0.0002)
                if behind > 0.5:  # the CPU cannot keep up: drop the backlog, stay responsive
                    wall0, sim0 = time.monotonic(), self.time

        self._rt_thread = threading.Thread(target=run, name="mujoco-realtime", daemon=True)
        self._rt_thread.start()

    def stop_realtime(self) -> None:
        if self._rt_thread is not None:
            self._rt_stop.set()
            self._rt_thread.join(timeout=2.0)
            self._rt_thread = None

    def open(self) -> None:
        """Nothing to start: this world lives in this process (``SimWorld.open`` starts one)."""

    def close(self) -> None:
        self.stop_realtime()
        self._close_renderers()

    def _close_renderers(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers = {}

    def _read_robot(self) -> None:
        # arm and finger joints come first in qpos and qvel (checked in load())
        self.controller.update_kinematics(self.data.qpos[:9], self.data.qvel[:9])

    def _step(self) -> None:
        d, dt = self.data, self.config.timestep_s
        self._check_contacts()
        if self.external_arm:
            d.ctrl[:7] = 0.0
        else:
            self._read_robot()
            d.ctrl[:7] = self._arm_torque(dt)
        d.ctrl[self.hand_act] = self._gripper_force(dt)
        if self.steps % 10 == 0:
            self._update_human(10 * dt)
        self._apply_grip()
        mujoco.mj_step(self.model, d)
        self.steps += 1
        row = self.ft_ring[self.steps % FT_HISTORY]
        row[0] = d.time
        row[1:] = d.sensordata[:6]  # force then torque (checked in load)

    # ------------------------------------------------------------ arm

    def _arm_torque(self, dt: float) -> np.ndarray:
        c, path, motion = self.controller, self.path, self.motion
        if motion.status == MotionStatus.RUNNING:
            v_max = min(self.motion_speed, self.safety_speed, self.config.max_tcp_speed_mps)
            if isinstance(path, CartesianPath):
                path.advance(dt, v_max)
                ref_pos, ref_rot, ref_vel = path.reference()
                tau = c.cartesian_torque(ref_pos, ref_rot, ref_vel, self.stiffness)
                if path.done and self.steps % 10 == 0:
                    self._finish_if_reached(path.goal)
                return tau
            path.advance(dt, v_max)
            tau = c.joint_torque(path.reference())
            err = float(np.max(np.abs(path.goal - self.data.qpos[self.arm_qadr])))
            if not path.done:
                self.motion_deadline = self.time + MOTION_TIMEOUT_MARGIN_S
            elif err < 0.01 and np.linalg.norm(c.tcp_velocity[:3]) < REACHED_SPEED_MPS:
                self._end_motion(MotionStatus.REACHED, "joint target reached")
                self.hold_pose = c.pose.copy()
            elif self.time > self.motion_deadline:
                self._end_motion(MotionStatus.FAILED, f"joint target not reached: error {err:.3f} rad")
                self.hold_pose = c.pose.copy()
            return tau
        return c.cartesian_torque(self._hold_pos, self._hold_rot, self._zero3, self.stiffness)

    def _finish_if_reached(self, goal: np.ndarray) -> None:
        """Called once the reference has arrived: reached, or failed when the arm does not
        converge within MOTION_TIMEOUT_MARGIN_S (unreachable target, obstruction)."""
        if self.motion_deadline == 0.0:
            self.motion_deadline = self.time + MOTION_TIMEOUT_MARGIN_S
        dp, dr = pose_error(goal, self.controller.pose)
        pe, re = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
        self.motion.position_error_m, self.motion.orientation_error_rad = pe, re
        speed = float(np.linalg.norm(self.controller.tcp_velocity[:3]))
        if self.time <= self.motion_deadline and pe < REACHED_POS_M and re < REACHED_ROT_RAD and speed < REACHED_SPEED_MPS:
            self.hold_pose = goal.copy()
            self._end_motion(MotionStatus.REACHED, f"reached within {pe * 1000:.1f} mm")
        elif self.time > self.motion_deadline:
            self.hold_pose = self.controller.pose.copy()
            self._end_motion(MotionStatus.FAILED,
                             f"target not reached: {pe * 1000:.0f} mm, {math.degrees(re):.0f} deg off")

    def _end_motion(self, status: MotionStatus, message: str) -> None:
        self.motion.status, self.motion.message = status, message
        self.path = None

    def move_to_pose(self, pose: np.ndarray, speed_mps: float | None) -> None:
        c = self.controller
        self.path = CartesianPath(c.pose, pose)
        self.motion_speed = min(speed_mps or self.config.max_tcp_speed_mps,
                                self.config.max_tcp_speed_mps)
        self._start_motion()

    def move_to_joints(self, q: np.ndarray, speed_scale: float,
                       max_tcp_mps: float | None = None) -> None:
        self.path = JointPath(self.data.qpos[self.arm_qadr], q, JOINT_SPEED_RAD_S * speed_scale)
        self.motion_speed = min(max_tcp_mps or self.config.max_tcp_speed_mps,
                                self.config.max_tcp_speed_mps)
        self._start_motion()

    def _start_motion(self) -> None:
        self.motion = MotionState(MotionStatus.RUNNING, "moving")
        self.motion_deadline = 0.0  # set once the reference has arrived at the goal

    def stop_arm(self, message: str = "stopped") -> None:
        """Hold the current pose from the next control step on."""
        self._read_robot()
        self.hold_pose = self.controller.pose.copy()
        if self.motion.status == MotionStatus.RUNNING:
            self._end_motion(MotionStatus.STOPPED, message)

    def set_safety_speed(self, v: float) -> None:
        """A speed cap from the safety layer; 0 pauses the running motion where it is."""
        self.safety_speed = max(0.0, v)

    def step(self) -> None:
        """One physics step, for a caller that owns the stepping (franky-sim's server loop)."""
        with self.lock:
            self._step()

    def _check_contacts(self) -> None:
        """The net contact force on the robot from everything else, as an arm's external
        wrench estimate feels it: a held object's included, so the squeeze of the fingers
        cancels and its weight, a pull on it or a knock against it remain. (Leaving out the
        fingers' contacts but not the palm's read 28 N while a ball was carried; issue 20.)"""
        d = self.data
        if not d.ncon:
            self.contact_force = 0.0
            return
        contact = d.contact  # (each attribute access builds a new view: read them once)
        geoms = contact.geom
        robot1, robot2 = self.robot_geom[geoms[:, 0]], self.robot_geom[geoms[:, 1]]
        touching = np.nonzero(robot1 ^ robot2)[0]
        if len(touching):
            f6 = np.zeros(6)
            local = np.empty((len(touching), 3))
            for row, i in enumerate(touching):
                mujoco.mj_contactForce(self.model, d, int(i), f6)
                local[row] = f6[:3]
            frames = contact.frame[touching].reshape(-1, 3, 3)
            sign = np.where(robot2[touching], 1.0, -1.0)
            total = np.einsum("kji,kj,k->i", frames, local, sign)
        else:
            total = np.zeros(3)
        self.external_force[:] = total
        self.contact_force = float(np.linalg.norm(total))
        self.max_contact_force = max(self.max_contact_force, self.contact_force)
        if self.contact_force > self.config.max_contact_force_n and \
                self.motion.status == MotionStatus.RUNNING:
            self.hold_pose = self.controller.pose.copy()
            self._end_motion(MotionStatus.FAILED, f"contact force {self.contact_force:.0f} N above "
                             f"the {self.config.max_contact_force_n:.0f} N limit")

    # ------------------------------------------------------------ gripper

    def gripper_width(self) -> float:
        return float(np.sum(self.data.qpos[self.finger_qadr]))

    def _gripper_force(self, dt: float) -> float:
        g, qpos, qvel = self.gripper, self.data.qpos, self.data.qvel
        w = float(qpos[7] + qpos[8])  # the fingers follow the arm's joints (checked in load)
        if g.contact:  # squeezing: each finger presses with the commanded force...
            if w > 0.001:
                return -2.0 * g.force
            # ...until the object has slipped out: closed on nothing, stop pressing
            g.contact, g.target_width, g.ref_width = False, 0.0, 0.0
        w_dot = float(qvel[7] + qvel[8])
        step = g.speed * dt
        g.ref_width += min(max(g.target_width - g.ref_width, -step), step)
        if g.mode == "grasp":
            if not g.contact and g.ref_width < w - 0.004 and abs(w_dot) < 0.01:
                g.stall_time += dt
                g.contact = g.stall_time > 0.02
            if g.contact:
                g.moving = False
                return -2.0 * g.force
        force = 2.0 * (3000.0 * (g.ref_width - w) - 60.0 * w_dot)
        g.moving = abs(g.target_width - w) > 0.002 or abs(w_dot) > 0.005
        return min(max(force, -2 * GRIPPER_MAX_FORCE_N), 2 * GRIPPER_MAX_FORCE_N)

    def gripper_move(self, width: float, speed: float) -> None:
        self.gripper = GripperState("move", width, speed, 0.0, self.gripper_width(), True)

    def gripper_grasp(self, width: float, speed: float, force: float) -> None:
        # close past the expected width so the fingers stall on the object and squeeze
        self.gripper = GripperState("grasp", 0.0, speed, force, self.gripper_width(), True)
        self.gripper_expected = width

    def gripper_is_grasped(self) -> bool:
        g, w = self.gripper, self.gripper_width()
        return g.mode == "grasp" and g.contact and 0.002 < w < GRIPPER_MAX_WIDTH_M - 0.002

    # ------------------------------------------------------------ F/T sensor

    def ft_raw(self) -> np.ndarray:
        """Wrench the hand exerts on the flange, in the sensor frame, with sensor noise."""
        d = self.data
        f = d.sensordata[self.ft_force_adr: self.ft_force_adr + 3]
        t = d.sensordata[self.ft_torque_adr: self.ft_torque_adr + 3]
        noise = self.rng.normal(0.0, self.config.ft_noise_n, 6) * np.array([1, 1, 1, .02, .02, .02])
        return np.concatenate((f, t)) + noise

    def ft_history(self, since_s: float) -> np.ndarray:
        """Rows (time, wrench) of the samples newer than ``since_s``, oldest first, with
        sensor noise."""
        order = np.roll(np.arange(FT_HISTORY), -(self.steps % FT_HISTORY) - 1)
        rows = self.ft_ring[order]
        rows = rows[(rows[:, 0] > since_s) & (rows[:, 0] > 0)].copy()
        noise = self.rng.normal(0.0, self.config.ft_noise_n, (len(rows), 6))
        rows[:, 1:] += noise * np.array([1, 1, 1, .02, .02, .02])
        return rows

    # ------------------------------------------------------------ person

    def _object_observations(self) -> list[tuple[np.ndarray, np.ndarray]]:
        d, out = self.data, []
        for b in self.object_bodies:  # the person looks at (and grips) the object's middle
            pos = d.xipos[b].copy()
            vel = d.cvel[b][3:].copy()
            out.append((pos, vel))
        return out

    def _update_human(self, dt: float) -> None:
        self.human.update(self.time, dt, self._object_observations())
        self._sync_human()

    def _sync_human(self) -> None:
        h, d = self.human, self.data
        if self._synced is not None and np.array_equal(self._synced[0], h.body) and \
                np.array_equal(self._synced[1], h.hand):
            return  # nobody moved
        self._synced = (h.body.copy(), h.hand.copy())
        d.mocap_pos[self.human_body_mocap] = h.body
        d.mocap_pos[self.human_hand_mocap] = h.hand
        self._segments_posed = False  # the arms follow at the next render (only a camera sees them)

    def _pose_segments(self) -> None:
        """The arms' segments where the person's arms now are: before a render, not every
        step (they collide with nothing; posing them costs 0.25 ms)."""
        if self._segments_posed:
            return
        self._segments_posed = True
        d = self.data
        for mocap, geom, (a, b) in zip(self.segment_mocap, self.segment_geom,
                                       self.human.segments()):
            d.mocap_pos[mocap] = (a + b) / 2
            axis = b - a
            length = float(np.linalg.norm(axis))
            if length > 1e-6:  # a capsule's z along the segment, half its length long
                u = axis / length
                q = np.array([1.0 + u[2], -u[1], u[0], 0.0])
                n = float(np.linalg.norm(q))
                q = q / n if n > 1e-6 else np.array([0.0, 1.0, 0.0, 0.0])
                d.mocap_quat[mocap] = q
                self.model.geom_size[geom][1] = length / 2
                mujoco.mju_quat2Mat(self._mat, q)
                d.geom_xmat[geom] = self._mat
            # drawn from geom_xpos now (the next step computes the same from the mocap pose);
            # the rest of the state is left as the step made it
            d.geom_xpos[geom] = d.mocap_pos[mocap]

    def _apply_grip(self) -> None:
        d = self.data
        if self.grip_applied is not None:
            d.xfrc_applied[self.object_bodies, :3] = 0.0
            self.grip_applied = None
        if self.human.hand_closed and self.human.target_object is not None:
            i = self.human.target_object
            b = self.object_bodies[i]
            f = self.human.grip_force(d.xipos[b], d.cvel[b][3:],
                                      self.object_masses[i] * -self.model.opt.gravity[2])
            d.xfrc_applied[b, :3] = f
            self.grip_applied = f

    def walk_human_to(self, xy: tuple[float, float]) -> None:
        with self.lock:
            self.human.walk_to(xy)

    def human_hears(self, text: str) -> None:
        """The person hears the robot say ``text``."""
        with self.lock:
            self.human.hear(text)

    def human_snapshot(self) -> tuple[np.ndarray, np.ndarray, bool, float, float]:
        """Body and hand positions, whether the hand is closed, the sim time and the
        person's height."""
        h = self.human
        return h.body.copy(), h.hand.copy(), h.hand_closed, self.time, h.config.height_m

    # ------------------------------------------------------------ cameras

    def render(self, camera: str, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """RGB (uint8) and metric depth (float32, metres along the optical axis), both read
        from one render pass."""
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height, width)
        r = self._renderers[key]
        self._pose_segments()
        if camera == PERSON_CAMERA.name:  # the arm drawn by its collision meshes: 8 ms, not 45
            if not hasattr(self, "_coarse"):
                self._coarse = mujoco.MjvOption()
                self._coarse.geomgroup[:] = (1, 1, 0, 1, 0, 0)
            r.update_scene(self.data, camera=camera, scene_option=self._coarse)
        else:
            r.update_scene(self.data, camera=camera)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        zbuf = np.empty((height, width), dtype=np.float32)
        r._gl_context.make_current()
        mujoco.mjr_render(r._rect, r._scene, r._mjr_context)
        mujoco.mjr_readPixels(rgb, zbuf, r._rect, r._mjr_context)
        # OpenGL reads bottom-up; undo the reversed-Z perspective projection (as Renderer does)
        rgb, zbuf = rgb[::-1], zbuf[::-1]
        extent = self.model.stat.extent
        near = np.float32(self.model.vis.map.znear * extent)
        far = np.float32(self.model.vis.map.zfar * extent)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        depth = (d / (zbuf.astype(np.float64) + c)).astype(np.float32)
        if self.config.depth_noise_m > 0:
            depth += self.config.depth_noise_m * self.rng.standard_normal(depth.shape,
                                                                          dtype=np.float32)
        depth[(depth > 5.0) | ~np.isfinite(depth)] = 0.0  # nothing within range: a hole
        return np.ascontiguousarray(rgb), depth

    def capture(self, camera: str, width: int, height: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """RGB, depth, the camera's pose (OpenCV convention) and the sim time of one frame."""
        rgb, depth = self.render(camera, width, height)
        return rgb, depth, self.camera_pose_cv(camera), self.time

    def camera_pose_cv(self, camera: str) -> np.ndarray:
        """Camera pose in the OpenCV optical convention (z forward, y down)."""
        cam = self.model.camera(camera).id
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[cam].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        pose[:3, 3] = self.data.cam_xpos[cam]
        return pose

    def camera_fovy_deg(self, camera: str) -> float:
        return float(self.model.cam_fovy[self.model.camera(camera).id])

    # ------------------------------------------------------------ ground truth (scoring only)

    def object_truth(self) -> list[dict]:
        """Where each object really is: for tests and scoring, never for the pipeline."""
        out = []
        for i, (obj, b) in enumerate(zip(self.scene.objects, self.object_bodies)):
            out.append({"index": i, "kind": obj.kind, "color": obj.color,
                        "position": self.data.xpos[b].copy(),
                        "com": self.data.xipos[b].copy(),
                        "height_m": SPECS[obj.kind].height_m,
                        "held_by_human": self.human.hand_closed and self.human.target_object == i})
        return out
