"""Stage ``export``: the robot's URDF with the identified parameters (``identified.urdf``).

Reads ``params.json`` with ``hubo_arm.params_file.read_params`` (the robot is the
given one or the file's ``robot``, loaded with the file's joints), refuses a physically
inconsistent estimate (naming the link and the violated condition), and writes the
URDF with the identified masses, CoMs, inertias, friction and rotor inertia (see
``identification.urdf.export``).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from hubo_arm.params_file import read_params
from hubo_arm.results.export import ExportResult
from hubo_arm.robot import Robot
from identification.errors import DataError
from identification.io.provenance import check_outputs
from identification.urdf.export import export_identified_urdf, load_identified_model
from identification.urdf.sidecar import sidecar_path


def run_export(
    robot: Robot | str | os.PathLike | None,
    params_path: str | os.PathLike,
    out_path: str | os.PathLike,
    progress: Callable[[str], None] | None = None,
) -> ExportResult:
    """Write ``out_path``: the URDF of ``robot`` (default: the params file's ``robot``)
    with the identified parameters of ``params_path``; returns what it holds."""
    say = progress or (lambda _msg: None)
    params = read_params(params_path)
    robot = params.load_robot(robot if robot is None or isinstance(robot, Robot) else str(robot))
    check_outputs({out_path: (".urdf",), sidecar_path(out_path): (".json",)},
                  inputs=[params_path, robot.urdf_path])
    joint_names = params.joint_names
    theta = params.standard_estimate
    say(f"export: {robot.name}, {len(joint_names)} joints, method {params.method or '?'}")
    comment = (f"identified by hubo-arm ({params.method or 'unknown'} method, "
               f"{os.path.basename(str(params_path))}), exported from {robot.urdf_path.name}")
    try:
        summary = export_identified_urdf(
            robot.urdf_path, out_path, joint_names, theta, params.column_names,
            package_dirs=robot.package_dirs, comment=comment,
            coulomb_speed=float(params.raw.get("coulomb_speed") or 0.0),
        )
    except ValueError as exc:  # the exporter judges the numbers; this stage knows the file
        raise DataError(f"{params_path}: {exc}", file=str(params_path)) from exc
    model = load_identified_model(out_path, joint_names)
    say(f"export: wrote {out_path} (reload relative difference "
        f"{summary['reload_relative_difference']:.2g}) and {summary['sidecar']} "
        f"({', '.join(summary['in_sidecar'])})")
    return ExportResult(**summary, params=str(params_path), robot=robot.name,
                        method=params.method or None, total_mass=float(sum(summary["masses"])),
                        nv=int(model.nv))
