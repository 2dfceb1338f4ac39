"""Stage ``identify``: base parameters of the robot from an experiment data file.

Reads the data (validated against the robot's joints), estimates missing
velocities and accelerations, builds the observation matrix over the standard
parameters (plus friction / rotor inertia columns when asked), computes the base
parameters, estimates them, and writes ``params.json`` (see the contracts:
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
from identification.atomic import atomic_write_json
from identification.base_parameters import BaseParameters, compute_base_parameters
from identification.data import (
    DEFAULT_CUTOFF,
    PreparedData,
    prepare,
    read_data,
    regression_system,
)
from identification.estimators import (
    DEFAULT_MAX_CONDITION,
    METHODS,
    Estimate,
    check_conditioning,
    estimate,
    ols,
)
from identification.json_file import to_jsonable
from identification.provenance import check_outputs
from identification.regressor import ColumnSet

ALL_METHODS = (*METHODS, "physical")
# Largest observation matrix built (rows x columns): 3e8 doubles are 2.4 GB.
MAX_REGRESSOR_ENTRIES = 300_000_000


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def prior_vector(robot: Robot, columns: ColumnSet) -> np.ndarray:
    """Nominal (CAD) standard parameters plus zeros for friction and rotor inertia."""
    n_extra = len(columns.names(robot.nv)) - 10 * robot.nv
    return np.concatenate([robot.parameters(), np.zeros(n_extra)])


def _physical(
    w: np.ndarray, tau: np.ndarray, base: BaseParameters, robot: Robot, columns: ColumnSet,
    options: dict[str, Any],
) -> tuple[Estimate, np.ndarray, list[dict[str, Any]], dict[str, Any]]:
    from identification.physical import physical_estimate

    w_base = base.base_regressor(w)
    first = ols(w_base, tau, robot.nv)
    result = physical_estimate(w, tau, base, prior_vector(robot, columns), robot.nv, **options)
    theta = np.asarray(result.theta, dtype=float)
    values = np.asarray(result.base_values, dtype=float)
    residual = tau - w @ theta
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(values != 0.0, 100.0 * first.base_std / np.abs(values), np.inf)
    est = Estimate(
        method="physical",
        base_values=values,
        base_std=first.base_std,
        relative_std_percent=rel,
        residual_rms=np.sqrt(np.mean(residual.reshape(-1, robot.nv) ** 2, axis=0)),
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


def _regression_data(
    robot: Robot, data_path: str | os.PathLike, base: BaseParameters, columns: ColumnSet,
    cutoff: float, decimate: int | None, max_cond: float, say: Callable[[str], None],
) -> tuple[PreparedData, np.ndarray, np.ndarray]:
    """The prepared samples and the regression system ``(W, tau)`` of a data file, refused
    when too large or when its base regressor is rank deficient or ill-conditioned."""
    data = read_data(data_path, robot.joint_names, n_parameters=base.n_base)
    warn_data_limits(robot, data)  # wrong units (degrees, N mm) show up as data beyond limits
    prepared = prepare(data, cutoff=cutoff, decimate=decimate)
    say(f"identify: {prepared.n_samples} samples ({prepared.derivatives} derivatives)")
    if prepared.n_samples * robot.nv < base.n_base:
        raise HuboArmError(
            f"{data_path}: {prepared.n_samples} samples left after filtering and decimation, "
            f"too few for {base.n_base} base parameters"
        )
    rows = prepared.full_q.shape[0] if prepared.filtered else prepared.n_samples
    n_columns = len(base.column_names)
    if rows * robot.nv * n_columns > MAX_REGRESSOR_ENTRIES:
        raise HuboArmError(
            f"{data_path}: {rows} samples x {robot.nv} joints x {n_columns} columns make an "
            f"observation matrix larger than {MAX_REGRESSOR_ENTRIES:.0e} values; use a shorter "
            "data file"
        )
    w, tau = regression_system(robot.model, robot.data, prepared, columns)
    try:
        check_conditioning(base.base_regressor(w), max_cond)
    except ValueError as exc:
        hint = "" if "rank deficient" in str(exc) else ", or accept it with a larger max_cond"
        raise HuboArmError(f"{data_path}: {exc}; use a richer excitation trajectory{hint}") \
            from exc
    return prepared, w, tau


@dataclass(frozen=True)
class IdentifySettings:
    """The identification stage's options.

    ``method``: ols, wls, ridge (option ``epsilon``), svd (option ``rtol``) or physical
    (options passed to ``identification.physical.physical_estimate``), with
    ``method_options``; ``friction`` and ``armature`` add those columns. ``cutoff`` (Hz)
    and ``decimate`` apply when velocities and accelerations must be estimated. ``seed``
    drives the random states of the base parameter computation. Data whose base regressor
    is rank deficient or has a condition number above ``max_cond`` are refused (every
    method; ``inf`` refuses only rank deficiency).
    """

    method: str = "ols"
    friction: bool = False
    armature: bool = False
    cutoff: float = DEFAULT_CUTOFF
    seed: int = 0
    decimate: int | None = None
    max_cond: float = DEFAULT_MAX_CONDITION
    method_options: dict[str, Any] = field(default_factory=dict)


def run_identify(
    robot: Robot | str,
    data_path: str | os.PathLike,
    out_path: str | os.PathLike,
    settings: IdentifySettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Identify the base parameters from ``data_path`` and write ``out_path`` (params.json).

    ``settings`` (default ``IdentifySettings()``) with ``changes`` to its fields applied;
    a change that is not a field (``epsilon``, ``rtol``, ``prior_weight``, ...) is a method
    option. ``warn`` gets warnings (default: printed on stderr), e.g. when svd drops
    singular values.
    """
    say = progress or (lambda _msg: None)
    fields = {f.name for f in dataclasses.fields(IdentifySettings)}
    options = {k: changes.pop(k) for k in list(changes) if k not in fields}
    s = with_changes(IdentifySettings, settings, changes)
    method, friction, armature, cutoff = s.method, s.friction, s.armature, s.cutoff
    seed, decimate, max_cond = s.seed, s.decimate, s.max_cond
    method_options = {**s.method_options, **options}
    warn = warn or (lambda msg: print(f"hubo-arm: warning: {msg}", file=sys.stderr, flush=True))
    if method not in ALL_METHODS:
        raise HuboArmError(f"unknown method '{method}' (known: {', '.join(ALL_METHODS)})")
    if not (isinstance(max_cond, (int, float)) and max_cond >= 1):
        raise HuboArmError(f"maximum condition number (max_cond) must be >= 1, got {max_cond}")
    robot = resolve_robot(robot)
    check_outputs({out_path: (".json",)}, inputs=[data_path, truth_path(data_path)])
    columns = ColumnSet(friction=bool(friction), armature=bool(armature))
    names = columns.names(robot.nv)
    started = time.perf_counter()
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=seed)
    say(f"identify: {len(names)} parameters, {base.n_base} base parameters")
    prepared, w, tau = _regression_data(robot, data_path, base, columns, cutoff, decimate,
                                        max_cond, say)
    links: list[dict[str, Any]] | None = None
    try:
        if method == "physical":
            est, theta, links, _ = _physical(w, tau, base, robot, columns, method_options)
        else:
            est = estimate(method, base.base_regressor(w), tau, robot.nv, **method_options)
            theta = base.standard_from_base(est.base_values)
    except ValueError as exc:
        raise HuboArmError(f"{data_path}: {exc}") from exc
    if prepared.variance_inflation > 1.0:
        est = est.with_variance_scaled(prepared.variance_inflation)
    if est.extras.get("dropped"):
        warn(f"svd kept {est.extras['rank']} of {base.n_base} singular values (rtol "
             f"{est.extras['rtol']:.3g}): {est.extras['dropped']} directions of the base "
             "parameters are not identified (the minimum-norm estimate has no component along "
             f"them); truncated condition number {est.extras['truncated_condition_number']:.4g}")
    elapsed = time.perf_counter() - started

    true_full = true_vector(data_path, robot, columns, warn, load_truth, truth_path(data_path))
    true_base = base.project(true_full) if true_full is not None else None
    entries = _base_entries(base, est, true_base)
    options = to_jsonable(est.extras)
    params: dict[str, Any] = {
        "robot": robot_source(robot),
        "joint_names": robot.joint_names,
        "method": method,
        "friction": bool(friction),
        "armature": bool(armature),
        "column_names": names,
        "base_indices": [int(i) for i in base.base_indices],
        "base_parameters": entries,
        "standard_estimate": [float(v) for v in theta],
        "classification": base.classification(),
        "condition_number": _finite_or_none(est.condition_number),
        "max_condition_number": _finite_or_none(max_cond),
        "residual_rms": [float(v) for v in est.residual_rms],
        "n_samples": int(prepared.n_samples),
        "data": str(data_path),
        "derivatives": prepared.derivatives,
        "cutoff": prepared.cutoff,
        "decimate": int(prepared.decimate),
        "estimator": options,
        "seed": int(seed),
    }
    if links is not None:
        params["links"] = to_jsonable(links)
    if true_base is not None:
        error = est.base_values - true_base
        params["true_base_error_max"] = float(np.max(np.abs(error)))
    atomic_write_json(out_path, params)
    say(f"identify: {method}, condition number {est.condition_number:.4g}, wrote {out_path}")
    summary = {
        "params": str(out_path),
        "method": method,
        "n_base": base.n_base,
        "n_samples": int(prepared.n_samples),
        "condition_number": params["condition_number"],
        "residual_rms": params["residual_rms"],
        "seconds": elapsed,
        **({k: options[k] for k in ("rank", "dropped", "truncated_condition_number")}
           if method == "svd" else {}),
        **({k: options[k] for k in ("prior_weight", "prior_weight_automatic", "fit_excess")}
           if method == "physical" else {}),
        **({"true_base_error_max": params["true_base_error_max"]} if true_base is not None else {}),
    }
    return summary
