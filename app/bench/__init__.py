"""Benchmarks run by ``handover bench``. Each module has ``run() -> Result``."""

from __future__ import annotations

import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

# name -> module; a benchmark is listed when it measures something real
BENCHES = {
    "sim": "app.bench.sim",
    "dialogue": "app.bench.dialogue",
    "perception": "app.bench.perception",
    "drivers": "app.bench.drivers",
    "grasp": "app.bench.grasp",
    "tree": "app.bench.tree",
    "putback": "app.bench.putback",
    "stopping": "app.bench.stopping",
    "people": "app.bench.people",
    "tracking": "app.bench.tracking",
}


@dataclass
class Result:
    bench: str
    figures: dict[str, float | int | None] = field(default_factory=dict)
    goals: list[dict] = field(default_factory=list)

    def goal(self, figure: str, op: str, target: float) -> None:
        """Record a goal of the issue, judged on the figure measured in this same run."""
        value = self.figures[figure]
        met = value is not None and (value >= target if op == ">=" else value <= target
                                     if op == "<=" else value < target if op == "<"
                                     else value > target)
        self.goals.append({"figure": figure, "op": op, "target": target, "value": value,
                           "met": bool(met)})

    def as_dict(self) -> dict:
        return {"bench": self.bench, "machine": machine(), "figures": self.figures,
                "goals": self.goals}


def machine() -> str:
    return (f"{os.cpu_count()} cores, {platform.machine()}, "
            f"Python {platform.python_version_tuple()[0]}.{platform.python_version_tuple()[1]}")


def on_own_address(profile, host: str) -> None:
    """Move a franka_sim profile's devices from its franky-sim address to ``host`` (a free
    loopback address), so a bench's simulator never meets another one."""
    home = profile.devices["arm"]["host"]
    for device in profile.devices.values():
        for key, value in device.items():
            if isinstance(value, str) and home in value:
                device[key] = value.replace(home, host)


def play_recorded(profile, scenario, record_dir, watch=None, prepare=None
                  ) -> tuple[dict, list[str], str]:
    """One lockstep run of ``scenario`` on ``profile`` (already the run's profile), with a
    record in ``record_dir``; ``prepare(run)`` before the first tick, ``watch(snap, hal)``
    after each. The scored outcome, what the robot said, and the record's path; the record is
    closed whatever happens."""
    from app.core import Run, open_hal, open_record

    record = open_record(Path(record_dir), scenario, scenario.seed, profile.name)
    hal = run = None
    out: dict = {"outcome": "failed", "reason": ""}
    said: list[str] = []
    try:
        hal = open_hal(profile, scenario, scenario.seed, lockstep=True)
        run = Run(hal, scenario, record=record)
        if prepare is not None:
            prepare(run)
        out = run.play(None if watch is None else lambda snap: watch(snap, hal))
        said = list(getattr(hal.speech_out, "spoken", []))
    finally:
        if run is not None:
            run.finish(dict(out))
        else:
            record.close()
        if hal is not None:
            hal.disconnect()
    return out, said, str(record.path)


def runs_from_env(name: str, default: int) -> int:
    """A count of runs from the environment variable ``name``; BadInput naming it when it is
    no count."""
    from app.errors import BadInput

    text = os.environ.get(name, str(default))
    if not text.strip().isdigit() or int(text) < 1:
        raise BadInput(f"{name} must be a whole number of runs (1 or more), not {text!r}")
    return int(text)


def choices_from_env(name: str, allowed, refusal: str) -> list[str]:
    """The comma-separated choices the environment variable ``name`` lists (all of
    ``allowed`` by default); BadInput with ``refusal`` (formatted with ``text`` and
    ``allowed``) when it lists none or one that is not allowed."""
    from app.errors import BadInput

    text = os.environ.get(name, ",".join(allowed))
    chosen = [c.strip() for c in text.split(",") if c.strip()]
    if not chosen or any(c not in allowed for c in chosen):
        raise BadInput(refusal.format(text=text, allowed=", ".join(allowed)))
    return chosen


def percentile(values, q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(values, dtype=float), q))


def try_place(rng, kind: str, placed: list, area_x: tuple[float, float],
              area_y: tuple[float, float], gap_m: float, tries: int):
    """An ``ObjectPlacement`` of ``kind`` (random colour and yaw) in the area, clear of every
    placed object by ``gap_m``; None when ``tries`` random spots all touch one."""
    import math

    from hardware.mujoco.objects import FOOTPRINT_M
    from hardware.mujoco.scene import ObjectPlacement
    from language.vocabulary import COLORS

    for _ in range(tries):
        x, y = rng.uniform(*area_x), rng.uniform(*area_y)
        if all(math.hypot(x - p.x, y - p.y) >= FOOTPRINT_M[kind] + FOOTPRINT_M[p.kind] + gap_m
               for p in placed):
            return ObjectPlacement(kind, str(rng.choice(COLORS)), float(x), float(y),
                                   float(rng.uniform(0, 2 * math.pi)))
    return None
