"""Stage ``validate``: predict the torques of another experiment with identified parameters.

The predicted torque is ``W(q, dq, ddq) @ standard_estimate`` over the columns of
``params.json`` (its friction model and Coulomb speed included); it is compared with
the measured torque of one or more logs, read like ``identify`` reads them (windows,
resampling, gaps, currents), at the samples kept after derivative estimation (raw,
resampled values). The torques are predicted in blocks (``streaming.predict_segment``)
and the metrics accumulated as they go: no observation matrix and, without plots, no
series is held (with plots the predicted torques, 48 bytes per sample for 6 joints, are
kept to pick the samples drawn). Writes
``report.json`` (per-joint metrics of ``identification.estimation.validation`` over all samples,
over the samples where each joint moves, and per file) and two PNG figures:
``torque.png`` (measured and estimated) and ``torque_error.png``. The parameters file
is read by ``hubo_arm.params_file.read_params`` (robot reloaded with its joints); the
output paths are checked and the figures rendered before anything is written, so a
failure leaves no partial output.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.params_file import read_params
from hubo_arm.robot import Robot
from hubo_arm.settings import with_changes
from hubo_arm.stages.identify import check_log_settings, data_specs, import_data
from identification.estimation.validation import torque_metrics
from identification.io.atomic import OutputSet
from identification.io.json_file import to_jsonable
from identification.io.provenance import check_outputs, inputs_record
from identification.logs.log_import import DEFAULT_GAP_FACTOR
from identification.logs.velocity_source import velocity_sources_text
from identification.signal.filters import DEFAULT_CUTOFF
from identification.streaming.stream import (
    MetricsAccumulator,
    ProgressClock,
    derivative_sources,
    predict_segment,
    stderr_progress,
)

DEFAULT_MOVING_SPEED = 0.05  # rad/s: a joint "moves" above this speed (about 3 deg/s)
PLOT_BUCKETS = 4000  # longer series are plotted as the extremes of this many time buckets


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


@dataclass(frozen=True)
class ValidateSettings:
    """How the validation logs are read (as in ``IdentifySettings``): ``rate`` (Hz,
    resampling; None: the median step), ``drive_gains`` (N m per A) for ``current_``
    columns, ``torque_source``, ``gap_factor``, ``stamps``, ``velocity_source``,
    ``columns`` (the logs' own column names and units);
    ``moving_speed`` (rad/s): a joint moves where its estimated speed exceeds this (the
    "moving" metrics)."""

    rate: float | None = None
    drive_gains: Any = None
    torque_source: str = "auto"
    gap_factor: float = DEFAULT_GAP_FACTOR
    moving_speed: float = DEFAULT_MOVING_SPEED
    stamps: str = "auto"
    velocity_source: str = "auto"
    columns: Any = None  # column map (identification.logs.column_map)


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


def run_validate(
    robot: Robot | str | None,
    params_path: str | os.PathLike,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike | None = None,
    plot_dir: str | os.PathLike | None = None,
    progress: Callable[[str], None] | None = None,
    settings: ValidateSettings | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Compare predicted and measured torque on ``data_path`` (one log or a list, each
    ``file`` or ``file@T0:T1``); returns (and writes to ``out_path``, if given) the
    report; PNG plots go to ``plot_dir`` (None: no plots). ``robot`` None loads the robot
    named in the parameters file. ``settings`` / ``changes``: ``ValidateSettings``."""
    say = progress or (lambda _msg: None)
    s = with_changes(ValidateSettings, settings, changes)
    check_log_settings(s)
    if not (isinstance(s.moving_speed, (int, float)) and math.isfinite(s.moving_speed)
            and s.moving_speed >= 0):
        raise HuboArmError(f"moving speed must be >= 0 rad/s, got {s.moving_speed}")
    specs = data_specs(data_path)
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
    inputs = [params_path, *[p for spec in specs for p in spec.paths]]
    try:
        check_outputs({t: None for t in targets}, inputs)
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    say(f"validate: {robot.name}, parameters of {params_path} (method "
        f"{params.method or '?'}), reading {len(specs)} data file(s)")
    cutoff = params.raw.get("cutoff") or DEFAULT_CUTOFF
    if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)):
        raise HuboArmError(f"{params_path}: 'cutoff' must be a number of Hz, got {cutoff!r}")
    try:
        logs, prepared, _ = import_data(robot, specs, s, cutoff, 1, say)
    except HuboArmError as exc:
        if "cut-off" not in str(exc) or "cutoff" not in params.raw:
            raise
        # the cut-off is the identification's, recorded in params.json: say so
        raise HuboArmError(f"{exc} (the cutoff {cutoff:g} Hz of {params_path}, used when the "
                           "parameters were identified; this data file is sampled too slowly "
                           "for it)") from exc
    say(f"validate: predicting the torques of {prepared.n_samples} "
        f"samples in {len(prepared.prepared)} segment(s)")
    callback = stderr_progress("validate", write=say) if progress is not None else None
    total = sum(logs.segments[i].n_samples for i in prepared.indices)
    offset = 0
    plotting = plot_dir is not None
    # metrics accumulate in the stream; the series are kept only to draw them
    predictions, measured_parts = [], []
    try:
        for info, index in zip(prepared.prepared, prepared.indices, strict=True):
            segment = logs.segments[index]
            clock = ProgressClock(callback, segment.n_samples, offset, total)
            predictions.append(predict_segment(
                robot.model, segment, theta, columns, cutoff=cutoff, pin_data=robot.data,
                clock=clock, keep_series=plotting, moving_speed=float(s.moving_speed)))
            offset += segment.n_samples
            if plotting:
                measured_parts.append(segment.tau[info.start:info.stop])  # decimate 1: a view
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    measured_all = _merged([p.measured for p in predictions])
    metrics = measured_all.metrics(robot.joint_names)
    n_samples = int(measured_all.n)
    first = prepared.prepared[0]
    first_sources = velocity_sources_text(
        derivative_sources(logs.segments[prepared.indices[0]], first),
        logs.summary.get("velocity_source", {}).get("joints"))
    files = []
    for index, summary in enumerate(logs.files):
        mine = [k for k, seg in enumerate(prepared.indices) if logs.segment_files[seg] == index]
        n = int(sum(prepared.prepared[k].n_samples for k in mine))
        entry: dict[str, Any] = {"file": summary["file"], "window": summary["window"], "rows": n}
        if n:
            entry["rms_error"] = _merged([predictions[k].measured for k in mine]
                                         ).rms_error().tolist()
        files.append(entry)
    report: dict[str, Any] = {
        "robot": params.robot,
        "joint_names": robot.joint_names,
        "params": str(params_path),
        "data": specs[0].text if len(specs) == 1 else [spec.text for spec in specs],
        "method": params.method or None,
        "friction_model": columns.model,
        "coulomb_speed": columns.coulomb_speed,
        "n_samples": n_samples,
        "derivatives": first.derivatives,
        "derivative_sources": first_sources,
        "cutoff": first.cutoff,
        "joints": metrics["joints"],
        "overall": metrics["overall"],
        "moving_speed": float(s.moving_speed),
        "moving": _merged([p.moving for p in predictions]).metrics(robot.joint_names,
                                                                   counted=True),
        "files": files,
        "import": {**logs.summary, "files": logs.files, "segments_dropped": prepared.dropped},
        "inputs": inputs_record(inputs),
    }
    if first.derivatives == "estimated":
        filtered = _merged([p.filtered for p in predictions if p.filtered is not None])
        report["against_filtered_torque"] = filtered.metrics(robot.joint_names)
    pngs: list[tuple[Path, bytes]] = []
    if plot_dir is not None:
        from hubo_arm.plots.identification import figure_png, torque_error_figure, torque_fit_figure

        say(f"validate: drawing {fit_path.name} and {error_path.name}")
        predicted, measured = _joined([p.predicted for p in predictions]), _joined(measured_parts)
        t_plot = []
        shift = 0.0
        for t in (p.t for p in predictions):  # segments one after the other on the time axis
            t_plot.append(t - t[0] + shift)
            shift = t_plot[-1][-1] + (t[1] - t[0] if t.shape[0] > 1 else 0.0)
        t_plot = np.concatenate(t_plot)
        rows = plot_rows(predicted - measured)
        t_drawn, measured_drawn, predicted_drawn = t_plot[rows], measured[rows], predicted[rows]
        # Rendered before any file is written: a plotting failure leaves nothing behind.
        name = ", ".join(spec.path.name for spec in specs)
        pngs.append((fit_path, figure_png(torque_fit_figure(
            t_drawn, measured_drawn, predicted_drawn, robot.joint_names,
            title=f"Measured and estimated torque ({name})"))))
        pngs.append((error_path, figure_png(torque_error_figure(
            t_drawn, predicted_drawn - measured_drawn, robot.joint_names,
            title=f"Torque error, estimated - measured ({name})",
            rms=[metrics["joints"][j]["rms_error"] for j in robot.joint_names]))))
        report["plots"] = [str(fit_path), str(error_path)]
    else:
        report["plots"] = []
    with OutputSet() as out:
        for path, payload in pngs:
            out.bytes(path, payload)
        if out_path is not None:
            out.json(out_path, to_jsonable(report))
    overall = metrics["overall"]
    moving_overall = report["moving"]["overall"]
    say(f"validate: {n_samples} samples, RMS error {overall['rms_error']:.4g} N m, "
        f"max {overall['max_error']:.4g} N m"
        + (f", moving samples {moving_overall['rms_error']:.4g} N m" if moving_overall else "")
        + (f", wrote {out_path}" if out_path else ""))
    return to_jsonable(report)
