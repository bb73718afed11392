"""What perception hands to the dialogue and grasp stages: typed, immutable results."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

UNKNOWN = "unknown"


@dataclass(frozen=True, eq=False)
class DetectedObject:
    """One object on the table, in the robot base frame (metres).

    - ``centroid``: centre of the object's body, amodal (the hidden back is completed from
      the kind's symmetry): on the axis of a round object (ball, can, bottle, cup without its
      handle), the centre of a box; its height is half the object's height above the table.
    - ``axes``: 3x3, columns are the principal axes: the major and minor axis of the footprint
      in the table plane, then the table normal (up). ``size``: extents (m) along them.
    - ``height_m``: top of the object above the table plane.
    - ``kind``: cup, ball, box, bottle, can, or ``unknown`` when the shape does not match one
      confidently (``confidence`` below the threshold); ``confidence`` (0..1) is the kind's.
    - ``color``: one of red, green, blue, yellow, orange, purple, or ``unknown``;
      ``color_confidence`` (0..1) is the share of the object's coloured points that agree.
    - ``points`` (Nx3 float32), ``normals`` (Nx3 float32, unit, facing the camera) and
      ``colors`` (Nx3 uint8): the object's own measured points, for grasp planning.
    - ``truncated``: the object touches the image border or the workspace boundary, so part
      of it is out of view and its shape, size and centroid are less certain.
    """

    id: int
    kind: str
    color: str
    centroid: np.ndarray
    axes: np.ndarray
    size: np.ndarray
    height_m: float
    confidence: float
    points: np.ndarray
    normals: np.ndarray
    colors: np.ndarray
    color_confidence: float = 1.0
    truncated: bool = False
    kind_scores: tuple[tuple[str, float], ...] = ()  # every kind's score, best first
    stamp_s: float = 0.0

    @property
    def label(self) -> str:
        """"red cup"; "red object" when the kind is unknown."""
        kind = "object" if self.kind == UNKNOWN else self.kind
        return kind if self.color == UNKNOWN else f"{self.color} {kind}"

    def __repr__(self) -> str:
        c = ", ".join(f"{v:.3f}" for v in self.centroid)
        return (f"DetectedObject(id={self.id}, {self.label!r}, conf={self.confidence:.2f}, "
                f"centroid=({c}), points={len(self.points)}"
                f"{', truncated' if self.truncated else ''})")


@dataclass(frozen=True)
class Perception:
    """One run of the pipeline on one frame: the objects, the frame's stamp (s), the table
    plane (normal, offset; None when no table was found), how many clusters were rejected
    (too small, too flat, not an object colour) and the stage times (ms)."""

    objects: list[DetectedObject]
    stamp_s: float
    table_found: bool = True
    plane: tuple[tuple[float, float, float], float] | None = None
    rejected: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def total_ms(self) -> float:
        return float(sum(self.timings_ms.values()))
