"""Child process: franky-sim's libfranka-protocol server driving the FR3 and hand of our own
MuJoCo world (table, objects, person, cameras, wrist F/T), so the arm, the camera images and
the person share one scene and one clock.

franky-sim answers libfranka on ``<host>:1337`` (robot) and ``<host>:1338`` (hand); its robot
model writes joint torques and finger forces, our world steps the physics, the person and the
F/T ring. The wrist F/T is served as an ATI Net F/T (RDT emulator) on the same host. The
parent reads the cameras, the person and the objects' ground truth, and waits for sim time,
over the socket it passes as file descriptor ``link_fd``; requests are answered between two
physics steps, so every answer describes one instant of the simulation. The sim time is
written after every step to the 8 bytes of file ``clock_fd`` (a little-endian double), which
the parent maps to read the clock without a round trip.

Started by ``hardware.franka.sim.FrankySim``: ``python -m hardware.franka.sim_server CONFIG``
with CONFIG a JSON object. Prints one line ``READY {...}`` once every port is bound, then runs
until SIGTERM or until its stdin closes (the parent is gone).
"""

from __future__ import annotations

import base64
import json
import mmap
import pickle
import signal
import struct
import sys
import threading
import time
from multiprocessing.connection import Connection

import numpy as np


def _die_with_parent(on_exit) -> None:
    """The parent holds our stdin open; end of file means it is gone (whichever of its
    threads started us), so nothing is left running."""

    def watch() -> None:
        try:
            while sys.stdin.read(1024):
                pass
        except (OSError, ValueError):
            pass
        on_exit()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def make_simulator(world):
    """franky-sim's simulator and robot classes over ``world`` (a ``MujocoWorld`` built with
    ``external_arm``)."""
    from franky_sim.base_simulator import BaseSimulator
    from franky_sim.mujoco_simulator import FrankaMujocoRobot

    model, data = world.model, world.data

    class WorldRobot(FrankaMujocoRobot):
        """The arm of our world. franky-sim's robot model drives its joints; the hand is our
        world's gripper model (a grasp closes until the fingers stall on the object, then
        squeezes with the commanded force, as the Franka Hand does; franky-sim's own hand
        only servoes to the commanded width). The external wrench estimate is filled in as
        the MuJoCo backend measures it: the net contact force on the robot, a held object's
        included (franky-sim itself reports zero)."""

        grasp_next = False  # set by the gripper server's start_grasp (see main)

        def set_hand_goal(self, width: float, max_velocity: float, max_force: float) -> None:
            speed = min(float(max_velocity), 0.1)
            if self.grasp_next:
                self.grasp_next = False
                world.gripper_grasp(float(width), speed, float(max_force))
            else:
                world.gripper_move(float(width), speed)

        def _get_hand_width(self) -> float:
            return world.gripper_width()

        def _pre_step(self) -> None:
            pass  # the world's gripper model runs in its own step

        @property
        def state(self):
            # libfranka reports the wrench the robot applies: the opposite of the environment's
            changes = {"O_F_ext_hat_K": (*(-world.external_force).tolist(), 0.0, 0.0, 0.0)}
            if self.errors:
                flags = tuple(i in self.errors for i in range(ERROR_FLAGS))
                changes.update(last_motion_errors=flags, reflex_reason=flags)
            return super().state.replace(**changes)

    WorldRobot.errors = ()  # indices of the error flags the next states report (see below)

    class WorldSimulator(BaseSimulator):
        def __init__(self) -> None:
            super().__init__()
            q = tuple(float(x) for x in data.qpos[world.arm_qadr])
            width = float(np.sum(data.qpos[world.finger_qadr]))
            self.robot = WorldRobot(initial_q=q, initial_hand_width=width)

        def _start(self) -> None:
            self.robot._attach_to_scene(model, data, "")

        def _get_robots(self):
            return [self.robot]

        def _step(self) -> None:
            world.step()

    return WorldSimulator()


# the flag's index among the robot state's error flags (libfranka-common's robot::Error enum)
COMMUNICATION_CONSTRAINTS_VIOLATION = 25
ERROR_FLAGS = 41  # the error flags in franky-sim's robot state (last_motion_errors)
MAX_MISSED_COMMANDS = 20  # an FR3 stops after 20 control cycles in a row without a command


def enforce_communication_constraints(robot_server, robot,
                                      max_missed: int = MAX_MISSED_COMMANDS) -> None:
    """What an FR3's Control does and franky-sim does not: a motion whose controller misses
    ``max_missed`` 1 ms cycles in a row (a starved control loop) is aborted with a reflex,
    ``communication_constraints_violation``, and the arm holds where it is. franky-sim would
    instead keep the last command and jump to the late one, and a jump yanks the hand (the
    wrist F/T reads tens of newtons after a 50 ms stall; issue 20). The error flags clear with
    the next motion (franky recovers from errors before it starts one)."""
    from franky_sim.franka_robot_protocol import MoveStatus, RobotCommand
    from franky_sim.franka_server import BaseCommand

    post_process, start_motion = robot_server._post_process_commands, robot_server.start_motion
    missed = 0

    def guarded_post_process() -> None:
        nonlocal missed
        fresh = robot_server._FrankaRobotServer__has_new_command
        missed = 0 if fresh or not robot_server.current_motion_id else missed + 1
        if missed >= max_missed:
            motion_id, missed = robot_server.current_motion_id, 0
            robot.errors = (COMMUNICATION_CONSTRAINTS_VIOLATION,)
            robot_server.stop_motion(send_preemption_signal=False)
            BaseCommand.send_response(robot_server._tcp_socket, RobotCommand.kMove, motion_id,
                                      MoveStatus.kReflexAborted)
        post_process()

    def clearing_start_motion(*args, **kwargs):
        nonlocal missed
        robot.errors, missed = (), 0
        return start_motion(*args, **kwargs)

    robot_server._post_process_commands = guarded_post_process
    robot_server.start_motion = clearing_start_motion


class Link:
    """Answers the parent's requests between physics steps (see ``hardware.franka.sim``)."""

    def __init__(self, conn: Connection, world) -> None:
        self.conn, self.world = conn, world
        self.closed = False

    def after_step(self, _sim=None) -> None:
        if self.closed:
            return
        try:
            while self.conn.poll():
                self._handle(self.conn.recv())
        except (EOFError, OSError):
            self.closed = True

    def _send(self, *reply) -> None:
        try:
            self.conn.send(reply)
        except (OSError, ValueError):
            self.closed = True

    def _handle(self, request: tuple) -> None:
        w, (rid, op, *args) = self.world, request
        try:
            if op == "capture":
                result = w.capture(*args)
            elif op == "camera_fovy_deg":
                result = w.camera_fovy_deg(*args)
            elif op == "camera_pose_cv":
                result = w.camera_pose_cv(*args)
            elif op == "human":
                result = w.human_snapshot()
            elif op == "walk_human_to":
                result = w.walk_human_to(tuple(args[0]))
            elif op == "human_hears":
                result = w.human_hears(args[0])
            elif op == "object_truth":
                result = w.object_truth()
            else:
                raise ValueError(f"unknown request {op!r}")
        except Exception as exc:  # noqa: BLE001 - the parent gets the reason, the sim runs on
            self._send(rid, "error", f"{type(exc).__name__}: {exc}")
            return
        self._send(rid, "ok", result)


STEP_S = 0.001  # franky-sim's control cycle: one physics step per libfranka packet
MAX_BEHIND_S = 0.05  # further behind than this (a loaded machine): resume pacing from now


def run_paced(server, wall_per_sim_s: float) -> None:
    """franky-sim's own loop sleeps 1 ms minus the step's cost after every step; each sleep
    overshoots (timer slack, a virtual machine's scheduler), so it ran at 0.6 x real time
    here with no client at all. This one keeps an absolute schedule: an overshoot is made up
    by the steps after it. ``wall_per_sim_s`` 0 steps as fast as the CPU allows."""
    period = STEP_S * wall_per_sim_s
    server.running = True
    due = time.monotonic()
    while server.running:
        server.run_once(realtime=False)
        if period <= 0:
            continue
        due += period
        ahead = due - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -MAX_BEHIND_S:
            due = time.monotonic()


def main() -> None:
    import os

    from hardware.netguard import install_guard

    install_guard()  # the parent's loopback-only mode holds in this process too
    config = json.loads(sys.argv[1])
    os.environ.setdefault("MUJOCO_GL", "egl")
    import franky_sim

    from hardware.mujoco.world import MujocoWorld
    from hardware.netft.emulator import RDTEmulator

    world_config, scene, human = pickle.loads(base64.b64decode(config["world"]))
    world = MujocoWorld(world_config, scene, human)
    sim = make_simulator(world)
    sim.init()
    server = franky_sim.SimulationServer(sim, hostname_candidates=[config["host"]])
    try:
        server.init()
    except OSError as exc:
        print(f"FAILED cannot bind {config['host']}:1337/1338: {exc}", flush=True)
        sys.exit(3)

    enforce_communication_constraints(server.robot_servers[0], sim.robot)
    gripper_server = server.robot_servers[0].gripper_server
    start_grasp = gripper_server.start_grasp

    def grasp(*args, **kwargs):
        sim.robot.grasp_next = True
        start_grasp(*args, **kwargs)

    gripper_server.start_grasp = grasp

    wrench = np.zeros(6)
    lock = threading.Lock()

    def after_step(_sim) -> None:
        with lock:
            wrench[:] = world.data.sensordata[:6]  # force then torque (checked by the world)

    sim.register_post_step_callback(after_step)
    clock = mmap.mmap(int(config["clock_fd"]), 8)

    def publish_time(_sim) -> None:
        struct.pack_into("<d", clock, 0, world.data.time)

    publish_time(sim)
    sim.register_post_step_callback(publish_time)
    link = Link(Connection(int(config["link_fd"])), world)
    sim.register_post_step_callback(link.after_step)
    ft = config.get("ft")
    emulator = None
    ready = {"host": server.robot_servers[0].hostname}
    if ft:
        def source() -> list[float]:
            with lock:
                return wrench.tolist()

        emulator = RDTEmulator(source, config["host"], ft["port"], rate_hz=ft["rate_hz"],
                               counts_per_force=ft["counts_per_force"],
                               counts_per_torque=ft["counts_per_torque"],
                               http_port=ft.get("http_port"))
        try:
            emulator.start()
        except OSError as exc:
            print(f"FAILED cannot bind the F/T emulator on {config['host']}: {exc}", flush=True)
            server.cleanup()
            sys.exit(3)
        ready.update(ft_port=emulator.port, ft_url=emulator.http_url)

    def on_term(*_args) -> None:
        server.running = False

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    _die_with_parent(on_term)
    print("READY " + json.dumps(ready), flush=True)
    try:
        run_paced(server, float(config.get("realtime", 1.0)))
    finally:
        if emulator is not None:
            emulator.stop()
        server.cleanup()
        world.close()


if __name__ == "__main__":
    main()
