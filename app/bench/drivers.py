"""``handover bench drivers``: the real-device drivers over loopback.

- Net F/T: the RDT sample rate the driver sustains from the emulator streaming at 1 kHz, the
  packets lost, and the age of the newest sample when a behaviour reads it (100 Hz ticks).
- franky against franky-sim: command-to-state round trip (a joint motion is sent; the time
  until the robot's state, as the HAL reads it, carries the new commanded position ``q_d``),
  median and p99; and the time from ``stop()`` at about 0.3 m/s to the arm standing still
  (TCP speed below 5 mm/s), on franky-sim (on the robot's clock, which is sim time, and on the
  wall) and on the MuJoCo backend (sim time).
"""

from __future__ import annotations

import time

import numpy as np

from app.bench import Result, percentile

NETFT_RATE_HZ = 1000.0
NETFT_SECONDS = 3.0
TICK_HZ = 100.0
ROUND_TRIPS = 40
ESTOPS = 5
STILL_MPS = 0.005


def _netft(result: Result) -> None:
    """The emulator runs in a process of its own, as a sensor is a machine of its own: the
    figures are the driver's, not those of two threads sharing one interpreter."""
    import subprocess
    import sys

    from hardware.netft import NetFTSensor

    emu = subprocess.Popen([sys.executable, "-m", "hardware.netft.emulator", "--rate",
                            str(NETFT_RATE_HZ)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           text=True)
    try:
        ready = emu.stdout.readline().split()
        port, url = int(ready[1]), ready[2]
        sensor = NetFTSensor("127.0.0.1", port, calibration_url=url, rate_hz=NETFT_RATE_HZ,
                             timeout_s=0.5)
        with sensor:
            time.sleep(0.3)
            s0, t0 = sensor.stats(), time.monotonic()
            ages = []
            next_tick = t0
            while time.monotonic() - t0 < NETFT_SECONDS:
                next_tick += 1.0 / TICK_HZ
                time.sleep(max(0.0, next_tick - time.monotonic()))
                w = sensor.wrench()
                ages.append((time.monotonic() - w.stamp_s) * 1000)
            s1, t1 = sensor.stats(), time.monotonic()
    finally:
        emu.terminate()
        emu.wait(timeout=5)
    received = s1.received - s0.received
    lost = s1.lost - s0.lost
    result.figures["netft_rate_hz_configured"] = NETFT_RATE_HZ
    result.figures["netft_rate_hz_sustained"] = round(received / (t1 - t0), 1)
    result.figures["netft_lost_pct"] = round(100.0 * lost / max(1, received + lost), 3)
    result.figures["netft_out_of_order"] = s1.out_of_order - s0.out_of_order
    result.figures["netft_newest_age_ms_p50"] = round(percentile(ages, 50), 3)
    result.figures["netft_newest_age_ms_p99"] = round(percentile(ages, 99), 3)
    result.figures["netft_newest_age_ms_max"] = round(max(ages), 3)


def _top_down(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def _wait(predicate, timeout_s: float, step_s: float = 0.0005) -> float | None:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout_s:
        if predicate():
            return time.perf_counter() - t0
        time.sleep(step_s)
    return None


def _franky(result: Result) -> None:
    from hardware.franka.devices import FrankaArm
    from hardware.franka.sim import FrankySim, FrankySimConfig, free_loopback_host
    from hardware.interfaces import MotionStatus

    host = free_loopback_host()
    sim = FrankySim(FrankySimConfig(host, ft=None))
    arm = FrankaArm(host, simulator=sim, timeout_s=0.5)
    arm.connect()
    try:
        trips = []
        home = arm.home_joints
        for i in range(ROUND_TRIPS):
            q = home.copy()
            q[0] += 0.05 if i % 2 == 0 else -0.05
            before = arm.commanded_joints()
            t0 = time.perf_counter()
            arm.move_to_joints(q, 0.5)
            dt = _wait(lambda b=before: np.max(np.abs(arm.commanded_joints() - b)) > 1e-6, 1.0)
            # dt counts from the poll start; the round trip counts from the command
            if dt is not None:
                trips.append((time.perf_counter() - t0) * 1000)
            _wait(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 5.0, 0.005)
        result.figures["franky_cmd_to_state_ms_p50"] = round(percentile(trips, 50), 2)
        result.figures["franky_cmd_to_state_ms_p99"] = round(percentile(trips, 99), 2)
        result.figures["franky_cmd_to_state_samples"] = len(trips)
        stops: list[float] = []
        walls: list[float] = []
        commands: list[float] = []
        for i in range(ESTOPS):
            y = -0.25 if i % 2 == 0 else 0.25
            arm.move_to_pose(_top_down(0.55, y, 0.25), 0.5)
            if _wait(lambda: arm.ee_speed() > 0.3, 3.0, 0.002) is None:
                continue
            t0, r0 = time.perf_counter(), arm.robot_time()
            arm.stop()
            if _wait(lambda: arm.commanded_tcp_speed() < STILL_MPS, 5.0) is None:
                continue
            commands.append((arm.robot_time() - r0) * 1000)
            if _wait(lambda: arm.ee_speed() < STILL_MPS, 5.0) is None:
                continue
            stops.append((arm.robot_time() - r0) * 1000)
            walls.append((time.perf_counter() - t0) * 1000)
            _wait(lambda: arm.ee_speed() < 0.0005, 2.0, 0.01)
        # on the robot's clock (franky-sim: sim time, as the MuJoCo figure), and on the wall
        result.figures["franky_estop_to_still_ms_p50"] = (
            round(percentile(stops, 50), 1) if stops else None)
        result.figures["franky_estop_to_still_ms_max"] = round(max(stops), 1) if stops else None
        result.figures["franky_estop_to_still_wall_ms_p50"] = (
            round(percentile(walls, 50), 1) if walls else None)
        # what the robot is told: the commanded TCP speed at rest (franky-sim's arm then
        # follows its command with a ~0.1 s lag, its joint PD's kv/kp)
        result.figures["franky_estop_to_commanded_still_ms_p50"] = (
            round(percentile(commands, 50), 1) if commands else None)
        result.figures["franky_estops"] = len(stops)
    finally:
        arm.disconnect()


def _mujoco_estop(result: Result) -> None:
    from hardware.hal import build_hal
    from hardware.interfaces import MotionStatus
    from hardware.mujoco.scene import SceneSpec
    from hardware.profile import load_profile

    hal = build_hal(load_profile("sim"), scene=SceneSpec())
    stops = []
    with hal:
        for i in range(ESTOPS):
            y = -0.25 if i % 2 == 0 else 0.25
            hal.arm.move_to_pose(_top_down(0.55, y, 0.25), 0.5)
            t = 0.0
            while hal.arm.ee_speed() <= 0.3 and t < 3.0:
                hal.advance(0.001)
                t += 0.001
            hal.arm.stop()
            t0 = hal.now()
            while hal.arm.ee_speed() >= STILL_MPS and hal.now() - t0 < 3.0:
                hal.advance(0.001)
            stops.append((hal.now() - t0) * 1000)
            assert hal.arm.motion_progress().status == MotionStatus.STOPPED
            hal.advance(0.3)
    result.figures["mujoco_estop_to_still_ms_p50"] = round(percentile(stops, 50), 1)
    result.figures["mujoco_estop_to_still_ms_max"] = round(max(stops), 1)


def run() -> Result:
    result = Result("drivers")
    _netft(result)
    _franky(result)
    _mujoco_estop(result)
    return result
