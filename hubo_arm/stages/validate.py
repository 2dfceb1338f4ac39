"""Stage ``validate``: predict the torques of another experiment with identified parameters.

The predicted torque is ``W(q, dq, ddq) @ standard_estimate`` over the columns of
``params.json``; it is compared with the data file's measured torque (the raw
values, at the samples kept after derivative estimation). Writes ``report.json``
(per-joint metrics of ``identification.validation``) and two PNG figures:
``torque.png`` (measured and estimated) and ``torque_error.png``. The parameters file
is read by ``hubo_arm.params_file.read_params`` (robot reloaded with its joints); the
output paths are checked and the figures rendered before anything is written, so a
failure leaves no partial output.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import warn_data_limits
from hubo_arm.params_file import read_params
from hubo_arm.robot import Robot
from identification.atomic import atomic_write_bytes, atomic_write_json
from identification.data import DEFAULT_CUTOFF, prepare, read_data
from identification.provenance import check_outputs
from identification.regressor import observation_matrix
from identification.validation import torque_metrics


def check_output_path(path: str | os.PathLike) -> Path:
    """Raise unless ``path`` can be written as a file (its folder exists or can be made)."""
    target = Path(path)
    if target.is_dir():
        raise HuboArmError(f"{target}: is a folder, not a file name")
    folder = target.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise HuboArmError(f"{folder}: exists and is not a folder (output {target})")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise HuboArmError(f"{folder}: folder is not writable (output {target})")
    return target


def _write_all(files: list[tuple[Path, Callable[[Path], Any]]]) -> None:
    """Write every file (atomically each); if one fails, remove those already written."""
    written: list[Path] = []
    try:
        for path, write in files:
            write(path)
            written.append(path)
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise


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
    params = read_params(params_path)
    robot = params.load_robot(robot)
    columns, theta = params.columns, params.standard_estimate
    targets = [check_output_path(out_path)] if out_path is not None else []
    if plot_dir is not None:
        folder = Path(plot_dir)
        fit_path, error_path = folder / "torque.png", folder / "torque_error.png"
        targets += [check_output_path(fit_path), check_output_path(error_path)]
    if len(set(targets)) < len(targets):
        raise HuboArmError(f"{out_path}: the report would overwrite a plot of {plot_dir}")
    check_outputs({out_path: (".json",)} if out_path else {}, inputs=[params_path, data_path])
    say(f"validate: {robot.name}, parameters of {params_path} (method "
        f"{params.method or '?'}), reading {data_path}")
    data = read_data(data_path, robot.joint_names)
    warn_data_limits(robot, data)  # wrong units (degrees, N mm) show up as data beyond limits
    cutoff = params.raw.get("cutoff") or DEFAULT_CUTOFF
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)):
        raise HuboArmError(f"{params_path}: 'cutoff' must be a number of Hz, got {cutoff!r}")
    prepared = prepare(data, cutoff=cutoff, decimate=1)
    say(f"validate: predicting the torques of {prepared.n_samples} samples "
        f"({prepared.derivatives} derivatives)")
    w = observation_matrix(robot.model, robot.data, prepared.q, prepared.dq, prepared.ddq, columns)
    predicted = (w @ theta).reshape(prepared.n_samples, robot.nv)
    measured = prepared.tau_measured
    metrics = torque_metrics(predicted, measured, robot.joint_names)
    report: dict[str, Any] = {
        "robot": params.robot,
        "joint_names": robot.joint_names,
        "params": str(params_path),
        "data": str(data_path),
        "method": params.method or None,
        "n_samples": prepared.n_samples,
        "derivatives": prepared.derivatives,
        "cutoff": prepared.cutoff,
        "joints": metrics["joints"],
        "overall": metrics["overall"],
    }
    if prepared.derivatives == "estimated":
        filtered = torque_metrics(predicted, prepared.tau, robot.joint_names)
        report["against_filtered_torque"] = filtered
    files: list[tuple[Path, Callable[[Path], Any]]] = []
    if plot_dir is not None:
        from hubo_arm.plots.identification import figure_png, torque_error_figure, torque_fit_figure

        say(f"validate: drawing {fit_path.name} and {error_path.name}")
        # Rendered before any file is written: a plotting failure leaves nothing behind.
        name = Path(data_path).name
        fit_png = figure_png(torque_fit_figure(
            prepared.t, measured, predicted, robot.joint_names,
            title=f"Measured and estimated torque ({name})"))
        error_png = figure_png(torque_error_figure(
            prepared.t, predicted - measured, robot.joint_names,
            title=f"Torque error, estimated - measured ({name})"))
        files += [(fit_path, lambda p: atomic_write_bytes(p, fit_png)),
                  (error_path, lambda p: atomic_write_bytes(p, error_png))]
        report["plots"] = [str(fit_path), str(error_path)]
    else:
        report["plots"] = []
    if out_path is not None:
        files.append((Path(out_path), lambda p: atomic_write_json(p, report)))
    _write_all(files)
    overall = metrics["overall"]
    say(f"validate: {prepared.n_samples} samples, RMS error {overall['rms_error']:.4g} N m, "
        f"max {overall['max_error']:.4g} N m" + (f", wrote {out_path}" if out_path else ""))
    return report
