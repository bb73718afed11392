"""Scenario files (docs/scenario.md): load, validate, and turn into the world's
scene and person. Unknown keys and bad values are errors naming the file and the field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.config import Choice, ConfigError, ListOf, Num, Opt, Vec, check, load_yaml
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.objects import COLORS, KINDS, SPECS
from hardware.mujoco.scene import ObjectPlacement, SceneSpec

OUTCOMES = ("delivered", "declined", "not_found", "not_taken", "aborted", "failed")
TABLE_X = (0.35, 0.72)
TABLE_Y = (-0.32, 0.32)


def _dialogue_entry(value):
    if not isinstance(value, dict) or len(value) != 1:
        raise ValueError("each entry is one of {say: TEXT}, {audio: FILE}, {silent: true}")
    (key, v), = value.items()
    if key == "say" and isinstance(v, str) and v.strip():
        return {"say": v}
    if key == "audio" and isinstance(v, str) and v.strip():
        return {"audio": v}
    if key == "silent" and v is True:
        return {"silent": True}
    raise ValueError(f"bad entry {value!r}: use {{say: TEXT}}, {{audio: FILE}} or {{silent: true}}")


def _event(value):
    if not isinstance(value, dict) or "at" not in value:
        raise ValueError("each event needs 'at' (sim seconds) and one of estop, human_to")
    at = value["at"]
    if isinstance(at, bool) or not isinstance(at, (int, float)) or at < 0:
        raise ValueError(f"'at' must be a time in seconds >= 0, got {at!r}")
    rest = {k: v for k, v in value.items() if k != "at"}
    if rest.keys() == {"estop"} and rest["estop"] is True:
        return {"at": float(at), "estop": True}
    if rest.keys() == {"human_to"}:
        xy = rest["human_to"]
        if isinstance(xy, list) and len(xy) == 2 and all(
                isinstance(c, (int, float)) and not isinstance(c, bool) for c in xy):
            return {"at": float(at), "human_to": [float(c) for c in xy]}
        raise ValueError(f"human_to must be [x, y] in metres, got {xy!r}")
    raise ValueError(f"unknown event {value!r} (allowed: estop: true, human_to: [x, y])")


SCHEMA = {
    "name": str,
    "seed": Opt(Num(0, 2**31 - 1, integer=True), 0),
    "scene": {
        "objects": ListOf({
            "kind": Choice(KINDS),
            "color": Choice(COLORS),
            "at": Vec(2),
            "yaw": Opt(Num(-2 * math.pi, 2 * math.pi), 0.0),
        }),
        "jitter": Opt(Num(0, 0.05), 0.0),
    },
    "human": {
        "position": Vec(2, -3.0, 3.0),
        "takes_object": Opt(bool, True),
        "pull_force": Opt(Num(2.0, 60.0), 12.0),
        "reach_delay": Opt(Num(0.0, 30.0), 1.0),
    },
    "dialogue": Opt(ListOf(_dialogue_entry), []),
    "events": Opt(ListOf(_event), []),
    "expect": Opt({
        "outcome": Choice(OUTCOMES),
        "object": Opt({"kind": Choice(KINDS), "color": Choice(COLORS)}),
    }),
}


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    seed: int
    objects: tuple[ObjectPlacement, ...]
    jitter: float
    human: HumanConfig
    dialogue: tuple[dict, ...]
    events: tuple[dict, ...]
    expect_outcome: str
    expect_object: dict | None

    def scene(self, seed: int | None = None) -> SceneSpec:
        """The objects, each moved by up to ``jitter`` (drawn from the seed)."""
        rng = np.random.default_rng(self.seed if seed is None else seed)
        objects = []
        for obj in self.objects:
            dx, dy = rng.uniform(-self.jitter, self.jitter, 2) if self.jitter else (0.0, 0.0)
            objects.append(ObjectPlacement(obj.kind, obj.color, obj.x + dx, obj.y + dy, obj.yaw))
        return SceneSpec(objects=tuple(objects), human_xy=self.human.position)

    def audio_path(self, entry: dict) -> Path:
        return (self.path.parent / entry["audio"]).resolve()


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    return parse_scenario(load_yaml(path), path)


def parse_scenario(raw: object, path: Path) -> Scenario:
    """Validate a scenario's data; ``path`` names it in messages and anchors audio files."""
    origin = str(path)
    data = check(raw, SCHEMA, "", origin)
    objects = []
    for i, obj in enumerate(data["scene"]["objects"]):
        x, y = obj["at"]
        if not (TABLE_X[0] <= x <= TABLE_X[1] and TABLE_Y[0] <= y <= TABLE_Y[1]):
            raise ConfigError(f"{origin}: scene.objects[{i}].at: {obj['at']} is off the "
                              f"placement area x {TABLE_X[0]}..{TABLE_X[1]}, "
                              f"y {TABLE_Y[0]}..{TABLE_Y[1]}")
        objects.append(ObjectPlacement(obj["kind"], obj["color"], x, y, obj["yaw"]))
    for i, a in enumerate(objects):
        for j in range(i):
            b = objects[j]
            gap = math.hypot(a.x - b.x, a.y - b.y) - SPECS[a.kind].radius_m - SPECS[b.kind].radius_m
            if gap < -0.002:
                raise ConfigError(f"{origin}: scene.objects[{i}]: overlaps scene.objects[{j}]")
    for i, entry in enumerate(data["dialogue"]):
        if "audio" in entry and not (path.parent / entry["audio"]).is_file():
            raise ConfigError(f"{origin}: dialogue[{i}].audio: no such file {entry['audio']!r}")
    h = data["human"]
    human = HumanConfig(tuple(h["position"]), h["takes_object"], h["pull_force"],
                        h["reach_delay"])
    expect = data["expect"] or {"outcome": "delivered", "object": None}
    return Scenario(path, data["name"], data["seed"], tuple(objects), data["scene"]["jitter"],
                    human, tuple(data["dialogue"]), tuple(sorted(data["events"],
                                                                 key=lambda e: e["at"])),
                    expect["outcome"], expect["object"])


def scenario_files(path: str | Path) -> list[Path]:
    """One file, or every .yaml/.yml in a directory (sorted)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".yaml", ".yml"))
        if not files:
            raise ConfigError(f"{path}: no scenario files (*.yaml) in this directory")
        return files
    if not path.exists():
        raise ConfigError(f"{path}: no such file")
    return [path]
