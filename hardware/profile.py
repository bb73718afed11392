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


# ---- ATI Net F/T over RDT (hardware/netft/) --------------------------------------------


def is_placeholder(value: Any) -> bool:
    """A template's ``<what to put here>``: a profile holding one is a template, refused
    before anything connects (see ``Profile.template_problem``)."""
    return isinstance(value, str) and value.startswith("<") and value.endswith(">")


def _host(value: Any) -> str:
    if is_placeholder(value):
        return value
    if not isinstance(value, str) or not value.strip() or any(c.isspace() for c in value):
        raise ValueError(f"expected an IP address or host name, got {value!r}")
    return value


def _calibration_url(value: Any) -> str:
    from urllib.parse import urlsplit

    if value == "auto" or (isinstance(value, str) and urlsplit(value).scheme in ("http", "https")
                           and urlsplit(value).netloc):
        return value
    raise ValueError(f"expected an http:// URL of netftapi2.xml or 'auto', got {value!r}")


NETFT_FT_SENSOR = {
    "backend": Choice(("netft",)),
    "address": _host,
    "port": Opt(Num(1, 65535, integer=True), 49152),
    "counts_per_force": Opt(Num(1, 1e9, why="counts per newton, cfgcpf"), None),
    "counts_per_torque": Opt(Num(1, 1e9, why="counts per newton-metre, cfgcpt"), None),
    "calibration_url": Opt(_calibration_url, None),  # 'auto': http://<address>/netftapi2.xml
    "rate_hz": Opt(Num(1, 7000, why="the Net F/T's RDT output rate is at most 7000 Hz"), None),
    "timeout_s": Opt(Num(0.01, 5.0), 0.5),
    "frame": Opt(str, "ft_sensor"),
}


def _check_netft(value: dict) -> str | None:
    """The fields one at a time are fine; this checks them together."""
    if value["calibration_url"] is None and (value["counts_per_force"] is None
                                             or value["counts_per_torque"] is None):
        return ("give counts_per_force and counts_per_torque, or calibration_url "
                "(the sensor's netftapi2.xml, or 'auto')")
    return None


# (device, backend) -> a check across the fields; returns the problem or None
BACKEND_CHECKS = {("ft_sensor", "netft"): _check_netft}
# ---- end Net F/T ---------------------------------------------------------------------------


# ---- Franka FR3 and hand on franky (hardware/franka/) --------------------------------------

FRANKA_ARM = {
    "backend": Choice(("franka",)),
    "host": _host,  # the FCI address of the robot (franky-sim: a 127.x.y.z of its own)
    "simulator": Opt(Choice(("none", "franky_sim")), "none"),
    "controller": Opt(Choice(("cartesian_impedance", "joint_impedance")), "cartesian_impedance"),
    "stiffness_n_per_m": Opt(Num(10, 3000, why="the FR3's Cartesian impedance range"), 2000.0),
    "rotational_stiffness_nm_per_rad": Opt(Num(1, 300, why="the FR3's Cartesian impedance "
                                                           "range"), 120.0),
    "max_joint_torque_nm": Opt(Num(1, 87, why="the FR3's joint torque limit"), 40.0),
    "dynamics_factor": Opt(Num(0.01, 1.0), 1.0),
    "realtime": Opt(bool, False),  # true: refuse to run without a realtime kernel
    "timeout_s": Opt(Num(0.05, 5.0), 0.5),
}
FRANKA_GRIPPER = {
    "backend": Choice(("franka",)),
    "host": Opt(_host, None),  # default: the arm's
    "timeout_s": Opt(Num(0.05, 5.0), 0.5),
}


def _check_franka_arm(value: dict) -> str | None:
    if value["simulator"] == "franky_sim" and not value["host"].startswith("127."):
        return "with simulator: franky_sim the host must be a loopback address 127.x.y.z"
    return None


BACKEND_CHECKS[("arm", "franka")] = _check_franka_arm
# ---- end Franka ----------------------------------------------------------------------------


# device -> backend -> schema of that backend's fields
DEVICE_BACKENDS: dict[str, dict[str, dict]] = {
    "arm": {"mujoco": {
        "backend": Choice(("mujoco",)),
        "stiffness_n_per_m": Opt(Num(100, 5000), 2000.0),
        "rotational_stiffness_nm_per_rad": Opt(Num(10, 300), 120.0),
    }, "franka": FRANKA_ARM},
    "gripper": {"mujoco": {"backend": Choice(("mujoco",))}, "franka": FRANKA_GRIPPER},
    "ft_sensor": {"mujoco": {
        "backend": Choice(("mujoco",)),
        "noise_n": Opt(Num(0, 5), 0.05),
    }, "netft": NETFT_FT_SENSOR},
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
    # (field, what it asks for) of every ``<placeholder>`` left in the file
    placeholders: tuple[tuple[str, str], ...] = ()

    def uses_mujoco(self) -> bool:
        return any(d.get("backend") == "mujoco" for d in self.devices.values())

    @property
    def is_template(self) -> bool:
        return bool(self.placeholders)

    def template_problem(self) -> str:
        """Why a template cannot connect, and what to do about it."""
        fields = ", ".join(f"{where} to {what}" for where, what in self.placeholders)
        return (f"{self.path} is a template: copy it (e.g. to profiles/my_lab.yaml) "
                f"and set {fields}")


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
            problem = BACKEND_CHECKS.get((name, value["backend"]), lambda v: None)(value)
            if problem:
                raise ConfigError(f"{origin}: devices.{name}: {problem}")
        devices[name] = value
    uses_mujoco = any(d.get("backend") == "mujoco" for d in devices.values())
    if uses_mujoco and devices["arm"]["backend"] == "franka":
        for name in ("gripper", "ft_sensor"):
            if devices[name]["backend"] == "mujoco":
                raise ConfigError(f"{origin}: devices.{name}: with the franka arm use the "
                                  f"franka gripper and a netft sensor, not mujoco")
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
    placeholders = tuple((f"devices.{name}.{key}", value[1:-1].strip())
                         for name, fields in devices.items() for key, value in fields.items()
                         if is_placeholder(value))
    return Profile(top["name"], path, top["description"], profile_world, devices, safety,
                   placeholders)


def list_profiles() -> list[Path]:
    return sorted(PROFILES_DIR.glob("*.yaml"))
