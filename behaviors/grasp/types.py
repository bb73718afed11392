"""Typed results of grasp planning and execution, shared by the planners, the behaviours,
the run record and the bench. Plain dataclasses: no py_trees here."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Grasp families: how the hand comes at the object. The closing axis is always horizontal
# (objects stand on the table, so no finger can go under them); the families differ in the
# tilt of the approach about that axis.
FAMILIES = ("top", "angled", "side")

# What a held object of each kind may weigh (kg): everyday ranges, wide enough for a full or
# an empty cup, used to verify a lift with the F/T sensor (nothing felt: it slipped; far
# more: something else came along).
EXPECTED_MASS_KG: dict[str, tuple[float, float]] = {
    "cup": (0.08, 0.60),
    "ball": (0.03, 0.60),
    "box": (0.05, 1.00),
    "bottle": (0.10, 1.50),
    "can": (0.10, 0.60),
    "unknown": (0.03, 1.50),
}


@dataclass(frozen=True, eq=False)
class Grasp:
    """One grasp of the parallel hand, in the robot base frame.

    - ``pose``: TCP pose (4x4) at the grasp. Its z axis is the approach direction (from the
      hand into the object), its y axis the closing axis (the fingers move along it), x = y × z;
      a top-down grasp is ``Rz(yaw) @ diag(1, -1, -1)``.
    - ``pregrasp``: the TCP pose ``approach_m`` back along the approach, where the hand opens
      and the F/T sensor is tared before the straight-line approach.
    - ``width_m``: expected finger width on the object; ``opening_m``: how wide the hand opens
      for the approach (checked collision-free with the object and its neighbours).
    - ``contacts``: the two expected finger contact points (2x3).
    - ``score`` (0..1, higher is better) and its ``terms``; ``family`` (see ``FAMILIES``);
      ``q``: the arm's joint solution (7,) at ``pose`` when IK was checked, else None.
    - ``force_n``: grip force for this grasp, None to use the executor's setting.
    """

    pose: np.ndarray
    pregrasp: np.ndarray
    width_m: float
    opening_m: float
    contacts: np.ndarray
    score: float
    family: str
    terms: dict[str, float] = field(default_factory=dict)
    q: np.ndarray | None = None
    force_n: float | None = None

    @property
    def approach(self) -> np.ndarray:
        """Unit approach direction (base frame)."""
        return self.pose[:3, 2].copy()

    @property
    def closing_axis(self) -> np.ndarray:
        return self.pose[:3, 1].copy()

    @property
    def position(self) -> np.ndarray:
        return self.pose[:3, 3].copy()

    def describe(self) -> str:
        p = self.pose[:3, 3]
        return (f"{self.family} grasp at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}), "
                f"{self.width_m * 1000:.0f} mm wide, score {self.score:.2f}")


@dataclass(frozen=True, eq=False)
class GraspPlan:
    """Ranked grasps (best first) and why the rest were rejected.

    ``rejected`` names, per family without a single surviving grasp, the reason most of its
    candidates failed (or why the family had no candidates at all); ``rejections`` counts
    every reason per family. ``reason`` is a one-line summary when the plan is empty.
    """

    grasps: tuple[Grasp, ...]
    rejected: dict[str, str] = field(default_factory=dict)
    rejections: dict[str, dict[str, int]] = field(default_factory=dict)
    candidates: int = 0
    planning_ms: float = 0.0
    planner: str = "antipodal"
    reason: str = ""

    @property
    def ok(self) -> bool:
        return bool(self.grasps)

    @property
    def best(self) -> Grasp | None:
        return self.grasps[0] if self.grasps else None

    def __len__(self) -> int:
        return len(self.grasps)

    def summary(self) -> str:
        if self.grasps:
            fams = sorted({g.family for g in self.grasps})
            return (f"{len(self.grasps)} grasps ({', '.join(fams)}) from {self.candidates} "
                    f"candidates in {self.planning_ms:.0f} ms; best: {self.grasps[0].describe()}")
        return f"no grasp: {self.reason or 'no candidate'}"


@dataclass(frozen=True)
class StageReport:
    """The stage of a grasp attempt under way (``/grasp/stage``), and, once it failed, why.

    Each step of an attempt writes it when it starts (``reason`` empty) and when it fails:
    ``reason`` is the text the run record and the spoken explanation give, ``fault`` says a
    device failed (the execution ends: no further attempt)."""

    stage: str
    reason: str = ""
    fault: bool = False


@dataclass(frozen=True)
class GraspExecution:
    """One execution of a grasp plan (``/grasp/execution``): what its steps share between
    them, replaced (``dataclasses.replace``) as the steps go.

    - ``label``, ``kind``: the target; ``expected_weight_n``: what it may weigh (low, high).
    - ``rank``: the plan's grasp being tried (-1 before the first); ``started_s``: when its
      attempt began; ``open``: an attempt under way that is not recorded yet.
    - ``closed_width_m``: the finger width once closed; ``width_m``, ``weight_n``: the
      latest width and the load weighed after the lift.
    - ``failures``: attempts failed so far; ``last_reason``: the latest one's reason;
      ``out_of_grasps``: the plan ran out; ``fault``: a device failed (its feedback).
    """

    label: str = "object"
    kind: str | None = None
    expected_weight_n: tuple[float, float] = (0.0, float("inf"))
    rank: int = -1
    started_s: float = 0.0
    open: bool = False
    closed_width_m: float | None = None
    width_m: float | None = None
    weight_n: float | None = None
    failures: int = 0
    last_reason: str = ""
    out_of_grasps: bool = False
    fault: str = ""

    @property
    def attempt(self) -> int:
        """The attempt under way, counted from 1 in this execution."""
        return self.rank + 1


@dataclass(frozen=True)
class GraspAttempt:
    """One executed grasp attempt, as the run record logs it.

    ``outcome`` is ``held`` (lifted and the weight felt), ``failed`` or ``interrupted`` (the
    execution was cancelled); ``reason`` says what went wrong (empty when held); ``stage``
    the stage the attempt ended in (see ``StageReport``). ``width_m`` is the finger width
    measured after closing (after weighing, once weighed), ``weight_n`` the load the F/T
    sensor felt after the lift, against ``expected_weight_n`` (low, high)."""

    number: int
    rank: int
    target: str
    family: str
    score: float
    outcome: str
    reason: str
    stage: str
    width_m: float | None = None
    planned_width_m: float | None = None
    weight_n: float | None = None
    expected_weight_n: tuple[float, float] | None = None
    started_s: float = 0.0
    ended_s: float = 0.0
