"""The model stage: what a loaded robot is (joints, axes, limits, inertias, D-H table)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from hubo_arm.dh import ModifiedDH, from_joint_axes
from hubo_arm.robot import DEFAULT_EFFORT_LIMIT, DEFAULT_VELOCITY_LIMIT, Robot
from identification.regressor.base_parameters import compute_base_parameters
from identification.urdf.checks import joint_units


def joint_kind(model: pin.Model, joint_id: int) -> str:
    """``prismatic`` or ``revolute`` (Pinocchio's joint type of a 1-DOF joint)."""
    short = model.joints[joint_id].shortname()
    return "prismatic" if short.startswith("JointModelP") else "revolute"


def joint_kinds(robot: Robot) -> list[str]:
    """``prismatic`` or ``revolute`` for every joint, in chain order."""
    return [joint_kind(robot.model, j) for j in range(1, robot.model.njoints)]


def _motion_part(jac: np.ndarray, kind: str, column: int) -> np.ndarray:
    """A joint's axis from its Jacobian column: angular part, linear for a slider."""
    jac = np.asarray(jac).reshape(6, -1)  # a one-joint model's Jacobian comes as (6,)
    return (jac[:3] if kind == "prismatic" else jac[3:])[:, column].copy()


def local_axes(robot: Robot) -> list[np.ndarray]:
    """Each joint's axis in its own frame (the direction of rotation or of sliding)."""
    model = robot.model
    data = model.createData()
    q0 = pin.neutral(model)
    axes = []
    for j, kind in zip(range(1, model.njoints), joint_kinds(robot), strict=True):
        jac = pin.computeJointJacobian(model, data, q0, j)
        axes.append(_motion_part(jac, kind, model.joints[j].idx_v))
    return axes


def _axes_at_zero(robot: Robot) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A point on and the direction of every joint axis at q = 0, in the base frame."""
    model = robot.model
    data = model.createData()
    jac = pin.computeJointJacobians(model, data, pin.neutral(model))
    points = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    directions = [_motion_part(jac, kind, model.joints[j].idx_v)
                  for j, kind in zip(range(1, model.njoints), joint_kinds(robot), strict=True)]
    return points, directions


def dh_description(robot: Robot) -> ModifiedDH:
    """The robot's modified D-H table: HUBO's derived table, else one derived from its axes."""
    written = robot.profile.dh(robot.joint_names)
    if written is not None:
        return written
    points, directions = _axes_at_zero(robot)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, pin.neutral(robot.model))
    tool = data.oMf[robot.tool_frame_id()].homogeneous
    return from_joint_axes(points, directions, tool, joints=robot.joint_names,
                           prismatic=[k == "prismatic" for k in joint_kinds(robot)])


def describe(robot: Robot, seed: int = 0) -> dict[str, Any]:
    """A JSON-able description of the robot (SI units; angles of the D-H table in rad)."""
    model = robot.model
    joints = []
    kinds = joint_kinds(robot)
    for k, (name, axis) in enumerate(zip(robot.joint_names, local_axes(robot), strict=True)):
        inertia = model.inertias[k + 1]
        joints.append(
            {
                "name": name,
                "type": kinds[k],
                "units": joint_units(kinds[k]),
                "axis": np.round(axis, 12).tolist(),
                "position_limits": [float(robot.q_lower[k]), float(robot.q_upper[k])],
                "excitation_limits": [float(robot.q_exc_lower[k]), float(robot.q_exc_upper[k])],
                "velocity_limit": float(robot.v_max[k]),
                "effort_limit": float(robot.tau_max[k]),
                "link_mass": float(inertia.mass),
                "link_com": inertia.lever.tolist(),
                "link_inertia_about_com": np.asarray(inertia.inertia).tolist(),
            }
        )
    base = compute_base_parameters(model, robot.q_exc_lower, robot.q_exc_upper, seed=seed)
    try:
        with np.errstate(all="raise"):
            dh_table: list[dict[str, Any]] | str = dh_description(robot).table()
        if not np.all(np.isfinite([row[key] for row in dh_table
                                   for key in ("a", "alpha", "d", "theta_offset")])):
            dh_table = "not available: the derivation gave non-finite values"
    except (ValueError, FloatingPointError) as exc:
        dh_table = f"not available: {exc}"
    return {
        "robot": robot.name,
        "urdf": str(robot.urdf_path),
        "n_joints": robot.nv,
        "tool_frame": robot.tool_frame,
        "gravity": model.gravity.linear.tolist(),
        "total_mass": float(sum(model.inertias[j].mass for j in range(1, model.njoints))),
        "n_standard_parameters": 10 * robot.nv,
        "n_base_parameters": base.n_base,
        "defaulted_limits": robot.defaulted_limits,
        "fixed_by_limits": dict(robot.fixed_by_limits),
        "locked_joints": {name: {"position": robot.locked_at.get(name), "reason": why}
                          for name, why in robot.locked_reasons.items()},
        "acceleration_limit": robot.a_max.tolist(),  # rad/s^2: no URDF gives one
        "urdf_warnings": list(robot.urdf_warnings),
        "joints": joints,
        "dh": dh_table,
    }


def format_text(info: dict[str, Any]) -> str:
    """A human-readable summary of ``describe``'s output (degrees for angles)."""
    lines = [
        f"robot {info['robot']} ({info['urdf']})",
        f"{info['n_joints']} joints, tool frame {info['tool_frame']}, "
        f"moving mass {info['total_mass']:.3f} kg, gravity {info['gravity']} m/s^2",
        f"{info['n_standard_parameters']} standard parameters, "
        f"{info['n_base_parameters']} base parameters",
        "",
        f"{'joint':<20} {'axis':<16} {'limits (deg)':<16} {'excitation (deg)':<17} "
        f"{'v (rad/s)':>9} {'tau (N m)':>9} {'mass (kg)':>9}",
    ]
    sliders = False
    for j in info["joints"]:
        axis = " ".join(f"{v:+.0f}" if abs(v - round(v)) < 1e-9 else f"{v:+.2f}" for v in j["axis"])
        if j.get("type") == "prismatic":  # limits in m, m/s, N: marked with the unit
            sliders = True
            lim = "{:.3f} .. {:.3f} m".format(*j["position_limits"])
            exc = "{:.3f} .. {:.3f} m".format(*j["excitation_limits"])
            speed, effort = f"{j['velocity_limit']:.2f} m/s", f"{j['effort_limit']:.1f} N"
        else:
            lim = "{:.0f} .. {:.0f}".format(*np.degrees(j["position_limits"]))
            exc = "{:.0f} .. {:.0f}".format(*np.degrees(j["excitation_limits"]))
            speed, effort = f"{j['velocity_limit']:.2f}", f"{j['effort_limit']:.1f}"
        lines.append(
            f"{j['name']:<20} {axis:<16} {lim:<16} {exc:<17} {speed:>9} "
            f"{effort:>9} {j['link_mass']:>9.4f}"
        )
    if sliders:
        lines.append("note: prismatic joints are in m, m/s and N (marked)")
    # the URDF's warnings (urdf_warnings) are said on stderr as the robot loads: not twice
    defaults = {"position": "+-180 deg (+-pi rad; m for a prismatic joint)",
                "velocity": f"{DEFAULT_VELOCITY_LIMIT:g} rad/s",
                "effort": f"{DEFAULT_EFFORT_LIMIT:g} N m"}
    for kind, names in info.get("defaulted_limits", {}).items():
        joints = ", ".join(names)
        lines.append(f"note: the URDF gives no {kind} limit (absent, or 0) for {joints}: "
                     f"{defaults.get(kind, 'a default')} used")
    for name, lock in info.get("locked_joints", {}).items():
        if name not in info.get("fixed_by_limits", {}):
            held = "" if lock["position"] is None else f" at {lock['position']:.6g}"
            lines.append(f"note: joint {name} is locked{held} ({lock['reason']}): not "
                         "identified")
    for name, value in info.get("fixed_by_limits", {}).items():
        lines.append(f"note: joint {name} has equal lower and upper position limits "
                     f"({value:.6g}): a fixed joint, locked there")
    accel = info.get("acceleration_limit")
    if accel:
        lines.append(f"note: no URDF gives an acceleration limit; files meant for the robot "
                     f"are checked against {max(accel):g} rad/s^2 (--accel-limit)")
    lines += ["", "link inertia about the CoM (kg m^2): Ixx Ixy Ixz Iyy Iyz Izz; CoM (m)"]
    for j in info["joints"]:
        i = np.asarray(j["link_inertia_about_com"])
        values = " ".join(
            f"{v:+.3e}" for v in (i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2])
        )
        com = " ".join(f"{v:+.4f}" for v in j["link_com"])
        lines.append(f"{j['name']:<20} {values}   CoM {com}")
    lines += ["", "modified D-H table: a_{i-1} (m), alpha_{i-1} (deg), d_i (m), theta offset "
              "(deg); the joint variable is theta_i, or d_i (+ q) where marked"]
    if isinstance(info["dh"], str):
        lines.append(info["dh"])
    else:
        for row in info["dh"]:
            lines.append(
                f"{row['joint']:<20} {row['a']:>+10.6f} {np.degrees(row['alpha']):>+9.3f} "
                f"{row['d']:>+10.6f} {np.degrees(row['theta_offset']):>+9.3f}"
                + ("   prismatic: d_i + q" if row.get("variable") == "d" else "")
            )
    return "\n".join(lines)
