"""The robot a stage uses with a ``params.json``, checked against the URDF it was identified on.

identify records its URDF with its SHA-256 in params.json's ``inputs``. validate, payload
and export load the given robot (or the file's), then compare: another URDF file (another
SHA-256) is a one-line warning naming both (the base parameters belong to the identified
robot's kinematics), and when the file's base parameters then no longer fit the robot,
the refusal says that the URDF differs from the one identified. Another joint set stays
an error (``ParamsFile.check_robot``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from hubo_arm.errors import HuboArmError
from hubo_arm.params_file import ParamsFile
from hubo_arm.robot import Robot
from identification.io.json_file import read_json
from identification.io.provenance import file_sha256
from identification.urdf.sidecar import sidecar_path


def recorded_urdf(params: ParamsFile) -> tuple[str, str] | None:
    """The URDF params.json was identified with, ``(path, sha256)`` from its ``inputs``
    (None when the file records none)."""
    inputs = params.raw.get("inputs")
    if not isinstance(inputs, list):
        return None
    for entry in inputs:
        if (isinstance(entry, dict) and isinstance(entry.get("path"), str)
                and isinstance(entry.get("sha256"), str)
                and entry["path"].lower().endswith(".urdf")):
            return entry["path"], entry["sha256"]
    return None


def exported_from(urdf: str | os.PathLike) -> set[str]:
    """The SHA-256 of the source URDF an exported URDF was written from (its sidecar's
    ``source.inputs``, when the sidecar beside it belongs to it); empty otherwise."""
    path = sidecar_path(urdf)
    if not path.is_file():
        return set()
    try:
        content = read_json(path, "sidecar")
    except (OSError, ValueError):
        return set()
    if not isinstance(content, dict) or content.get("urdf_sha256") != file_sha256(urdf):
        return set()
    source = content.get("source")
    inputs = source.get("inputs") if isinstance(source, dict) else None
    return {str(e["sha256"]) for e in inputs or [] if isinstance(e, dict)
            and str(e.get("path", "")).lower().endswith(".urdf") and "sha256" in e}


def urdf_difference(params: ParamsFile, robot: Robot) -> str | None:
    """One line naming both URDFs and their SHA-256 when ``robot``'s URDF is not the one
    params.json records; None when it is, when it is an export of it (its sidecar says
    so) or when nothing is recorded."""
    recorded = recorded_urdf(params)
    if recorded is None or not Path(robot.urdf_path).is_file():
        return None
    used = file_sha256(robot.urdf_path)
    if used == recorded[1] or recorded[1] in exported_from(robot.urdf_path):
        return None
    return (f"{robot.urdf_path} (sha256 {used[:12]}) is not the URDF {params.path} was "
            f"identified with ({recorded[0]}, sha256 {recorded[1][:12]})")


def params_robot(params: ParamsFile, robot: Robot | str | os.PathLike | None,
                 warn: Callable[[str], None], stage: str) -> Robot:
    """The robot to use with ``params`` (the given one, else the file's ``robot``), with
    the file's joints, checked against it; a warning when its URDF is another file than
    the identified one, and a refusal saying so when the base parameters no longer fit."""
    robot = params.loaded_robot(robot)
    difference = urdf_difference(params, robot)
    try:
        params.check_robot(robot)
    except HuboArmError as exc:
        same_joints = (params.joint_names == robot.joint_names
                       and params.column_names == params.columns.names(robot.nv))
        if difference is None or not same_joints:
            raise
        raise HuboArmError(f"{difference}: the URDF differs from the one identified, and its "
                           f"kinematics give other base parameters than {params.path} holds "
                           "(use the identified URDF, or identify on this one)",
                           file=params.path) from exc
    if difference is not None:
        warn(f"{stage}: {difference}: the base parameters belong to the identified robot's "
             "kinematics")
    return robot
