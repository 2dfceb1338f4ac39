"""Write ``urdf/hubo_arm.urdf`` (the HUBO2+ left upper limb) from ``hubo_arm.hubo.data``.

Usage: ``python scripts/build_hubo_urdf.py [--out urdf/hubo_arm.urdf]``.
Visual geometry: a sphere at every joint and a cylinder from each joint to the next
(the palm is a box), so a viewer shows a recognisable arm. Collision geometry: the
envelope primitives of ``hubo_arm.hubo.collision`` (torso box and head, one shape per link).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yourdfpy
from lxml import etree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hubo_arm.hubo.collision import primitives_of  # noqa: E402
from hubo_arm.hubo.data import (  # noqa: E402
    BASE_LINK,
    CHAIN,
    PALM_CENTER,
    PALM_JOINT,
    PALM_LINK,
    PALM_MASS,
    PALM_SIZE,
    inertia_matrix,
)

DEFAULT_OUT = ROOT / "urdf" / "hubo_arm.urdf"
JOINT_RADIUS = 0.028  # m, sphere at each joint
LINK_RADIUS = 0.020  # m, cylinder along each link
COLORS = {
    "torso": (0.55, 0.57, 0.60, 1.0),
    "link": (0.85, 0.86, 0.88, 1.0),
    "joint": (0.15, 0.35, 0.75, 1.0),
    "palm": (0.90, 0.55, 0.20, 1.0),
}


def translation(xyz) -> np.ndarray:
    """A 4x4 homogeneous transform that only translates (m)."""
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return pose


def cylinder_between(start, end) -> tuple[np.ndarray, float]:
    """Pose and length of a URDF cylinder (axis z) from ``start`` to ``end`` (m)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    direction = end - start
    length = float(np.linalg.norm(direction))
    z = direction / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = (start + end) / 2
    return pose, length


def material(kind: str) -> yourdfpy.Material:
    """A named flat colour."""
    return yourdfpy.Material(name=kind, color=yourdfpy.Color(rgba=np.array(COLORS[kind])))


def shapes(name: str, parts) -> tuple[list[yourdfpy.Visual], list[yourdfpy.Collision]]:
    """Visual elements from ``(kind, pose, geometry)`` parts, collision elements from the
    link's primitives in ``hubo_arm.hubo.collision``."""
    visuals = [
        yourdfpy.Visual(
            name=f"{name}_{index}", origin=pose, geometry=geometry, material=material(kind)
        )
        for index, (kind, pose, geometry) in enumerate(parts)
    ]
    return visuals, collision_elements(name)


def collision_elements(link: str) -> list[yourdfpy.Collision]:
    """The URDF collision elements of a link, from the primitive table."""
    elements = []
    for index, shape in enumerate(primitives_of(link)):
        if shape.kind == "cylinder":
            pose, length = cylinder_between(shape.start, shape.end)
            geometry = yourdfpy.Geometry(
                cylinder=yourdfpy.Cylinder(radius=shape.radius, length=length)
            )
        elif shape.kind == "sphere":
            pose = translation(shape.start)
            geometry = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=shape.radius))
        else:
            pose = translation(shape.start)
            geometry = yourdfpy.Geometry(box=yourdfpy.Box(size=np.array(shape.size)))
        elements.append(
            yourdfpy.Collision(name=f"{link}_collision_{index}", origin=pose, geometry=geometry)
        )
    return elements


def link_parts(index: int) -> list:
    """Geometry of chain link ``index``: a joint sphere and a cylinder to the next joint."""
    sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=JOINT_RADIUS))
    parts = [("joint", np.eye(4), sphere)]
    end = CHAIN[index + 1].offset if index + 1 < len(CHAIN) else (0.0, 0.0, -0.03)
    if np.linalg.norm(end) > 1e-9:
        pose, length = cylinder_between((0.0, 0.0, 0.0), end)
        cylinder = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=LINK_RADIUS, length=length))
        parts.append(("link", pose, cylinder))
    return parts


def torso_parts() -> list:
    """Geometry of the torso: a box for the chest and a cylinder to the shoulder pitch."""
    chest = yourdfpy.Geometry(box=yourdfpy.Box(size=np.array([0.16, 0.2, 0.3])))
    pose, length = cylinder_between((0.0, 0.0, 0.0), CHAIN[0].offset)
    shoulder = yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=0.025, length=length))
    return [("torso", translation((0.0, -0.02, -0.12)), chest), ("torso", pose, shoulder)]


def palm_inertia() -> np.ndarray:
    """Inertia of the palm box about its centre (kg m^2)."""
    a, b, c = PALM_SIZE
    return PALM_MASS / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def build_robot() -> yourdfpy.Robot:
    """The URDF tree: torso, six revolute joints, the palm fixed to link 6."""
    links, joints = [], []
    visuals, collisions = shapes(BASE_LINK, torso_parts())
    links.append(yourdfpy.Link(name=BASE_LINK, visuals=visuals, collisions=collisions))
    parent = BASE_LINK
    for index, row in enumerate(CHAIN):
        visuals, collisions = shapes(row.link, link_parts(index))
        inertial = yourdfpy.Inertial(
            origin=translation(row.com), mass=row.mass, inertia=inertia_matrix(row)
        )
        links.append(
            yourdfpy.Link(name=row.link, inertial=inertial, visuals=visuals, collisions=collisions)
        )
        lower, upper = (math.radians(v) for v in row.cad_limits_deg)
        joints.append(
            yourdfpy.Joint(
                name=row.joint,
                type="revolute",
                parent=parent,
                child=row.link,
                origin=translation(row.offset),
                axis=np.array(row.axis, dtype=float),
                limit=yourdfpy.Limit(
                    effort=row.effort, velocity=row.velocity, lower=lower, upper=upper
                ),
            )
        )
        parent = row.link
    # The palm frame sits at the palm's centre (the tool frame, where a payload is held).
    box = yourdfpy.Geometry(box=yourdfpy.Box(size=np.array(PALM_SIZE)))
    visuals, collisions = shapes(PALM_LINK, [("palm", np.eye(4), box)])
    links.append(
        yourdfpy.Link(
            name=PALM_LINK,
            inertial=yourdfpy.Inertial(origin=np.eye(4), mass=PALM_MASS, inertia=palm_inertia()),
            visuals=visuals,
            collisions=collisions,
        )
    )
    joints.append(
        yourdfpy.Joint(
            name=PALM_JOINT,
            type="fixed",
            parent=parent,
            child=PALM_LINK,
            origin=translation(PALM_CENTER),
        )
    )
    materials = [material(kind) for kind in COLORS]
    return yourdfpy.Robot(name="hubo_arm", links=links, joints=joints, materials=materials)


def build_urdf_string() -> str:
    """The URDF text, byte for byte what ``urdf/hubo_arm.urdf`` must hold."""
    urdf = yourdfpy.URDF(robot=build_robot(), build_scene_graph=False, load_meshes=False)
    tree = urdf.write_xml()
    root = tree.getroot() if hasattr(tree, "getroot") else tree
    root.insert(
        0,
        etree.Comment(
            " Generated by scripts/build_hubo_urdf.py from hubo_arm/hubo/data.py; do not edit."
            " HUBO2+ left upper limb, CAD data of openHubo. "
        ),
    )
    body = etree.tostring(root, pretty_print=True, encoding="unicode")
    return '<?xml version="1.0"?>\n' + body


def main(argv: list[str] | None = None) -> int:
    """Write the URDF file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output URDF path")
    args = parser.parse_args(argv)
    from identification.io.atomic import atomic_write_text

    atomic_write_text(args.out, build_urdf_string())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
