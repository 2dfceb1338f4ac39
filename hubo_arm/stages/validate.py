"""Stage ``validate``: predict the torques of another experiment with identified parameters.

The predicted torque is ``W(q, dq, ddq) @ standard_estimate`` over the columns of
``params.json``; it is compared with the data file's measured torque (the raw
values, at the samples kept after derivative estimation). Writes ``report.json``
(per-joint metrics of ``identification.validation``) and two PNG figures:
``torque.png`` (measured and estimated) and ``torque_error.png``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot
from hubo_arm.stages.measure import resolve_robot
from identification.atomic import atomic_write_json
from identification.data import DEFAULT_CUTOFF, prepare, read_data
from identification.regressor import ColumnSet, observation_matrix
from identification.validation import torque_metrics

PARAMS_KEYS = ("robot", "joint_names", "friction", "armature", "column_names",
               "standard_estimate")


def load_params(path: str | os.PathLike) -> dict[str, Any]:
    """Read a ``params.json`` and check the keys ``validate`` needs."""
    try:
        params = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise HuboArmError(f"{path}: parameters file not found") from exc
    except json.JSONDecodeError as exc:
        raise HuboArmError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from exc
    if not isinstance(params, dict):
        raise HuboArmError(f"{path}: expected a JSON object")
    for key in PARAMS_KEYS:
        if key not in params:
            raise HuboArmError(f"{path}: missing key '{key}'")
    return params


def _check_params(params: dict[str, Any], robot: Robot, path: Any) -> tuple[ColumnSet, np.ndarray]:
    if params["joint_names"] != robot.joint_names:
        raise HuboArmError(
            f"{path}: parameters are for joints {', '.join(map(str, params['joint_names']))}, "
            f"robot {robot.name} has {', '.join(robot.joint_names)}"
        )
    columns = ColumnSet(friction=bool(params["friction"]), armature=bool(params["armature"]))
    if params["column_names"] != columns.names(robot.nv):
        raise HuboArmError(f"{path}: column_names do not match the robot and its friction/"
                           "armature flags")
    try:
        theta = np.asarray(params["standard_estimate"], dtype=float)
    except (TypeError, ValueError) as exc:
        raise HuboArmError(f"{path}: 'standard_estimate' is not a list of numbers") from exc
    if theta.shape != (len(params["column_names"]),) or not np.all(np.isfinite(theta)):
        raise HuboArmError(f"{path}: 'standard_estimate' must hold one finite number per column")
    return columns, theta


def run_validate(
    robot: Robot | str | None,
    params_path: str | os.PathLike,
    data_path: str | os.PathLike,
    out_path: str | os.PathLike | None = None,
    plot_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Compare predicted and measured torque on ``data_path``; returns (and writes to
    ``out_path``, if given) the report; PNG plots go to ``plot_dir`` (None: no plots).
    ``robot`` None loads the robot named in the parameters file."""
    say = progress or (lambda _msg: None)
    params = load_params(params_path)
    robot = resolve_robot(params["robot"] if robot is None else robot)
    columns, theta = _check_params(params, robot, params_path)
    data = read_data(data_path, robot.joint_names)
    cutoff = params.get("cutoff") or DEFAULT_CUTOFF
    prepared = prepare(data, cutoff=cutoff, decimate=1)
    w = observation_matrix(robot.model, robot.data, prepared.q, prepared.dq, prepared.ddq, columns)
    predicted = (w @ theta).reshape(prepared.n_samples, robot.nv)
    measured = prepared.tau_measured
    metrics = torque_metrics(predicted, measured, robot.joint_names)
    report: dict[str, Any] = {
        "robot": params["robot"],
        "joint_names": robot.joint_names,
        "params": str(params_path),
        "data": str(data_path),
        "method": params.get("method"),
        "n_samples": prepared.n_samples,
        "derivatives": prepared.derivatives,
        "cutoff": prepared.cutoff,
        "joints": metrics["joints"],
        "overall": metrics["overall"],
    }
    if prepared.derivatives == "estimated":
        filtered = torque_metrics(predicted, prepared.tau, robot.joint_names)
        report["against_filtered_torque"] = filtered
    plots: list[str] = []
    if plot_dir is not None:
        from hubo_arm.plots.identification import plot_torque_error, plot_torque_fit

        folder = Path(plot_dir)
        fit_path, error_path = folder / "torque.png", folder / "torque_error.png"
        plot_torque_fit(prepared.t, measured, predicted, robot.joint_names, fit_path,
                        title=f"Measured and estimated torque ({Path(data_path).name})")
        plot_torque_error(prepared.t, predicted - measured, robot.joint_names, error_path,
                          title=f"Torque error, estimated - measured ({Path(data_path).name})")
        plots = [str(fit_path), str(error_path)]
    report["plots"] = plots
    if out_path is not None:
        atomic_write_json(out_path, report)
    overall = metrics["overall"]
    say(f"validate: {prepared.n_samples} samples, RMS error {overall['rms_error']:.4g} N m, "
        f"max {overall['max_error']:.4g} N m" + (f", wrote {out_path}" if out_path else ""))
    return report
