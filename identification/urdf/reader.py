"""Reading URDF files for loading: parse a path or text, make continuous joints revolute,
read the rotor inertia (``<dynamics armature>``) that Pinocchio's parser ignores."""

from __future__ import annotations

import math
import os

import numpy as np
from lxml import etree


def revolute_urdf_text(root: etree._Element) -> str:
    """URDF text with continuous joints made revolute (+-2 pi), so nq == nv."""
    for joint in root.findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = etree.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", repr(-2 * math.pi))
            limit.set("upper", repr(2 * math.pi))
    return etree.tostring(root, encoding="unicode")


def rename_links_named_like_joints(root: etree._Element) -> None:
    """A link named like a joint becomes ``<name>_link`` (SO-100's 'gripper' is both):
    Pinocchio cannot lock a joint whose frame name another frame shares."""
    joints = {joint.get("name") for joint in root.findall("joint")}
    links = {link.get("name") for link in root.findall("link")}
    for name in sorted(joints & links):
        new = f"{name}_link"
        while new in links or new in joints:
            new += "_"
        root.find(f"link[@name='{name}']").set("name", new)
        for joint in root.findall("joint"):
            for tag in ("parent", "child"):
                element = joint.find(tag)
                if element is not None and element.get("link") == name:
                    element.set("link", new)


def parse_urdf(urdf: str | os.PathLike) -> tuple[etree._Element, str]:
    """The root element of a URDF given as a path or as text, and how to name it."""
    text = str(urdf)
    try:
        if text.lstrip().startswith("<"):
            return etree.fromstring(text.encode("utf-8")), "URDF text"
        return etree.parse(text).getroot(), text
    except (OSError, etree.XMLSyntaxError) as exc:
        raise ValueError(f"{text[:80]}: cannot read the URDF: {exc}") from exc


def read_armature(urdf: str | os.PathLike, joint_names: list[str]) -> np.ndarray:
    """The ``<dynamics armature>`` of each joint of a URDF (path or text), kg m^2; 0 if absent."""
    return armature_of(parse_urdf(urdf)[0], joint_names)


def armature_of(root: etree._Element, joint_names: list[str]) -> np.ndarray:
    """The ``<dynamics armature>`` of each of ``joint_names`` in a parsed URDF (kg m^2)."""
    joints = {joint.get("name"): joint for joint in root.findall("joint")}
    out = np.zeros(len(joint_names))
    for j, name in enumerate(joint_names):
        dynamics = joints[name].find("dynamics") if name in joints else None
        if dynamics is not None and dynamics.get("armature") is not None:
            try:
                out[j] = float(dynamics.get("armature"))
            except ValueError as exc:
                raise ValueError(
                    f"joint {name}: armature '{dynamics.get('armature')}' is not a number"
                ) from exc
    return out
