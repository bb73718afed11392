"""The HAL a tree is set up with, and the factory that builds it from a profile.

Vendor SDKs are imported only when a profile asks for their backend.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.config import ConfigError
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
    """Devices for ``profile`` (not yet connected). ``scene`` and ``human`` place the objects
    and the person in a simulated world; they default to the demo table. A template profile
    (one with ``<placeholders>`` left) is refused here, before any device is made."""
    if profile.is_template:
        raise ConfigError(profile.template_problem())
    devices: dict[str, object] = {}
    cfg = profile.devices
    world = _world(profile, scene, human, seed)
    if world is not None:
        from hardware.mujoco import devices as mj

        makers = {
            "arm": lambda c: mj.MujocoArm(world, c["stiffness_n_per_m"],
                                          c["rotational_stiffness_nm_per_rad"]),
            "gripper": lambda c: mj.MujocoGripper(world),
            "ft_sensor": lambda c: mj.MujocoForceTorque(world),
            "camera": lambda c: mj.MujocoCamera(world, c["name"], c["width"], c["height"]),
            "wrist_camera": lambda c: mj.MujocoCamera(world, c["name"], c["width"], c["height"],
                                                      device_name="wrist_camera"),
            "human": lambda c: mj.MujocoHumanSensor(world),
        }
        for name, maker in makers.items():
            if name in cfg and cfg[name]["backend"] == "mujoco":
                devices[name] = maker(cfg[name])
    clock = (lambda: world.time) if world is not None else None  # as HAL.now()
    if cfg["ft_sensor"]["backend"] == "netft":
        devices["ft_sensor"] = _netft_sensor(cfg["ft_sensor"], clock)
    if cfg["arm"]["backend"] == "franka":
        from hardware.franka.factory import franka_devices

        simulator = getattr(world, "simulator", None)  # a SimWorld: franky-sim serves the arm
        devices.update(franka_devices(cfg, profile.safety, simulator, devices.get("ft_sensor"),
                                      clock))
    if "speech_in" in cfg or "speech_out" in cfg:
        from hardware.audio import make_speech_input, make_speech_output

        if "speech_in" in cfg:
            devices["speech_in"] = make_speech_input(cfg["speech_in"], clock=clock)
        if "speech_out" in cfg:
            devices["speech_out"] = make_speech_output(cfg["speech_out"], clock=clock)
    return HAL(profile=profile, world=world, **devices)


def _world(profile: Profile, scene, human, seed: int):
    """The simulated world of a profile: our own ``MujocoWorld`` in this process, or, with
    franky-sim as the arm, the world inside franky-sim's process; ``None`` for real devices.
    (With a real arm, MuJoCo cameras and person are stand-ins that do not see the arm.)"""
    if not profile.uses_mujoco():
        return None
    from hardware.mujoco.human import HumanConfig
    from hardware.mujoco.scene import DEMO_SCENE
    from hardware.mujoco.world import WorldConfig

    cfg = profile.devices
    config = WorldConfig(
        timestep_s=profile.world["timestep_s"],
        seed=seed,
        max_tcp_speed_mps=profile.safety.max_tcp_speed_mps,
        max_contact_force_n=profile.safety.max_contact_force_n,
        ft_noise_n=cfg["ft_sensor"].get("noise_n", 0.05),
        depth_noise_m=profile.world["depth_noise_m"],
    )
    scene, human = scene or DEMO_SCENE, human or HumanConfig()
    if cfg["arm"].get("simulator") == "franky_sim":
        from hardware.franka.factory import franky_sim_world

        return franky_sim_world(cfg, config, scene, human)
    from hardware.mujoco.world import MujocoWorld

    return MujocoWorld(config, scene, human)


def _netft_sensor(c: dict, clock=None) -> ForceTorqueSensor:
    """An ATI Net F/T from its profile fields (``calibration_url: auto``: the sensor's own)."""
    from hardware.netft import NetFTSensor

    url = c["calibration_url"]
    if url == "auto":
        url = f"http://{c['address']}/netftapi2.xml"
    return NetFTSensor(c["address"], c["port"], counts_per_force=c["counts_per_force"],
                       counts_per_torque=c["counts_per_torque"], calibration_url=url,
                       rate_hz=c["rate_hz"], timeout_s=c["timeout_s"], frame=c["frame"],
                       clock=clock)
