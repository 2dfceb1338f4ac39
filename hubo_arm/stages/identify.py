"""Stage ``identify``: base parameters of the robot from one or more logs.

Reads every log (``file`` or ``file@T0:T1``, validated against the robot's joints;
jittery stamps resampled, gaps split, currents turned into torques with the drive
gains: ``identification.logs.log_import``), estimates missing velocities and
accelerations per segment, builds the observation matrix over the standard
parameters plus the friction model's columns (default ``viscous-coulomb-offset``
with a smooth sign; ``identification.regressor.friction``) and rotor inertia when asked,
drops the equations of slow samples (``min_speed``), computes the base parameters,
streams every segment into a reduced system (``identification.streaming.stream``: the
observation matrix is built, filtered and decimated in blocks and folded into per-joint
QR factors, so memory does not grow with the log beyond its raw signals), estimates
them from it, and writes ``params.json`` (see the contracts:
``robot``, ``joint_names``, ``method``, ``friction``, ``armature``,
``column_names``, ``base_indices``, ``base_parameters``, ``standard_estimate``,
``classification``, ``condition_number``, ``residual_rms``, ``n_samples``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import warn_data_limits
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from hubo_arm.stages.measure import load_truth, robot_source, truth_path
from hubo_arm.truth_file import true_vector
from identification.estimation.estimators import DEFAULT_MAX_CONDITION, METHODS, Estimate
from identification.io.atomic import OutputSet
from identification.io.json_file import to_jsonable
from identification.io.provenance import check_outputs, inputs_record
from identification.logs.column_map import parse_column_map
from identification.logs.log_import import (
    DEFAULT_GAP_FACTOR,
    STAMP_MODES,
    TORQUE_SOURCES,
    DataSpec,
    LogImport,
    import_logs,
    parse_data_spec,
    parse_drive_gains,
)
from identification.logs.segments import (
    PlannedSegments,
    motion_span_of,
    plan_segments,
    segment_mask,
    segments_velocity_noise,
)
from identification.logs.velocity_source import (
    VELOCITY_SOURCES,
    choose_velocity_source,
    velocity_sources_text,
)
from identification.regressor.base_parameters import BaseParameters, compute_base_parameters
from identification.regressor.friction import (
    COULOMB_SPEED_NOISE_FACTOR,
    MIN_SPEED_FLOOR,
    MIN_SPEED_NOISE_FACTOR,
    check_coulomb_speed,
    check_friction_model,
    check_min_speed,
    default_coulomb_speed,
    default_min_speed,
)
from identification.regressor.observation import ColumnSet
from identification.signal.filters import DEFAULT_CUTOFF, lowpass
from identification.streaming.reduced_estimators import check_conditioning, estimate, ols
from identification.streaming.reduction import ReducedSystem
from identification.streaming.stream import (
    ProgressClock,
    derivative_sources,
    kept_velocities,
    new_accumulator,
    reduce_segment,
    stderr_progress,
)

ALL_METHODS = (*METHODS, "physical")
POORLY_IDENTIFIED_PERCENT = 20.0  # base parameters with a larger relative std are listed


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def prior_vector(robot: Robot, columns: ColumnSet) -> np.ndarray:
    """Nominal (CAD) standard parameters plus zeros for friction and rotor inertia."""
    n_extra = len(columns.names(robot.nv)) - 10 * robot.nv
    return np.concatenate([robot.parameters(), np.zeros(n_extra)])


def _physical(
    system: ReducedSystem, base: BaseParameters, robot: Robot, columns: ColumnSet,
    options: dict[str, Any], blocks: list[ReducedSystem] | None = None,
) -> tuple[Estimate, np.ndarray, list[dict[str, Any]], dict[str, Any]]:
    from identification.physical.estimate import physical_estimate

    first = ols(system)
    result = physical_estimate(None, None, base, prior_vector(robot, columns), robot.nv,
                               factor=system.physical_factor(base.projection),
                               n_rows=system.rows, blocks=blocks, **options)
    theta = np.asarray(result.theta, dtype=float)
    values = np.asarray(result.base_values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = np.where(values != 0.0, 100.0 * first.base_std / np.abs(values), np.inf)
    est = Estimate(
        method="physical",
        base_values=values,
        base_std=first.base_std,
        relative_std_percent=rel,
        residual_rms=system.residual_rms(base.project(theta)),
        condition_number=first.condition_number,
        covariance=first.covariance,
        extras={"success": bool(result.success), "cost": float(result.cost),
                "uncertainty_from": "ols", **result.summary(),
                "path": [dict(step) for step in result.path]},
    )
    return est, theta, list(result.links), {"success": bool(result.success)}


def _base_entries(
    base: BaseParameters, est: Estimate, true_base: np.ndarray | None
) -> list[dict[str, Any]]:
    """The ``base_parameters`` entries of params.json."""
    expressions = base.expressions()
    return [{
        "name": name,
        "expression": expressions[i],
        "value": float(est.base_values[i]),
        "std": float(est.base_std[i]),
        "relative_std_percent": _finite_or_none(est.relative_std_percent[i]),
        "true_value": float(true_base[i]) if true_base is not None else None,
    } for i, name in enumerate(base.names)]


@dataclass
class StreamedData:
    """The streamed regression data: the reduced system of all files, that of each file
    (None when none of its segments was kept), and per kept segment the times (s) of its
    first and last kept sample and its motion span (``motion_span_of``)."""

    system: ReducedSystem
    files: list[ReducedSystem | None]
    bounds: list[tuple[float, float]]
    spans: list[tuple[float, float] | None]
    sources: dict[str, str]


def _torque_above_cutoff(tau: np.ndarray, info) -> np.ndarray:
    """``tau - lowpass(tau)`` at the kept rows (n_kept, nv), N m: one joint at a time, so
    the filter's padded copies are of one column (the same numbers as all at once)."""
    out = np.empty((len(info.indices), tau.shape[1]))
    for j in range(tau.shape[1]):
        column = tau[:, j]
        out[:, j] = (column - lowpass(column, info.rate, info.cutoff, info.order))[info.indices]
    return out


def _stream_data(
    robot: Robot, logs: LogImport, base: BaseParameters, columns: ColumnSet,
    plans: PlannedSegments, cutoff: float | None, decimate: int | None, min_speed: float,
    max_cond: float, where: str, say: Callable[[str], None], verbose: bool,
) -> StreamedData:
    """Every kept segment folded into per-file reduced systems (the equations of slow
    samples left out per joint, as ``segments.stacked_system`` zeroes them), refused when
    the base regressor is rank deficient or ill-conditioned."""
    n_samples = plans.n_samples
    say(f"identify: {n_samples} samples from {len(logs.files)} file(s), "
        f"{len(plans.prepared)} segment(s)")
    if n_samples * robot.nv < base.n_base:
        raise HuboArmError(f"{where}: {n_samples} samples left after filtering and decimation, "
                           f"too few for {base.n_base} base parameters")
    accumulators = [new_accumulator(robot.model, base, columns) for _ in logs.files]
    used = [False] * len(logs.files)
    # progress lines (samples, rate, time left) go where the stage's messages go
    callback = stderr_progress("identify", write=say) if verbose else None
    total = sum(logs.segments[i].n_samples for i in plans.indices)
    offset = 0
    bounds, spans = [], []
    try:
        for info, index in zip(plans.prepared, plans.indices, strict=True):
            segment = logs.segments[index]
            t = segment.t[info.indices]
            dq = kept_velocities(segment, info)
            residual = None
            if info.filtered and min_speed > 0:  # the torque above the cut-off (bursts)
                residual = _torque_above_cutoff(segment.tau, info)
            keep = segment_mask(t, dq, info.filtered, info.cutoff, min_speed,
                                torque_residual=residual)
            del residual
            bounds.append((float(t[0]), float(t[-1])))
            spans.append(motion_span_of(t, dq, IDLE_SPEED))
            del t, dq
            file_index = logs.segment_files[index]
            clock = ProgressClock(callback, segment.n_samples, offset, total)
            reduce_segment(robot.model, segment, base, columns, accumulators[file_index],
                           cutoff=cutoff, decimate=decimate, keep=keep, pin_data=robot.data,
                           clock=clock)
            used[file_index] = True
            offset += segment.n_samples
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    files = [a.system() if u else None for a, u in zip(accumulators, used, strict=True)]
    kept = [f for f in files if f is not None]
    system = kept[0]
    for other in kept[1:]:
        system = system.combine(other)
    try:
        check_conditioning(system, max_cond)
    except ValueError as exc:
        hint = "" if "rank deficient" in str(exc) else ", or accept it with a larger max_cond"
        slow = "" if min_speed <= 0 else f" (or a lower min_speed than {min_speed:.3g} rad/s)"
        raise HuboArmError(f"{where}: {exc}; use a richer excitation trajectory{slow}{hint}") \
            from exc
    first = logs.segments[plans.indices[0]]
    sources = velocity_sources_text(derivative_sources(first, plans.prepared[0]),
                                    logs.summary.get("velocity_source", {}).get("joints"))
    return StreamedData(system, files, bounds, spans, sources)


def _joint_rms(system: ReducedSystem, values: np.ndarray) -> list[float | None]:
    """Per joint: RMS of the residual over the equations kept (N m), None if none."""
    energy = system.joint_residual_energy(values)
    count = system.joint_equations()
    return [float(np.sqrt(energy[j] / count[j])) if count[j] else None
            for j in range(system.n_joints)]


def _file_residuals(logs: LogImport, plans: PlannedSegments, data: StreamedData,
                    values: np.ndarray, n_joints: int) -> list[dict[str, Any]]:
    """Per file: samples used, equations kept per joint and the residual RMS per joint
    (``values``: the base parameters whose residual is taken)."""
    out = []
    for index, summary in enumerate(logs.files):
        mine = [k for k, seg in enumerate(plans.indices) if logs.segment_files[seg] == index]
        samples = int(sum(plans.prepared[k].n_samples for k in mine))
        system = data.files[index]
        if system is not None:
            count, rms = system.joint_equations(), _joint_rms(system, values)
        else:
            count, rms = np.zeros(n_joints, int), [None] * n_joints
        out.append({"file": summary["file"], "window": summary["window"], "rows": samples,
                    "equations_kept": [int(c) for c in count], "residual_rms": rms,
                    **idle_parts(data, mine)})
    return out


IDLE_SPEED = 0.01  # rad/s: below this on every joint the robot is taken to rest
IDLE_HINT = 1.0  # s: idle parts longer than this are pointed out


def idle_parts(data: StreamedData, mine: list[int]) -> dict[str, Any]:
    """Rest at the start and end of a file's kept samples (s), and the motion's span."""
    spans = [data.spans[k] for k in mine]
    spans = [s for s in spans if s is not None]
    if not mine:
        return {}
    t_first = data.bounds[mine[0]][0]
    t_last = data.bounds[mine[-1]][1]
    if not spans:
        return {"motion": None, "idle_start_s": float(t_last - t_first), "idle_end_s": 0.0}
    start, end = spans[0][0], spans[-1][1]
    return {"motion": [start, end], "idle_start_s": float(start - t_first),
            "idle_end_s": float(t_last - end)}


DEFAULT_FRICTION_MODEL = "viscous-coulomb-offset"


@dataclass(frozen=True)
class IdentifySettings:
    """The identification stage's options.

    ``method``: ols, wls, ridge (option ``epsilon``), svd (option ``rtol``) or physical
    (options passed to ``identification.physical.estimate.physical_estimate``), with
    ``method_options``. ``friction_model``: none, viscous, coulomb, viscous-coulomb or
    viscous-coulomb-offset (None: the default ``viscous-coulomb-offset``, or
    ``viscous-coulomb`` when the older ``friction`` is True); ``armature`` adds rotor
    inertia. ``coulomb_speed`` (rad/s): the v_s of ``tanh(dq / v_s)``, 0 the hard sign,
    None 3 x the velocity noise measured in the data. ``min_speed`` (rad/s): equations of
    a joint slower than this (and one cut-off period around) are dropped; None: 5 x the
    velocity noise, at least 0.01, with a Coulomb term (else 0); 0: none. ``rate`` (Hz):
    resampling rate (None: the median step). ``drive_gains`` (N m per A; list,
    "G1,...,Gn" or a JSON file path) turn ``current_`` columns into torques;
    ``torque_source``: auto (tau_ when present), tau or current. ``gap_factor``: a step
    longer than that many median steps splits a file. ``stamps``: auto, measured or
    clock (see ``identification.logs.log_import``). ``velocity_source``: auto (per joint, the
    measured dq_ or the positions, whichever leaves less noise), measured or positions
    (``identification.logs.velocity_source``). ``columns``: the logs' own column names and
    units (inline ``q_{joint}=their_q_{index}*factor,...``, a dict or a JSON file;
    ``identification.logs.column_map``). ``cutoff`` (Hz) and ``decimate``
    apply when derivatives are estimated.
    ``seed`` drives the random states of the base parameter computation. Data whose base
    regressor is rank deficient or has a condition number above ``max_cond`` are refused
    (every method; ``inf`` refuses only rank deficiency).
    """

    method: str = "ridge"  # the paper's estimator (eq. 26), as in the pipeline
    friction: bool = False
    armature: bool = False
    cutoff: float = DEFAULT_CUTOFF
    seed: int = 0
    decimate: int | None = None
    max_cond: float = DEFAULT_MAX_CONDITION
    method_options: dict[str, Any] = field(default_factory=dict)
    friction_model: str | None = None
    coulomb_speed: float | None = None  # rad/s
    min_speed: float | None = None  # rad/s
    rate: float | None = None  # Hz
    drive_gains: Any = None  # N m per A
    torque_source: str = "auto"
    gap_factor: float = DEFAULT_GAP_FACTOR
    stamps: str = "auto"
    velocity_source: str = "auto"
    columns: Any = None  # column map: the log's own names and units (logs.column_map)

    def resolved_friction_model(self) -> str:
        """The friction model used: the given one, else the default (see the class)."""
        if self.friction_model is not None:
            return self.friction_model
        return "viscous-coulomb" if self.friction else DEFAULT_FRICTION_MODEL


def check_log_settings(s: Any) -> None:
    """One-line HuboArmError for a bad friction or log option (before any work)."""
    try:
        if getattr(s, "friction_model", None) is not None:
            check_friction_model(s.friction_model)
        if getattr(s, "coulomb_speed", None) is not None:
            check_coulomb_speed(s.coulomb_speed)
        if getattr(s, "min_speed", None) is not None:
            check_min_speed(s.min_speed)
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    if s.rate is not None and not (isinstance(s.rate, (int, float)) and math.isfinite(s.rate)
                                   and s.rate > 0):
        raise HuboArmError(f"resampling rate must be a positive number of Hz, got {s.rate}")
    if getattr(s, "stamps", "auto") not in STAMP_MODES:
        raise HuboArmError(f"unknown time-stamp mode '{s.stamps}' (choose from "
                           f"{', '.join(STAMP_MODES)})")
    if getattr(s, "velocity_source", "auto") not in VELOCITY_SOURCES:
        raise HuboArmError(f"unknown velocity source '{s.velocity_source}' (choose from "
                           f"{', '.join(VELOCITY_SOURCES)})")
    try:
        parse_column_map(getattr(s, "columns", None))
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    if s.torque_source not in TORQUE_SOURCES:
        raise HuboArmError(f"unknown torque source '{s.torque_source}' "
                           f"(choose from {', '.join(TORQUE_SOURCES)})")
    if not (isinstance(s.gap_factor, (int, float)) and math.isfinite(s.gap_factor)
            and s.gap_factor > 1):
        raise HuboArmError(f"gap factor must be a number of median steps > 1, got {s.gap_factor}")


def data_specs(data_path: Any) -> list[DataSpec]:
    """One or more ``file`` / ``file@T0:T1`` as DataSpecs (HuboArmError on a bad window)."""
    paths = [data_path] if isinstance(data_path, (str, os.PathLike, DataSpec)) else list(data_path)
    if not paths:
        raise HuboArmError("no data file given")
    try:
        return [parse_data_spec(p) for p in paths]
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc


def import_data(robot: Robot, specs: list[DataSpec], s: Any, cutoff: float | None,
                decimate: int | None, say: Callable[[str], None] | None = None,
                ) -> tuple[LogImport, PlannedSegments, np.ndarray]:
    """Read, resample and plan every log: the import, the planned segments
    (``segments.plan_segments``; nothing filtered yet) and the per-joint velocity noise
    (rad/s). With measured velocities, each joint's velocity source (the measured dq_ or
    the positions, ``velocity_source.choose_velocity_source``) is chosen first and stated
    in the import summary (``velocity_source``)."""
    try:
        gains = parse_drive_gains(s.drive_gains, robot.joint_names)
        options = dict(drive_gains=gains, torque_source=s.torque_source,
                       gap_factor=s.gap_factor, stamps=getattr(s, "stamps", "auto"),
                       column_map=parse_column_map(getattr(s, "columns", None)))
        logs = import_logs(specs, robot.joint_names, rate=s.rate, **options)
        logs.segments, choice = choose_velocity_source(
            logs.segments, cutoff, getattr(s, "velocity_source", "auto"))
        if choice is not None:
            logs.summary["velocity_source"] = {**choice.to_dict(), "text": choice.describe()}
            if say is not None:
                say(f"{choice.describe()} (velocity noise {choice.noise_measured[0].max():.3g} "
                    f"rad/s from dq_, {choice.noise_positions[0].max():.3g} rad/s from the "
                    "positions, largest joint)")
        plans = plan_segments(logs.segments, cutoff=cutoff, decimate=decimate)
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    for segment in logs.segments:  # wrong units (degrees, N mm) show as data beyond limits
        if segment.locate is None:  # resampled: the file's lines are gone, its times are not
            segment.locate = lambda row, t=segment.t: f"t = {t[row]:.6g} s"
        warn_data_limits(robot, segment)
    return logs, plans, segments_velocity_noise(logs.segments, plans)


def run_identify(
    robot: Robot | str,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike,
    settings: IdentifySettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Identify the base parameters from ``data_path`` (one log or a list; each
    ``file`` or ``file@T0:T1``) and write ``out_path`` (params.json).

    ``settings`` (default ``IdentifySettings()``) with ``changes`` to its fields applied;
    a change that is not a field (``epsilon``, ``rtol``, ``prior_weight``, ...) is a method
    option. ``warn`` gets warnings (default: printed on stderr), e.g. when svd drops
    singular values.
    """
    say = progress or (lambda _msg: None)
    fields = {f.name for f in dataclasses.fields(IdentifySettings)}
    options = {k: changes.pop(k) for k in list(changes) if k not in fields}
    s = with_changes(IdentifySettings, settings, changes)
    method, armature, cutoff = s.method, s.armature, s.cutoff
    seed, decimate, max_cond = s.seed, s.decimate, s.max_cond
    method_options = {**s.method_options, **options}
    warn = warn or (lambda msg: print(f"hubo-arm: warning: {msg}", file=sys.stderr, flush=True))
    if method not in ALL_METHODS:
        raise HuboArmError(f"unknown method '{method}' (known: {', '.join(ALL_METHODS)})")
    if not (isinstance(max_cond, (int, float)) and max_cond >= 1):
        raise HuboArmError(f"maximum condition number (max_cond) must be >= 1, got {max_cond}")
    check_log_settings(s)
    friction_model = s.resolved_friction_model()
    specs = data_specs(data_path)
    try:
        check_outputs({out_path: (".json",)},
                      [spec.path for spec in specs] + [truth_path(spec.path) for spec in specs])
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    robot = resolve_robot(robot)
    started = time.perf_counter()
    logs, plans, velocity_noise = import_data(robot, specs, s, cutoff, decimate, say)
    where = specs[0].text if len(specs) == 1 else f"{len(specs)} data files"
    coulomb_speed = (default_coulomb_speed(velocity_noise) if s.coulomb_speed is None
                     else float(s.coulomb_speed))
    has_coulomb = ColumnSet(friction_model=friction_model).coulomb
    if s.min_speed is not None:
        min_speed = float(s.min_speed)
    else:  # slow samples are dropped for the Coulomb term's sake (stiction, breakaway)
        min_speed = default_min_speed(velocity_noise) if has_coulomb else 0.0
    columns = ColumnSet(armature=bool(armature), friction_model=friction_model,
                        coulomb_speed=coulomb_speed if has_coulomb else 0.0)
    names = columns.names(robot.nv)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=seed)
    say(f"identify: {len(names)} parameters, {base.n_base} base parameters, friction "
        f"{friction_model}" + (f" (Coulomb speed {columns.coulomb_speed:.3g} rad/s)"
                               if columns.coulomb else ""))
    streamed = _stream_data(robot, logs, base, columns, plans, cutoff, decimate, min_speed,
                            max_cond, where, say, verbose=progress is not None)
    system = streamed.system
    links: list[dict[str, Any]] | None = None
    try:
        if method == "physical":
            runs = [f for f in streamed.files if f is not None]  # held-out blocks: the runs
            est, theta, links, _ = _physical(system, base, robot, columns, method_options,
                                             blocks=runs if len(runs) > 1 else None)
        else:
            est = estimate(method, system, **method_options)
            theta = base.standard_from_base(est.base_values)
    except ValueError as exc:
        raise HuboArmError(f"{where}: {exc}") from exc
    inflation = plans.prepared[0].variance_inflation
    n_kept, n_rows = int(system.joint_equations().sum()), int(system.rows)
    if n_kept < n_rows and n_kept > base.n_base:  # zeroed rows counted as equations
        inflation *= (n_rows - base.n_base) / (n_kept - base.n_base)
    if inflation > 1.0:
        est = est.with_variance_scaled(inflation)
    if est.extras.get("dropped"):
        warn(f"svd kept {est.extras['rank']} of {base.n_base} singular values (rtol "
             f"{est.extras['rtol']:.3g}): {est.extras['dropped']} directions of the base "
             "parameters are not identified (the minimum-norm estimate has no component along "
             f"them); truncated condition number {est.extras['truncated_condition_number']:.4g}")
    values = base.project(theta)  # W theta = W_base values
    files = _file_residuals(logs, plans, streamed, values, robot.nv)
    residual_rms = _joint_rms(system, values)
    elapsed = time.perf_counter() - started
    for f in files:
        if f.get("idle_start_s", 0) > IDLE_HINT or f.get("idle_end_s", 0) > IDLE_HINT:
            motion = f.get("motion")
            window = ("" if motion is None else
                      f" (e.g. {f['file']}@{motion[0]:.4g}:{motion[1]:.4g})")
            say(f"identify: {f['file']} rests {f['idle_start_s']:.3g} s at the start and "
                f"{f['idle_end_s']:.3g} s at the end; a time window can cut them{window}")

    single = len(specs) == 1 and specs[0].t_start is None and specs[0].t_end is None
    try:
        simulated = load_truth(specs[0].path) if single else None
    except (ValueError, OSError):
        simulated = None  # true_vector below names a malformed sidecar
    if isinstance(simulated, dict) and simulated.get("armature_enabled") and not armature:
        warn(f"{specs[0].path}: the simulated robot has rotor inertia (its truth sidecar says "
             "so) and the model has none: add the armature option (the pipeline does)")
    true_full = (true_vector(specs[0].path, robot, columns, warn, load_truth,
                             truth_path(specs[0].path)) if single else None)
    true_base = base.project(true_full) if true_full is not None else None
    entries = _base_entries(base, est, true_base)
    poorly = [e["name"] for e in entries if e["relative_std_percent"] is None
              or e["relative_std_percent"] > POORLY_IDENTIFIED_PERCENT]
    options = to_jsonable(est.extras)
    first = plans.prepared[0]
    params: dict[str, Any] = {
        "robot": robot_source(robot),
        "joint_names": robot.joint_names,
        "method": method,
        "friction": columns.viscous or columns.coulomb or columns.offset,
        "friction_model": friction_model,
        "coulomb_speed": float(columns.coulomb_speed),
        "coulomb_speed_source": ("given" if s.coulomb_speed is not None else
                                 f"{COULOMB_SPEED_NOISE_FACTOR:g} x the velocity noise"),
        "min_speed": float(min_speed),
        "min_speed_source": ("given" if s.min_speed is not None else
                             f"{MIN_SPEED_NOISE_FACTOR:g} x the velocity noise, at least "
                             f"{MIN_SPEED_FLOOR:g} rad/s" if has_coulomb else
                             "none without a Coulomb term"),
        "velocity_noise": [float(v) for v in velocity_noise],
        "equations_kept_fraction": float(n_kept / n_rows),
        "armature": bool(armature),
        "column_names": names,
        "base_indices": [int(i) for i in base.base_indices],
        "base_parameters": entries,
        "poorly_identified": poorly,
        "standard_estimate": [float(v) for v in theta],
        "classification": base.classification(),
        "condition_number": _finite_or_none(est.condition_number),
        "max_condition_number": _finite_or_none(max_cond),
        "residual_rms": residual_rms,
        "n_samples": int(plans.n_samples),
        "data": specs[0].text if len(specs) == 1 else [spec.text for spec in specs],
        "files": files,
        "derivatives": first.derivatives,
        "derivative_sources": streamed.sources,
        "cutoff": first.cutoff,
        "decimate": int(first.decimate),
        "import": {**logs.summary, "files": logs.files, "segments_dropped": plans.dropped},
        "estimator": options,
        "seed": int(seed),
        "inputs": inputs_record([spec.path for spec in specs]),
    }
    if links is not None:
        params["links"] = to_jsonable(links)
    if true_base is not None:
        error = est.base_values - true_base
        params["true_base_error_max"] = float(np.max(np.abs(error)))
    with OutputSet() as out:
        out.json(out_path, params)
    say(f"identify: {method}, condition number {est.condition_number:.4g}, wrote {out_path}")
    summary = {
        "params": str(out_path),
        "method": method,
        "friction_model": friction_model,
        "coulomb_speed": float(columns.coulomb_speed),
        "min_speed": float(min_speed),
        "n_base": base.n_base,
        "n_samples": int(plans.n_samples),
        "files": [{"file": f["file"], "rows": f["rows"]} for f in files],
        "condition_number": params["condition_number"],
        "residual_rms": params["residual_rms"],
        "poorly_identified": poorly,
        "seconds": elapsed,
        **({k: options[k] for k in ("rank", "dropped", "truncated_condition_number")}
           if method == "svd" else {}),
        **({k: options[k] for k in ("prior_weight", "prior_weight_automatic", "fit_excess")}
           if method == "physical" else {}),
        **({"true_base_error_max": params["true_base_error_max"]} if true_base is not None else {}),
    }
    return summary
