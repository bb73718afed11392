"""Deciding that the person has taken the object, from the wrist F/T samples.

Released only on evidence of the person's hand: a sustained pull above the held load, or the
load being taken over. Never on a timeout. Plain numpy: no py_trees here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PullDetector:
    held_load: np.ndarray  # force (N) the sensor read while presenting, before any contact
    pull_threshold_n: float = 3.0
    sustain_s: float = 0.03
    taken_over_fraction: float = 0.35  # the load fell below this share of the held weight

    def first_crossing(self, times: np.ndarray, forces: np.ndarray) -> float | None:
        """Time of the first sample of the first sustained run of evidence, or None."""
        if len(times) == 0:
            return None
        rise = np.linalg.norm(forces - self.held_load, axis=1) > self.pull_threshold_n
        held = float(np.linalg.norm(self.held_load))
        if held > 1.0:
            rise |= np.linalg.norm(forces, axis=1) < self.taken_over_fraction * held
        return first_sustained(times, rise, self.sustain_s)


def first_sustained(times: np.ndarray, flags: np.ndarray, sustain_s: float) -> float | None:
    """Time of the first sample of the first run of true ``flags`` lasting ``sustain_s``."""
    start = None
    for t, flag in zip(times, flags):
        if not flag:
            start = None
        elif start is None:
            start = t
        if start is not None and t - start >= sustain_s:
            return float(start)
    return None
