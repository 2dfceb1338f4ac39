"""Closed-loop metrics: RMS, convergence time, and the model's torque prediction error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from control.regressor import torque_regressor


def rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root mean square along ``axis``."""
    return np.sqrt(np.mean(np.square(x), axis=axis))


def convergence_time(t: np.ndarray, error: np.ndarray, tol: float) -> float | None:
    """First time after which ||error(t)|| stays below tol (s), or None if never."""
    norm = np.linalg.norm(error, axis=1)
    above = np.flatnonzero(norm >= tol)
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def torque_prediction_error(
    model: pin.Model, q_lower: np.ndarray, q_upper: np.ndarray,
    pairs: list[tuple[np.ndarray, np.ndarray]], seed: int = 0, n_samples: int = 50,
) -> list[float]:
    """RMS (N m) of Y (theta_hat - theta_true) over random states within the position
    limits (rad), for each (theta_hat, theta_true) pair (10 n standard values each)."""
    rng = np.random.default_rng(seed + 7919)
    data = model.createData()
    ys = []
    for _ in range(n_samples):
        q = rng.uniform(q_lower, q_upper)
        ys.append(torque_regressor(
            model, data, q, rng.standard_normal(model.nv), rng.standard_normal(model.nv)))
    w = np.vstack(ys)
    return [float(rms(w @ (estimate - truth))) for estimate, truth in pairs]
