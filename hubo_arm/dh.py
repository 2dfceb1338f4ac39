"""Modified Denavit-Hartenberg description of a serial arm (Craig's convention, paper eq. 4-5).

Row i holds ``(a_{i-1}, alpha_{i-1}, d_i, theta_offset_i)``: lengths in m, angles in
rad, and the joint angle is ``theta_i = q_i + theta_offset_i``. ``base`` is the
pose of frame 0 in the robot's base frame, ``tool`` the pose of the tool in frame n.
From a table this module computes forward kinematics (eq. 4), builds a Pinocchio
model and writes a URDF; ``from_joint_axes`` derives a table from the joint axis
lines of an arm at its zero configuration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

AXIS_TOL = 1e-12


@dataclass(frozen=True)
class DHRow:
    """One modified D-H row: a_{i-1} (m), alpha_{i-1} (rad), d_i (m), theta offset (rad);
    the joint variable is theta_i (revolute) or, for a ``prismatic`` joint, d_i (m)."""

    a: float
    alpha: float
    d: float
    theta_offset: float
    joint: str = ""
    prismatic: bool = False


def link_transform(row: DHRow, q: float) -> np.ndarray:
    """The 4x4 transform from frame i-1 to frame i of eq. 4 at joint value ``q`` (rad, or
    m added to d_i for a prismatic joint)."""
    theta = row.theta_offset if row.prismatic else q + row.theta_offset
    d = row.d + q if row.prismatic else row.d
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    return np.array(
        [
            [ct, -st, 0.0, row.a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


@dataclass
class ModifiedDH:
    """A modified D-H table with its base and tool transforms (4x4, m)."""

    rows: list[DHRow]
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.rows)

    def frames(self, q: Sequence[float]) -> list[np.ndarray]:
        """Poses of frames 0..n and of the tool in the base frame at ``q`` (n + 2 poses)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"expected {self.n} joint angles, got shape {q.shape}")
        poses = [np.array(self.base, dtype=float)]
        for row, qi in zip(self.rows, q, strict=True):
            poses.append(poses[-1] @ link_transform(row, qi))
        poses.append(poses[-1] @ self.tool)
        return poses

    def forward_kinematics(self, q: Sequence[float]) -> np.ndarray:
        """Pose of the tool in the base frame (4x4)."""
        return self.frames(q)[-1]

    def joint_placement(self, i: int) -> pin.SE3:
        """Placement of joint frame i (0-based row) in its parent at q = 0, offset included."""
        pose = link_transform(self.rows[i], 0.0)
        if i == 0:
            pose = self.base @ pose
        return pin.SE3(pose[:3, :3], pose[:3, 3])

    def build_model(
        self,
        inertias: Sequence[pin.Inertia] | None = None,
        tool_frame: str = "tool",
        name: str = "dh_arm",
    ) -> pin.Model:
        """A Pinocchio model: revolute (or prismatic) joints along each z_i, inertias in the
        D-H frames."""
        model = pin.Model()
        model.name = name
        parent = 0
        parent_frame = 0
        for i, row in enumerate(self.rows):
            joint_name = row.joint or f"joint{i + 1}"
            joint = pin.JointModelPZ() if row.prismatic else pin.JointModelRZ()
            parent = model.addJoint(parent, joint, self.joint_placement(i), joint_name)
            inertia = inertias[i] if inertias is not None else pin.Inertia.Zero()
            model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
            joint_frame = model.addJointFrame(parent, parent_frame)
            parent_frame = model.addBodyFrame(
                f"{joint_name}_link", parent, pin.SE3.Identity(), joint_frame
            )
        tool = pin.SE3(self.tool[:3, :3], self.tool[:3, 3])
        model.addFrame(pin.Frame(tool_frame, parent, parent_frame, tool, pin.FrameType.OP_FRAME))
        return model

    def table(self) -> list[dict[str, float | str]]:
        """Rows as dictionaries (m, rad); ``variable`` is ``theta`` or ``d`` (prismatic)."""
        return [
            {"joint": r.joint, "a": r.a, "alpha": r.alpha, "d": r.d, "theta_offset": r.theta_offset,
             "variable": "d" if r.prismatic else "theta"}
            for r in self.rows
        ]


def extract_row(parent: np.ndarray, child: np.ndarray, joint: str = "") -> DHRow:
    """The D-H row relating two frames at q = 0; ValueError if they are not in D-H form."""
    t = np.linalg.inv(parent) @ child
    alpha = float(np.arctan2(-t[1, 2], t[2, 2]))
    theta = float(np.arctan2(-t[0, 1], t[0, 0]))
    ca, sa = np.cos(alpha), np.sin(alpha)
    d = float(ca * t[2, 3] - sa * t[1, 3])
    row = DHRow(a=float(t[0, 3]), alpha=alpha, d=d, theta_offset=theta, joint=joint)
    error = np.abs(link_transform(row, 0.0) - t).max()
    if error > 1e-9:
        raise ValueError(
            f"joint {joint or '?'}: frames are not related by a D-H transform (error {error:.2e})"
        )
    return row


def _closest_points(p1, u1, p2, u2) -> tuple[np.ndarray, np.ndarray] | None:
    """Closest points of two lines, or None when they are parallel."""
    w = p1 - p2
    b = u1 @ u2
    denom = 1.0 - b * b
    if denom < 1e-14:
        return None
    d, e = u1 @ w, u2 @ w
    s = (b * e - d) / denom
    t = (e - b * d) / denom
    return p1 + s * u1, p2 + t * u2


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _frame(origin: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = origin
    return pose


def from_joint_axes(
    points: Sequence[Sequence[float]],
    directions: Sequence[Sequence[float]],
    tool: np.ndarray,
    base: np.ndarray | None = None,
    joints: Sequence[str] | None = None,
    prismatic: Sequence[bool] | None = None,
) -> ModifiedDH:
    """Derive a modified D-H table from joint axis lines at q = 0 (all in the base frame).

    ``points[i]`` lies on axis i, ``directions[i]`` is its positive direction (z_i keeps it,
    so q keeps its sign). Frame i sits at the foot of the common normal to axis i+1,
    x_i along it; for intersecting axes x_i = z_i x z_{i+1} (sign kept close to x_{i-1});
    for parallel axes the normal through the previous origin; frame n has d_n = 0 and
    theta_n = 0. ``base`` is frame 0 (default: frame 1 at q = 0); ``tool`` the tool pose;
    ``prismatic[i]``: joint i slides along its axis (its variable is d_i).
    """
    p = [np.asarray(x, dtype=float) for x in points]
    u = [_unit(np.asarray(x, dtype=float)) for x in directions]
    n = len(p)
    names = list(joints) if joints is not None else [f"joint{i + 1}" for i in range(n)]
    frames: list[np.ndarray] = []
    x_prev = None
    for i in range(n):
        if i == 0 and base is not None:
            # Frame 1's origin and x come from the base's x axis line meeting axis 1.
            base_arr = np.asarray(base, dtype=float)
            hit = _closest_points(base_arr[:3, 3], base_arr[:3, 0], p[0], u[0])
            origin_start = hit[1] if hit is not None else p[0]
            x_prev = base_arr[:3, 0]
        else:
            origin_start = p[i] if i == 0 else frames[-1][:3, 3]
        if i == n - 1:
            hit = (
                _closest_points(frames[-1][:3, 3], frames[-1][:3, 0], p[i], u[i])
                if frames
                else None
            )
            origin = hit[1] if hit is not None else origin_start
            x_ref = frames[-1][:3, 0] if frames else (x_prev if x_prev is not None else None)
            if x_ref is None:
                x_ref = (
                    np.cross(u[i], [1.0, 0, 0])
                    if abs(u[i][0]) < 0.9
                    else np.cross(u[i], [0, 1.0, 0])
                )
            x = _unit(x_ref - (x_ref @ u[i]) * u[i])
            frames.append(_frame(origin, x, u[i]))
            break
        hit = _closest_points(p[i], u[i], p[i + 1], u[i + 1])
        if hit is None:  # parallel axes: the normal through the point nearest the previous origin
            foot = p[i] + ((origin_start - p[i]) @ u[i]) * u[i]
            offset = (p[i + 1] - foot) - ((p[i + 1] - foot) @ u[i]) * u[i]
            origin = foot
            if np.linalg.norm(offset) < AXIS_TOL:
                ref = frames[-1][:3, 0] if frames else np.array([1.0, 0, 0])
                offset = ref - (ref @ u[i]) * u[i]
            x = _unit(offset)
        else:
            on_i, on_next = hit
            origin = on_i
            gap = on_next - on_i
            if np.linalg.norm(gap) > 1e-12:
                x = _unit(gap)
            else:
                x = _unit(np.cross(u[i], u[i + 1]))
                ref = frames[-1][:3, 0] if frames else x_prev
                if ref is not None and x @ ref < -1e-12:
                    x = -x
        frames.append(_frame(origin, x, u[i]))
    frame0 = np.asarray(base, dtype=float) if base is not None else frames[0]
    rows = []
    parent = frame0
    for i, frame in enumerate(frames):
        row = extract_row(parent, frame, names[i])
        rows.append(replace(row, prismatic=bool(prismatic[i])) if prismatic is not None else row)
        parent = frame
    tool_in_n = np.linalg.inv(frames[-1]) @ np.asarray(tool, dtype=float)
    return ModifiedDH(rows=rows, base=np.array(frame0, dtype=float), tool=tool_in_n)


def to_urdf(
    dh: ModifiedDH,
    inertias: Sequence[pin.Inertia] | None = None,
    limits: Sequence[tuple[float, float, float, float]] | None = None,
    name: str = "dh_arm",
    base_link: str = "base",
    tool_link: str = "tool",
) -> str:
    """URDF text of the D-H arm: one revolute (or prismatic) joint along each z_i, the tool
    as a fixed link.

    ``limits[i] = (lower, upper, velocity, effort)`` in rad, rad/s and N m (default: +-pi, 0, 0).
    """
    import yourdfpy
    from lxml import etree

    links = [yourdfpy.Link(name=base_link)]
    joints = []
    parent = base_link
    for i, row in enumerate(dh.rows):
        joint_name = row.joint or f"joint{i + 1}"
        child = f"{joint_name}_link"
        inertial = None
        if inertias is not None:
            inertia = inertias[i]
            com = np.eye(4)
            com[:3, 3] = inertia.lever
            inertial = yourdfpy.Inertial(
                origin=com, mass=float(inertia.mass), inertia=np.array(inertia.inertia)
            )
        links.append(yourdfpy.Link(name=child, inertial=inertial))
        lower, upper, velocity, effort = limits[i] if limits is not None else (-np.pi, np.pi, 0, 0)
        limit = yourdfpy.Limit(effort=effort, velocity=velocity, lower=lower, upper=upper)
        joints.append(
            yourdfpy.Joint(
                name=joint_name,
                type="prismatic" if row.prismatic else "revolute",
                parent=parent,
                child=child,
                origin=dh.joint_placement(i).homogeneous,
                axis=np.array([0.0, 0.0, 1.0]),
                limit=limit,
            )
        )
        parent = child
    links.append(yourdfpy.Link(name=tool_link))
    joints.append(
        yourdfpy.Joint(
            name=f"{tool_link}_joint",
            type="fixed",
            parent=parent,
            child=tool_link,
            origin=np.array(dh.tool, dtype=float),
        )
    )
    urdf = yourdfpy.URDF(
        robot=yourdfpy.Robot(name=name, links=links, joints=joints),
        build_scene_graph=False,
        load_meshes=False,
    )
    tree = urdf.write_xml()
    root = tree.getroot() if hasattr(tree, "getroot") else tree
    return '<?xml version="1.0"?>\n' + etree.tostring(root, pretty_print=True, encoding="unicode")


def axes_at_zero(model: pin.Model) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A point on and the direction of every joint axis at q = 0, in the base frame."""
    data = model.createData()
    jac = pin.computeJointJacobians(model, data, pin.neutral(model)).reshape(6, -1)
    points = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    directions = [jac[3:, model.joints[j].idx_v].copy() for j in range(1, model.njoints)]
    return points, directions
