"""The HAL a tree is set up with, and the factory that builds it from a profile.

Vendor SDKs are imported only when a profile asks for their backend.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.config import ConfigError
from hardware.devices_config import BuildContext, Devices
from hardware.interfaces import (
    Arm,
    Camera,
    Device,
    ForceTorqueSensor,
    Gripper,
    HardwareError,
    HumanSensor,
    SpeechInput,
    SpeechOutput,
)
from hardware.profile import Profile


@dataclass
class HAL:
    profile: Profile
    arm: Arm
    gripper: Gripper
    ft_sensor: ForceTorqueSensor
    camera: Camera
    human: HumanSensor
    wrist_camera: Camera | None = None
    speech_in: SpeechInput | None = None
    speech_out: SpeechOutput | None = None
    world: object | None = None  # the MujocoWorld when the profile simulates one
    # Scripted runs step sim time only between ticks: a behaviour's background job (say,
    # perception) is then waited for, so its result arrives on the same tick every run.
    lockstep: bool = False
    connected: list[str] = field(default_factory=list)

    def devices(self) -> dict[str, Device]:
        names = ("arm", "gripper", "ft_sensor", "camera", "wrist_camera", "human", "speech_in",
                 "speech_out")
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}

    def connect(self) -> None:
        """Connect every device; on a failure, disconnect what was connected and re-raise."""
        for name, device in self.devices().items():
            try:
                device.connect()
            except HardwareError:
                self.disconnect()
                raise
            self.connected.append(name)

    def disconnect(self) -> None:
        for name in reversed(self.connected):
            try:
                self.devices()[name].disconnect()
            except HardwareError:
                pass  # tearing down: the next device must still be released
        self.connected.clear()
        if self.world is not None:
            self.world.close()

    def now(self) -> float:
        """Seconds on the HAL's clock: sim time with a simulated world, else monotonic."""
        if self.world is not None:
            return self.world.time
        import time

        return time.monotonic()

    def advance(self, seconds: float) -> None:
        """Lockstep runs: let ``seconds`` pass (sim time), else nothing to do."""
        if self.world is not None:
            self.world.advance(seconds)

    def __enter__(self) -> HAL:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()


def build_hal(profile: Profile, scene=None, human=None, seed: int = 0) -> HAL:
    """Devices for ``profile`` (not yet connected), each made by its config's ``make``
    (``hardware/devices_config.py``). ``scene`` and ``human`` place the objects and the person
    in a simulated world; they default to the demo table. A template profile (one with
    ``<placeholders>`` left) is refused here, before any device is made."""
    if profile.is_template:
        raise ConfigError(profile.template_problem())
    configs = profile.device_configs()
    world = _world(profile, configs, scene, human, seed)
    ctx = BuildContext(world=world, safety=profile.safety, devices=configs,
                       clock=(lambda: world.time) if world is not None else None)  # HAL.now()
    try:
        for name, config in configs.configs().items():
            ctx.built[name] = config.make(ctx)
    except BaseException:
        if world is not None:
            world.close()
        raise
    return HAL(profile=profile, world=world, **ctx.built)


def _world(profile: Profile, configs: Devices, scene, human, seed: int):
    """The simulated world of a profile: our own ``MujocoWorld`` in this process, or, with
    franky-sim as the arm, the world inside franky-sim's process; ``None`` for real devices.
    (With a real arm, MuJoCo cameras and person are stand-ins that do not see the arm.)"""
    if not configs.uses_mujoco():
        return None
    from hardware.mujoco.human import HumanConfig
    from hardware.mujoco.scene import DEMO_SCENE
    from hardware.mujoco.world import WorldConfig

    config = WorldConfig(
        timestep_s=profile.world["timestep_s"],
        seed=seed,
        max_tcp_speed_mps=profile.safety.max_tcp_speed_mps,
        max_contact_force_n=profile.safety.max_contact_force_n,
        ft_noise_n=getattr(configs.ft_sensor, "noise_n", 0.05),
        depth_noise_m=profile.world["depth_noise_m"],
    )
    scene, human = scene or DEMO_SCENE, human or HumanConfig()
    if getattr(configs.arm, "simulator", None) == "franky_sim":
        from hardware.franka.factory import franky_sim_world

        return franky_sim_world(configs.arm, configs.ft_sensor, config, scene, human)
    from hardware.mujoco.world import MujocoWorld

    return MujocoWorld(config, scene, human)
