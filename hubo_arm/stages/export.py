"""Stage ``export``: the robot's URDF with the identified parameters (``identified.urdf``).

The steps of ``run_export``: read ``params.json`` with ``hubo_arm.params_file.read_params``
(the robot is the given one or the file's ``robot``, loaded with the file's joints) and,
with a payload, ``payload.json`` (``hubo_arm.results.payload.PayloadResult``, checked
against the robot and its frame); check the outputs; add the payload to the link of its
frame's joint (``identification.payload.inertia.loaded_parameters``); write the URDF with
the identified masses, CoMs, inertias, viscous and Coulomb friction and rotor inertia and,
beside it, the sidecar with what a URDF cannot hold (friction offsets, the Coulomb
smoothing speed, the rotor inertia; ``identification.urdf.export``: a physically
inconsistent estimate is refused, naming the link and the violated condition); then
repeat the estimate's plausibility flags (``identification.physical.plausibility``, of
the unloaded estimate against the robot's URDF): the file is written, the user decides.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.results.export import ExportResult
from hubo_arm.results.payload import PayloadResult
from hubo_arm.robot import Robot
from hubo_arm.software import software_versions
from hubo_arm.stages.params_robot import params_robot
from identification.errors import DataError
from identification.io.provenance import check_outputs, file_sha256, inputs_record
from identification.physical.plausibility import plausibility_report
from identification.regressor.parameters import N_LINK_PARAMETERS
from identification.urdf.export import export_identified_urdf, load_identified_model
from identification.urdf.sidecar import sidecar_path


def read_payload(path: str | os.PathLike, robot: Robot, params: ParamsFile,
                 warn: Callable[[str], None]) -> PayloadResult:
    """``payload.json`` checked against the robot: its joints and its frame, refused when
    it says no payload is detectable; a warning when it was estimated against another
    params file than the one exported."""
    from identification.payload.inertia import payload_frame

    payload = PayloadResult.read(path)
    payload.check_usable(path, robot.joint_names, robot.name,
                         "nothing to attach to the URDF (export without --payload)")
    try:
        payload_frame(robot.model, payload.frame)
    except ValueError as exc:
        raise HuboArmError(f"{path}: {exc}", file=str(path), value=payload.frame) from exc
    recorded = next((entry.get("sha256") for entry in payload.inputs
                     if isinstance(entry, dict) and entry.get("path") == payload.params), None)
    if recorded is not None and Path(params.path).is_file() and recorded != file_sha256(
            params.path):
        warn(f"{path}: the payload was estimated against {payload.params}, not against "
             f"{params.path} (another unloaded estimate): its mass and centre of mass are "
             "relative to that one")
    return payload


def loaded_theta(robot: Robot, params: ParamsFile, payload: PayloadResult | None
                 ) -> np.ndarray:
    """The full parameter vector to export: the estimate, with the payload added to the
    link of its frame's joint."""
    theta = np.array(params.standard_estimate, dtype=float)
    if payload is None:
        return theta
    from identification.payload.inertia import PayloadInertia, loaded_parameters

    mass, com, inertia = payload.inertia_values()
    body = PayloadInertia(float(mass), np.asarray(com, dtype=float),
                          np.asarray(inertia, dtype=float))
    return loaded_parameters(robot.model, payload.frame, body, theta)


def plausibility(robot: Robot, params: ParamsFile) -> dict[str, Any]:
    """The plausibility record of the unloaded estimate against the robot's URDF."""
    n = N_LINK_PARAMETERS * robot.nv
    prior = np.concatenate([robot.parameters(),
                            np.zeros(len(params.column_names) - n)])
    return plausibility_report(params.standard_estimate, prior, robot.model,
                               robot.collision_model, robot.joint_names).to_dict()


def write_urdf(robot: Robot, params: ParamsFile, params_path: str | os.PathLike,
               out_path: str | os.PathLike, theta: np.ndarray,
               payload: PayloadResult | None, payload_path: str | os.PathLike | None
               ) -> dict[str, Any]:
    """The URDF and its sidecar, with provenance; the exporter's refusals name the file."""
    carried = "" if payload is None else (
        f", carrying the payload of {os.path.basename(str(payload_path))} "
        f"({payload.mass:.4g} kg at {payload.frame}, in the link of joint {payload.joint})")
    comment = (f"identified by hubo-arm ({params.method or 'unknown'} method, "
               f"{os.path.basename(str(params_path))}), exported from {robot.urdf_path.name}"
               + carried)
    source = {"params": str(params_path), "method": params.method or None,
              "robot": robot.name, "source_urdf": str(robot.urdf_path),
              "payload": None if payload is None else {
                  "file": str(payload_path), "frame": payload.frame, "joint": payload.joint,
                  "mass": payload.mass, "com": list(payload.com)},
              "inputs": inputs_record([params_path, robot.urdf_path, payload_path]),
              "software": software_versions(),
              # what validate checks a model against: the states and logs it was fitted on
              **{key: params.raw[key] for key in ("state_range",) if key in params.raw},
              "identified_on": [e for e in params.raw.get("inputs") or []
                                if isinstance(e, dict)],
              "locked_joints": (params.raw.get("import") or {}).get("locked_joints")}
    try:
        return export_identified_urdf(
            robot.urdf_path, out_path, params.joint_names, theta, params.column_names,
            package_dirs=robot.package_dirs, comment=comment, source=source,
            coulomb_speed=float(params.raw.get("coulomb_speed") or 0.0),
        )
    except ValueError as exc:  # the exporter judges the numbers; this stage knows the file
        raise DataError(f"{params_path}: {exc}", file=str(params_path)) from exc


def _stderr_warning(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


def run_export(
    robot: Robot | str | os.PathLike | None,
    params_path: str | os.PathLike,
    out_path: str | os.PathLike,
    progress: Callable[[str], None] | None = None,
    *,
    payload_path: str | os.PathLike | None = None,
    warn: Callable[[str], None] | None = None,
) -> ExportResult:
    """Write ``out_path``: the URDF of ``robot`` (default: the params file's ``robot``)
    with the identified parameters of ``params_path`` (and, given ``payload_path``, the
    payload of that payload.json attached to its frame), and its sidecar; returns what
    they hold. ``warn`` gets the plausibility flags (default: printed on stderr)."""
    say, warn = progress or (lambda _msg: None), warn or _stderr_warning
    params = read_params(params_path)
    robot = params_robot(params, robot, warn, "export")
    payload = None if payload_path is None else read_payload(payload_path, robot, params, warn)
    check_outputs({out_path: (".urdf",), sidecar_path(out_path): (".json",)},
                  inputs=[params_path, robot.urdf_path, payload_path])
    say(f"export: {robot.name}, {len(params.joint_names)} joints, method "
        f"{params.method or '?'}" + ("" if payload is None else
                                     f", payload {payload.mass:.4g} kg at {payload.frame}"))
    summary = write_urdf(robot, params, params_path, out_path, loaded_theta(robot, params, payload),
                         payload, payload_path)
    model = load_identified_model(out_path, params.joint_names)
    say(f"export: wrote {out_path} ({', '.join(summary['in_urdf'])}) and its sidecar "
        f"{summary['sidecar']} ({', '.join(summary['in_sidecar'])}); reloaded, the pair "
        f"gives the estimate's torques to {summary['torque_relative_difference']:.2g} "
        "(relative)")
    check = plausibility(robot, params)
    for flag in check["flags"]:
        warn(f"{flag} (exported as identified: the user decides)")
    return ExportResult(**summary, params=str(params_path), robot=robot.name,
                        method=params.method or None, total_mass=float(sum(summary["masses"])),
                        nv=int(model.nv), plausibility=check,
                        payload=None if payload is None else {
                            "file": str(payload_path), "frame": payload.frame,
                            "joint": payload.joint, "mass": payload.mass,
                            "com": list(payload.com), "point_mass": payload.point_mass})
