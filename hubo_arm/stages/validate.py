"""Stage ``validate``: predict the torques of another experiment with identified parameters.

The predicted torque is ``W(q, dq, ddq) @ standard_estimate`` over the columns of
``params.json`` (its friction model and Coulomb speed included); it is compared with the
measured torque of one or more logs, read like ``identify`` reads them
(``log_reading.read_logs``: windows, resampling, gaps, currents), at the samples kept after
derivative estimation (raw, resampled values). The steps of ``run_validate``: read the
parameters (``hubo_arm.params_file.read_params``, robot reloaded with its joints), check
the outputs, read the logs, predict the torques in blocks (``streaming.predict_segment``,
the metrics accumulated as they go: no observation matrix and, without plots, no series is
held; with plots the predicted torques, 48 bytes per sample for 6 joints, are kept to pick
the samples drawn), render the figures, then write ``report.json`` (the ``ValidateResult``:
per-joint metrics of ``identification.estimation.validation`` over all samples, over the
samples where each joint moves, and per file) and the PNGs ``torque.png`` (measured and
estimated) and ``torque_error.png``, all or none.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.results.validate import ValidateResult
from hubo_arm.robot import Robot
from hubo_arm.settings import is_number, with_changes
from hubo_arm.stages.log_reading import LogSettings, ReadLogs, data_specs, data_text, read_logs
from identification.errors import InputError
from identification.estimation.validation import torque_metrics
from identification.io.atomic import OutputSet
from identification.io.provenance import check_outputs, inputs_record
from identification.logs.log_import import DataSpec
from identification.signal.filters import DEFAULT_CUTOFF
from identification.streaming.stream import (
    MetricsAccumulator,
    ProgressClock,
    predict_segment,
    stderr_progress,
)

DEFAULT_MOVING_SPEED = 0.05  # rad/s: a joint "moves" above this speed (about 3 deg/s)
PLOT_BUCKETS = 4000  # longer series are plotted as the extremes of this many time buckets
PLOT_NAMES = ("torque.png", "torque_error.png")


@dataclass(frozen=True)
class ValidateSettings:
    """How the validation logs are read (``log``, a ``LogSettings``, as identify reads
    them); ``moving_speed`` (rad/s): a joint moves where its estimated speed exceeds this
    (the "moving" metrics)."""

    log: LogSettings = field(default_factory=LogSettings)
    moving_speed: float = DEFAULT_MOVING_SPEED

    def __post_init__(self) -> None:
        if not (is_number(self.moving_speed) and self.moving_speed >= 0):
            raise InputError(f"moving speed must be >= 0 rad/s, got {self.moving_speed}",
                             value=self.moving_speed)


def check_output_path(path: str | os.PathLike) -> Path:
    """Raise unless ``path`` can be written as a file (its folder exists or can be made)."""
    target = Path(path)
    if target.is_dir():
        raise InputError(f"{target}: is a folder, not a file name", file=str(target))
    folder = target.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder (output {target})",
                         file=str(folder))
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{folder}: folder is not writable (output {target})", file=str(folder))
    return target


def moving_metrics(predicted: np.ndarray, measured: np.ndarray, moving: np.ndarray,
                   joint_names: list[str]) -> dict[str, Any]:
    """``torque_metrics`` per joint over the samples where that joint moves (``moving``
    (n, nv) boolean), with the sample count; joints that never move get None."""
    joints: dict[str, Any] = {}
    for j, name in enumerate(joint_names):
        mask = moving[:, j]
        if not mask.any():
            joints[name] = None
            continue
        m = torque_metrics(predicted[mask, j:j + 1], measured[mask, j:j + 1], [name])
        joints[name] = {**m["joints"][name], "n_samples": int(mask.sum())}
    pooled_p, pooled_m = predicted[moving], measured[moving]
    overall = (torque_metrics(pooled_p[:, None], pooled_m[:, None], ["all"])["overall"]
               if pooled_p.size else None)
    return {"joints": joints, "overall": overall}


def plot_rows(error: np.ndarray, buckets: int = PLOT_BUCKETS) -> np.ndarray:
    """Rows to draw of a long series: all when short, else per bucket of consecutive
    samples those where some joint's ``error`` (n, nv) is smallest or largest, so spikes
    stay visible (a figure of 1e6 points per line costs hundreds of MB to draw)."""
    n = error.shape[0]
    if n <= 4 * buckets:
        return np.arange(n)
    size = -(-n // buckets)
    full = (n // size) * size
    blocks = error[:full].reshape(-1, size, error.shape[1])
    starts = (np.arange(blocks.shape[0]) * size)[:, None]
    picked = [starts + blocks.argmin(axis=1), starts + blocks.argmax(axis=1), starts,
              np.arange(full, n)[None, :]]
    return np.unique(np.concatenate([p.reshape(-1) for p in picked] + [np.array([n - 1])]))


def _merged(parts: list[MetricsAccumulator]) -> MetricsAccumulator:
    """The metrics of all the segments' samples."""
    out = parts[0]
    for other in parts[1:]:
        out = out.merge(other)
    return out


def _joined(parts: list[np.ndarray]) -> np.ndarray:
    """The series of the segments one after the other (no copy for a single segment)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


# ----------------------------------------------------------------------------- the steps


def output_targets(out_path: str | os.PathLike | None, plot_dir: str | os.PathLike | None,
                   inputs: list) -> tuple[Path | None, list[Path]]:
    """The report and plot paths, checked writable, distinct and none of them an input."""
    report = check_output_path(out_path) if out_path is not None else None
    plots = ([check_output_path(Path(plot_dir) / name) for name in PLOT_NAMES]
             if plot_dir is not None else [])
    targets = ([report] if report is not None else []) + plots
    if len(set(targets)) < len(targets):
        raise InputError(f"{out_path}: the report would overwrite a plot of {plot_dir}",
                         file=str(out_path))
    check_outputs({t: None for t in targets}, inputs)
    return report, plots


def params_cutoff(params: ParamsFile, params_path: str | os.PathLike) -> float:
    """The low-pass cut-off (Hz) the parameters were identified with (else the default)."""
    cutoff = params.raw.get("cutoff") or DEFAULT_CUTOFF
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)):
        raise HuboArmError(f"{params_path}: 'cutoff' must be a number of Hz, got {cutoff!r}",
                           file=str(params_path), value=cutoff)
    return float(cutoff)


def read_validation_logs(robot: Robot, specs: list[DataSpec], s: ValidateSettings,
                         cutoff: float, params: ParamsFile, params_path: str | os.PathLike,
                         say: Callable[[str], None]) -> ReadLogs:
    """The logs, read as identify read its own (at the cut-off of the parameters)."""
    try:
        return read_logs(robot, specs, s.log, cutoff, 1, say)
    except InputError as exc:
        if exc.value != cutoff or exc.limit is None or "cutoff" not in params.raw:
            raise
        # the cut-off is the identification's, recorded in params.json: say so
        raise InputError(f"{exc} (the cutoff {cutoff:g} Hz of {params_path}, used when the "
                         "parameters were identified; this data file is sampled too slowly "
                         "for it)", file=exc.file, value=cutoff, limit=exc.limit) from exc


@dataclass
class Predictions:
    """Per kept segment: the predicted torques' metrics (and series, with ``plotting``),
    and the measured torques to draw."""

    parts: list[Any]
    measured: list[np.ndarray]

    def merged(self, name: str) -> MetricsAccumulator:
        """The metrics ``name`` (measured, moving, filtered) over every segment."""
        return _merged([getattr(p, name) for p in self.parts if getattr(p, name) is not None])


def predict_torques(robot: Robot, logs: ReadLogs, params: ParamsFile, cutoff: float,
                    moving_speed: float, plotting: bool, verbose: bool,
                    say: Callable[[str], None]) -> Predictions:
    """The torques of every kept segment predicted in blocks, the metrics accumulated as
    they go (the series kept only to draw them)."""
    say(f"validate: predicting the torques of {logs.plans.n_samples} "
        f"samples in {len(logs.plans.prepared)} segment(s)")
    callback = stderr_progress("validate", write=say) if verbose else None
    total = sum(logs.segments[i].n_samples for i in logs.plans.indices)
    offset = 0
    out = Predictions([], [])
    for info, index in zip(logs.plans.prepared, logs.plans.indices, strict=True):
        segment = logs.segments[index]
        clock = ProgressClock(callback, segment.n_samples, offset, total)
        out.parts.append(predict_segment(
            robot.model, segment, params.standard_estimate, params.columns, cutoff=cutoff,
            pin_data=robot.data, clock=clock, keep_series=plotting,
            moving_speed=moving_speed))
        offset += segment.n_samples
        if plotting:
            out.measured.append(segment.tau[info.start:info.stop])  # decimate 1: a view
    return out


def file_metrics(logs: ReadLogs, predictions: Predictions) -> list[dict[str, Any]]:
    """Per file: its window, the samples compared and the RMS error per joint (N m)."""
    files = []
    for index, summary in enumerate(logs.imported.files):
        mine = logs.file_segments(index)
        n = int(sum(logs.plans.prepared[k].n_samples for k in mine))
        entry: dict[str, Any] = {"file": summary["file"], "window": summary["window"], "rows": n}
        if n:
            entry["rms_error"] = _merged([predictions.parts[k].measured for k in mine]
                                         ).rms_error().tolist()
        files.append(entry)
    return files


def validate_result(robot: Robot, params: ParamsFile, params_path: str | os.PathLike,
                    specs: list[DataSpec], s: ValidateSettings, logs: ReadLogs,
                    predictions: Predictions, plots: list[Path],
                    report: Path | None) -> ValidateResult:
    """The result of the steps, as report.json holds it."""
    measured = predictions.merged("measured")
    metrics = measured.metrics(robot.joint_names)
    first = logs.plans.prepared[0]
    filtered = (predictions.merged("filtered").metrics(robot.joint_names)
                if first.derivatives == "estimated" else None)
    return ValidateResult(
        robot=params.robot, joint_names=robot.joint_names, params=str(params_path),
        data=data_text(specs), method=params.method or None,
        friction_model=params.columns.model, coulomb_speed=params.columns.coulomb_speed,
        n_samples=int(measured.n), derivatives=first.derivatives,
        derivative_sources=logs.derivative_sources(), cutoff=first.cutoff,
        joints=metrics["joints"], overall=metrics["overall"],
        moving_speed=float(s.moving_speed),
        moving=predictions.merged("moving").metrics(robot.joint_names, counted=True),
        files=file_metrics(logs, predictions), import_summary=logs.import_record(),
        inputs=inputs_record([params_path, *[p for spec in specs for p in spec.paths]]),
        against_filtered_torque=filtered, plots=[str(p) for p in plots], path=report,
    )


def render_plots(robot: Robot, result: ValidateResult, predictions: Predictions,
                 specs: list[DataSpec], plots: list[Path], say: Callable[[str], None]
                 ) -> list[tuple[Path, bytes]]:
    """The two figures as PNG bytes, rendered before any file is written (a plotting
    failure leaves nothing behind); long series drawn by ``plot_rows``."""
    from hubo_arm.plots.identification import figure_png, torque_error_figure, torque_fit_figure

    fit_path, error_path = plots
    say(f"validate: drawing {fit_path.name} and {error_path.name}")
    predicted = _joined([p.predicted for p in predictions.parts])
    measured = _joined(predictions.measured)
    t_plot = []
    shift = 0.0
    for t in (p.t for p in predictions.parts):  # segments one after the other on the time axis
        t_plot.append(t - t[0] + shift)
        shift = t_plot[-1][-1] + (t[1] - t[0] if t.shape[0] > 1 else 0.0)
    rows = plot_rows(predicted - measured)
    t_drawn, measured_drawn, predicted_drawn = np.concatenate(t_plot)[rows], measured[rows], \
        predicted[rows]
    name = ", ".join(spec.path.name for spec in specs)
    names = robot.joint_names
    return [
        (fit_path, figure_png(torque_fit_figure(
            t_drawn, measured_drawn, predicted_drawn, names,
            title=f"Measured and estimated torque ({name})"))),
        (error_path, figure_png(torque_error_figure(
            t_drawn, predicted_drawn - measured_drawn, names,
            title=f"Torque error, estimated - measured ({name})",
            rms=[result.joints[j].rms_error for j in names]))),
    ]


def run_validate(
    robot: Robot | str | None,
    params_path: str | os.PathLike,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike | None = None,
    plot_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] | None = None,
    settings: ValidateSettings | None = None,
    **changes: Any,
) -> ValidateResult:
    """Compare predicted and measured torque on ``data_path`` (one log or a list, each
    ``file`` or ``file@T0:T1``); returns the result (and writes it to ``out_path``, if
    given); PNG plots go to ``plot_dir`` (None: no plots). ``robot`` None loads the robot
    named in the parameters file. ``settings`` / ``changes``: ``ValidateSettings`` (the
    fields of its ``log`` by their names)."""
    say = progress or (lambda _msg: None)
    s = with_changes(ValidateSettings, settings, changes)
    specs = data_specs(data_path)
    params = read_params(params_path)
    robot = params.load_robot(robot)
    report, plots = output_targets(out_path, plot_dir,
                                   [params_path, *[p for spec in specs for p in spec.paths]])
    say(f"validate: {robot.name}, parameters of {params_path} (method "
        f"{params.method or '?'}), reading {len(specs)} data file(s)")
    cutoff = params_cutoff(params, params_path)
    logs = read_validation_logs(robot, specs, s, cutoff, params, params_path, say)
    predictions = predict_torques(robot, logs, params, cutoff, float(s.moving_speed),
                                  bool(plots), progress is not None, say)
    result = validate_result(robot, params, params_path, specs, s, logs, predictions, plots,
                             report)
    pngs = render_plots(robot, result, predictions, specs, plots, say) if plots else []
    with OutputSet() as out:
        for path, payload in pngs:
            out.bytes(path, payload)
        if report is not None:
            out.json(report, result.to_json())
    moving = result.moving.overall
    say(f"validate: {result.n_samples} samples, RMS error {result.overall.rms_error:.4g} N m, "
        f"max {result.overall.max_error:.4g} N m"
        + (f", moving samples {moving.rms_error:.4g} N m" if moving else "")
        + (f", wrote {out_path}" if out_path else ""))
    return result
