"""The estimators of ``estimation.estimators`` on a ``ReducedSystem`` (no W in memory).

Each function gives the numbers of its dense namesake on ``(W_base, tau)``: the SVD of
the base regressor is taken from its R factor (same singular values and right vectors,
``U^T tau`` from ``Q^T tau``), residuals from the per-joint factors. One difference, in
accuracy only: the residual energy outside the range of W (ridge/GCV) is the factor's
last diagonal entry squared instead of ``|tau|^2 - |U^T tau|^2``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from identification.errors import DataError, InputError
from identification.estimation.estimators import (
    Estimate,
    equilibrated_condition,
    gcv_epsilon,
    method_options,
    numerical_rank,
    rank_deficient,
    refuse_ill_conditioned,
    weakest_combination,
)
from identification.streaming.reduction import ReducedSystem


def _split(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    p = r.shape[1] - 1
    return r[:p, :p], r[:p, p], float(abs(r[p, p]))


def _svd(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``s``, ``vt`` of the regressor and ``U^T tau``, and the outside residual norm."""
    rw, z, rho = _split(r)
    u, s, vt = np.linalg.svd(rw)
    return s, vt, u.T @ z, rho


def _check(system: ReducedSystem) -> None:
    if system.rows < system.n_base:
        raise DataError(
            f"{system.rows} equations for {system.n_base} base parameters: need at least as many"
        )


def _finish(method: str, system: ReducedSystem, values: np.ndarray, covariance: np.ndarray,
            cond: float, extras: dict[str, Any]) -> Estimate:
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(values != 0.0, 100.0 * std / np.abs(values), np.inf)
    return Estimate(method=method, base_values=values, base_std=std, relative_std_percent=rel,
                    residual_rms=system.residual_rms(values), condition_number=cond,
                    covariance=covariance, extras=extras)


def _residual_variance(system: ReducedSystem, values: np.ndarray, dof: float) -> float:
    energy = float(np.sum(system.joint_residual_energy(values)))
    return energy / max(system.rows - dof, 1.0)


def singular_values(system: ReducedSystem) -> np.ndarray:
    """Singular values of the (unweighted) base regressor, descending."""
    return np.linalg.svd(_split(system.factor())[0], compute_uv=False)


def condition_number(system: ReducedSystem) -> float:
    """Condition number of the base regressor (inf if rank deficient)."""
    s = singular_values(system)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def check_conditioning(system: ReducedSystem, max_cond: float,
                       names: list[str] | None = None) -> float:
    """``estimators.check_conditioning`` on the reduced system (``names``: the base
    parameters', named in a refusal)."""
    if not (isinstance(max_cond, (int, float)) and max_cond >= 1):
        raise InputError(f"maximum condition number must be a number >= 1, got {max_cond}",
                         value=max_cond)
    s = singular_values(system)
    rank = numerical_rank(s, (system.rows, system.n_base))
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    if rank < system.n_base:
        raise rank_deficient(rank, cond, _split(system.factor())[0], names)
    if cond > max_cond:  # the factor's columns have the regressor's norms
        factor = _split(system.factor())[0]
        scaled = equilibrated_condition(factor)
        refuse_ill_conditioned(cond, scaled, max_cond,
                               weakest_combination(factor, names) if scaled > max_cond else "")
    return cond


def scaled_condition(system: ReducedSystem, names: list[str] | None = None
                     ) -> tuple[float, str]:
    """The condition number with every column scaled to unit norm, and the combination
    the data excite least (text; ``names``: the base parameters')."""
    factor = _split(system.factor())[0]
    return equilibrated_condition(factor), weakest_combination(factor, names)


def ols(system: ReducedSystem) -> Estimate:
    """``estimators.ols``: covariance ``sigma^2 (W^T W)^-1``."""
    _check(system)
    s, vt, beta, _ = _svd(system.factor())
    if s[-1] <= s[0] * 1e-14:
        raise DataError(
            f"base regressor is rank deficient (condition number {s[0] / max(s[-1], 1e-300):.3g});"
            " the data do not excite every base parameter"
        )
    values = vt.T @ (beta / s)
    sigma2 = _residual_variance(system, values, system.n_base)
    covariance = sigma2 * (vt.T / s**2) @ vt
    return _finish("ols", system, values, covariance, float(s[0] / s[-1]),
                   {"sigma": float(np.sqrt(sigma2))})


def wls(system: ReducedSystem, iterations: int | None = None, tol: float = 1e-3) -> Estimate:
    """``estimators.wls``: per-joint weights ``1 / sigma_j`` from the residuals, iterated."""
    first = ols(system)
    values = first.base_values
    p, n_joints, n_samples = system.n_base, system.n_joints, system.n_samples
    rounds = 20 if iterations is None else max(int(iterations), 1)
    previous = None
    done = 0
    for done in range(1, rounds + 1):
        energy = system.joint_residual_energy(values)
        sigma = np.sqrt(energy / max(n_samples - p / n_joints, 1.0))
        if not sigma.max() > 0:
            return _finish("wls", system, values, np.zeros((p, p)), first.condition_number,
                           {"joint_sigma": [0.0] * n_joints, "iterations": done})
        sigma = np.maximum(sigma, float(sigma.max()) * 1e-6)
        s, vt, beta, _ = _svd(system.factor(1.0 / sigma))
        values = vt.T @ (beta / s)
        if previous is not None and iterations is None:
            if np.max(np.abs(sigma - previous) / sigma) < tol:
                break
        previous = sigma
    covariance = (vt.T / s**2) @ vt
    return _finish("wls", system, values, covariance, first.condition_number,
                   {"joint_sigma": [float(v) for v in sigma], "iterations": done})


def ridge(system: ReducedSystem, epsilon: float | None = None) -> Estimate:
    """``estimators.ridge`` (eq. 26); ``epsilon`` None: chosen by GCV."""
    _check(system)
    s, vt, beta, rho = _svd(system.factor())
    chosen_by = "given"
    if epsilon is None:
        epsilon = gcv_epsilon(s, beta, system.rows, rho**2)
        chosen_by = "gcv"
    epsilon = float(epsilon)
    if not (np.isfinite(epsilon) and epsilon >= 0):
        raise InputError(f"ridge epsilon must be a finite number >= 0, got {epsilon}",
                         value=epsilon)
    g = s / (s**2 + epsilon)
    values = vt.T @ (g * beta)
    trace_h = float(np.sum(s**2 / (s**2 + epsilon)))
    sigma2 = _residual_variance(system, values, trace_h)
    covariance = sigma2 * (vt.T * g**2) @ vt
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return _finish("ridge", system, values, covariance, cond,
                   {"epsilon": epsilon, "epsilon_chosen_by": chosen_by,
                    "effective_dof": trace_h, "sigma": float(np.sqrt(sigma2))})


def truncated_svd(system: ReducedSystem, rtol: float = 1e-8) -> Estimate:
    """``estimators.truncated_svd`` (eq. 25): singular values below ``rtol s_max`` dropped."""
    _check(system)
    if not (np.isfinite(rtol) and 0 <= rtol < 1):
        raise InputError(f"svd relative tolerance must be in [0, 1), got {rtol}", value=rtol)
    s, vt, beta, _ = _svd(system.factor())
    if not s[0] > 0:
        raise DataError("base regressor is zero: the data do not excite any parameter")
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    keep = s > rtol * s[0]
    rank = int(np.sum(keep))
    s_r, vt_r = s[keep], vt[keep]
    values = vt_r.T @ (beta[keep] / s_r)
    sigma2 = _residual_variance(system, values, rank)
    covariance = sigma2 * (vt_r.T / s_r**2) @ vt_r
    return _finish("svd", system, values, covariance, cond,
                   {"rank": rank, "n_columns": int(system.n_base),
                    "dropped": int(system.n_base - rank),
                    "truncated_condition_number": float(s_r[0] / s_r[-1]),
                    "rtol": float(rtol), "sigma": float(np.sqrt(sigma2))})


def estimate(method: str, system: ReducedSystem, **options: Any) -> Estimate:
    """``estimators.estimate`` on a reduced system (same methods and options)."""
    given = method_options(method, options)
    function = {"ols": ols, "wls": wls, "ridge": ridge, "svd": truncated_svd}[method]
    return function(system, **given)


def normal_equations_ols(system_or_w: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """OLS through the normal equations ``(W^T W) theta = W^T tau`` (Cholesky), for
    comparison only: it squares the condition number (what this module avoids)."""
    import scipy.linalg

    w = np.asarray(system_or_w, dtype=float)
    gram = w.T @ w
    rhs = w.T @ np.asarray(tau, dtype=float).reshape(-1)
    return scipy.linalg.cho_solve(scipy.linalg.cho_factor(gram), rhs)
