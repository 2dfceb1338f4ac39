"""Verification of an excitation trajectory on a dense grid: every limit's margin, the
distances of the collision pairs, and the criterion at a given sampling.

Units: rad, rad/s, rad/s^2, N m, m, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from identification.excitation.collision import CollisionChecker
from identification.excitation.criteria import criterion_value
from identification.regressor.base_parameters import BaseParameters
from identification.regressor.observation import ColumnSet, extra_columns
from identification.trajectories.fourier import (
    LIMIT_CHECK_RATE,
    MAX_CHECK_SAMPLES,
    FourierTrajectory,
    LimitViolation,
)

if TYPE_CHECKING:
    from identification.excitation.problem import ExcitationLimits


def dense_times(period: float, rate: float) -> np.ndarray:
    """Times 0 .. period inclusive at ``rate`` Hz (at least)."""
    count = int(math.ceil(period * rate))
    return np.linspace(0.0, period, count + 1)


def verify_trajectory(
    model: pin.Model,
    trajectory: FourierTrajectory,
    limits: ExcitationLimits,
    rate: float = 1000.0,
    joint_names: list[str] | None = None,
    collision: CollisionChecker | None = None,
    distances: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, Any]:
    """Margins per joint and constraint on a dense grid (``rate`` Hz, torques by rnea).

    A margin is limit minus peak (rad, rad/s, rad/s^2, N m): negative means violated.
    With ``collision``, the distances of its pairs at every dense sample too: the
    closest approach (distance, pair, time) under ``collision``, and a ``distance``
    violation (naming the pair and the time) where a pair comes closer than its threshold.
    ``distances`` (default ``collision.distances``) computes them, e.g. in worker
    processes (:meth:`ExcitationProblem.collision_distances`).
    """
    if trajectory.n_joints != model.nv:
        raise ValueError(f"trajectory has {trajectory.n_joints} joints, the model {model.nv}")
    names = joint_names or [model.names[j] for j in range(1, model.njoints)]
    t = dense_times(trajectory.period, rate)
    q, qd, qdd = trajectory.evaluate(t)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(t))])
    margins = {
        "position_lower": q.min(axis=0) - limits.q_lower,
        "position_upper": limits.q_upper - q.max(axis=0),
        "velocity": limits.v_max - np.abs(qd).max(axis=0),
        "acceleration": limits.a_max - np.abs(qdd).max(axis=0),
        "torque": limits.tau_max - np.abs(tau).max(axis=0),
    }
    peaks = {
        "position_min": q.min(axis=0), "position_max": q.max(axis=0),
        "velocity": np.abs(qd).max(axis=0), "acceleration": np.abs(qdd).max(axis=0),
        "torque": np.abs(tau).max(axis=0),
    }
    scale = {"position_lower": limits.q_upper - limits.q_lower,
             "position_upper": limits.q_upper - limits.q_lower,
             "velocity": limits.v_max, "acceleration": limits.a_max, "torque": limits.tau_max}
    violations = []
    for key, margin in margins.items():
        for j in np.flatnonzero(margin < -1e-9):
            violations.append({"joint": names[j], "constraint": key, "margin": float(margin[j]),
                               "relative": float(margin[j] / scale[key][j])})
    worst_key, worst_j, worst_rel = None, None, math.inf
    for key, margin in margins.items():
        rel = margin / scale[key]
        j = int(np.argmin(rel))
        if rel[j] < worst_rel:
            worst_key, worst_j, worst_rel = key, j, float(rel[j])
    collision_report = None
    if collision is not None:
        collision_report = dense_collision_check(collision, q, t, distances)
        if collision_report["worst_clearance"] < -1e-9:
            pair = collision_report["worst"]["pair"]
            violations.append({
                "joint": f"{pair[0]} / {pair[1]}", "constraint": "distance",
                "margin": collision_report["worst_clearance"],
                "relative": collision_report["worst_clearance"] / collision.violation_scale,
                "pair": pair, "time": collision_report["worst"]["time"],
                "distance": collision_report["worst"]["distance"],
                "threshold": collision_report["worst"]["threshold"]})
            rel = collision_report["worst_clearance"] / collision.violation_scale
            if rel < worst_rel:
                worst_key, worst_j, worst_rel = "distance", None, float(rel)
    rest = {
        "qd_start": float(np.abs(qd[0]).max()), "qdd_start": float(np.abs(qdd[0]).max()),
        "qd_end": float(np.abs(qd[-1]).max()), "qdd_end": float(np.abs(qdd[-1]).max()),
    }
    if worst_key == "distance":
        pair = collision_report["worst"]["pair"]
        worst = {"joint": f"{pair[0]} / {pair[1]}", "constraint": "distance",
                 "relative_margin": worst_rel}
    else:
        worst = {"joint": names[worst_j], "constraint": worst_key, "relative_margin": worst_rel}
    report = {
        "rate_hz": float(rate),
        "n_samples": int(len(t)),
        "joint_names": list(names),
        "units": {"position_lower": "rad", "position_upper": "rad", "velocity": "rad/s",
                  "acceleration": "rad/s^2", "torque": "N m", "distance": "m"},
        "margins": {k: v.tolist() for k, v in margins.items()},
        "peaks": {k: v.tolist() for k, v in peaks.items()},
        "worst": worst,
        "violations": violations,
        "rest": rest,
        "feasible": not violations,
    }
    if collision_report is not None:
        report["collision"] = collision_report
    return report


def dense_collision_check(collision: CollisionChecker, q: np.ndarray, times: np.ndarray,
                          distances: Callable[[np.ndarray], np.ndarray] | None = None,
                          ) -> dict[str, Any]:
    """Distances of every checked pair at every configuration of ``q`` (T, n) at ``times``:
    the closest approach, and the pair and time with the least clearance (distance minus
    its threshold; differs from the closest one only for pairs with a reduced threshold).
    ``distances`` (default ``collision.distances``): q (T, n) -> (T, pairs), in metres."""
    if collision.n_pairs == 0:
        return {"min_distance": collision.min_distance, "pairs_checked": 0,
                "closest": None, "worst": None, "worst_clearance": math.inf,
                "excluded": collision.excluded, "reduced_thresholds": collision.reduced}
    if distances is None or collision.bounds is not None:
        # the broad phase: exact distances only near the closest approach (far cheaper)
        (k, j, closest), (kw, jw, clearance) = collision.extremes(q)
        worst_distance = clearance + float(collision.thresholds[jw])
    else:  # every distance, e.g. in the worker processes
        table = distances(q)  # (T, pairs)
        k, j = (int(i) for i in np.unravel_index(int(np.argmin(table)), table.shape))
        gaps = table - collision.thresholds
        kw, jw = (int(i) for i in np.unravel_index(int(np.argmin(gaps)), gaps.shape))
        closest, clearance = float(table[k, j]), float(gaps[kw, jw])
        worst_distance = float(table[kw, jw])

    def entry(k: int, j: int, distance: float) -> dict[str, Any]:
        return {"distance": float(distance), "pair": list(collision.pair_names[j]),
                "time": float(times[k]), "threshold": float(collision.thresholds[j])}

    return {"min_distance": collision.min_distance, "pairs_checked": collision.n_pairs,
            "closest": entry(k, j, closest), "worst": entry(kw, jw, worst_distance),
            "worst_clearance": float(clearance),
            "excluded": collision.excluded, "reduced_thresholds": collision.reduced}


def trajectory_regressor(
    model: pin.Model, base: BaseParameters, trajectory: FourierTrajectory, n_samples: int,
    columns: ColumnSet | None = None,
) -> np.ndarray:
    """The base regressor (``n_samples * nv`` rows) of a trajectory sampled at ``n_samples``
    points over one period, over the base columns of ``columns`` (default: the rigid
    body's)."""
    t = np.linspace(0.0, trajectory.period, n_samples, endpoint=False)
    q, qd, qdd = trajectory.evaluate(t)
    data = model.createData()
    blocks = np.array([pin.computeJointTorqueRegressor(model, data, q[k], qd[k], qdd[k])
                       for k in range(n_samples)]).reshape(n_samples, model.nv, -1)
    w = blocks.reshape(n_samples * model.nv, -1)
    if columns is not None and columns.has_extra:
        w = np.hstack([w, extra_columns(qd, qdd, columns)])
    return w[:, base.base_indices]


def trajectory_criterion(
    model: pin.Model, base: BaseParameters, trajectory: FourierTrajectory, n_samples: int,
    criterion: str, columns: ColumnSet | None = None,
) -> float:
    """The criterion of a trajectory sampled at ``n_samples`` points over one period, over
    the base columns of ``columns`` (default: the rigid body's)."""
    return criterion_value(trajectory_regressor(model, base, trajectory, n_samples, columns),
                           criterion, n_samples)


CLEARANCE_TOLERANCE = 1e-6  # m: a shortfall below this is the distance solver's rounding


def clearance_violations(collision: CollisionChecker, trajectory: Any,
                         rate: float = LIMIT_CHECK_RATE) -> list[LimitViolation]:
    """Where one period of ``trajectory`` on a grid at ``rate`` Hz brings two bodies (or a
    body and an obstacle) closer than ``collision``'s threshold for them: the pair with the
    least clearance, its distance, threshold and time (m, s); empty when every pair keeps
    its distance. A fast margin check screens the grid; exact distances follow only when it
    flags a sample."""
    if collision.n_pairs == 0:
        return []
    count = trajectory.period * rate
    if not count <= MAX_CHECK_SAMPLES:
        return []  # the limit check already refused such a period
    t = np.linspace(0.0, trajectory.period, int(math.ceil(count)) + 1)
    with np.errstate(all="ignore"):
        q = trajectory.evaluate(t)[0]
    if collision.shortfall(q) - collision.grid_margin <= CLEARANCE_TOLERANCE:
        return []
    report = dense_collision_check(collision, q, t)
    if not report["worst_clearance"] < -CLEARANCE_TOLERANCE:
        return []
    worst = report["worst"]
    a, b = worst["pair"]
    text = (f"bodies {a} and {b} come {worst['distance']:.4g} m apart at "
            f"t = {worst['time']:.4g} s, closer than their clearance {worst['threshold']:.4g} m")
    return [LimitViolation(f"{a} / {b}", "clearance", float(worst["distance"]),
                           float(worst["threshold"]), float(worst["time"]), text)]
