"""franky-sim for a profile's ``franka`` arm: the world it runs (``franky_sim_world``, called
by ``build_hal``) and the wrapper of a Net F/T it serves (``SimServedSensor``). The arm and
hand themselves are made by their configs (``hardware/devices_config.py``).

With ``simulator: franky_sim`` the arm's host gets its own franky-sim process, started by the
first device that connects and stopped when the last one lets go. It drives the arm of the
profile's simulated world (table, objects, person, cameras); a Net F/T on that same host is
served from that world's wrist force/torque sensor behind the RDT emulator.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urlsplit

from hardware.franka.sim import FrankySim, FrankySimConfig, SimFT, SimWorld
from hardware.interfaces import ForceTorqueSensor, Wrench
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


def franky_sim_world(arm: Any, ft_sensor: Any, world: WorldConfig, scene: SceneSpec,
                     human: HumanConfig) -> SimWorld:
    """franky-sim on the arm's host, driving the arm of a world with ``scene`` and ``human``;
    a Net F/T on that same host (``arm``, ``ft_sensor``: their configs) is served from the
    world's wrist sensor."""
    ft = None
    if ft_sensor.backend == "netft" and ft_sensor.address == arm.host:
        url = ft_sensor.calibration_url
        http_port = urlsplit(url).port if url and url != "auto" else None
        ft = SimFT(port=ft_sensor.port,
                   http_port=http_port or (80 if url == "auto" else None),
                   rate_hz=ft_sensor.rate_hz or 500.0,
                   counts_per_force=ft_sensor.counts_per_force or 1_000_000.0,
                   counts_per_torque=ft_sensor.counts_per_torque or 1_000_000.0)
    return SimWorld(FrankySim(FrankySimConfig(arm.host, world=world, scene=scene,
                                              human=human, ft=ft)))
