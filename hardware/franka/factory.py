"""Devices of a profile's ``franka`` backends; ``build_hal`` calls ``franka_devices``.

With ``simulator: franky_sim`` the arm's host gets its own franky-sim process, started by the
first device that connects and stopped when the last one lets go. It drives the arm of the
profile's simulated world (table, objects, person, cameras); a Net F/T on that same host is
served from that world's wrist force/torque sensor behind the RDT emulator.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

from hardware.franka.devices import FrankaArm, FrankaGripper
from hardware.franka.sim import FrankySim, FrankySimConfig, SimFT, SimWorld
from hardware.interfaces import Device, ForceTorqueSensor, Wrench
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.scene import SceneSpec
from hardware.mujoco.world import WorldConfig


class SimServedSensor(ForceTorqueSensor):
    """A force/torque sensor whose peer lives in a ``FrankySim``: keeps the simulator up
    while connected."""

    def __init__(self, sensor: ForceTorqueSensor, simulator: FrankySim) -> None:
        self.sensor, self.simulator = sensor, simulator
        self.name, self.frame, self.timeout_s = sensor.name, sensor.frame, sensor.timeout_s
        self._acquired = False

    def connect(self) -> None:
        if self.sensor.is_connected:
            return
        if not self._acquired:
            self.simulator.acquire()
            self._acquired = True
        try:
            self.sensor.connect()
        except Exception:
            self._release()
            raise

    def disconnect(self) -> None:
        self.sensor.disconnect()
        self._release()

    def _release(self) -> None:
        if self._acquired:
            self._acquired = False
            self.simulator.release()

    @property
    def is_connected(self) -> bool:
        return self.sensor.is_connected

    def wrench(self) -> Wrench:
        return self.sensor.wrench()

    def tare(self) -> None:
        self.sensor.tare()

    def history(self, since_s: float):
        return self.sensor.history(since_s)

    def read(self) -> dict:
        return self.sensor.read()

    def __getattr__(self, name: str) -> Any:  # stats(), calibration, ... of the driver
        sensor = self.__dict__.get("sensor")
        if sensor is None:
            raise AttributeError(name)
        return getattr(sensor, name)


def franky_sim_world(cfg: dict[str, dict], world: WorldConfig, scene: SceneSpec,
                     human: HumanConfig) -> SimWorld:
    """franky-sim on the arm's host, driving the arm of a world with ``scene`` and ``human``;
    a Net F/T on that same host is served from the world's wrist sensor."""
    arm_cfg, ft_cfg = cfg["arm"], cfg["ft_sensor"]
    ft = None
    if ft_cfg["backend"] == "netft" and ft_cfg["address"] == arm_cfg["host"]:
        url = ft_cfg.get("calibration_url")
        http_port = urlsplit(url).port if url and url != "auto" else None
        ft = SimFT(port=ft_cfg["port"], http_port=http_port or (80 if url == "auto" else None),
                   rate_hz=ft_cfg["rate_hz"] or 500.0,
                   counts_per_force=ft_cfg["counts_per_force"] or 1_000_000.0,
                   counts_per_torque=ft_cfg["counts_per_torque"] or 1_000_000.0)
    return SimWorld(FrankySim(FrankySimConfig(arm_cfg["host"], world=world, scene=scene,
                                              human=human, ft=ft)))


def franka_devices(cfg: dict[str, dict], safety: Any, simulator: FrankySim | None = None,
                   ft_sensor: ForceTorqueSensor | None = None,
                   clock: Any = None) -> dict[str, Device]:
    """The arm and gripper of a profile (``cfg`` = profile.devices), stamping readings with
    ``clock`` (the HAL's), and ``ft_sensor`` wrapped when ``simulator`` serves it."""
    out: dict[str, Device] = {}
    arm_cfg = cfg["arm"]
    sim = simulator
    if sim is not None and sim.config.ft is not None and ft_sensor is not None:
        out["ft_sensor"] = SimServedSensor(ft_sensor, sim)
    out["arm"] = FrankaArm(
        arm_cfg["host"], simulator=sim, controller=arm_cfg["controller"],
        stiffness_n_per_m=arm_cfg["stiffness_n_per_m"],
        rotational_stiffness_nm_per_rad=arm_cfg["rotational_stiffness_nm_per_rad"],
        max_tcp_speed_mps=safety.max_tcp_speed_mps,
        max_contact_force_n=safety.max_contact_force_n,
        max_joint_torque_nm=arm_cfg["max_joint_torque_nm"],
        dynamics_factor=arm_cfg["dynamics_factor"], realtime=arm_cfg["realtime"],
        timeout_s=arm_cfg["timeout_s"], clock=clock)
    g = cfg.get("gripper", {})
    if g.get("backend") == "franka":
        out["gripper"] = FrankaGripper(g["host"] or arm_cfg["host"], simulator=sim,
                                       timeout_s=g["timeout_s"], clock=clock)
    return out
