"""Run records: one JSON line per tick (the tree's statuses and feedback) and per event
(utterances, replies, safety events, grasp attempts, the outcome). Each line is flushed as it
is written, so a killed run leaves a readable record up to its last tick."""

from __future__ import annotations

import dataclasses
import enum
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def jsonable(value: Any) -> Any:
    """Plain JSON types for dataclasses, numpy values, enums and paths."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.name not in ("points", "normals", "colors")}  # clouds stay out of records
    if isinstance(value, np.ndarray):
        return np.round(value, 5).tolist() if value.size <= 64 else f"<array {value.shape}>"
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else round(float(value), 6)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (str, int, bool)):
        return value
    return repr(value)


class RunRecord:
    def __init__(self, path: Path, header: dict) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("w", buffering=1)  # line-buffered: every line reaches the disk
        self.write({"type": "header", "wall_time": time.time(), **header})

    def write(self, line: dict, plain: bool = False) -> None:
        """One line; ``plain`` lines hold only JSON types already and skip the conversion."""
        if self._file.closed:
            return
        self._file.write(json.dumps(line if plain else jsonable(line), separators=(",", ":"))
                         + "\n")
        self._file.flush()

    def event(self, sim_time: float, kind: str, **data: Any) -> None:
        self.write({"type": "event", "t": round(sim_time, 4), "event": kind, **data})

    def tick(self, number: int, sim_time: float, tree: list[dict],
             arm: dict | None = None) -> None:
        """The tree's snapshot: a list of plain dicts (name, status, feedback, ...); ``arm``:
        where the arm was and what it felt on that tick (see ``TreeRunner.arm_state``)."""
        line = {"type": "tick", "n": number, "t": round(sim_time, 4), "tree": tree}
        if arm is not None:
            line["arm"] = arm
        self.write(line, plain=True)

    def close(self) -> None:
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()


def read_record(path: Path) -> Iterator[dict]:
    """Lines of a record; a line cut short by a killed run is skipped, not fatal."""
    with Path(path).open() as f:
        for line in f:
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue
