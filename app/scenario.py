"""Scenario files (docs/scenario.md): load, validate, and turn into the world's
scene and person. Unknown keys and bad values are errors naming the file and the field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, ConfigDict, ValidationInfo, field_validator, model_validator

from hardware.config import Config, ConfigError, Problem, Text, load_yaml, number, validate, vector
from hardware.mujoco.human import HumanConfig
from hardware.mujoco.objects import SPECS
from hardware.mujoco.scene import TABLE_FOOTPRINT, ObjectPlacement, SceneSpec
from language.vocabulary import COLORS, KINDS

OUTCOMES = ("delivered", "declined", "not_found", "not_taken", "aborted", "failed")
TABLE_X = (0.35, 0.72)
TABLE_Y = (-0.32, 0.32)


class PlacedObject(Config):
    """An object on the table; robot base frame, metres and radians."""

    kind: Literal[KINDS]
    color: Literal[COLORS]
    at: vector(2)
    yaw: number(-2 * math.pi, 2 * math.pi) = 0.0

    @field_validator("at")
    @classmethod
    def _in_the_placement_area(cls, at: list[float]) -> list[float]:
        x, y = at
        if not (TABLE_X[0] <= x <= TABLE_X[1] and TABLE_Y[0] <= y <= TABLE_Y[1]):
            raise ValueError(f"{at} is off the placement area x {TABLE_X[0]}..{TABLE_X[1]}, "
                             f"y {TABLE_Y[0]}..{TABLE_Y[1]}")
        return at


class Scene(Config):
    objects: list[PlacedObject]
    jitter: number(0, 0.05) = 0.0
    """each object moved up to this far (m), drawn from the seed"""

    @model_validator(mode="after")
    def _apart(self):
        for i, a in enumerate(self.objects):
            for j, b in enumerate(self.objects[:i]):
                gap = (math.hypot(a.at[0] - b.at[0], a.at[1] - b.at[1])
                       - SPECS[a.kind].radius_m - SPECS[b.kind].radius_m)
                if gap < -0.002:
                    raise Problem(f"overlaps scene.objects[{j}]", "objects", i)
        return self


def outside_the_table(at: list[float]) -> list[float]:
    (x0, x1), (y0, y1) = TABLE_FOOTPRINT
    if x0 <= at[0] <= x1 and y0 <= at[1] <= y1:
        raise ValueError(f"{at} is inside the table's footprint (x {x0:.2f}..{x1:.2f}, "
                         f"y {y0:.2f}..{y1:.2f}): people stand at its far edge (x > {x1:.2f}) "
                         f"or its sides (|y| > {y1:.2f})")
    return at


Standing = Annotated[vector(2, -3.0, 3.0), AfterValidator(outside_the_table)]


class Person(Config):
    position: Standing
    """where the person stands (x, y) in the robot base frame, outside the table's footprint"""
    takes_object: bool = True
    """false: the hand comes to the object but never pulls"""
    pull_force: number(2.0, 60.0) = 12.0
    """N: how hard the person pulls once holding"""
    reach_delay: number(0.0, 30.0) = 1.0
    """s: after the robot presents the object until the hand arrives"""
    height: number(1.2, 2.2) = 1.75
    """m: the standing height; shoulder, hip and head heights follow"""
    reach: number(0.3, 1.0) = 0.65
    """m from the shoulder to an object's middle the hand reaches for"""
    steps_back_when_asked: bool = True
    """steps back 0.3 m when the robot asks"""


def _wav_exists(audio: str, info: ValidationInfo) -> str:
    """An audio file named relative to the scenario file must be there."""
    folder = (info.context or {}).get("folder")
    if folder is not None and not (folder / audio).is_file():
        raise ValueError(f"no such file {audio!r}")
    return audio


class Line(Config):
    """What the person says at one listen: one of say, audio, silent."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        {"required": ["say"]}, {"required": ["audio"]}, {"required": ["silent"]}]})

    say: Text | None = None
    audio: Text | None = None
    """a WAV file, relative to the scenario file"""
    silent: Literal[True] | None = None
    """says nothing; the robot's listen times out"""

    _exists = field_validator("audio")(_wav_exists)

    @model_validator(mode="after")
    def _one_of(self):
        if len(self.model_fields_set) != 1:
            raise ValueError("each entry is one of {say: TEXT}, {audio: FILE}, {silent: true}")
        return self


class Event(Config):
    """At a sim time: the operator presses emergency stop, the person walks, or the person
    says something out of turn (not an answer to a listen: the stop spotter hears it)."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        {"required": ["estop"]}, {"required": ["human_to"]}, {"required": ["say"]},
        {"required": ["audio"]}]})

    at: number(0, why="sim seconds from the start")
    estop: Literal[True] | None = None
    human_to: Standing | None = None
    say: Text | None = None
    """said out of turn, e.g. "stop" while the arm moves or the robot speaks"""
    audio: Text | None = None
    """the same as a WAV file, relative to the scenario file"""

    _exists = field_validator("audio")(_wav_exists)

    @model_validator(mode="after")
    def _one_of(self):
        if len(self.model_fields_set - {"at"}) != 1:
            raise ValueError("each event is {at: S, estop: true}, {at: S, human_to: [x, y]}, "
                             "{at: S, say: TEXT} or {at: S, audio: FILE}")
        return self


class ExpectedObject(Config):
    kind: Literal[KINDS]
    color: Literal[COLORS]


class Expect(Config):
    outcome: Literal[OUTCOMES]
    object: ExpectedObject | None = None
    """with delivered: what must end up in the hand"""


class ScenarioFile(Config):
    """A scenario (scenarios/*.yaml, docs/scenario.md): the table, the person, what they say,
    what happens, and the outcome to expect."""

    model_config = ConfigDict(title="handover scenario")

    name: Text
    seed: number(0, 2**31 - 1, integer=True) = 0
    scene: Scene
    human: Person
    dialogue: list[Line] = []
    events: list[Event] = []
    expect: Expect | None = None
    """without it the run must end delivered"""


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
        return SceneSpec(objects=tuple(objects), human_xy=self.human.position,
                         human_height_m=self.human.height_m)

    def audio_path(self, entry: dict) -> Path:
        return (self.path.parent / entry["audio"]).resolve()


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    return parse_scenario(load_yaml(path), path)


def parse_scenario(raw: object, path: Path) -> Scenario:
    """Validate a scenario's data; ``path`` names it in messages and anchors audio files."""
    data = validate(ScenarioFile, raw, str(path), context={"folder": path.parent})
    objects = tuple(ObjectPlacement(o.kind, o.color, o.at[0], o.at[1], o.yaw)
                    for o in data.scene.objects)
    h = data.human
    human = HumanConfig(tuple(h.position), h.takes_object, h.pull_force, h.reach_delay,
                        h.height, h.reach, h.steps_back_when_asked)
    events = sorted((e.model_dump(exclude_none=True) for e in data.events), key=lambda e: e["at"])
    expect = data.expect or Expect(outcome="delivered")
    return Scenario(path, data.name, data.seed, objects, data.scene.jitter, human,
                    tuple(line.model_dump(exclude_none=True) for line in data.dialogue),
                    tuple(events), expect.outcome,
                    expect.object.model_dump() if expect.object else None)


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
