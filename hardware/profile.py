"""Hardware profiles: which backend drives each device, with what parameters, and the safety
limits. A profile is validated completely before anything connects."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hardware.config import Choice, ConfigError, Num, Opt, check, load_yaml

PROFILES_DIR = Path(__file__).resolve().parents[1] / "profiles"
DEFAULT_PROFILE = "sim"
ISO_HAND_FORCE_N = 140.0  # ISO/TS 15066 quasi-static contact limit for the hand


def _mujoco_camera(default_name: str, w: int, h: int) -> dict:
    return {
        "backend": Choice(("mujoco",)),
        "name": Opt(Choice((default_name,)), default_name),
        "width": Opt(Num(64, 1920, integer=True), w),
        "height": Opt(Num(48, 1080, integer=True), h),
    }


# device -> backend -> schema of that backend's fields
DEVICE_BACKENDS: dict[str, dict[str, dict]] = {
    "arm": {"mujoco": {
        "backend": Choice(("mujoco",)),
        "stiffness_n_per_m": Opt(Num(100, 5000), 2000.0),
        "rotational_stiffness_nm_per_rad": Opt(Num(10, 300), 120.0),
    }},
    "gripper": {"mujoco": {"backend": Choice(("mujoco",))}},
    "ft_sensor": {"mujoco": {
        "backend": Choice(("mujoco",)),
        "noise_n": Opt(Num(0, 5), 0.05),
    }},
    "camera": {"mujoco": _mujoco_camera("table_cam", 640, 480)},
    "wrist_camera": {"mujoco": _mujoco_camera("wrist_cam", 320, 240)},
    "human": {"mujoco": {"backend": Choice(("mujoco",))}},
}
REQUIRED_DEVICES = ("arm", "gripper", "ft_sensor", "camera", "human")
SPEECH_DEVICES = ("speech_in", "speech_out")

WORLD_SCHEMA = {
    "timestep_s": Opt(Num(0.0002, 0.002, why="the arm controller runs at 1 kHz"), 0.001),
    "depth_noise_m": Opt(Num(0, 0.01), 0.0005),
}

SAFETY_SCHEMA = {
    "max_tcp_speed_mps": Num(0.01, 2.0, why="the FR3's Cartesian speed limit is 2 m/s"),
    "reduced_tcp_speed_mps": Num(0.01, 0.25, why="ISO/TS 15066 reduced speed near a person"),
    "max_contact_force_n": Num(1, ISO_HAND_FORCE_N,
                               why="the ISO/TS 15066 quasi-static limit for hands"),
    "zones_m": {
        "intimate": Num(0.1, 1.0),
        "personal": Num(0.2, 3.0),
        "social": Num(0.5, 8.0),
    },
}


@dataclass(frozen=True)
class SafetyLimits:
    max_tcp_speed_mps: float
    reduced_tcp_speed_mps: float
    max_contact_force_n: float
    intimate_m: float
    personal_m: float
    social_m: float


@dataclass(frozen=True)
class Profile:
    name: str
    path: Path
    description: str
    world: dict[str, Any]
    devices: dict[str, dict[str, Any]]
    safety: SafetyLimits

    def uses_mujoco(self) -> bool:
        return any(d.get("backend") == "mujoco" for d in self.devices.values())


def _device(name: str):
    backends = DEVICE_BACKENDS[name]

    def validate(value: Any) -> dict:
        if not isinstance(value, dict) or "backend" not in value:
            raise ValueError(f"expected a mapping with a backend (one of {', '.join(backends)})")
        if value["backend"] not in backends:
            raise ValueError(f"unknown backend {value['backend']!r} "
                             f"(allowed: {', '.join(backends)})")
        return value

    return validate


def _speech(name: str):
    def validate(value: Any) -> dict:
        if not isinstance(value, dict):
            raise ValueError("expected a mapping with a backend")
        from hardware.audio import make_speech_input, make_speech_output

        make = make_speech_input if name == "speech_in" else make_speech_output
        make({k: v for k, v in value.items() if k != "sim_clock"})  # builds, connects nothing
        return value

    return validate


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
    origin = str(path)
    raw = load_yaml(path)
    devices_schema: dict[str, Any] = {d: _device(d) for d in REQUIRED_DEVICES}
    devices_schema["wrist_camera"] = Opt(_device("wrist_camera"))
    for d in SPEECH_DEVICES:
        devices_schema[d] = Opt(_speech(d))
    top = check(raw, {
        "name": str,
        "description": Opt(str, ""),
        "world": Opt(WORLD_SCHEMA, None),
        "devices": devices_schema,
        "safety": SAFETY_SCHEMA,
    }, "", origin)
    devices = {}
    for name, value in top["devices"].items():
        if value is None:
            continue
        if name in DEVICE_BACKENDS:
            value = check(value, DEVICE_BACKENDS[name][value["backend"]], f"devices.{name}", origin)
        devices[name] = value
    uses_mujoco = any(d.get("backend") == "mujoco" for d in devices.values())
    if top["world"] is not None and not uses_mujoco:
        raise ConfigError(f"{origin}: world: only used when a device has the mujoco backend")
    profile_world = top["world"] or check({}, WORLD_SCHEMA, "world", origin)
    s = top["safety"]
    zones = s["zones_m"]
    if not zones["intimate"] < zones["personal"] < zones["social"]:
        raise ConfigError(f"{origin}: safety.zones_m: must grow outwards: "
                          "intimate < personal < social")
    if s["reduced_tcp_speed_mps"] > s["max_tcp_speed_mps"]:
        raise ConfigError(f"{origin}: safety.reduced_tcp_speed_mps: above max_tcp_speed_mps")
    safety = SafetyLimits(s["max_tcp_speed_mps"], s["reduced_tcp_speed_mps"],
                          s["max_contact_force_n"], zones["intimate"], zones["personal"],
                          zones["social"])
    return Profile(top["name"], path, top["description"], profile_world, devices, safety)


def list_profiles() -> list[Path]:
    return sorted(PROFILES_DIR.glob("*.yaml"))
