"""The tick runner: ticks a tree against a HAL, snapshots it, and writes the run record.

Lockstep (scripted runs): each ``step()`` ticks once, then advances sim time by one tick
period, so a run is as fast as the CPU allows and the same for the same seed. The console
calls ``step(advance=False)`` from a worker while the world runs in real-time pacing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import py_trees
from py_trees.common import Status

from app.record import RunRecord
from behaviors.safety.behaviour import safety_board
from behaviors.work import wait_for_background_work
from hardware.interfaces import HardwareError

TICK_PERIOD_S = 0.02  # 50 Hz: a pull is noticed within 20 ms

# list-valued blackboard keys whose new items become events of the run record
EVENT_KEYS = {
    "/dialogue/turns": "dialogue",
    "/grasp/attempts": "grasp_attempt",
}


@dataclass
class BehaviourSnapshot:
    id: str
    name: str
    depth: int
    kind: str
    status: str
    feedback: str
    running_s: float


@dataclass
class TickSnapshot:
    number: int
    sim_time: float
    root_status: str
    behaviours: list[BehaviourSnapshot] = field(default_factory=list)


def _kind(b: py_trees.behaviour.Behaviour) -> str:
    if isinstance(b, py_trees.composites.Sequence):
        return "sequence"
    if isinstance(b, py_trees.composites.Selector):
        return "selector"
    if isinstance(b, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(b, py_trees.decorators.Decorator):
        return "decorator"
    return "behaviour"


class TreeRunner:
    def __init__(self, root: py_trees.behaviour.Behaviour, hal, record: RunRecord | None = None,
                 tick_period_s: float = TICK_PERIOD_S) -> None:
        self.tree = py_trees.trees.BehaviourTree(root)
        self.hal = hal
        self.record = record
        self.tick_period_s = tick_period_s
        self.ticks = 0
        self.last: TickSnapshot | None = None
        self._running_since: dict[str, float] = {}
        self._seen: dict[str, int] = {}
        self._flat: list[tuple] = []
        self._flatten(self.tree.root, 0)
        self.board = safety_board()
        self.tree.setup(timeout=15.0, hal=hal, tick_period_s=tick_period_s)

    @property
    def root(self) -> py_trees.behaviour.Behaviour:
        return self.tree.root

    @property
    def done(self) -> bool:
        return self.ticks > 0 and self.root.status in (Status.SUCCESS, Status.FAILURE)

    def step(self, advance: bool = True) -> TickSnapshot:
        """One tick, its snapshot and record lines; then one tick period of sim time."""
        self.tree.tick()
        self.ticks += 1
        now = self.hal.now()
        snap = self.snapshot(now)
        if self.record is not None:
            self.record.tick(snap.number, now, [vars(b) for b in snap.behaviours],
                             self.arm_state())
            self.record_events(now)
        self.last = snap
        if advance:
            wait_for_background_work(self.hal)  # lockstep: jobs end before time moves
            self.hal.advance(self.tick_period_s)
        return snap

    def arm_state(self) -> dict | None:
        """The TCP position (m), joint positions (rad), TCP speed (m/s) and the forces the
        safety guard read this tick (N), for the run record; None when the arm does not
        answer (the safety guard reports that)."""
        status = self.board.get("/safety/status")
        try:
            arm = self.hal.arm
            tcp, q, speed = arm.ee_pose()[:3, 3], arm.joint_state().position, arm.ee_speed()
        except HardwareError:
            return None
        return {"tcp_m": [round(float(x), 4) for x in tcp],
                "q_rad": [round(float(x), 4) for x in q], "speed_mps": round(float(speed), 3),
                "wrist_force_n": round(status.wrist_force_n, 2),
                "external_force_n": round(status.external_force_n, 2)}

    def snapshot(self, now: float) -> TickSnapshot:
        snap = TickSnapshot(self.ticks, now, self.root.status.value)
        running = self._running_since
        out = snap.behaviours
        for b, key, depth, kind in self._flat:
            status = b.status
            if status == Status.RUNNING:
                since = running.setdefault(key, now)
            else:
                since = running.pop(key, None)
            out.append(BehaviourSnapshot(key, b.name, depth, kind, status.value,
                                         b.feedback_message or "",
                                         round(now - since, 3) if since is not None else 0.0))
        return snap

    def _flatten(self, b, depth: int) -> None:
        """The tree in display order, with what never changes computed once."""
        self._flat.append((b, str(b.id), depth, _kind(b)))
        for child in b.children:  # a decorator lists its child here too
            self._flatten(child, depth + 1)

    def record_events(self, now: float) -> None:
        """Write the blackboard's new dialogue turns, grasp attempts and safety events."""
        if self.record is None:
            return
        storage = board()
        for key, kind in EVENT_KEYS.items():
            items = storage.get(key) or []
            for item in items[self._seen.get(key, 0):]:
                self.record.event(now, kind, data=item)
            self._seen[key] = len(items)
        status = self.board.get("/safety/status")
        seen = self._seen.get("safety", 0)
        for ev in status.events[seen:]:
            self.record.event(ev.t, "safety", what=ev.kind, message=ev.message)
        self._seen["safety"] = len(status.events)

    def shutdown(self) -> None:
        """Invalidate whatever is still running (its behaviours stop their motions)."""
        self.root.stop(Status.INVALID)


def reset_blackboard() -> None:
    """A run starts from an empty blackboard (py_trees keeps one per process)."""
    py_trees.blackboard.Blackboard.clear()


def board() -> Mapping:
    """The blackboard's values by key, read-only (what the tree wrote, e.g. ``/task/outcome``)."""
    return MappingProxyType(py_trees.blackboard.Blackboard.storage)

