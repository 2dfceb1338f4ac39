"""Stage ``identify``: base parameters of the robot from one or more logs.

The steps of ``run_identify``: read the logs (``log_reading.read_logs``: validated against
the robot's joints; jittery stamps resampled, gaps split, currents turned into torques with
the drive gains, the segments planned), choose the regression model (the friction model's
columns, default ``viscous-coulomb-offset`` with a smooth sign,
``identification.regressor.friction``, the rotor inertia, the base parameters, the speed
below which a joint's equations are dropped), stream every segment into a reduced system
(``identification.streaming.stream``: the observation matrix is built, filtered and
decimated in blocks and folded into per-joint QR factors, so memory does not grow with the
log beyond its raw signals), estimate the parameters from it, and write ``params.json``
from the ``IdentifyResult`` (docs/reference/file-formats.md).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from hubo_arm.results.identify import BaseParameter, IdentifyResult, SettingsSelection
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import baseline, check_choice, is_number, setting_names, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.log_reading import (
    LogSettings,
    ReadLogs,
    data_specs,
    data_text,
    import_for_identify,
)
from hubo_arm.stages.measure import load_truth, robot_source, truth_path
from hubo_arm.stages.settings_choice import choose_settings
from hubo_arm.truth_file import true_vector
from identification.errors import DataError, InputError
from identification.estimation.estimators import (
    DEFAULT_MAX_CONDITION,
    Estimate,
    method_options,
    poorly_identified,
)
from identification.estimation.state_range import StateRange
from identification.io.atomic import OutputSet
from identification.io.provenance import check_outputs, inputs_record
from identification.logs.log_import import DataSpec, window_text
from identification.logs.masks import MASK_LEVELS, MaskCounts, counted_mask
from identification.logs.segments import (
    motion_span_of,
    native_rates,
    torque_above_cutoff,
    variance_inflation,
)
from identification.physical.blocks import DEFAULT_BLOCKS, BlockedAccumulator
from identification.physical.plausibility import plausibility_report
from identification.regressor.base_parameters import BaseParameters, compute_base_parameters
from identification.regressor.friction import (
    COULOMB_SPEED_NOISE_FACTOR,
    FRICTION_MODELS,
    MIN_SPEED_FLOOR,
    MIN_SPEED_NOISE_FACTOR,
    check_coulomb_speed,
    check_min_speed,
    default_coulomb_speed,
    default_min_speed,
)
from identification.regressor.joint_inertia import check_joint_inertia, spread_poses
from identification.regressor.observation import ColumnSet
from identification.signal.filters import DEFAULT_CUTOFF
from identification.streaming.reduced_estimators import (
    check_conditioning,
    estimate,
    ols,
    scaled_condition,
)
from identification.streaming.reduction import QRAccumulator, ReducedSystem
from identification.streaming.stream import (
    ProgressClock,
    new_accumulator,
    reduce_segment,
    row_velocities,
    stderr_progress,
)

Method = Literal["ols", "wls", "ridge", "svd", "physical"]
FrictionModel = Literal["none", "viscous", "coulomb", "viscous-coulomb", "viscous-coulomb-offset"]
ALL_METHODS = get_args(Method)
PHYSICAL_OPTIONS = ("prior_weight", "tol", "max_iterations")  # physical_estimate's
DEFAULT_FRICTION_MODEL = "viscous-coulomb-offset"
IDLE_SPEED = 0.01  # rad/s: below this on every joint the robot is taken to rest
IDLE_HINT = 1.0  # s: idle parts longer than this are pointed out
WINDOW_CHUNKS = 10  # stream blocks per held-out time window (physical, one run)

assert get_args(FrictionModel) == FRICTION_MODELS  # one list of friction models


def check_method_options(method: str, options: dict[str, Any]) -> None:
    """InputError for an option that does not apply to ``method`` (None: not given)."""
    if method != "physical":
        method_options(method, options)
        return
    extra = sorted(k for k, v in options.items() if v is not None and k not in PHYSICAL_OPTIONS)
    if extra:
        raise InputError(f"option '{extra[0]}' does not apply to method 'physical'",
                         value=extra[0])


@dataclass(frozen=True)
class IdentifySettings:
    """The identification stage's options, checked when made.

    ``method``: ols, wls, ridge (option ``epsilon``), svd (option ``rtol``) or physical
    (options ``prior_weight``, ``tol``, ``max_iterations`` of
    ``identification.physical.estimate.physical_estimate``), with ``method_options``.
    ``friction_model``: none, viscous, coulomb, viscous-coulomb or viscous-coulomb-offset
    (None: chosen by cross-validation among them, ``settings_choice``; ``viscous-coulomb``
    when the older ``friction`` is True); ``armature`` adds rotor inertia.
    ``coulomb_speed`` (rad/s): the v_s of ``tanh(dq / v_s)``, 0 the hard sign, None
    cross-validated (3 x the velocity noise measured in the data where cross-validation
    cannot run). ``min_speed`` (rad/s): equations of a joint slower than this (and one cut-off
    period around) are dropped; None: 5 x the velocity noise, at least 0.01, with a
    Coulomb term (else 0); 0: none. ``cutoff`` (Hz; None: cross-validated) and
    ``decimate`` apply when derivatives are estimated. ``seed`` drives the random states
    of the base parameter
    computation. Data whose base regressor is rank deficient or has a condition number
    above ``max_cond`` are refused (every method; ``inf`` refuses only rank deficiency).
    ``log``: how the logs are read (``LogSettings``). The defaults are the pipeline's (a
    real arm has friction and rotor inertia); ``ideal()`` is the paper's setting.
    """

    method: Method = "ridge"  # the paper's estimator (eq. 26), as in the pipeline
    friction: bool = False
    armature: bool = True
    cutoff: float | None = None  # Hz; None: cross-validated (settings_choice)
    seed: int = 0
    decimate: int | None = None
    max_cond: float = DEFAULT_MAX_CONDITION
    method_options: dict[str, Any] = field(default_factory=dict)
    friction_model: FrictionModel | None = None
    coulomb_speed: float | None = None  # rad/s
    min_speed: float | None = None  # rad/s
    log: LogSettings = field(default_factory=LogSettings)

    def __post_init__(self) -> None:
        check_choice("method", self.method, Method)
        check_method_options(self.method, self.method_options)
        if not (isinstance(self.max_cond, (int, float)) and self.max_cond >= 1):
            raise InputError(f"maximum condition number (max_cond) must be >= 1, got "
                             f"{self.max_cond}", value=self.max_cond)
        if self.friction_model is not None:
            check_choice("friction model", self.friction_model, FrictionModel)
            if self.friction and self.friction_model != "viscous-coulomb":
                raise InputError(f"friction (viscous-coulomb) contradicts friction model "
                                 f"'{self.friction_model}'", value=self.friction_model)
        if self.coulomb_speed is not None:
            check_coulomb_speed(self.coulomb_speed)
        if self.min_speed is not None:
            check_min_speed(self.min_speed)
        if self.cutoff is not None and not (is_number(self.cutoff) and self.cutoff > 0):
            raise InputError(f"cut-off must be a positive number of Hz, got {self.cutoff}",
                             value=self.cutoff)

    @classmethod
    def ideal(cls, **changes: Any) -> IdentifySettings:
        """The paper's setting: rigid bodies only (no friction, no rotor inertia), its fixed
        5 Hz filter (nothing cross-validated)."""
        return cls(**{"friction_model": "none", "armature": False, "cutoff": DEFAULT_CUTOFF,
                      **changes})

    def resolved_friction_model(self) -> str:
        """The friction model used: the given one, else the default (see the class)."""
        if self.friction_model is not None:
            return self.friction_model
        return "viscous-coulomb" if self.friction else DEFAULT_FRICTION_MODEL


def identify_settings(settings: IdentifySettings | None, changes: dict[str, Any],
                      ideal: bool = False) -> IdentifySettings:
    """``settings`` (or ``IdentifySettings.ideal()``) with ``changes``; a change that is not
    a setting (``epsilon``, ``rtol``, ``prior_weight``, ...) is a method option."""
    settings = baseline(IdentifySettings, settings, ideal)
    names = setting_names(settings or IdentifySettings())
    options = {k: v for k, v in changes.items() if k not in names}
    s = with_changes(IdentifySettings, settings,
                     {k: v for k, v in changes.items() if k in names})
    if options:
        s = with_changes(IdentifySettings, s,
                         {"method_options": {**s.method_options, **options}})
    return s


def prior_vector(robot: Robot, columns: ColumnSet) -> np.ndarray:
    """Nominal (CAD) standard parameters plus zeros for friction and rotor inertia."""
    n_extra = len(columns.names(robot.nv)) - 10 * robot.nv
    return np.concatenate([robot.parameters(), np.zeros(n_extra)])


# ----------------------------------------------------------------------------- the model


@dataclass(frozen=True)
class RegressionModel:
    """The columns fitted (rigid bodies, friction, rotor inertia), their base parameters,
    and the speed (rad/s) below which a joint's equations are dropped, with the sources of
    the Coulomb and minimum speeds."""

    columns: ColumnSet
    base: BaseParameters
    min_speed: float
    coulomb_speed_source: str
    min_speed_source: str


def regression_model(robot: Robot, s: IdentifySettings, velocity_noise: np.ndarray,
                     say: Callable[[str], None], coulomb_source: str | None = None
                     ) -> RegressionModel:
    """The columns of the settings' friction model and rotor inertia, the Coulomb and
    minimum speeds (given, or from the velocity noise measured in the data) and the base
    parameters over the robot's position range; ``coulomb_source``: where a Coulomb speed
    in ``s`` came from (None: given)."""
    friction_model = s.resolved_friction_model()
    has_coulomb = ColumnSet(friction_model=friction_model).coulomb
    coulomb_speed = (default_coulomb_speed(velocity_noise) if s.coulomb_speed is None
                     else float(s.coulomb_speed))
    if s.min_speed is not None:
        min_speed = float(s.min_speed)
    else:  # slow samples are dropped for the Coulomb term's sake (stiction, breakaway)
        min_speed = default_min_speed(velocity_noise) if has_coulomb else 0.0
    columns = ColumnSet(armature=bool(s.armature), friction_model=friction_model,
                        coulomb_speed=coulomb_speed if has_coulomb else 0.0)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns,
                                   seed=s.seed)
    say(f"identify: {len(columns.names(robot.nv))} parameters, {base.n_base} base parameters, "
        f"friction {friction_model}" + (f" (Coulomb speed {columns.coulomb_speed:.3g} rad/s)"
                                        if columns.coulomb else ""))
    coulomb_source = coulomb_source or (
        "given" if s.coulomb_speed is not None else
        f"{COULOMB_SPEED_NOISE_FACTOR:g} x the velocity noise")
    min_source = ("given" if s.min_speed is not None else
                  f"{MIN_SPEED_NOISE_FACTOR:g} x the velocity noise, at least "
                  f"{MIN_SPEED_FLOOR:g} rad/s" if has_coulomb else "none without a Coulomb term")
    return RegressionModel(columns, base, min_speed, coulomb_source, min_source)


# ----------------------------------------------------------------------------- streaming


@dataclass
class StreamedData:
    """The streamed regression data: the reduced system of all files, that of each file
    (None when none of its segments was kept), per kept segment the times (s) of its
    first and last kept sample and its motion span (``motion_span_of``), and for the
    physical estimate of one run its time windows."""

    system: ReducedSystem
    files: list[ReducedSystem | None]
    bounds: list[tuple[float, float]]
    spans: list[tuple[float, float] | None]
    windows: list[ReducedSystem] | None = None  # time windows of a single run (physical)
    masks: MaskCounts = field(default_factory=MaskCounts)  # what each friction mask dropped
    state_range: StateRange | None = None  # the positions and velocities fitted

    def heldout_blocks(self) -> tuple[list[ReducedSystem] | None, str]:
        """The held-out blocks of the physical estimate and what they are: the runs when
        there are several, else the time windows of the one run (None: neither)."""
        runs = [f for f in self.files if f is not None]
        if len(runs) > 1:
            return runs, f"{len(runs)} runs"
        if self.windows is not None and len(self.windows) > 1:
            return self.windows, f"{len(self.windows)} time windows of one run"
        if self.windows is not None:  # the filter emits the rows of a short run at once
            return None, "none (the run is too short to be cut into time windows)"
        return None, "none"


def _reduce_segments(robot: Robot, logs: ReadLogs, model: RegressionModel, s: IdentifySettings,
                     say: Callable[[str], None], verbose: bool,
                     level: str = MASK_LEVELS[0]) -> StreamedData:
    """Every kept segment folded into its file's reduced system, the equations of slow
    samples left out per joint (as ``segments.stacked_system`` zeroes them; ``level``: the
    masks applied, ``identification.logs.masks``)."""
    imported, plans = logs.imported, logs.plans
    accumulators = file_accumulators(robot, logs, model, blocked=s.method == "physical")
    used = [False] * len(imported.files)
    # progress lines (samples, rate, time left) go where the stage's messages go
    callback = stderr_progress("identify", write=say) if verbose else None
    total = sum(imported.segments[i].n_samples for i in plans.indices)
    offset = 0
    bounds, spans, masks = [], [], MaskCounts(level=level)
    covered = StateRange.empty(robot.nv)
    for info, index in zip(plans.prepared, plans.indices, strict=True):
        segment = imported.segments[index]
        t = segment.t[info.indices]
        every_dq = row_velocities(segment, info)
        dq = every_dq[info.indices]
        residual = None
        if info.filtered and model.min_speed > 0:  # the torque above the cut-off (bursts)
            residual = torque_above_cutoff(segment.tau, info)
        keep, counts = counted_mask(t, dq, info.filtered, info.cutoff, model.min_speed,
                                    residual, level)
        masks.add(counts)
        del residual
        bounds.append((float(t[0]), float(t[-1])))
        spans.append(motion_span_of(t, dq, IDLE_SPEED))
        covered.update(segment.q, every_dq)  # every row's (the edges: a filter's cut)
        del t, dq, every_dq
        file_index = imported.segment_files[index]
        clock = ProgressClock(callback, segment.n_samples, offset, total)
        accumulator = accumulators[file_index]
        reduce_segment(robot.model, segment, model.base, model.columns, accumulator,
                       cutoff=s.cutoff, decimate=s.decimate, keep=keep, pin_data=robot.data,
                       clock=clock, block=stream_block(accumulator, info.decimate))
        used[file_index] = True
        offset += segment.n_samples
    files = [a.system() if u else None for a, u in zip(accumulators, used, strict=True)]
    kept = [f for f in files if f is not None]
    system = kept[0]
    for other in kept[1:]:
        system = system.combine(other)
    runs = [a for a, u in zip(accumulators, used, strict=True) if u]
    windows = (runs[0].block_systems() if len(runs) == 1 and isinstance(runs[0],
                                                                         BlockedAccumulator)
               else None)
    return StreamedData(system, files, bounds, spans, windows, masks, covered)


def file_accumulators(robot: Robot, logs: ReadLogs, model: RegressionModel, blocked: bool
                      ) -> list[QRAccumulator | BlockedAccumulator]:
    """One accumulator per file; ``blocked`` (the physical estimate, one run): each keeps
    ``DEFAULT_BLOCKS`` contiguous time windows of its samples apart, the held-out blocks
    of a log of one run (``identification.physical.blocks``)."""
    out: list[QRAccumulator | BlockedAccumulator] = []
    for index in range(len(logs.imported.files)):
        accumulator = new_accumulator(robot.model, model.base, model.columns)
        samples = sum(logs.plans.prepared[k].n_samples for k in logs.file_segments(index))
        if blocked and samples >= DEFAULT_BLOCKS:
            accumulator = BlockedAccumulator(accumulator, math.ceil(samples / DEFAULT_BLOCKS))
        out.append(accumulator)
    return out


def stream_block(accumulator: QRAccumulator | BlockedAccumulator, decimate: int) -> int | None:
    """The stream's block (raw samples) for ``accumulator``: a tenth of a time window, so
    that a window holds whole blocks of nearly equal count (None: the stream's own)."""
    if not isinstance(accumulator, BlockedAccumulator):
        return None
    return max(1, accumulator.block_samples * decimate // WINDOW_CHUNKS)


def stream_data(robot: Robot, logs: ReadLogs, model: RegressionModel, s: IdentifySettings,
                where: str, say: Callable[[str], None], verbose: bool,
                warn: Callable[[str], None] | None = None) -> StreamedData:
    """The reduced system of every kept segment; DataError when too few samples are left or
    the base regressor is rank deficient or ill-conditioned (naming the data files). When
    the friction masks make it ill-conditioned, the masks are relaxed (``logs.masks``) and
    ``warn`` says so."""
    n_samples, n_base = logs.plans.n_samples, model.base.n_base
    say(f"identify: {n_samples} samples from {len(logs.imported.files)} file(s), "
        f"{len(logs.plans.prepared)} segment(s)")
    if n_samples * robot.nv < n_base:
        raise DataError(f"{where}: {n_samples} samples left after filtering and decimation, "
                        f"too few for {n_base} base parameters", file=where)
    first: DataError | None = None
    tried: list[tuple[str, MaskCounts, DataError]] = []  # per mask level: its failure
    for level in MASK_LEVELS:  # the masks never make a well-excited log ill-conditioned
        streamed = _reduce_segments(robot, logs, model, s, say, verbose, level)
        say(f"identify: friction masks ({level}) dropped {streamed.masks.describe()}")
        try:
            cond = check_conditioning(streamed.system, s.max_cond, model.base.names)
        except DataError as exc:
            first = first or exc
            tried.append((level, streamed.masks, exc))
            if streamed.masks.total_dropped == 0:
                break  # ill-conditioned with every equation: the log's own
            continue
        if first is not None:
            (warn or _stderr_warning)(f"{where}: with the friction masks the base regressor is "
                            f"ill-conditioned ({first}); kept more equations (masks: {level}), "
                            f"condition number {cond:.3g}")
        if cond > s.max_cond:
            scaled, weakest = scaled_condition(streamed.system, model.base.names)
            (warn or _stderr_warning)(
                f"{where}: condition number {cond:.3g} is above the limit {s.max_cond:.3g}; "
                f"accepted because with every column scaled to unit norm it is {scaled:.3g} "
                "(the rest comes from the parameters' units); least excited: "
                f"{weakest}; check relative_std_percent, or use a richer excitation")
        return streamed
    raise conditioning_failure(where, tried, s.cutoff) from first


def conditioning_failure(where: str, tried: list[tuple[str, MaskCounts, DataError]],
                         cutoff: float | None) -> DataError:
    """The error when every friction-mask level tried (``(level, counts, error)``,
    strictest first) leaves the base regressor rank deficient or ill-conditioned: the
    headline is the best level's (lowest condition number: what the log itself allows),
    and when a stricter level did worse, what its masks removed (the widening drops the
    samples within 1 / cut-off of a slow one: a fast motion's reversals are that close)."""

    def cond(exc: DataError) -> float:
        return float(exc.value) if isinstance(exc.value, (int, float)) else math.inf

    # on a tie the level that kept the most equations: the log's own, not the masks'
    best_level, best_counts, best = min(tried, key=lambda x: (cond(x[2]), x[1].total_dropped))
    hint = "" if best.limit is None else ", or accept it with a larger max_cond"
    worse = [(level, counts, exc) for level, counts, exc in tried
             if level != best_level and cond(exc) > cond(best)]
    masks = ""
    if worse:
        level, counts, exc = worse[0]
        share = counts.total_dropped / counts.equations if counts.equations else 0.0
        why = (f"; the widening drops the samples within 1/cut-off = {1.0 / cutoff:.3g} s "
               "of a slow one: a higher --cutoff widens less"
               if cutoff and counts.dropped.get("widened") else "")
        full = str(exc)
        headline = (full.split(", condition number")[0] + ")" if "(rank " in full
                    else full.split(" (")[0])
        masks = (f"; the friction masks ({level}) made it worse ({headline}): they removed "
                 f"{100 * share:.0f} % of the equations ({counts.describe()}){why}")
    text = "; ".join(f"masks {level} (dropped {counts.describe()}): condition number "
                     f"{cond(exc):.3g}" for level, counts, exc in tried)
    where_best = ("with every equation kept (friction masks none)"
                  if best_counts.total_dropped == 0
                  else f"with the friction masks at '{best_level}'")
    return DataError(f"{where}: {where_best}, {best}{masks}; use a richer excitation "
                     f"trajectory{hint} (tried {text})", file=where, value=best.value,
                     limit=best.limit)


# ----------------------------------------------------------------------------- estimation


@dataclass(frozen=True)
class Fit:
    """The estimate, the full parameter vector reproducing it (``theta``), the base
    parameters whose residual is reported (``values = base.project(theta)``), the physical
    estimate's links and plausibility (None for the other methods) and the equations kept
    / stacked."""

    estimate: Estimate
    theta: np.ndarray
    values: np.ndarray
    links: list[dict[str, Any]] | None
    n_kept: int
    n_rows: int
    plausibility: dict[str, Any] | None = None  # physical only: plausibility_report's record
    joint_inertia: dict[str, Any] | None = None  # check_joint_inertia's record at the log's poses


def _physical(system: ReducedSystem, base: BaseParameters, robot: Robot, columns: ColumnSet,
              options: dict[str, Any], blocks: list[ReducedSystem] | None = None,
              blocks_text: str = "none",
              ) -> tuple[Estimate, np.ndarray, list[dict[str, Any]], np.ndarray]:
    """The physically consistent estimate on the reduced system, its uncertainty from OLS,
    and the prior it was drawn to (the URDF's; a box of fitted mass for each link the
    URDF gives no mass, ``missing_prior``); ``blocks``: the held-out blocks its prior
    weight is chosen on (``blocks_text``: what they are, recorded as ``heldout_from``)."""
    from identification.physical.estimate import physical_estimate
    from identification.physical.missing_prior import filled_prior

    first = ols(system)
    factor = system.physical_factor(base.projection)
    prior = prior_vector(robot, columns)
    filled = filled_prior(prior, robot.nv, robot.model, robot.collision_model, factor)
    if filled is not None:
        prior = filled.theta
    result = physical_estimate(None, None, base, prior, robot.nv, factor=factor,
                               n_rows=system.rows, blocks=blocks, **options)
    theta = np.asarray(result.theta, dtype=float)
    values = np.asarray(result.base_values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = np.where(values != 0.0, 100.0 * first.base_std / np.abs(values), np.inf)
    est = Estimate(
        method="physical", base_values=values, base_std=first.base_std,
        relative_std_percent=rel, residual_rms=system.residual_rms(base.project(theta)),
        condition_number=first.condition_number, covariance=first.covariance,
        extras={"success": bool(result.success), "cost": float(result.cost),
                "uncertainty_from": "ols", **result.summary(),
                "heldout_from": (blocks_text if result.n_blocks or blocks is None
                                 else "not used (the weight was given)"),
                "prior_from_geometry": filled.summary() if filled is not None else None,
                "path": [dict(step) for step in result.path]},
    )
    return est, theta, list(result.links), prior


def fit_parameters(robot: Robot, model: RegressionModel, streamed: StreamedData,
                   logs: ReadLogs, s: IdentifySettings, where: str,
                   warn: Callable[[str], None]) -> Fit:
    """The settings' estimate on the reduced system, its variance inflated for the
    filtered noise's correlation and the zeroed rows, and the svd's dropped directions
    warned about."""
    system, base = streamed.system, model.base
    links = None
    prior = prior_vector(robot, model.columns)
    options = {k: v for k, v in s.method_options.items() if v is not None}  # None: not given
    try:
        if s.method == "physical":
            blocks, blocks_text = streamed.heldout_blocks()
            est, theta, links, prior = _physical(system, base, robot, model.columns, options,
                                                 blocks=blocks, blocks_text=blocks_text)
        else:
            est = estimate(s.method, system, **options)
            theta = base.standard_from_base(est.base_values)
    except DataError as exc:  # the estimator sees numbers; this stage knows the files
        raise DataError(f"{where}: {exc}", file=where, value=exc.value) from exc
    inflation = variance_inflation(logs.segments, logs.plans,  # filter and upsampling
                                   native_rates(logs.imported.files, logs.imported.segment_files))
    n_kept, n_rows = int(system.joint_equations().sum()), int(system.rows)
    if base.n_base < n_kept < n_rows:  # zeroed rows counted as equations
        inflation *= (n_rows - base.n_base) / (n_kept - base.n_base)
    if inflation > 1.0:
        est = est.with_variance_scaled(inflation)
    extras = est.extras
    if extras.get("dropped"):
        warn(f"svd kept {extras['rank']} of {base.n_base} singular values (rtol "
             f"{extras['rtol']:.3g}): {extras['dropped']} directions of the base "
             "parameters are not identified (the minimum-norm estimate has no component along "
             f"them); truncated condition number {extras['truncated_condition_number']:.4g}")
    plausibility = None
    if s.method == "physical":
        plausibility = plausibility_report(theta, prior, robot.model, robot.collision_model,
                                           robot.joint_names).to_dict()
    values = base.project(theta)  # W theta = W_base v
    # no std where it says nothing: the physical estimate's, a truncation's dropped directions
    std = None if s.method == "physical" or extras.get("dropped") else est.base_std
    inertia = check_joint_inertia(robot.model, base, values, log_poses(logs), std,
                                  robot.joint_names)
    if not inertia.simulable:
        warn(inertia.describe(s.method))
    return Fit(est, theta, values, links, n_kept, n_rows, plausibility, inertia.to_dict())


def log_poses(logs: ReadLogs) -> np.ndarray:
    """Poses (rad) spread evenly over the kept segments' samples, for checking M(q)."""
    rows = [logs.segments[index].q[info.indices]
            for info, index in zip(logs.plans.prepared, logs.plans.indices, strict=True)]
    return spread_poses(np.vstack(rows))


def say_physical(fit: Fit, say: Callable[[str], None], warn: Callable[[str], None]) -> None:
    """The physical estimate's weight, its solver and its plausibility: the weight and why,
    the solver's status, one warning per plausibility flag (on stderr whatever the
    progress setting: the user decides), the total moving mass against the prior's."""
    extras, check = fit.estimate.extras, fit.plausibility
    rule = extras["weight_rule"]
    why = {"held-out blocks": f"held-out blocks, {extras.get('heldout_from')}",
           "given": "given"}.get(rule, f"{rule}, held-out blocks {extras.get('heldout_from')}")
    say(f"identify: physical: prior weight {extras['prior_weight']:.4g} ({why}), solver "
        f"{extras['solver_status']} ({extras['solver_iterations']} Newton iterations)")
    if extras.get("plausibility_step"):  # the held-out choice's masses were implausible
        say(f"identify: physical: {extras['plausibility_step']}")
    filled = extras.get("prior_from_geometry")
    if filled:  # on stderr: the prior is not the URDF's for these links
        from identification.physical.missing_prior import describe

        warn(describe(filled))
    for flag in check["flags"]:
        warn(flag)
    error = check["total_mass_error"]
    say(f"identify: total moving mass {check['total_mass']:.4g} kg (prior "
        f"{check['prior_total_mass']:.4g} kg"
        + (f", {100 * error:+.1f} %)" if error is not None else ")"))
    if check["flags"] and "time windows" in str(extras.get("heldout_from")):
        say("identify: the prior weight was chosen on time windows of one run, which share "
            "what the run shares (offsets, temperature): identify on several runs (repeat "
            "--data) so that runs predict each other, or give --prior-weight")


# ----------------------------------------------------------------------------- the result


def _joint_rms(system: ReducedSystem, values: np.ndarray) -> list[float | None]:
    """Per joint: RMS of the residual over the equations kept (N m), None if none."""
    energy = system.joint_residual_energy(values)
    count = system.joint_equations()
    return [float(np.sqrt(energy[j] / count[j])) if count[j] else None
            for j in range(system.n_joints)]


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


def file_records(logs: ReadLogs, streamed: StreamedData, values: np.ndarray,
                 n_joints: int) -> list[dict[str, Any]]:
    """Per file: samples used, equations kept per joint, the residual RMS per joint of the
    base parameters ``values`` and its idle parts."""
    out = []
    for index, summary in enumerate(logs.imported.files):
        mine = logs.file_segments(index)
        samples = int(sum(logs.plans.prepared[k].n_samples for k in mine))
        system = streamed.files[index]
        if system is not None:
            count, rms = system.joint_equations(), _joint_rms(system, values)
        else:
            count, rms = np.zeros(n_joints, int), [None] * n_joints
        out.append({"file": summary["file"], "window": summary["window"], "rows": samples,
                    "equations_kept": [int(c) for c in count], "residual_rms": rms,
                    **idle_parts(streamed, mine)})
    return out


def say_idle_parts(files: list[dict[str, Any]], say: Callable[[str], None]) -> None:
    """Point out long rests at the start or end of a file, with a window that cuts them."""
    for f in files:
        if f.get("idle_start_s", 0) > IDLE_HINT or f.get("idle_end_s", 0) > IDLE_HINT:
            motion = f.get("motion")
            window = "" if motion is None else f" (e.g. {window_text(f['file'], *motion)})"
            say(f"identify: {f['file']} rests {f['idle_start_s']:.3g} s at the start and "
                f"{f['idle_end_s']:.3g} s at the end; a time window can cut them{window}")


def true_base(specs: list[DataSpec], robot: Robot, model: RegressionModel, armature: bool,
              warn: Callable[[str], None]) -> np.ndarray | None:
    """The true base parameters of one whole simulated log (its truth sidecar), or None;
    warns when the simulated robot has rotor inertia and the model has none."""
    if not (len(specs) == 1 and specs[0].t_start is None and specs[0].t_end is None):
        return None
    path = specs[0].path
    try:
        simulated = load_truth(path)
    except (ValueError, OSError):
        simulated = None  # true_vector below names a malformed sidecar
    if isinstance(simulated, dict) and simulated.get("armature_enabled") and not armature:
        warn(f"{path}: the simulated robot has rotor inertia (its truth sidecar says so) and "
             "the model has none: identify without --no-armature (armature=False)")
    full = true_vector(path, robot, model.columns, warn, load_truth, truth_path(path))
    return None if full is None else model.base.project(full)


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def base_entries(base: BaseParameters, est: Estimate, truth: np.ndarray | None
                 ) -> tuple[BaseParameter, ...]:
    """The ``base_parameters`` of params.json."""
    expressions = base.expressions()
    return tuple(BaseParameter(
        name=name, expression=expressions[i], value=float(est.base_values[i]),
        std=float(est.base_std[i]), relative_std_percent=_finite_or_none(
            est.relative_std_percent[i]),
        true_value=float(truth[i]) if truth is not None else None,
    ) for i, name in enumerate(base.names))


def identify_result(robot: Robot, specs: list[DataSpec], s: IdentifySettings, logs: ReadLogs,
                    model: RegressionModel, streamed: StreamedData, fit: Fit,
                    files: list[dict[str, Any]], truth: np.ndarray | None,
                    out_path: str | os.PathLike, seconds: float,
                    selection: SettingsSelection | None = None) -> IdentifyResult:
    """The result of the steps, as params.json holds it (``files``: ``file_records``)."""
    columns, base, est, first = model.columns, model.base, fit.estimate, logs.plans.prepared[0]
    entries = base_entries(base, est, truth)
    poorly = [e.name for e in entries if poorly_identified(e.relative_std_percent)]
    return IdentifyResult(
        software=software_versions(),
        robot=robot_source(robot), joint_names=robot.joint_names, method=s.method,
        friction=columns.viscous or columns.coulomb or columns.offset,
        friction_model=columns.model, coulomb_speed=float(columns.coulomb_speed),
        coulomb_speed_source=model.coulomb_speed_source, min_speed=float(model.min_speed),
        min_speed_source=model.min_speed_source, velocity_noise=logs.velocity_noise,
        equations_kept_fraction=fit.n_kept / fit.n_rows,
        friction_masks=streamed.masks.to_dict(), armature=bool(s.armature),
        column_names=columns.names(robot.nv), base_indices=base.base_indices,
        base_parameters=entries, poorly_identified=poorly, standard_estimate=fit.theta,
        classification=base.classification(),
        condition_number=_finite_or_none(est.condition_number),
        max_condition_number=_finite_or_none(s.max_cond),
        residual_rms=_joint_rms(streamed.system, fit.values), n_samples=logs.plans.n_samples,
        data=data_text(specs), files=files,
        derivatives=first.derivatives, derivative_sources=logs.derivative_sources(),
        cutoff=first.cutoff, decimate=first.decimate, import_summary=logs.import_record(),
        estimator=est.extras, seed=s.seed,
        inputs=inputs_record([p for spec in specs for p in spec.paths]
                              + [robot.urdf_path, *s.log.input_files()]),
        links=fit.links, plausibility=fit.plausibility, joint_inertia=fit.joint_inertia,
        settings_selection=selection,
        state_range=(None if streamed.state_range is None
                     else streamed.state_range.to_json(list(robot.joint_names))),
        true_base_error_max=(None if truth is None
                             else float(np.max(np.abs(est.base_values - truth)))),
        path=out_path, seconds=seconds,
    )


def _stderr_warning(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


def run_identify(
    robot: Robot | str,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike,
    settings: IdentifySettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
    ideal: bool = False,
    **changes: Any,
) -> IdentifyResult:
    """Identify the base parameters from ``data_path`` (one log or a list; each ``file``
    or ``file@T0:T1``), write ``out_path`` (params.json) and return its result.

    ``settings`` (default ``IdentifySettings()``, the pipeline's; ``ideal``:
    ``IdentifySettings.ideal()``, the paper's) with ``changes`` to its fields (and to
    those of its ``log``) applied; a change that is not a field (``epsilon``, ``rtol``,
    ``prior_weight``, ...) is a method option. ``warn`` gets warnings (default: printed on
    stderr), e.g. when svd drops singular values.
    """
    s = identify_settings(settings, changes, ideal)
    say, warn = progress or (lambda _msg: None), warn or _stderr_warning
    specs = data_specs(data_path)
    check_outputs({out_path: (".json",)},
                  [p for spec in specs for p in spec.paths]
                  + [truth_path(spec.path) for spec in specs])
    robot = resolve_robot(robot)
    started = time.perf_counter()
    where = specs[0].text if len(specs) == 1 else f"{len(specs)} data files"
    choice = choose_settings(robot, import_for_identify(robot, specs, s.log), s, say, warn,
                             cutoff_given="cutoff" in changes or not ideal)  # not --ideal's
    s, logs = choice.settings, choice.logs
    model = regression_model(robot, s, logs.velocity_noise, say, choice.coulomb_source)
    streamed = stream_data(robot, logs, model, s, where, say, verbose=progress is not None,
                           warn=warn)
    fit = fit_parameters(robot, model, streamed, logs, s, where, warn)
    if fit.plausibility is not None:
        say_physical(fit, say, warn)
    files = file_records(logs, streamed, fit.values, robot.nv)
    seconds = time.perf_counter() - started
    say_idle_parts(files, say)
    truth = true_base(specs, robot, model, s.armature, warn)
    result = identify_result(robot, specs, s, logs, model, streamed, fit, files, truth,
                             out_path, seconds, choice.record)
    with OutputSet() as out:
        out.json(out_path, result.to_json())
    say(f"identify: {s.method}, condition number {fit.estimate.condition_number:.4g}, "
        f"wrote {out_path}")
    return result
