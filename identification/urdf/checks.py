"""Checks of a URDF's content before it becomes a model: what Pinocchio would accept silently.

Robot-agnostic, on the URDF text. ``check_urdf`` refuses (ValueError naming the joint
or link) what would give a wrong model: a ``<mimic>`` joint among the moving joints
(Pinocchio would make it an independent degree of freedom), a moving joint that a locked
joint mimics (the follower would stay still while it moves), a non-finite mass,
inertia, centre of mass, joint origin or axis (Pinocchio turns ``nan`` into 0 or
prints C++ errors), and limits of a moving joint that would remove a safety limit: a lower
position limit above the upper one, a limit that is not a finite number, a negative
velocity or effort limit. It reports the limits a moving joint does not give (the loader
says which default it uses) and the joints whose position limits are equal (they cannot
move: the loader locks them). It returns warnings for nominal inertials that no rigid body has
(negative mass, an inertia matrix that is not positive semi-definite or breaks the
triangle inequality of its principal moments), which identification does not need
but a simulation on the nominal model does.

``joint_kinds`` and ``JOINT_UNITS`` describe a joint's kind and the units of its
position, velocity and effort: rad, rad/s, N m for revolute joints; m, m/s, N for
prismatic ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from lxml import etree

from identification.errors import DataError

INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
TRIANGLE_TOLERANCE = 1e-9  # relative to the trace of the inertia

# Units of position, velocity and effort per joint kind.
JOINT_UNITS: dict[str, dict[str, str]] = {
    "revolute": {"position": "rad", "velocity": "rad/s", "effort": "N m"},
    "continuous": {"position": "rad", "velocity": "rad/s", "effort": "N m"},
    "prismatic": {"position": "m", "velocity": "m/s", "effort": "N"},
}


@dataclass(frozen=True)
class UrdfReport:
    """What ``check_urdf`` found: warnings (one line each, naming the link); per moving
    joint, the limits it does not give (``missing_limits``: ``position`` when neither
    ``lower`` nor ``upper`` is written, ``velocity`` / ``effort`` when absent or 0) and the
    joints whose position limits are equal (``fixed_by_limits``: joint -> position)."""

    warnings: list[str]
    missing_limits: dict[str, list[str]] = field(default_factory=dict)
    fixed_by_limits: dict[str, float] = field(default_factory=dict)


def _check_limits(joint: etree._Element, where: str) -> tuple[list[str], float | None]:
    """The limits a moving joint's ``<limit>`` does not give, and its position when
    ``lower == upper``; DataError naming the joint for ``lower > upper``, a limit that is
    not a finite number, or a negative velocity or effort limit (a typo must never remove
    a safety limit)."""
    name = joint.get("name", "?")
    place = f"{where}: joint '{name}'"
    limit = joint.find("limit")
    if limit is None:
        return ["position", "velocity", "effort"], None
    missing = []
    lower_text, upper_text = limit.get("lower"), limit.get("upper")
    fixed = None
    if lower_text is None and upper_text is None:
        missing.append("position")
    else:
        lower = _number(lower_text, "lower position limit", place, 0.0)
        upper = _number(upper_text, "upper position limit", place, 0.0)
        if lower > upper:
            raise DataError(f"{place}: its lower position limit {lower:.6g} is above its upper "
                            f"limit {upper:.6g} (swapped?); a joint's range is lower <= upper",
                            file=where, joint=name, value=lower, limit=upper)
        if lower == upper:
            fixed = lower
    for kind in ("velocity", "effort"):
        value = _number(limit.get(kind), f"{kind} limit", place, 0.0)
        if value < 0:
            raise DataError(f"{place}: its {kind} limit {value:.6g} is negative (a limit is a "
                            "magnitude)", file=where, joint=name, value=value)
        if value == 0:
            missing.append(kind)
    return missing, fixed


def _parse(text: str | bytes, where: str) -> etree._Element:
    if isinstance(text, str):
        text = text.encode("utf-8")
    try:
        root = etree.fromstring(text, parser=etree.XMLParser(resolve_entities=False,
                                                              no_network=True))
    except etree.XMLSyntaxError as exc:
        raise DataError(f"{where}: malformed URDF: {exc}", file=where) from exc
    if root is None or root.tag != "robot":
        tag = None if root is None else root.tag
        raise DataError(f"{where}: not a URDF (root element is <{tag}>, not <robot>)", file=where)
    return root


def _numbers(text: str | None, count: int, default: float, what: str, where: str) -> np.ndarray:
    """``count`` floats from a space-separated attribute (``default`` when absent)."""
    if text is None:
        return np.full(count, default)
    fields = text.split()
    if len(fields) != count:
        raise DataError(f"{where}: {what} needs {count} numbers, got {text!r}", file=where)
    try:
        values = np.array([float(f) for f in fields])
    except ValueError as exc:
        raise DataError(f"{where}: {what} is not numeric: {text!r}", file=where) from exc
    if not np.all(np.isfinite(values)):
        raise DataError(f"{where}: {what} is not finite: {text!r}", file=where)
    return values


def _number(text: str | None, what: str, where: str, default: float | None = None) -> float:
    if text is None:
        if default is None:
            raise DataError(f"{where}: {what} is missing", file=where)
        return default
    try:
        value = float(text)
    except ValueError as exc:
        raise DataError(f"{where}: {what} is not a number: {text!r}", file=where) from exc
    if not math.isfinite(value):
        raise DataError(f"{where}: {what} is not finite: {text!r}", file=where)
    return value


def inertial_problem(mass: float, inertia: np.ndarray) -> str | None:
    """Why (mass kg, 3x3 inertia about the CoM kg m^2) is not a rigid body, or None."""
    if mass < 0:
        return f"negative mass {mass:.6g} kg"
    if not np.allclose(inertia, inertia.T):
        return "inertia matrix not symmetric"
    moments = np.linalg.eigvalsh(inertia)
    scale = max(float(np.trace(inertia)), 1e-300)
    if moments[0] < -TRIANGLE_TOLERANCE * scale:
        return f"inertia not positive semi-definite (principal moment {moments[0]:.6g} kg m^2)"
    a, b, c = moments
    if a + b < c - TRIANGLE_TOLERANCE * scale:
        return (f"principal moments {a:.6g}, {b:.6g}, {c:.6g} kg m^2 break the triangle "
                "inequality (the largest exceeds the sum of the other two)")
    if mass == 0 and scale > 1e-300 and np.any(np.abs(inertia) > 0):
        return "zero mass with a non-zero inertia"
    return None


def _check_link(link: etree._Element, where: str) -> str | None:
    """Raise on a non-finite inertial of ``link``; the consistency warning, or None."""
    name = link.get("name", "?")
    inertial = link.find("inertial")
    if inertial is None:
        return None
    place = f"{where}: link '{name}'"
    mass_tag = inertial.find("mass")
    mass = _number(None if mass_tag is None else mass_tag.get("value"), "mass", place, 0.0)
    origin = inertial.find("origin")
    if origin is not None:
        _numbers(origin.get("xyz"), 3, 0.0, "inertial origin xyz", place)
        _numbers(origin.get("rpy"), 3, 0.0, "inertial origin rpy", place)
    tag = inertial.find("inertia")
    values = {k: 0.0 for k in INERTIA_KEYS}
    if tag is not None:
        for key in INERTIA_KEYS:
            values[key] = _number(tag.get(key), f"inertia {key}", place, 0.0)
    inertia = np.array([
        [values["ixx"], values["ixy"], values["ixz"]],
        [values["ixy"], values["iyy"], values["iyz"]],
        [values["ixz"], values["iyz"], values["izz"]],
    ])
    problem = inertial_problem(mass, inertia)
    if problem is None:
        return None
    return f"{place}: nominal inertial is not physically consistent: {problem}"


def _check_joint(joint: etree._Element, where: str) -> None:
    name = joint.get("name", "?")
    place = f"{where}: joint '{name}'"
    origin = joint.find("origin")
    if origin is not None:
        _numbers(origin.get("xyz"), 3, 0.0, "origin xyz", place)
        _numbers(origin.get("rpy"), 3, 0.0, "origin rpy", place)
    axis = joint.find("axis")
    if axis is not None and joint.get("type") in ("revolute", "continuous", "prismatic"):
        values = _numbers(axis.get("xyz"), 3, 0.0, "axis xyz", place)
        if not np.any(values):
            raise DataError(f"{place}: axis is the zero vector")


def check_urdf(
    text: str | bytes, where: str = "URDF", moving_joints: list[str] | None = None
) -> UrdfReport:
    """Check a URDF's content (see the module docstring); ValueError names the joint or link.

    ``moving_joints``: the joints that stay free in the model (default: every
    non-fixed joint); a ``<mimic>`` joint among them is refused, and so is a joint among
    them that a locked (or ``fixed``) joint mimics: both would make a wrong model. A
    coupling locked as a whole (a gripper's drive joint and its second finger) is fine.
    """
    root = _parse(text, where)
    joints = root.findall("joint")
    missing: dict[str, list[str]] = {}
    fixed: dict[str, float] = {}
    _check_locked_followers(root, where, moving_joints)
    for joint in joints:
        _check_joint(joint, where)
        name = joint.get("name", "?")
        moving = moving_joints is None or name in moving_joints
        if moving and joint.get("type") in ("revolute", "prismatic"):
            absent, position = _check_limits(joint, where)
            if absent:
                missing[name] = absent
            if position is not None:
                fixed[name] = position
        if joint.find("mimic") is None or joint.get("type") == "fixed":
            continue
        if moving:
            leader = joint.find("mimic").get("joint", "?")
            raise DataError(
                f"{where}: joint '{name}' mimics joint '{leader}' (<mimic>): coupled joints "
                f"are not supported; lock both (leave '{name}' and '{leader}' out of the "
                "joints) or remove the tag", file=where, joint=name
            )
    still = _links_that_never_move(root, moving_joints)
    warnings = [w for w in (_check_link(link, where) for link in root.findall("link")
                            if link.get("name") not in still) if w]
    return UrdfReport(warnings=warnings, missing_limits=missing, fixed_by_limits=fixed)


def _check_locked_followers(root: etree._Element, where: str,
                            moving_joints: list[str] | None) -> None:
    """DataError for a moving joint that other joints ``<mimic>`` while they are locked
    (or ``fixed`` in the file): on the robot they move with it, in a model that holds them
    still every link they carry is in the wrong place once it moves."""
    types = {j.get("name", "?"): j.get("type", "?") for j in root.findall("joint")}
    moving = set(moving_joints) if moving_joints is not None else {
        n for n, kind in types.items() if kind != "fixed"}
    followers: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        mimic = joint.find("mimic")
        leader = None if mimic is None else mimic.get("joint")
        if leader in types and joint.get("name", "?") not in moving:
            followers.setdefault(leader, []).append(joint.get("name", "?"))
    for leader, names in followers.items():
        if leader not in moving:
            continue
        fixed = [n for n in names if types.get(n) == "fixed"]
        one = len(names) == 1
        raise DataError(
            f"{where}: joint '{leader}' is kept but joint{'' if one else 's'} "
            f"{', '.join(repr(n) for n in names)} "
            f"{'mimics' if one else 'mimic'} it (<mimic>) and {'is' if one else 'are'} "
            + ("locked" if not fixed else "fixed in the file" if len(fixed) == len(names)
               else "locked or fixed in the file")
            + f": on the robot {'it moves' if one else 'they move'} with '{leader}', the model "
            f"would hold {'it' if one else 'them'} still; leave '{leader}' out of the joints "
            "too (locked with its followers) or remove the tag",
            file=where, joint=leader)


def link_parents(root: etree._Element) -> dict[str, tuple[str, str, str]]:
    """The URDF's link tree: child link -> (joint name, joint type, parent link)."""
    out = {}
    for joint in root.findall("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            out[child.get("link", "")] = (joint.get("name", ""), joint.get("type", ""),
                                          parent.get("link", ""))
    return out


def joints_above(parents: dict[str, tuple[str, str, str]], link: str) -> list[str]:
    """The joints from ``link`` up to the root (``link_parents``), nearest first."""
    joints: list[str] = []
    while link in parents and parents[link][0] not in joints:
        joint, _, link = parents[link]
        joints.append(joint)
    return joints


def _links_that_never_move(root: etree._Element, moving_joints: list[str] | None) -> set[str]:
    """The links no moving joint carries (the root and what is fixed to it): their
    inertials never enter the dynamics, so their consistency is not warned about (their
    non-finite numbers are still refused)."""
    moving = set(moving_joints) if moving_joints is not None else {
        j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"}
    parents = link_parents(root)
    return {link.get("name", "") for link in root.findall("link")
            if moving.isdisjoint(joints_above(parents, link.get("name", "")))}


def end_couplings(text: str | bytes, where: str = "URDF",
                  locked: frozenset[str] = frozenset()) -> list[str]:
    """The joints of ``<mimic>`` couplings (followers and the joints they follow) that
    hang beyond every other moving joint not in ``locked``: a mechanism at the end of
    the arm driven as one (a gripper's drive joint and knuckles), in file order. A
    coupling inside the arm (a parallelogram linkage) is not one; nor is any when no
    other joint moves."""
    root = _parse(text, where)
    movable = [j for j in root.findall("joint") if j.get("type") != "fixed"]
    group: dict[str, str] = {}  # joint -> the root of its coupling (union-find)

    def find(name: str) -> str:
        while group.get(name, name) != name:
            name = group[name]
        return name

    for joint in movable:
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint"):
            a, b = find(joint.get("name", "?")), find(mimic.get("joint"))
            group.setdefault(a, a)
            group.setdefault(b, b)
            group[a] = b
    coupled = set(group)
    arm = {j.get("name") for j in movable} - coupled - set(locked)
    if not coupled or not arm:
        return []
    parents = link_parents(root)
    child_of = {joint: child for child, (joint, _, _) in parents.items()}
    at_end = {g for g in {find(n) for n in coupled}
              if all(arm <= set(joints_above(parents, child_of.get(n, "")))
                     for n in coupled if find(n) == g)}
    return [j.get("name") for j in movable if j.get("name") in coupled
            and find(j.get("name")) in at_end]


def zero_limits(text: str | bytes, where: str = "URDF") -> dict[str, list[str]]:
    """The joints whose ``<limit>`` writes a velocity or effort of 0 (joint -> kinds):
    the placeholder URDF exporters write for "not given" (``_check_limits`` reports such a
    limit as missing, as it does an absent one)."""
    out: dict[str, list[str]] = {}
    for joint in _parse(text, where).findall("joint"):
        limit = joint.find("limit")
        if limit is None or joint.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        for kind in ("velocity", "effort"):
            try:
                value = float(limit.get(kind, "nan"))
            except ValueError:
                continue
            if value == 0:
                out.setdefault(joint.get("name", "?"), []).append(kind)
    return out


def joint_kinds(text: str | bytes, where: str = "URDF") -> dict[str, str]:
    """Every joint's URDF type by name: ``revolute``, ``continuous``, ``prismatic``, ..."""
    root = _parse(text, where)
    return {j.get("name", "?"): j.get("type", "?") for j in root.findall("joint")}


def joint_units(kind: str) -> dict[str, str]:
    """Units of position, velocity and effort of a joint kind (revolute units otherwise)."""
    return JOINT_UNITS.get(kind, JOINT_UNITS["revolute"])
