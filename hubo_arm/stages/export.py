"""Stage ``export``: the robot's URDF with the identified parameters (``identified.urdf``).

Reads ``params.json`` (``robot``, ``joint_names``, ``column_names``,
``standard_estimate``), refuses a physically inconsistent estimate (naming the link
and the violated condition), and writes the URDF with the identified masses, CoMs,
inertias, friction and rotor inertia (see ``identification.urdf_export``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, load_robot
from identification.urdf_export import export_identified_urdf, load_identified_model

REQUIRED_KEYS = ("joint_names", "column_names", "standard_estimate")


def read_params(params_path: str | os.PathLike) -> dict[str, Any]:
    """The parameters file as a dict, with the keys the export needs checked."""
    where = str(params_path)
    try:
        with open(params_path, encoding="utf-8") as handle:
            params = json.load(handle)
    except FileNotFoundError as exc:
        raise HuboArmError(f"{where}: parameters file not found") from exc
    except json.JSONDecodeError as exc:
        raise HuboArmError(f"{where}: not valid JSON ({exc.msg}, line {exc.lineno})") from exc
    if not isinstance(params, dict):
        raise HuboArmError(f"{where}: expected a JSON object")
    for key in REQUIRED_KEYS:
        if key not in params:
            raise HuboArmError(f"{where}: missing key '{key}'")
    names, columns, theta = (params[k] for k in REQUIRED_KEYS)
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise HuboArmError(f"{where}: 'joint_names' must be a non-empty list of names")
    if not (isinstance(columns, list) and all(isinstance(c, str) for c in columns)):
        raise HuboArmError(f"{where}: 'column_names' must be a list of names")
    if not isinstance(theta, list) or len(theta) != len(columns):
        raise HuboArmError(
            f"{where}: 'standard_estimate' must hold one value per column "
            f"({len(columns)} columns)"
        )
    if any(v is None or not isinstance(v, (int, float)) for v in theta):
        raise HuboArmError(f"{where}: 'standard_estimate' has a missing or non-numeric value")
    return params


def run_export(
    robot: Robot | str | os.PathLike | None,
    params_path: str | os.PathLike,
    out_path: str | os.PathLike,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write ``out_path``: the URDF of ``robot`` (default: the params file's ``robot``)
    with the identified parameters of ``params_path``; returns a summary dict."""
    say = progress or (lambda _msg: None)
    params = read_params(params_path)
    joint_names = list(params["joint_names"])
    if robot is None:
        if not isinstance(params.get("robot"), str):
            raise HuboArmError(f"{params_path}: no 'robot' key; give --robot")
        robot = params["robot"]
    if not isinstance(robot, Robot):
        try:
            robot = load_robot(robot, joints=joint_names)
        except HuboArmError as exc:
            raise HuboArmError(
                f"{params_path}: its joints do not fit robot '{robot}': {exc}"
            ) from exc
    if robot.joint_names != joint_names:
        raise HuboArmError(
            f"{params_path}: joints {', '.join(joint_names)} do not match the robot's "
            f"{', '.join(robot.joint_names)}"
        )
    theta = np.asarray(params["standard_estimate"], dtype=float)
    say(f"export: {robot.name}, {len(joint_names)} joints, method {params.get('method', '?')}")
    comment = (f"identified by hubo-arm ({params.get('method', 'unknown')} method, "
               f"{os.path.basename(str(params_path))}), exported from {robot.urdf_path.name}")
    try:
        summary = export_identified_urdf(
            robot.urdf_path, out_path, joint_names, theta, list(params["column_names"]),
            package_dirs=robot.package_dirs, comment=comment,
        )
    except ValueError as exc:
        raise HuboArmError(f"{params_path}: {exc}") from exc
    model = load_identified_model(out_path, joint_names)
    say(f"export: wrote {out_path} (reload relative difference "
        f"{summary['reload_relative_difference']:.2g})")
    return {
        **summary,
        "params": str(params_path),
        "robot": robot.name,
        "method": params.get("method"),
        "total_mass": float(sum(summary["masses"])),
        "nv": int(model.nv),
    }
