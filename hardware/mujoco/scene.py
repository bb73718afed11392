"""Builds the MJCF of the simulated world: the FR3 arm and hand (from franky-sim's model),
a table whose top is z = 0, the scenario's objects, a person, and the cameras.

The arm's position servos are replaced by torque motors so that our own impedance
controller drives it; an F/T sensor site sits where the hand meets link 7 (the flange).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from hardware.mujoco.objects import object_body_xml

ARM_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_joint1", "finger_joint2")
TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
HOME_Q = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
TCP_OFFSET_M = 0.1034  # flange to the centre between the fingertips, as Franka defines it
TABLE_COLOR = "0.55 0.53 0.50 1"


def _franky_assets() -> Path:
    return Path(str(resources.files("franky_sim") / "assets"))


@dataclass(frozen=True)
class ObjectPlacement:
    kind: str
    color: str
    x: float
    y: float
    yaw: float = 0.0


@dataclass(frozen=True)
class CameraSpec:
    name: str = "table_cam"
    position: tuple[float, float, float] = (1.05, 0.0, 0.80)
    look_at: tuple[float, float, float] = (0.52, 0.0, 0.0)
    fovy_deg: float = 58.0
    width: int = 640
    height: int = 480


@dataclass(frozen=True)
class SceneSpec:
    objects: tuple[ObjectPlacement, ...] = ()
    human_xy: tuple[float, float] = (0.35, 0.75)
    camera: CameraSpec = field(default_factory=CameraSpec)
    wrist_camera_size: tuple[int, int] = (320, 240)


def _look_at_xyaxes(pos: np.ndarray, target: np.ndarray) -> str:
    """MuJoCo's camera looks along -z with y up; xyaxes gives its x and y axes in world."""
    fwd = target - pos
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    return " ".join(f"{v:.6f}" for v in (*x, *y))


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
    for joint, limit in zip(ARM_JOINTS, TORQUE_LIMITS):
        ET.SubElement(actuator, "motor", name=joint, joint=joint, ctrlrange=f"{-limit} {limit}")
    # The hand's two fingers are coupled by the tendon; force on the tendon closes or opens.
    ET.SubElement(actuator, "motor", name="hand", tendon="split", ctrlrange="-140 140")
    hand = root.find(".//body[@name='hand']")
    ET.SubElement(hand, "site", name="ft_site", pos="0 0 0", size="0.01", group="4")
    ET.SubElement(hand, "site", name="tcp", pos=f"0 0 {TCP_OFFSET_M}", size="0.005", group="4")
    ET.SubElement(hand, "camera", name="wrist_cam", pos="0.05 0 0.02", fovy="70",
                  xyaxes="0 -1 0 1 0 0")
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


def world_mjcf(scene: SceneSpec, timestep_s: float = 0.001) -> str:
    root = ET.fromstring(arm_mjcf())
    root.set("model", "handover_world")
    option = root.find("option")
    option.set("timestep", str(timestep_s))
    option.set("cone", "elliptic")
    option.set("impratio", "10")
    ET.SubElement(option, "flag", sleep="enable")  # objects at rest cost nothing until touched
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "quality", shadowsize="0", offsamples="0")
    ET.SubElement(visual, "global", offwidth=str(max(scene.camera.width, 640)),
                  offheight=str(max(scene.camera.height, 480)))
    ET.SubElement(visual, "map", znear="0.01", zfar="20")
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.5 0.5 0.5")

    world = root.find("worldbody")
    cam = scene.camera
    pos = np.array(cam.position, dtype=float)
    parts = [
        '<light name="top" pos="0.5 0 2.0" dir="0 0 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>',
        '<geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" rgba="0.3 0.3 0.32 1"/>',
        f'<geom name="table" type="box" size="0.45 0.65 0.02" pos="0.55 0 -0.02" '
        f'rgba="{TABLE_COLOR}" friction="0.8 0.01 0.0005"/>',
        f'<camera name="{cam.name}" pos="{pos[0]} {pos[1]} {pos[2]}" fovy="{cam.fovy_deg}" '
        f'xyaxes="{_look_at_xyaxes(pos, np.array(cam.look_at, dtype=float))}"/>',
        f'<body name="human_body" mocap="true" pos="{scene.human_xy[0]} {scene.human_xy[1]} 0">'
        '<geom type="capsule" fromto="0 0 -0.75 0 0 0.85" size="0.18" rgba="0.35 0.35 0.4 1" '
        'contype="0" conaffinity="0"/>'
        '<geom type="sphere" pos="0 0 1.0" size="0.11" rgba="0.9 0.75 0.6 1" '
        'contype="0" conaffinity="0"/></body>',
        f'<body name="human_hand" mocap="true" pos="{scene.human_xy[0]} {scene.human_xy[1] - 0.2} 0.1">'
        '<geom type="sphere" size="0.04" rgba="0.9 0.75 0.6 1" contype="0" conaffinity="0"/>'
        "</body>",
    ]
    for i, obj in enumerate(scene.objects):
        parts.append(object_body_xml(f"obj{i}", obj.kind, obj.color, obj.x, obj.y, obj.yaw))
    for part in parts:
        world.append(ET.fromstring(part))
    contact = root.find("contact")
    ET.SubElement(contact, "exclude", body1="fr3_link0", body2="world")
    ET.SubElement(contact, "exclude", body1="fr3_link1", body2="world")
    return ET.tostring(root, encoding="unicode")


DEMO_SCENE = SceneSpec(objects=(
    ObjectPlacement("cup", "red", 0.55, 0.12),
    ObjectPlacement("ball", "blue", 0.50, -0.15),
    ObjectPlacement("box", "green", 0.62, -0.02, 0.6),
))
