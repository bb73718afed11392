"""Randomised scenarios for the tree benchmark: objects, poses, people, phrasings, seeds.

Every scenario asks for an object that is on the table and names it so that it is unique
(colour and kind, or the kind alone when only one of that kind is there), and expects it
delivered."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.scenario import TABLE_X, TABLE_Y, Scenario, parse_scenario
from hardware.mujoco.objects import SPECS
from language.vocabulary import COLORS, KINDS

PHRASES = (
    "bring me the {o}", "could you bring me the {o}", "please hand me the {o}",
    "can i have the {o}", "i would like the {o}", "pass me the {o} please",
    "give me the {o}", "fetch the {o} for me", "i'd love the {o}", "grab the {o} for me",
)
YES = ("yes", "yes please", "sure", "go ahead", "that's right")
PEOPLE = ((0.35, 0.75), (0.40, 0.80), (0.55, 0.78), (0.30, -0.75), (0.50, -0.80), (0.20, 0.70))


def _place(rng: np.random.Generator, kinds: list[str]) -> list[tuple[float, float]]:
    spots: list[tuple[float, float, float]] = []
    for kind in kinds:
        r = SPECS[kind].radius_m + 0.03  # room for a finger beside each object
        for _ in range(200):
            x, y = rng.uniform(TABLE_X[0] + 0.02, TABLE_X[1] - 0.02), rng.uniform(*TABLE_Y)
            if all(math.hypot(x - a, y - b) > r + rb for a, b, rb in spots):
                spots.append((x, y, r))
                break
        else:
            raise RuntimeError("could not place the objects")
    return [(x, y) for x, y, _ in spots]


@dataclass(frozen=True)
class Table:
    """Objects drawn for a random scenario, and the one the person asks for."""

    kinds: list[str]
    colors: list[str]
    spots: list[tuple[float, float]]
    target: int

    @property
    def mention(self) -> str:
        return f"{self.colors[self.target]} {self.kinds[self.target]}"

    def objects(self, rng: np.random.Generator) -> list[dict]:
        """The scenario's ``scene.objects``, each at a random yaw."""
        return [{"kind": k, "color": c, "at": [round(x, 3), round(y, 3)],
                 "yaw": round(float(rng.uniform(-math.pi, math.pi)), 3)}
                for k, c, (x, y) in zip(self.kinds, self.colors, self.spots)]


def random_table(rng: np.random.Generator, most: int) -> Table:
    """1 to ``most`` objects, no two the same (the request must be answerable), placed apart
    on the table, and which one is asked for."""
    n = int(rng.integers(1, most + 1))
    kinds = [str(k) for k in rng.choice(KINDS, n)]
    colors = [str(c) for c in rng.choice(COLORS, n)]
    for i in range(n):
        while (kinds[i], colors[i]) in set(zip(kinds[:i], colors[:i])):
            colors[i] = str(rng.choice(COLORS))
    spots = _place(rng, kinds)
    return Table(kinds, colors, spots, int(rng.integers(n)))


def random_scenario(seed: int) -> Scenario:
    rng = np.random.default_rng(seed)
    table = random_table(rng, 5)
    kinds, colors, target = table.kinds, table.colors, table.target
    mention = table.mention
    if kinds.count(kinds[target]) == 1 and rng.random() < 0.3:
        mention = kinds[target]
    data = {
        "name": f"random #{seed}: {mention}",
        "seed": seed,
        "scene": {"objects": table.objects(rng)},
        "human": {"position": list(PEOPLE[int(rng.integers(len(PEOPLE)))]),
                  "pull_force": round(float(rng.uniform(8, 20)), 1),
                  "reach_delay": round(float(rng.uniform(0.3, 2.0)), 2)},
        "dialogue": [{"say": str(rng.choice(PHRASES)).format(o=mention)},
                     {"say": str(rng.choice(YES))}],
        "expect": {"outcome": "delivered",
                   "object": {"kind": kinds[target], "color": colors[target]}},
    }
    return parse_scenario(data, Path(f"random-{seed}.yaml"))
