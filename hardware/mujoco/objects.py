"""The object vocabulary of the simulated table: shapes, sizes, masses and colours.

Every kind fits the FR3 hand (opening 0 to 80 mm) across at least one pair of faces. Sizes
and masses are those of everyday objects so that grasping is a real test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RGBA = {
    "red": (0.85, 0.08, 0.08, 1.0),
    "green": (0.10, 0.65, 0.15, 1.0),
    "blue": (0.10, 0.22, 0.85, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "orange": (1.00, 0.48, 0.02, 1.0),
    "purple": (0.50, 0.12, 0.68, 1.0),
}


# footprint radius in the table plane, a cup's handle included: objects this far apart (plus
# a gap) do not touch
FOOTPRINT_M = {"cup": 0.058, "ball": 0.032, "box": 0.043, "bottle": 0.030, "can": 0.033}


@dataclass(frozen=True)
class ObjectSpec:
    kind: str
    mass_kg: float
    height_m: float
    radius_m: float  # bounding radius in the table plane
    friction: float


SPECS = {
    "cup": ObjectSpec("cup", 0.22, 0.085, 0.036, 0.9),
    "ball": ObjectSpec("ball", 0.12, 0.064, 0.032, 0.9),
    "box": ObjectSpec("box", 0.20, 0.060, 0.043, 0.8),
    "bottle": ObjectSpec("bottle", 0.35, 0.190, 0.030, 0.8),
    "can": ObjectSpec("can", 0.30, 0.115, 0.033, 0.8),
}

BOX_HALF = (0.025, 0.035, 0.030)
CUP_WALL = 0.006
CUP_SEGMENTS = 16


def _geom(name: str, rgba: tuple, spec: ObjectSpec, mass: float, **attrs: str) -> str:
    # torsional friction keeps a pinched object from spinning; only a ball needs rolling friction
    attrs.setdefault("condim", "6" if spec.kind == "ball" else "4")
    extra = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    r = " ".join(f"{c:.3f}" for c in rgba)
    return (
        f'<geom name="{name}" rgba="{r}" mass="{mass:.5f}" friction="{spec.friction} 0.01 0.0005" '
        f'solref="0.004 1" {extra}/>'
    )


def object_body_xml(name: str, kind: str, color: str, x: float, y: float, yaw: float) -> str:
    """MJCF of one free object standing on the table (z = 0 is the table top)."""
    spec = SPECS[kind]
    rgba = RGBA[color]
    quat = f"{math.cos(yaw / 2):.6f} 0 0 {math.sin(yaw / 2):.6f}"
    geoms: list[str] = []
    if kind == "ball":
        r = spec.radius_m
        z = r
        geoms.append(_geom(f"{name}_g0", rgba, spec, spec.mass_kg, type="sphere", size=f"{r}"))
    elif kind == "box":
        hx, hy, hz = BOX_HALF
        z = hz
        geoms.append(
            _geom(f"{name}_g0", rgba, spec, spec.mass_kg, type="box", size=f"{hx} {hy} {hz}")
        )
    elif kind == "can":
        r, h = spec.radius_m, spec.height_m
        z = h / 2
        geoms.append(
            _geom(f"{name}_g0", rgba, spec, spec.mass_kg, type="cylinder", size=f"{r} {h / 2}")
        )
    elif kind == "bottle":
        r, h = spec.radius_m, spec.height_m
        body_h, shoulder_h, neck_r = 0.13, 0.02, 0.013
        neck_h = h - body_h - shoulder_h
        z = 0.0
        geoms.append(_geom(f"{name}_g0", rgba, spec, spec.mass_kg * 0.8, type="cylinder",
                           size=f"{r} {body_h / 2}", pos=f"0 0 {body_h / 2}"))
        geoms.append(_geom(f"{name}_g1", rgba, spec, spec.mass_kg * 0.12, type="cylinder",
                           size=f"{(r + neck_r) / 2} {shoulder_h / 2}",
                           pos=f"0 0 {body_h + shoulder_h / 2}"))
        geoms.append(_geom(f"{name}_g2", rgba, spec, spec.mass_kg * 0.08, type="cylinder",
                           size=f"{neck_r} {neck_h / 2}",
                           pos=f"0 0 {body_h + shoulder_h + neck_h / 2}"))
    elif kind == "cup":
        r, h, t = spec.radius_m, spec.height_m, CUP_WALL
        z = 0.0
        base_mass = spec.mass_kg * 0.3
        wall_mass = spec.mass_kg * 0.6 / CUP_SEGMENTS
        geoms.append(_geom(f"{name}_g0", rgba, spec, base_mass, type="cylinder",
                           size=f"{r} 0.004", pos="0 0 0.004"))
        half_w = r * math.tan(math.pi / CUP_SEGMENTS) + 0.001
        for i in range(CUP_SEGMENTS):
            a = 2 * math.pi * i / CUP_SEGMENTS
            cx, cy = (r - t / 2) * math.cos(a), (r - t / 2) * math.sin(a)
            q = f"{math.cos(a / 2):.6f} 0 0 {math.sin(a / 2):.6f}"
            geoms.append(_geom(f"{name}_w{i}", rgba, spec, wall_mass, type="box",
                               size=f"{t / 2} {half_w} {(h - 0.009) / 2}",
                               pos=f"{cx:.5f} {cy:.5f} {(h + 0.009) / 2}",
                               quat=q))
        handle_mass = spec.mass_kg * 0.1
        geoms.append(_geom(f"{name}_h", rgba, spec, handle_mass, type="box",
                           size="0.012 0.005 0.026", pos=f"{r + 0.010} 0 {h * 0.55}"))
    else:  # validated upstream; a KeyError above would already have fired
        raise ValueError(f"unknown object kind {kind!r}")
    return (
        f'<body name="{name}" pos="{x:.5f} {y:.5f} {z + 0.0005:.5f}" quat="{quat}">'
        f'<freejoint name="{name}_free"/>' + "".join(geoms) + "</body>"
    )
