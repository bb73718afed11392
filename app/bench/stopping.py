"""``handover bench stopping``: how each backend's arm stops when the safety layer's speed cap
drops to zero (the protective stop of speed and separation monitoring), from 0.25, 0.5 and
1.0 m/s: the arm's reaction (from the cap to the first braking), the stopping time and the
stopping distance, as ISO/TS 15066's T_r, T_s and S_s need them (issue 13). The arm runs a
0.7 m straight line across the table, alone (no objects, the person far away); each speed is
stopped three times, alternately each way, at the middle of the line.

On ``sim`` time is sim time (lockstep, 1 ms steps); on ``franka_sim`` it is franky-sim's
clock, read between wall-clock polls of 0.5 ms, so its figures carry that much jitter.
"""

from __future__ import annotations

import time

import numpy as np

from app.bench import Result, on_own_address
from hardware.franka.sim import free_loopback_host
from hardware.hal import build_hal
from hardware.interfaces import HardwareError, MotionStatus
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.scene import SceneSpec
from hardware.profile import load_profile

SPEEDS_MPS = (0.25, 0.5, 1.0)
REPEATS = 3
STILL_MPS = 0.005
LINE_Y_M = 0.35  # the line runs from -0.35 to +0.35 m in y, at x 0.45 m and z 0.35 m
BRAKING = 0.95  # the speed fell below this share of the speed at the cap: braking began


def _top_down(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


class _Clock:
    """Waits on the HAL: lockstep steps for sim, wall-clock polls for franky-sim."""

    def __init__(self, hal, lockstep: bool) -> None:
        self.hal, self.lockstep = hal, lockstep

    def tick(self) -> None:
        if self.lockstep:
            self.hal.advance(0.001)
        else:
            time.sleep(0.0005)

    def until(self, predicate, timeout_s: float) -> bool:
        end = self.hal.now() + timeout_s
        while not predicate():
            if self.hal.now() > end:
                return False
            self.tick()
        return True


def stop_once(hal, clock: _Clock, speed: float, direction: int) -> dict | None:
    """One stop from ``speed`` at the middle of the line; None when the arm never got near
    that speed (or never stood still) within the time allowed."""
    arm = hal.arm
    start, goal = _top_down(0.45, -direction * LINE_Y_M, 0.35), \
        _top_down(0.45, direction * LINE_Y_M, 0.35)
    arm.set_speed_limit(arm_limit(hal))
    arm.move_to_pose(start, 0.3)
    if not clock.until(lambda: arm.motion_progress().status != MotionStatus.RUNNING, 10.0):
        return None
    clock.until(lambda: arm.ee_speed() < 0.001, 2.0)
    arm.move_to_pose(goal, speed)
    reached = clock.until(lambda: direction * arm.ee_pose()[1, 3] >= 0.0, 5.0)
    if not reached:
        return None
    v0, p0, t0 = arm.ee_speed(), arm.ee_pose()[:3, 3].copy(), hal.now()
    arm.set_speed_limit(0.0)
    braking, farthest = None, 0.0
    while True:
        # the farthest the TCP got past the stop point: an arm whose command ran ahead of it
        # comes back some way once braked (franky-sim's does)
        farthest = max(farthest, float(np.linalg.norm(arm.ee_pose()[:3, 3] - p0)))
        speed = arm.ee_speed()
        if speed < STILL_MPS:
            break
        if braking is None and speed < BRAKING * v0:
            braking = hal.now() - t0
        if hal.now() - t0 > 3.0:
            return None
        clock.tick()
    out = {"speed_mps": v0, "reaction_s": braking if braking is not None else hal.now() - t0,
           "time_s": hal.now() - t0, "distance_m": farthest}
    arm.stop()
    arm.set_speed_limit(arm_limit(hal))
    clock.until(lambda: arm.ee_speed() < 0.001, 2.0)
    return out


def arm_limit(hal) -> float:
    return hal.profile.safety.max_tcp_speed_mps


def measure(profile_name: str) -> dict[str, list[dict]]:
    """Per commanded speed, the stops measured on ``profile_name``."""
    profile = load_profile(profile_name)
    lockstep = profile_name != "franka_sim"
    if not lockstep:
        on_own_address(profile, free_loopback_host())
    hal = build_hal(profile, scene=SceneSpec(human_xy=(1.2, 2.5)),
                    human=HumanConfig(position=(1.2, 2.5)))
    hal.lockstep = lockstep
    stops: dict[str, list[dict]] = {}
    clock = _Clock(hal, lockstep)
    with hal:
        for speed in SPEEDS_MPS:
            stops[f"{speed:g}"] = []
            for i in range(REPEATS):
                print(f"stopping {profile_name}: from {speed:g} m/s, {i + 1}/{REPEATS} ...",
                      flush=True)
                r = stop_once(hal, clock, speed, 1 if i % 2 == 0 else -1)
                if r is not None:
                    stops[f"{speed:g}"].append(r)
                    print(f"  at {r['speed_mps']:.2f} m/s: braking after "
                          f"{r['reaction_s'] * 1000:.0f} ms, still after "
                          f"{r['time_s'] * 1000:.0f} ms, {r['distance_m'] * 1000:.0f} mm",
                          flush=True)
                else:
                    print("  no stop measured (the arm did not get there)", flush=True)
    return stops


def run() -> Result:
    result = Result("stopping")
    for profile_name in ("sim", "franka_sim"):
        try:
            measured = measure(profile_name)
        except HardwareError as exc:  # one line, and the other backend is still measured
            print(f"stopping {profile_name}: not measured: {exc}", flush=True)
            measured = {f"{speed:g}": [] for speed in SPEEDS_MPS}
        for speed, stops in measured.items():
            key = f"{profile_name}_from_{speed}_mps"
            worst = (lambda k: round(max(s[k] for s in stops), 4)) if stops else (lambda k: None)
            result.figures[f"{key}_stops"] = len(stops)
            result.figures[f"{key}_speed_mps_min"] = (
                round(min(s["speed_mps"] for s in stops), 3) if stops else None)
            result.figures[f"{key}_reaction_s_max"] = worst("reaction_s")
            result.figures[f"{key}_time_s_max"] = worst("time_s")
            result.figures[f"{key}_distance_m_max"] = worst("distance_m")
    return result
