"""Hardware profiles: which backend drives each device, with what parameters, and the safety
limits. A profile is validated completely before anything connects (``ProfileFile``, with the
devices of ``hardware/devices_config.py``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import ConfigDict, Field, model_validator

from hardware.config import Config, ConfigError, Problem, Text, load_yaml, number, validate
from hardware.devices_config import Devices, is_placeholder

PROFILES_DIR = Path(__file__).resolve().parents[1] / "profiles"
DEFAULT_PROFILE = "sim"
ISO_HAND_FORCE_N = 140.0  # ISO/TS 15066 quasi-static contact limit for the hand


class World(Config):
    """The simulated world, when a device has the mujoco backend."""

    timestep_s: number(0.0002, 0.002, why="the arm controller runs at 1 kHz") = 0.001
    depth_noise_m: number(0, 0.01) = 0.0005


class Zones(Config):
    """Zones around the person (m of separation): what the console shows and the dialogue
    says. The arm's speed comes from ``separation`` (ISO/TS 15066), not from these."""

    intimate: number(0.1, 1.0)
    personal: number(0.2, 3.0)
    social: number(0.5, 8.0)

    @model_validator(mode="after")
    def _outwards(self):
        if not self.intimate < self.personal < self.social:
            raise ValueError("must grow outwards: intimate < personal < social")
        return self


class Stopping(Config):
    """How this profile's arm stops, as ``handover bench stopping`` measured it: the arm's
    reaction (from the speed cap falling to the first braking) and, from each speed, the
    stopping time and distance (the worst of the repeats)."""

    reaction_s: number(0.0, 1.0)
    speeds_mps: list[number(0.01, 2.0)] = Field(min_length=1)
    times_s: list[number(0.0, 5.0)] = Field(min_length=1)
    distances_m: list[number(0.0, 2.0)] = Field(min_length=1)

    @model_validator(mode="after")
    def _one_per_speed(self):
        if not len(self.speeds_mps) == len(self.times_s) == len(self.distances_m):
            raise ValueError("speeds_mps, times_s and distances_m need one entry per speed")
        if any(b <= a for a, b in zip(self.speeds_mps, self.speeds_mps[1:])):
            raise Problem("must grow", "speeds_mps")
        return self


class Separation(Config):
    """ISO/TS 15066 speed and separation monitoring: S_p = v_h (T_r + T_s) + v_r T_r + S_s +
    C + Z_d + Z_r, with T_r the arm's reaction plus one tick."""

    stopping: Stopping
    person_speed_mps: number(0.5, 3.0, why="ISO 13855 walking speed is 1.6 m/s") = 1.6
    """v_h, or the person's measured speed when that is higher"""
    intrusion_m: number(0.0, 1.0) = 0.05
    """C: how far a body part can reach in before it is seen"""
    person_uncertainty_m: number(0.0, 1.0) = 0.05
    """Z_d: the person tracker's position uncertainty"""
    robot_uncertainty_m: number(0.0, 0.5) = 0.01
    """Z_r: the arm's position uncertainty"""
    person_height_m: number(1.0, 2.2) = 1.75
    """the standing height assumed for the body regions when the tracker gives none"""
    floor_z_m: number(-2.0, 0.0) = -0.75
    """the floor's height in the arm's base frame"""
    payload_kg: number(0.0, 3.0, why="the FR3 carries at most 3 kg") = 0.5
    """the held object's mass that power and force limiting assumes"""


class Safety(Config):
    max_tcp_speed_mps: number(0.01, 2.0, why="the FR3's Cartesian speed limit is 2 m/s")
    reduced_tcp_speed_mps: number(0.01, 0.25, why="ISO/TS 15066 reduced speed near a person")
    """the cap of power and force limiting, and the speed while nobody is tracked"""
    max_contact_force_n: number(1, ISO_HAND_FORCE_N,
                                why="the ISO/TS 15066 quasi-static limit for hands")
    collaboration: list[Literal["ssm", "pfl"]] = Field(min_length=1)
    """ISO/TS 15066 modes allowed near a person: ssm (keep S_p) and pfl (move on at a
    contact-limited speed where ssm alone would stop)"""
    separation: Separation
    zones_m: Zones

    @model_validator(mode="after")
    def _ssm_first(self):
        if "ssm" not in self.collaboration:
            raise Problem("must include ssm (pfl only adds to it)", "collaboration")
        return self

    @model_validator(mode="after")
    def _reduced_below_max(self):
        if self.reduced_tcp_speed_mps > self.max_tcp_speed_mps:
            raise Problem("above max_tcp_speed_mps", "reduced_tcp_speed_mps")
        return self


class ProfileFile(Config):
    """A hardware profile (profiles/*.yaml)."""

    model_config = ConfigDict(title="handover hardware profile")

    name: Text
    description: Text = ""
    world: World | None = None
    devices: Devices
    safety: Safety

    @model_validator(mode="after")
    def _world_needs_mujoco(self):
        if self.world is not None and not self.devices.uses_mujoco():
            raise Problem("only used when a device has the mujoco backend", "world")
        return self


@dataclass(frozen=True)
class SafetyLimits:
    max_tcp_speed_mps: float
    reduced_tcp_speed_mps: float
    max_contact_force_n: float
    intimate_m: float
    personal_m: float
    social_m: float
    collaboration: tuple[str, ...] = ("ssm",)
    separation: Separation | None = None

    @property
    def pfl(self) -> bool:
        return "pfl" in self.collaboration


@dataclass(frozen=True)
class Profile:
    name: str
    path: Path
    description: str
    world: dict[str, Any]
    devices: dict[str, dict[str, Any]]  # name -> its config's fields, defaults filled in
    safety: SafetyLimits
    # (field, what it asks for) of every ``<placeholder>`` left in the file
    placeholders: tuple[tuple[str, str], ...] = ()

    def uses_mujoco(self) -> bool:
        return any(d.get("backend") == "mujoco" for d in self.devices.values())

    def device_configs(self) -> Devices:
        """``devices`` as config models (validated again: callers may have changed them)."""
        return validate(Devices, self.devices, str(self.path), ("devices",))

    @property
    def is_template(self) -> bool:
        return bool(self.placeholders)

    def template_problem(self) -> str:
        """Why a template cannot connect, and what to do about it."""
        fields = ", ".join(f"{where} to {what}" for where, what in self.placeholders)
        return (f"{self.path} is a template: copy it (e.g. to profiles/my_lab.yaml) "
                f"and set {fields}")


def resolve_profile_path(name_or_path: str) -> Path:
    """A name from profiles/ or a path to a YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        return candidate
    path = PROFILES_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in PROFILES_DIR.glob("*.yaml")))
        raise ConfigError(f"unknown profile {name_or_path!r} (known: {known})")
    return path


def load_profile(name_or_path: str) -> Profile:
    path = resolve_profile_path(name_or_path)
    top: ProfileFile = validate(ProfileFile, load_yaml(path), str(path))
    devices = {name: config.model_dump() for name, config in top.devices.configs().items()}
    s = top.safety
    safety = SafetyLimits(s.max_tcp_speed_mps, s.reduced_tcp_speed_mps, s.max_contact_force_n,
                          s.zones_m.intimate, s.zones_m.personal, s.zones_m.social,
                          tuple(dict.fromkeys(s.collaboration)), s.separation)
    placeholders = tuple(_placeholders(devices, "devices"))
    return Profile(top.name, path, top.description, (top.world or World()).model_dump(),
                   devices, safety, placeholders)


def _placeholders(fields: dict, where: str):
    """(dotted field, what it asks for) of each ``<placeholder>``, in nested configs too."""
    for key, value in fields.items():
        if isinstance(value, dict):
            yield from _placeholders(value, f"{where}.{key}")
        elif is_placeholder(value):
            yield f"{where}.{key}", value[1:-1].strip()


def list_profiles() -> list[Path]:
    return sorted(PROFILES_DIR.glob("*.yaml"))
