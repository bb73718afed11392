"""The simulated person: stands where the scenario says, walks when told, steps back when the
robot asks them to, and takes an object the robot presents: one held still within their reach
(``reach_m`` from the nearer shoulder), between their hip and head and clear above the table.
After ``reach_delay_s`` the hand reaches for it, closes and pulls with up to ``pull_force_n``
(or never closes, when ``takes_object`` is false). While it holds the object, the hand is on
the object (where the fingers are) and the arm draws it back toward the body.

The person only looks at what a person could see (the object's position and whether it is
held still, up in the air, within reach) and hears what the robot says; it never reads the
robot's internal state.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from hardware.mujoco.scene import TABLE_FOOTPRINT

FLOOR_Z_M = -0.75  # the floor, below the table top (z = 0)
SHOULDER_HEIGHT, SHOULDER_OUT_M, HIP_HEIGHT = 0.82, 0.19, 0.50  # of the height; m; of it
ABOVE_TABLE_M = 0.2  # an object lifted less than this (to be weighed) is not offered yet
STEP_BACK_M = 0.3
LEFT_ALONE_M = 0.10
CLOSER_M = 0.45  # asked to come closer: this far from the object, body to object
EDGE_M = 0.03  # how close to its edge a person stands
HAND_SPEED_MPS = 0.6
WALK_SPEED_MPS = 1.0
STILL_SPEED_MPS = 0.08  # a held object sways a little; a moving arm is faster than this
STILL_FOR_S = 0.3
GRIP_STIFFNESS_N_PER_M = 600.0
GRIP_DAMPING = 25.0
PULL_BACK_M = 0.25
PULL_SPEED_MPS = 0.15
FREE_M = 0.05  # the held object this close to the pulled-back hand: it came free
UPPER_ARM, FOREARM = 0.19, 0.17  # of the height: shoulder to elbow, elbow to the hand's middle


@dataclass(frozen=True)
class HumanConfig:
    position: tuple[float, float] = (0.35, 0.75)
    takes_object: bool = True
    pull_force_n: float = 12.0
    reach_delay_s: float = 1.0
    height_m: float = 1.75
    reach_m: float = 0.65  # from the shoulder to an object's middle the hand reaches for
    steps_back_when_asked: bool = True


class Phase(str, enum.Enum):
    IDLE = "idle"
    WAITING = "waiting"  # sees an object presented, waiting reach_delay
    REACHING = "reaching"
    HOLDING = "holding"  # hand closed on the object, pulling
    HOVERING = "hovering"  # hand at the object but never takes it


class SimulatedHuman:
    def __init__(self, config: HumanConfig) -> None:
        self.config = config
        self.body = np.array([*config.position, 0.0])
        self.walk_target: np.ndarray | None = None
        self.hand = self.rest_hand_position()
        self.phase = Phase.IDLE
        self.target_object: int | None = None
        self._still_since: float | None = None
        self._seen_at = 0.0
        self._pull_origin: np.ndarray | None = None
        # while holding, the hand is on the object and the arm draws it toward ``pull_to``
        self.pull_to: np.ndarray | None = None
        self._pulled_back = False
        self._seen: list[tuple[np.ndarray, np.ndarray]] = []
        # asked to step back while reaching: the object is left alone until the robot moves
        # it on (LEFT_ALONE_M from where it was)
        self._left_at: np.ndarray | None = None

    def facing(self) -> np.ndarray:
        f = -self.body[:2] / max(np.linalg.norm(self.body[:2]), 1e-6)
        return np.array([f[0], f[1], 0.0])

    def rest_hand_position(self) -> np.ndarray:
        return self.body + 0.22 * self.facing() + np.array([0.0, 0.0, 0.05])

    def carry_position(self) -> np.ndarray:
        """Where the hand holds a taken object: in front of the chest."""
        return self.body + 0.25 * self.facing() + np.array([0.0, 0.0, 0.3])

    def walk_to(self, xy: tuple[float, float]) -> None:
        self.walk_target = np.array([xy[0], xy[1], 0.0])

    def hear(self, text: str) -> None:
        """The robot said ``text``: a person asked to step back or to come closer does (if
        this one does what they are asked)."""
        if "step back" in text.lower():
            self.step_back()
        elif "come a little closer" in text.lower():
            self.come_closer()

    def come_closer(self) -> bool:
        """Walk to ``CLOSER_M`` from the object the robot holds up (the highest one), or as
        near as the table lets them (if this person does what they are asked)."""
        if not self.config.steps_back_when_asked or not self._seen:
            return False
        held = max(self._seen, key=lambda o: o[0][2])[0]
        away = self.body[:2] - held[:2]
        x, y = held[:2] + away / max(float(np.linalg.norm(away)), 1e-6) * CLOSER_M
        (x0, x1), (y0, y1) = TABLE_FOOTPRINT
        if x0 - EDGE_M < x < x1 + EDGE_M and y0 - EDGE_M < y < y1 + EDGE_M:
            if self.body[0] > x1:  # at the far edge: along it
                x = x1 + EDGE_M
            else:  # at a side
                y = (y1 + EDGE_M) if self.body[1] > 0 else (y0 - EDGE_M)
        self.walk_to((float(x), float(y)))
        return True

    def step_back(self) -> bool:
        """Step ``STEP_BACK_M`` away from the robot, the hand withdrawn, and leave the object
        the robot holds alone from now on (if this person does what they are asked)."""
        if not self.config.steps_back_when_asked:
            return False
        if self.phase in (Phase.WAITING, Phase.REACHING, Phase.HOVERING):
            self._left_at = self._seen[self.target_object][0].copy()
            self.phase, self._still_since = Phase.IDLE, None
        away = self.body[:2] / max(float(np.linalg.norm(self.body[:2])), 1e-6)
        self.walk_to(tuple(self.body[:2] + STEP_BACK_M * away))
        return True

    def can_take(self, pos: np.ndarray) -> bool:
        """An object's middle at ``pos`` is within reach, between hip and head, and clear
        above the table."""
        h = self.config.height_m
        side = pos[:2] - self.body[:2]
        side = side / max(float(np.linalg.norm(side)), 1e-6) * SHOULDER_OUT_M
        shoulder = np.array([*(self.body[:2] + side), FLOOR_Z_M + SHOULDER_HEIGHT * h])
        between = max(FLOOR_Z_M + HIP_HEIGHT * h, ABOVE_TABLE_M) <= pos[2] <= FLOOR_Z_M + h
        return bool(between and np.linalg.norm(pos - shoulder) <= self.config.reach_m)

    def segments(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Where the arms are drawn (``scene.PERSON_SEGMENTS``' order: the reaching arm's upper
        arm and forearm, the other arm's, the other hand), each as its two ends (a ball's
        twice): the reaching arm from its shoulder through a two-link elbow to ``hand``, the
        other hanging at the body's other side."""
        h = self.config.height_m
        l1, l2 = UPPER_ARM * h, FOREARM * h
        facing = self.facing()
        lateral = np.array([-facing[1], facing[0], 0.0])
        side = 1.0 if float(np.dot(self.hand - self.body, lateral)) >= 0 else -1.0
        up = np.array([0.0, 0.0, FLOOR_Z_M + SHOULDER_HEIGHT * h])
        shoulder = self.body + up + side * SHOULDER_OUT_M * lateral
        other = self.body + up - side * SHOULDER_OUT_M * lateral
        other_hand = other + 0.05 * facing - np.array([0.0, 0.0, 0.97 * (l1 + l2)])
        elbow = _elbow(shoulder, self.hand, l1, l2, side * lateral)
        other_elbow = _elbow(other, other_hand, l1, l2, -side * lateral)
        return [(shoulder, elbow), (elbow, self.hand.copy()), (other, other_elbow),
                (other_elbow, other_hand), (other_hand, other_hand)]

    @property
    def hand_closed(self) -> bool:
        return self.phase == Phase.HOLDING

    def update(self, t: float, dt: float, objects: list[tuple[np.ndarray, np.ndarray]]
               ) -> None:
        """Advance by ``dt``. ``objects``: (middle position, linear velocity) of each."""
        self._seen = objects
        if self.walk_target is not None:
            step = self.walk_target - self.body
            dist = np.linalg.norm(step)
            if dist <= WALK_SPEED_MPS * dt:
                self.body, self.walk_target = self.walk_target, None
            else:
                self.body = self.body + step / dist * WALK_SPEED_MPS * dt
        if self.phase == Phase.IDLE:
            self._move_hand(self.rest_hand_position(), dt, HAND_SPEED_MPS * 2)
            self._look_for_presented(t, objects)
        elif self.phase == Phase.WAITING:
            if not self._presented(objects[self.target_object]):
                self.phase, self._still_since = Phase.IDLE, None
            elif t - self._seen_at >= self.config.reach_delay_s:
                self.phase = Phase.REACHING
        elif self.phase == Phase.REACHING:
            if not self._presented(objects[self.target_object]):
                # the robot moves it on: it was not being offered yet
                self.phase, self._still_since = Phase.IDLE, None
                return
            pos = objects[self.target_object][0]
            grip_point = pos + 0.02 * self.facing_from(pos)
            if self._move_hand(grip_point, dt, HAND_SPEED_MPS):
                self.phase = Phase.HOLDING if self.config.takes_object else Phase.HOVERING
                self._pull_origin, self._pulled_back = self.hand.copy(), False
                self.pull_to = self.hand.copy()
        elif self.phase == Phase.HOVERING:
            if not self._presented(objects[self.target_object]):  # it is taken away again
                self.phase, self._still_since = Phase.IDLE, None
                return
            pos = objects[self.target_object][0]
            self._move_hand(pos + 0.02 * self.facing_from(pos), dt, HAND_SPEED_MPS)
        elif self.phase == Phase.HOLDING:
            pos = objects[self.target_object][0]
            if self._pulled_back and np.linalg.norm(pos - self.pull_to) < FREE_M:
                self.pull_to = _towards(self.pull_to, self.carry_position(), HAND_SPEED_MPS * dt)
                self.hand = self.pull_to.copy()  # it came free: carried to the chest
                return
            back = self.body + np.array([0, 0, 0.25]) - self._pull_origin
            back = self._pull_origin + back / max(np.linalg.norm(back), 1e-6) * PULL_BACK_M
            self.pull_to = _towards(self.pull_to, back, PULL_SPEED_MPS * dt)
            self._pulled_back = bool(np.array_equal(self.pull_to, back))
            self.hand = pos + 0.02 * self.facing_from(pos)  # the fingers are on the object

    def facing_from(self, pos: np.ndarray) -> np.ndarray:
        d = self.body + np.array([0, 0, pos[2]]) - pos
        d[2] = 0.0
        return d / max(np.linalg.norm(d), 1e-6)

    def grip_force(self, obj_pos: np.ndarray, obj_vel: np.ndarray, weight_n: float) -> np.ndarray:
        """Force (N) the closed hand applies to the held object: a spring to the hand that
        carries the object's weight and pulls with at most ``pull_force_n``."""
        pull = GRIP_STIFFNESS_N_PER_M * (self.pull_to - obj_pos) - GRIP_DAMPING * obj_vel
        norm = np.linalg.norm(pull)
        if norm > self.config.pull_force_n:
            pull *= self.config.pull_force_n / norm
        return pull + np.array([0.0, 0.0, weight_n])

    def _presented(self, obj: tuple[np.ndarray, np.ndarray]) -> bool:
        pos, vel = obj
        return self.can_take(pos) and bool(np.linalg.norm(vel) < STILL_SPEED_MPS * 2)

    def _look_for_presented(self, t: float, objects) -> None:
        if self._left_at is not None:
            if min(np.linalg.norm(pos - self._left_at) for pos, _ in objects) < LEFT_ALONE_M:
                return
            self._left_at = None
        for i, (pos, vel) in enumerate(objects):
            if self.can_take(pos) and np.linalg.norm(vel) < STILL_SPEED_MPS:
                if self._still_since is None or self.target_object != i:
                    self._still_since, self.target_object = t, i
                elif t - self._still_since >= STILL_FOR_S:
                    self.phase, self._seen_at = Phase.WAITING, t
                return
        self._still_since = None

    def _move_hand(self, target: np.ndarray, dt: float, speed: float) -> bool:
        self.hand = _towards(self.hand, target, speed * dt)
        return bool(np.array_equal(self.hand, target))


def _towards(point: np.ndarray, target: np.ndarray, step_m: float) -> np.ndarray:
    """``point`` moved ``step_m`` toward ``target`` (``target`` itself once within reach)."""
    step = target - point
    dist = float(np.linalg.norm(step))
    if dist <= max(step_m, 0.002):
        return target.copy()
    return point + step / dist * step_m


def _elbow(shoulder: np.ndarray, hand: np.ndarray, l1: float, l2: float, out: np.ndarray
           ) -> np.ndarray:
    """The elbow of an arm of lengths ``l1``, ``l2`` from ``shoulder`` to ``hand``, bent down
    and a little out (toward ``out``); on the straight line, stretched, when out of reach."""
    span = hand - shoulder
    d = float(np.linalg.norm(span))
    if d < 1e-6:
        return shoulder - np.array([0.0, 0.0, l1])
    e = span / d
    if d >= l1 + l2:
        return shoulder + e * d * l1 / (l1 + l2)
    a = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
    pole = np.array([0.0, 0.0, -1.0]) + 0.3 * out
    bend = pole - float(np.dot(pole, e)) * e
    n = float(np.linalg.norm(bend))
    bend = bend / n if n > 1e-6 else out
    return shoulder + a * e + np.sqrt(max(l1 * l1 - a * a, 0.0)) * bend
