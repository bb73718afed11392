"""Builds the MJCF of the simulated world: the FR3 arm and hand (from franky-sim's model),
a table whose top is z = 0, the scenario's objects, a person, and the cameras.

The arm's position servos are replaced by torque motors so that our own impedance
controller drives it; an F/T sensor site sits where the hand meets link 7 (the flange).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from hardware.fr3 import arm_mjcf
from hardware.mujoco.objects import object_body_xml

TABLE_COLOR = "0.55 0.53 0.50 1"
TABLE_FOOTPRINT = ((0.10, 1.00), (-0.65, 0.65))  # x, y (m) of the table top; nobody stands in it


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
    human_height_m: float = 1.75
    camera: CameraSpec = field(default_factory=CameraSpec)
    wrist_camera_size: tuple[int, int] = (320, 240)
    board: str | None = None  # a calibration board: "hand", "table" or none (see below)


# ---- the person (a visible body of mocap segments, posed by hardware/mujoco/human.py) ----

# A camera where a lab would put one to watch people: behind the robot's base, high, looking
# across the table at its far edge and sides (where people stand).
PERSON_CAMERA = CameraSpec("person_cam", position=(-1.0, 0.0, 1.9), look_at=(0.9, 0.0, 0.1),
                           fovy_deg=90.0, width=320, height=240)
TORSO_RADIUS_M, HEAD_RADIUS_M = 0.15, 0.11
ARM_RADIUS_M, HAND_RADIUS_M = 0.045, 0.04
TORSO_TOP = 0.80  # of the height: the torso capsule's axis ends here (the shoulders 0.82)
SKIN, CLOTHES = "0.9 0.75 0.6 1", "0.35 0.35 0.4 1"
# mocap bodies of the arms: (name, geom, radius, colour); capsules get their length and
# orientation each time the person moves (MujocoWorld._sync_human)
PERSON_SEGMENTS = (
    ("human_upper_arm", "capsule", ARM_RADIUS_M, CLOTHES),
    ("human_forearm", "capsule", ARM_RADIUS_M, CLOTHES),
    ("human_other_upper_arm", "capsule", ARM_RADIUS_M, CLOTHES),
    ("human_other_forearm", "capsule", ARM_RADIUS_M, CLOTHES),
    ("human_other_hand", "sphere", HAND_RADIUS_M, SKIN),
)


def person_xml(xy: tuple[float, float], height_m: float) -> list[str]:
    """The person: torso and head (``human_body``, at the body's position on the table
    plane), the reaching hand (``human_hand``) and the arms' segments. Nothing collides."""
    floor = -0.75
    off = 'contype="0" conaffinity="0"'
    head_z = floor + height_m - HEAD_RADIUS_M
    parts = [
        f'<body name="human_body" mocap="true" pos="{xy[0]} {xy[1]} 0">'
        f'<geom name="human_torso" type="capsule" fromto="0 0 {floor + TORSO_RADIUS_M:.4f} 0 0 '
        f'{floor + TORSO_TOP * height_m:.4f}" size="{TORSO_RADIUS_M}" rgba="{CLOTHES}" {off}/>'
        f'<geom name="human_head" type="sphere" pos="0 0 {head_z:.4f}" size="{HEAD_RADIUS_M}" '
        f'rgba="{SKIN}" {off}/></body>',
        f'<body name="human_hand" mocap="true" pos="{xy[0]} {xy[1] - 0.2} 0.1">'
        f'<geom name="human_hand" type="sphere" size="{HAND_RADIUS_M}" rgba="{SKIN}" {off}/>'
        "</body>"]
    for name, kind, radius, rgba in PERSON_SEGMENTS:
        size = f"{radius} 0.15" if kind == "capsule" else f"{radius}"
        parts.append(f'<body name="{name}" mocap="true" pos="{xy[0]} {xy[1]} 0">'
                     f'<geom name="{name}" type="{kind}" size="{size}" rgba="{rgba}" {off}/>'
                     "</body>")
    return parts


def camera_xml(cam: CameraSpec) -> str:
    pos = np.array(cam.position, dtype=float)
    return (f'<camera name="{cam.name}" pos="{pos[0]} {pos[1]} {pos[2]}" fovy="{cam.fovy_deg}" '
            f'xyaxes="{_look_at_xyaxes(pos, np.array(cam.look_at, dtype=float))}"/>')


def _look_at_xyaxes(pos: np.ndarray, target: np.ndarray) -> str:
    """MuJoCo's camera looks along -z with y up; xyaxes gives its x and y axes in world."""
    fwd = target - pos
    fwd /= np.linalg.norm(fwd)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    return " ".join(f"{v:.6f}" for v in (*x, *y))


def world_mjcf(scene: SceneSpec, timestep_s: float = 0.001) -> str:
    root = ET.fromstring(arm_mjcf())
    root.set("model", "handover_world")
    option = root.find("option")
    option.set("timestep", str(timestep_s))
    option.set("cone", "elliptic")
    option.set("impratio", "10")
    ET.SubElement(option, "flag", sleep="enable")  # objects at rest cost nothing until touched

    (tx0, tx1), (ty0, ty1) = TABLE_FOOTPRINT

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
        f'<geom name="table" type="box" size="{(tx1 - tx0) / 2:g} {(ty1 - ty0) / 2:g} 0.02" '
        f'pos="{(tx0 + tx1) / 2:g} {(ty0 + ty1) / 2:g} -0.02" '
        f'rgba="{TABLE_COLOR}" friction="0.8 0.01 0.0005"/>',
        f'<camera name="{cam.name}" pos="{pos[0]} {pos[1]} {pos[2]}" fovy="{cam.fovy_deg}" '
        f'xyaxes="{_look_at_xyaxes(pos, np.array(cam.look_at, dtype=float))}"/>',
        *person_xml(scene.human_xy, scene.human_height_m),
        camera_xml(PERSON_CAMERA),
    ]
    for i, obj in enumerate(scene.objects):
        parts.append(object_body_xml(f"obj{i}", obj.kind, obj.color, obj.x, obj.y, obj.yaw))
    for part in parts:
        world.append(ET.fromstring(part))
    if scene.board is not None:
        _add_board(root, scene.board)
    contact = root.find("contact")
    ET.SubElement(contact, "exclude", body1="fr3_link0", body2="world")
    ET.SubElement(contact, "exclude", body1="fr3_link1", body2="world")
    return ET.tostring(root, encoding="unicode")


# ---- the calibration board (only with SceneSpec.board: other worlds render without it) -------

# the plate's centre and axes (its x along the board's columns, y along its rows, z out of its
# face) in the hand's frame: on the side of the hand, clear of the fingers, facing the hand's +x
# (the table camera at the home pose); on the table, face up, where the wrist camera looks
BOARD_PLATES = {"hand": ("hand", "0.045 0 0.065", "0 1 0 0 0 1"),
                "table": (None, "0.5 0 0.001", "1 0 0 0 1 0")}
BOARD_TEXTURE = "charuco.png"


def scene_assets(scene: SceneSpec) -> dict[str, bytes]:
    """Files the MJCF names that are made in memory: the board's texture."""
    if scene.board is None:
        return {}
    import cv2

    from hardware.camera_calibration import BOARDS

    ok, png = cv2.imencode(".png", BOARDS[scene.board].image())
    return {BOARD_TEXTURE: png.tobytes()}


def _add_board(root: ET.Element, board: str) -> None:
    """A thin plate carrying the ChArUco board of ``board`` (``camera_calibration.BOARDS``),
    its texture stretched over the face exactly; no collisions and no mass, so the arm moves
    as without it."""
    from hardware.camera_calibration import BOARDS

    if board not in BOARD_PLATES:
        raise ValueError(f"board must be one of {', '.join(BOARD_PLATES)} or None, got {board!r}")
    body, pos, axes = BOARD_PLATES[board]
    width, height = BOARDS[board].size_m
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="charuco", type="2d", file=BOARD_TEXTURE)
    ET.SubElement(asset, "material", name="charuco", texture="charuco", texrepeat="1 1",
                  specular="0", shininess="0")
    parent = root.find("worldbody") if body is None else root.find(f".//body[@name='{body}']")
    ET.SubElement(parent, "geom", name="calibration_board", type="box", pos=pos, xyaxes=axes,
                  size=f"{width / 2:g} {height / 2:g} 0.001", material="charuco",
                  contype="0", conaffinity="0", mass="0")


DEMO_SCENE = SceneSpec(objects=(
    ObjectPlacement("cup", "red", 0.55, 0.12),
    ObjectPlacement("ball", "blue", 0.50, -0.15),
    ObjectPlacement("box", "green", 0.62, -0.02, 0.6),
))
