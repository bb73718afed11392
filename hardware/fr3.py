"""The Franka FR3 arm and hand, described once: joints, limits, home pose, TCP, reach, and
the Pinocchio model built from the same MJCF (franky-sim's model) the simulation runs.

Used by the simulated arm's controller, the MuJoCo world, the franky driver and the planners
that need kinematics (IK for grasp reachability), so all of them agree on the robot exactly.
"""

from __future__ import annotations

import functools
import threading
import tempfile
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np

ARM_DOF = 7
ARM_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, ARM_DOF + 1))
FINGER_JOINTS = ("finger_joint1", "finger_joint2")
TORQUE_LIMITS_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
# joint limits (rad), from Franka's datasheet
Q_MIN = np.array([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])
Q_MAX = np.array([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
DQ_MAX = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])  # joint speed limits (rad/s)
TCP_OFFSET_M = 0.1034  # flange to the centre between the fingertips, as Franka defines it
TCP_FRAME = "tcp"
SHOULDER_M = np.array([0.0, 0.0, 0.333])  # joint 2 in the base frame
REACH_M = 0.855  # the flange's farthest distance from the shoulder
MAX_TCP_SPEED_MPS = 1.7  # franky's translational velocity limit per axis
GRIPPER_MAX_WIDTH_M = 0.08


def _franky_assets() -> Path:
    return Path(str(resources.files("franky_sim") / "assets"))


def arm_mjcf() -> str:
    """The FR3 arm and hand alone, with torque motors, the TCP and F/T sites: the model both
    MuJoCo (inside the world) and Pinocchio (``buildModelFromMJCF``) load."""
    root = ET.parse(_franky_assets() / "fr3.xml").getroot()
    root.find("compiler").set("meshdir", str(_franky_assets() / "meshes"))
    for key in root.findall("keyframe"):
        root.remove(key)
    actuator = root.find("actuator")
    for act in list(actuator):
        actuator.remove(act)
    for joint, limit in zip(ARM_JOINTS, TORQUE_LIMITS_NM):
        ET.SubElement(actuator, "motor", name=joint, joint=joint, ctrlrange=f"{-limit} {limit}")
    # The hand's two fingers are coupled by the tendon; force on the tendon closes or opens.
    ET.SubElement(actuator, "motor", name="hand", tendon="split", ctrlrange="-140 140")
    hand = root.find(".//body[@name='hand']")
    ET.SubElement(hand, "site", name="ft_site", pos="0 0 0", size="0.01", group="4")
    ET.SubElement(hand, "site", name=TCP_FRAME, pos=f"0 0 {TCP_OFFSET_M}", size="0.005",
                  group="4")
    # MuJoCo cameras look along their -z (x cross y): this one along the fingers, +z of the hand
    ET.SubElement(hand, "camera", name="wrist_cam", pos="0.05 0 0.02", fovy="70",
                  xyaxes="0 -1 0 -1 0 0")
    for body in root.iter("body"):
        if body.get("name") in ("left_finger", "right_finger"):
            for geom in body.findall("geom"):
                if geom.get("class", "").startswith("fingertip_pad"):
                    geom.set("friction", "1.5 0.02 0.001")
                    geom.set("condim", "6")
    sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "force", name="ft_force", site="ft_site")
    ET.SubElement(sensor, "torque", name="ft_torque", site="ft_site")
    return ET.tostring(root, encoding="unicode")


@functools.lru_cache(maxsize=1)
def fr3_model():
    """The Pinocchio model: nine joints (seven arm joints, two fingers); frames ``tcp`` and
    ``ft_site``."""
    import pinocchio as pin

    with tempfile.NamedTemporaryFile("w", suffix=".xml") as f:
        f.write(arm_mjcf())
        f.flush()
        return pin.buildModelFromMJCF(f.name)


def joint_path_tcp_speed(start: np.ndarray, goal: np.ndarray, samples: int = 16) -> float:
    """How fast the TCP moves along the straight joint path from ``start`` to ``goal`` (seven
    arm joints), at the fastest point of the path: the largest |J(q) (goal - start)| along it,
    in metres per unit of the path's parameter. A joint move that runs its path at a rate of
    r per second moves the TCP at r times this at most (to the samples' spacing), which is how
    a joint move is held to a TCP speed cap."""
    import pinocchio as pin

    model = fr3_model()
    data, frame = model.createData(), model.getFrameId(TCP_FRAME)
    start, delta = np.asarray(start, dtype=float), np.asarray(goal, dtype=float) - start
    fingers = np.full(model.nq - ARM_DOF, GRIPPER_MAX_WIDTH_M / 4)
    peak = 0.0
    for s in np.linspace(0.0, 1.0, samples + 1):
        q = np.concatenate([start + s * delta, fingers])
        jacobian = pin.computeFrameJacobian(model, data, q, frame,
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        peak = max(peak, float(np.linalg.norm(jacobian[:3, :ARM_DOF] @ delta)))
    return peak


LINK_RADIUS_M = 0.09  # a capsule around each link's housing
HAND_RADIUS_M = 0.10  # the hand is 0.2 m across its fingers' travel


@functools.lru_cache(maxsize=1)
def moving_mass_kg() -> float:
    """The mass of everything that moves: links 1 to 7, the hand and its fingers."""
    return float(sum(inertia.mass for inertia in fr3_model().inertias[1:]))


@functools.lru_cache(maxsize=1)
def _kinematics():
    model = fr3_model()
    return model, model.createData(), model.getFrameId("hand"), model.getFrameId(TCP_FRAME)


def link_capsules(q: np.ndarray, held_radius_m: float = 0.0
                  ) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The arm at joint angles ``q`` (seven) as capsules (ends in the base frame, radius):
    base to joint 1, each joint to the next, joint 7 to the hand, the hand to the TCP, and a
    held object (a ball of ``held_radius_m`` at the TCP) when there is one."""
    import pinocchio as pin

    model, data, hand, tcp = _kinematics()
    fingers = np.full(model.nq - ARM_DOF, GRIPPER_MAX_WIDTH_M / 4)
    pin.framesForwardKinematics(model, data, np.concatenate([np.asarray(q, float), fingers]))
    joints = [np.zeros(3)] + [data.oMi[j].translation.copy() for j in range(1, ARM_DOF + 1)]
    points = joints + [data.oMf[hand].translation.copy()]
    capsules = [(a, b, LINK_RADIUS_M) for a, b in zip(points, points[1:])
                if np.linalg.norm(b - a) > 1e-6]
    tip = data.oMf[tcp].translation.copy()
    capsules.append((points[-1], tip, HAND_RADIUS_M))
    if held_radius_m > 0.0:
        capsules.append((tip, tip, held_radius_m))
    return capsules


SELF_CLEARANCE_M = 0.01  # how close two parts of the arm may come along a planned path
_HAND_BODIES = ("hand", "left_finger", "right_finger")


class _CollisionModel(threading.local):
    """The arm's MuJoCo model, alone, for checking postures (one MjData per thread)."""

    def __init__(self) -> None:
        import mujoco

        self.model = _arm_collision_model()
        self.data = mujoco.MjData(self.model)


@functools.lru_cache(maxsize=1)
def _arm_collision_model():
    import mujoco

    model = mujoco.MjModel.from_xml_string(arm_mjcf())
    model.geom_margin[:] = SELF_CLEARANCE_M  # report pairs this close, not only touching
    return model


_collision = None


def self_collision(q: np.ndarray, gripper_width_m: float = GRIPPER_MAX_WIDTH_M) -> str | None:
    """Which two parts of the arm come within ``SELF_CLEARANCE_M`` of each other at joint
    angles ``q`` (seven; the hand open to ``gripper_width_m``), as "link5 and hand"; None
    when none do. Neighbouring links, and the hand with its fingers, are not pairs."""
    import mujoco

    global _collision
    if _collision is None:
        _collision = _CollisionModel()
    model, data = _collision.model, _collision.data
    data.qpos[:ARM_DOF] = q
    data.qpos[ARM_DOF:ARM_DOF + 2] = gripper_width_m / 2
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    for contact in data.contact[:data.ncon]:
        if contact.dist >= SELF_CLEARANCE_M:  # convex-hull collision may report beyond it
            continue
        a, b = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g])
                for g in (contact.geom1, contact.geom2))
        if a in _HAND_BODIES and b in _HAND_BODIES:
            continue
        return f"{a.removeprefix('fr3_')} and {b.removeprefix('fr3_')}"
    return None
