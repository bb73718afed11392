"""``handover bench sim``: real-time factor of the MuJoCo world with the 1 kHz impedance
controller running and objects on the table, the controller's step cost, and the time of
one 640x480 RGB-D frame."""

from __future__ import annotations

import os
import time

import numpy as np

from app.bench import Result, percentile
from hardware.hal import build_hal
from hardware.profile import load_profile

SIM_SECONDS = 10.0
TARGETS = ([0.55, 0.12, 0.25], [0.50, -0.15, 0.20], [0.62, -0.02, 0.30], [0.40, 0.20, 0.35])


def _pinned_to_one_core():
    """The goal is per core: pin this process to one CPU while timing the physics."""
    if hasattr(os, "sched_getaffinity"):
        before = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(before)})
        return before
    return None


def run() -> Result:
    result = Result("sim")
    hal = build_hal(load_profile("sim"))
    with hal:
        world, arm = hal.world, hal.arm
        affinity = _pinned_to_one_core()
        try:
            warm = arm.ee_pose()  # one short motion first: compiles every part of the loop
            warm[:3, 3] += (0.0, 0.0, -0.02)
            arm.move_to_pose(warm, 0.2)
            world.advance(0.5)
            start_wall, start_sim = time.perf_counter(), world.time
            i = 0
            while world.time - start_sim < SIM_SECONDS:
                pose = arm.ee_pose()
                pose[:3, 3] = TARGETS[i % len(TARGETS)]
                arm.move_to_pose(pose, 0.5)
                i += 1
                for _ in range(40):
                    world.advance(0.05)
                    if arm.motion_progress().status.value != "running":
                        break
            wall = time.perf_counter() - start_wall
            result.figures["rtf"] = round((world.time - start_sim) / wall, 2)
            result.figures["motions"] = i
            # controller cost per step, timed around the controller alone
            costs = []
            for _ in range(3000):
                t0 = time.perf_counter_ns()
                world._read_robot()
                world.data.ctrl[:7] = world._arm_torque(world.config.timestep_s)
                costs.append((time.perf_counter_ns() - t0) / 1000.0)
                world.advance(world.config.timestep_s)
            result.figures["ctrl_step_us_mean"] = round(float(np.mean(costs)), 2)
            result.figures["ctrl_step_us_p99"] = round(percentile(costs, 99), 2)
        finally:
            if affinity:
                os.sched_setaffinity(0, affinity)
        hal.camera.capture()
        times = []
        for _ in range(20):
            t0 = time.perf_counter()
            frame = hal.camera.capture()
            times.append((time.perf_counter() - t0) * 1000)
        result.figures["rgbd_640x480_ms_p50"] = round(percentile(times, 50), 2)
        result.figures["rgbd_640x480_ms_p99"] = round(percentile(times, 99), 2)
        assert frame.rgb.shape == (480, 640, 3)
    result.goal("rtf", ">=", 20)
    result.goal("rgbd_640x480_ms_p50", "<", 30)
    return result
