"""Least-squares estimators of the base parameters (paper eq. 21, 25, 26).

All estimators take the base regressor ``w_base`` (rows sample-major: ``n_joints``
rows per sample, see ``regressor``), the stacked torques ``tau`` (N m) and the
number of joints, and return an ``Estimate``. Standard deviations come from the
usual linear-regression covariance: the residual variance estimated with the
degrees of freedom left (``sigma^2 = |r|^2 / (rows - dof)``) times the estimator's
sensitivity matrix.

- ``ols``: ordinary least squares (eq. 21 on the full-column-rank base regressor).
- ``wls``: weighted least squares; per-joint noise variances from the OLS residuals,
  rows weighted by ``1 / sigma_j``, re-solved (optionally iterated).
- ``ridge``: ``(W^T W + eps I)^-1 W^T tau`` (eq. 26); ``eps`` given, or chosen by
  generalised cross-validation (GCV).
- ``svd``: truncated SVD (eq. 25): singular values below ``rtol * s_max`` dropped.

``check_conditioning`` refuses a base regressor that is rank deficient or whose
condition number exceeds a threshold (``DEFAULT_MAX_CONDITION``): such data do not
excite every base parameter, and any estimator's answer would be noise. The threshold
applies to the smaller of the raw condition number and the one with the columns scaled
to unit norm (``equilibrated_condition``): a parameter's unit or size (the inertia of a 20 g wrist
link, in kg m^2, next to a 2 kg mass) says nothing about how well the data excite it,
and unit columns are within a factor sqrt(columns) of the best scaling (van der Sluis),
so a log refused by it is ill-conditioned in every unit. The raw condition number is
the one reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from identification.errors import DataError, InputError

METHODS = ("ols", "wls", "ridge", "svd")
# Well-excited runs give condition numbers of about 10-450 (HUBO, panda, ur5, with and without
# friction columns); data that do not excite the robot give 1e7 and more, and with realistic
# torque noise the estimates are already off by several times their size from 1e4 on (see
# docs/design/identification.md). 1e4 leaves a factor of 20 above the well-excited runs.
DEFAULT_MAX_CONDITION = 1e4
# A base parameter is "poorly identified" when its standard deviation is more than half its
# magnitude: the value is within two standard deviations of zero, so the data do not tell
# it from zero at the usual 95 % level (docs/design/identification.md, "Poorly identified").
POORLY_IDENTIFIED_PERCENT = 50.0  # relative standard deviation, %


def poorly_identified(relative_std_percent: float | None) -> bool:
    """True when a base parameter's relative standard deviation (%, ``100 std / |value|``)
    is above ``POORLY_IDENTIFIED_PERCENT`` or unknown (None, infinite or NaN): the one rule
    of params.json's ``poorly_identified``, the CLI and the report."""
    if relative_std_percent is None:
        return True
    value = float(relative_std_percent)
    return not value <= POORLY_IDENTIFIED_PERCENT


@dataclass
class Estimate:
    """Base parameter estimate, its uncertainty and the fit quality."""

    method: str
    base_values: np.ndarray  # (n_base,)
    base_std: np.ndarray  # (n_base,) standard deviations, in the parameters' units
    relative_std_percent: np.ndarray  # 100 std / |value| (inf where value == 0)
    residual_rms: np.ndarray  # (n_joints,) RMS of tau - W theta per joint, N m
    condition_number: float  # of the (unweighted) base regressor
    covariance: np.ndarray  # (n_base, n_base)
    extras: dict[str, Any] = field(default_factory=dict)

    def with_variance_scaled(self, factor: float) -> Estimate:
        """The same estimate with its covariance multiplied by ``factor`` (std by sqrt)."""
        std = self.base_std * np.sqrt(factor)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            rel = np.where(self.base_values != 0.0, 100.0 * std / np.abs(self.base_values), np.inf)
        return Estimate(self.method, self.base_values, std, rel, self.residual_rms,
                        self.condition_number, self.covariance * factor,
                        {**self.extras, "variance_inflation": float(factor)})

    def summary(self) -> dict[str, Any]:
        """JSON-able scalars: method, condition number, residual RMS, extras."""
        return {
            "method": self.method,
            "condition_number": float(self.condition_number),
            "residual_rms": [float(v) for v in self.residual_rms],
            **{k: v for k, v in self.extras.items() if np.isscalar(v) or v is None},
        }


def _check(w_base: np.ndarray, tau: np.ndarray, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(w_base, dtype=float)
    y = np.asarray(tau, dtype=float).reshape(-1)
    if w.ndim != 2:
        raise ValueError(f"base regressor must be 2-D, got shape {w.shape}")
    if w.shape[0] != y.shape[0]:
        raise ValueError(f"base regressor has {w.shape[0]} rows but tau has {y.shape[0]} values")
    if n_joints < 1 or w.shape[0] % n_joints:
        raise ValueError(
            f"{w.shape[0]} rows are not a whole number of samples of {n_joints} joints"
        )
    if w.shape[0] < w.shape[1]:
        raise ValueError(
            f"{w.shape[0]} equations for {w.shape[1]} base parameters: need at least as many"
        )
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(y))):
        raise DataError("regressor or torques contain NaN or inf")
    return w, y


def per_joint_rms(residual: np.ndarray, n_joints: int) -> np.ndarray:
    """RMS over samples of a sample-major stacked residual, one value per joint."""
    r = np.asarray(residual, dtype=float).reshape(-1, n_joints)
    return np.sqrt(np.mean(r**2, axis=0))


def condition_number(w: np.ndarray) -> float:
    """Ratio of the largest to the smallest singular value (inf if rank deficient)."""
    s = np.linalg.svd(w, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def numerical_rank(s: np.ndarray, shape: tuple[int, int]) -> int:
    """Rank from singular values ``s`` (descending) of a matrix of ``shape``: NumPy's rule."""
    if not s.size or not s[0] > 0:
        return 0
    return int(np.sum(s > s[0] * max(shape) * np.finfo(float).eps))


def equilibrated_condition(w: np.ndarray) -> float:
    """Condition number of ``w`` with each column scaled to unit norm (inf when a column is
    zero or the scaled matrix is rank deficient)."""
    w = np.asarray(w, dtype=float)
    norms = np.linalg.norm(w, axis=0)
    if not np.all(norms > 0):
        return float("inf")
    s = np.linalg.svd(w / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def weakest_combination(w: np.ndarray, names: list[str] | None, terms: int = 4) -> str:
    """The base parameter combination the data excite least, as text: the right singular
    vector of the smallest singular value of ``w`` with unit columns, its ``terms`` largest
    entries (coefficients of the unit columns, the largest 1 in size), e.g.
    ``Izz_2 - 0.998 Ia_2 (+2 smaller terms; singular value 4.1e-06 of the unit columns)``;
    "" without ``names``."""
    w = np.asarray(w, dtype=float)
    if names is None or len(names) != w.shape[1] or not w.size:
        return ""
    norms = np.linalg.norm(w, axis=0)
    _, s, vt = np.linalg.svd(w / np.where(norms > 0, norms, 1.0), full_matrices=False)
    v = vt[-1] / np.abs(vt[-1]).max()
    if v[np.argmax(np.abs(v))] < 0:
        v = -v
    order = [int(j) for j in np.argsort(-np.abs(v)) if abs(v[j]) >= 1e-3]
    text = ""
    for k, j in enumerate(order[:terms]):
        size = abs(v[j])
        sign = "-" if v[j] < 0 else ("+" if k else "")
        coefficient = "" if abs(size - 1.0) < 5e-4 else f"{size:.3g} "
        text += f"{' ' if k else ''}{sign}{' ' if k else ''}{coefficient}{names[j]}"
    rest = len(order) - terms
    more = f"+{rest} smaller term{'s' if rest > 1 else ''}; " if rest > 0 else ""
    return f"{text} ({more}singular value {s[-1]:.2g} of the unit columns)"


def rank_deficient(rank: int, cond: float, w: np.ndarray, names: list[str] | None) -> DataError:
    """The refusal of a rank-deficient base regressor ``w`` (or its R factor: the same
    column norms), naming with ``names`` the columns the data leave at zero (a joint that
    never moves: its friction and rotor-inertia columns) and the least excited combination."""
    w = np.asarray(w, dtype=float)
    detail = ""
    if names is not None and len(names) == w.shape[1] and w.size:
        norms = np.linalg.norm(w, axis=0)
        empty = [names[j] for j in np.flatnonzero(norms <= 1e-12 * max(norms.max(), 1e-300))]
        if empty:
            shown = ", ".join(empty[:8]) + (f" (+{len(empty) - 8} more)" if len(empty) > 8 else "")
            detail = f"; no signal at all in {shown}"
        else:
            detail = f"; least excited: {weakest_combination(w, names)}"
    return DataError(f"base regressor is rank deficient (rank {rank} of {w.shape[1]}, "
                     f"condition number {cond:.3g}{detail}): the data do not excite every "
                     "base parameter", value=cond)


def refuse_ill_conditioned(cond: float, scaled: float, max_cond: float,
                           weakest: str = "") -> None:
    """DataError when the column-scaled condition number ``scaled`` exceeds ``max_cond``;
    ``weakest``: the least excited combination (``weakest_combination``), named."""
    if scaled > max_cond:
        raise DataError(
            f"base regressor is ill-conditioned (condition number {cond:.3g}, {scaled:.3g} with "
            f"its columns scaled to unit norm > {max_cond:.3g}"
            + (f"; least excited: {weakest}" if weakest else "")
            + "): the data do not excite every base parameter well enough",
            value=scaled, limit=max_cond
        )


def check_conditioning(w_base: np.ndarray, max_cond: float = DEFAULT_MAX_CONDITION,
                       names: list[str] | None = None) -> float:
    """The condition number of the base regressor; ValueError if it is rank deficient or
    both its condition number and the one with unit columns (``equilibrated_condition``)
    exceed ``max_cond`` (``inf``: only rank deficiency is refused); ``names``: the base
    parameters', so that the refusal names the least excited combination."""
    if not (isinstance(max_cond, (int, float)) and max_cond >= 1):
        raise InputError(f"maximum condition number must be a number >= 1, got {max_cond}",
                         value=max_cond)
    w = np.asarray(w_base, dtype=float)
    s = np.linalg.svd(w, compute_uv=False)
    rank = numerical_rank(s, w.shape)
    cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
    if rank < w.shape[1]:
        raise rank_deficient(rank, cond, w, names)
    if cond > max_cond:
        scaled = equilibrated_condition(w)
        refuse_ill_conditioned(cond, scaled, max_cond,
                               weakest_combination(w, names) if scaled > max_cond else "")
    return cond


def _finish(
    method: str,
    values: np.ndarray,
    covariance: np.ndarray,
    w: np.ndarray,
    y: np.ndarray,
    n_joints: int,
    cond: float,
    extras: dict[str, Any],
) -> Estimate:
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rel = np.where(values != 0.0, 100.0 * std / np.abs(values), np.inf)
    residual = y - w @ values
    return Estimate(
        method=method,
        base_values=values,
        base_std=std,
        relative_std_percent=rel,
        residual_rms=per_joint_rms(residual, n_joints),
        condition_number=cond,
        covariance=covariance,
        extras=extras,
    )


def _svd(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u, s, vt = np.linalg.svd(w, full_matrices=False)
    return u, s, vt


def _residual_variance(residual: np.ndarray, dof: float) -> float:
    rows = residual.shape[0]
    return float(residual @ residual) / max(rows - dof, 1.0)


def ols(w_base: np.ndarray, tau: np.ndarray, n_joints: int) -> Estimate:
    """Ordinary least squares (eq. 21) with covariance ``sigma^2 (W^T W)^-1``."""
    w, y = _check(w_base, tau, n_joints)
    u, s, vt = _svd(w)
    if s[-1] <= s[0] * 1e-14:
        raise DataError(
            f"base regressor is rank deficient (condition number {s[0] / max(s[-1], 1e-300):.3g});"
            " the data do not excite every base parameter"
        )
    values = vt.T @ ((u.T @ y) / s)
    sigma2 = _residual_variance(y - w @ values, w.shape[1])
    covariance = sigma2 * (vt.T / s**2) @ vt
    return _finish("ols", values, covariance, w, y, n_joints, float(s[0] / s[-1]),
                   {"sigma": float(np.sqrt(sigma2))})


def wls(
    w_base: np.ndarray, tau: np.ndarray, n_joints: int, iterations: int | None = None,
    tol: float = 1e-3,
) -> Estimate:
    """Weighted least squares: rows of joint j weighted by ``1/sigma_j``.

    ``sigma_j^2`` is the residual variance of joint j (with the degrees of freedom
    shared out evenly between joints), first from OLS, then from the previous
    weighted fit: ``iterations`` times, or by default until no ``sigma_j`` changes
    by more than ``tol`` (relative; at most 20 rounds; the first OLS residuals
    leak the noisiest joint's error into the others). Covariance ``(W^T S^-1 W)^-1``.
    """
    w, y = _check(w_base, tau, n_joints)
    first = ols(w, y, n_joints)
    values = first.base_values
    rows, p = w.shape
    n_samples = rows // n_joints
    rounds = 20 if iterations is None else max(int(iterations), 1)
    previous = None
    done = 0
    for done in range(1, rounds + 1):
        r = (y - w @ values).reshape(n_samples, n_joints)
        sigma = np.sqrt(np.sum(r**2, axis=0) / max(n_samples - p / n_joints, 1.0))
        if not sigma.max() > 0:  # an exact fit: nothing to weight, no uncertainty
            return _finish("wls", values, np.zeros((p, p)), w, y, n_joints,
                           first.condition_number,
                           {"joint_sigma": [0.0] * n_joints, "iterations": done})
        sigma = np.maximum(sigma, float(sigma.max()) * 1e-6)  # bound the weight ratio
        weights = np.tile(1.0 / sigma, n_samples)
        u, s, vt = _svd(w * weights[:, None])
        values = vt.T @ ((u.T @ (y * weights)) / s)
        if previous is not None and iterations is None:
            if np.max(np.abs(sigma - previous) / sigma) < tol:
                break
        previous = sigma
    covariance = (vt.T / s**2) @ vt
    return _finish("wls", values, covariance, w, y, n_joints, first.condition_number,
                   {"joint_sigma": [float(v) for v in sigma], "iterations": done})


def gcv_score(s: np.ndarray, beta: np.ndarray, rows: int, outside: float, epsilon: float
              ) -> float:
    """GCV(eps) = rows |r|^2 / (rows - tr H)^2 of ridge at ``epsilon`` (see ``gcv_epsilon``)."""
    s2 = s**2
    f = epsilon / (s2 + epsilon)  # 1 - filter factor
    residual2 = outside + float(np.sum((f * beta) ** 2))
    trace_h = float(np.sum(s2 / (s2 + epsilon)))
    return rows * residual2 / max(rows - trace_h, 1e-12) ** 2


def ridge_gcv_score(w_base: np.ndarray, tau: np.ndarray, n_joints: int, epsilon: float
                    ) -> float:
    """The GCV score of ridge regression on ``(w_base, tau)`` at ``epsilon``."""
    w, y = _check(w_base, tau, n_joints)
    u, s, _ = _svd(w)
    beta = u.T @ y
    return gcv_score(s, beta, w.shape[0], max(float(y @ y - beta @ beta), 0.0), epsilon)


def gcv_epsilon(s: np.ndarray, beta: np.ndarray, rows: int, outside: float) -> float:
    """Ridge parameter minimising the generalised cross-validation score.

    ``s``: singular values of W; ``beta = U^T tau``; ``outside``: the squared norm of
    the part of tau outside the range of W. GCV(eps) = rows |r|^2 / (rows - tr H)^2.
    """
    s2 = s**2

    def score(log_eps: float) -> float:
        return gcv_score(s, beta, rows, outside, float(np.exp(log_eps)))

    lo = np.log(max(s2[-1], 1e-300) * 1e-14)  # down to round-off: noise-free data
    hi = np.log(s2[0] * 1e2)
    grid = np.linspace(lo, hi, 161)
    scores = np.array([score(g) for g in grid])
    k = int(np.argmin(scores))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    if b > a:
        best = scipy.optimize.minimize_scalar(score, bounds=(a, b), method="bounded")
        if best.fun <= scores[k]:
            return float(np.exp(best.x))
    return float(np.exp(grid[k]))


def ridge(
    w_base: np.ndarray, tau: np.ndarray, n_joints: int, epsilon: float | None = None
) -> Estimate:
    """Ridge regression (eq. 26). ``epsilon`` (units of W^T W) or None for GCV."""
    w, y = _check(w_base, tau, n_joints)
    u, s, vt = _svd(w)
    beta = u.T @ y
    outside = max(float(y @ y - beta @ beta), 0.0)
    chosen_by = "given"
    if epsilon is None:
        epsilon = gcv_epsilon(s, beta, w.shape[0], outside)
        chosen_by = "gcv"
    epsilon = float(epsilon)
    if not (np.isfinite(epsilon) and epsilon >= 0):
        raise InputError(f"ridge epsilon must be a finite number >= 0, got {epsilon}",
                         value=epsilon)
    g = s / (s**2 + epsilon)
    values = vt.T @ (g * beta)
    trace_h = float(np.sum(s**2 / (s**2 + epsilon)))
    sigma2 = _residual_variance(y - w @ values, trace_h)
    covariance = sigma2 * (vt.T * g**2) @ vt
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return _finish("ridge", values, covariance, w, y, n_joints, cond,
                   {"epsilon": epsilon, "epsilon_chosen_by": chosen_by,
                    "effective_dof": trace_h, "sigma": float(np.sqrt(sigma2))})


def truncated_svd(
    w_base: np.ndarray, tau: np.ndarray, n_joints: int, rtol: float = 1e-8
) -> Estimate:
    """Truncated SVD (eq. 25): keep singular values above ``rtol * s_max``.

    ``extras``: the kept ``rank``, the number ``dropped`` and the condition number of
    the kept part (``truncated_condition_number``); ``condition_number`` is that of
    the whole matrix."""
    w, y = _check(w_base, tau, n_joints)
    if not (np.isfinite(rtol) and 0 <= rtol < 1):
        raise InputError(f"svd relative tolerance must be in [0, 1), got {rtol}", value=rtol)
    u, s, vt = _svd(w)
    if not s[0] > 0:
        raise DataError("base regressor is zero: the data do not excite any parameter")
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    keep = s > rtol * s[0]
    rank = int(np.sum(keep))
    u, s_r, vt = u[:, keep], s[keep], vt[keep]
    values = vt.T @ ((u.T @ y) / s_r)
    sigma2 = _residual_variance(y - w @ values, rank)
    covariance = sigma2 * (vt.T / s_r**2) @ vt
    return _finish("svd", values, covariance, w, y, n_joints, cond,
                   {"rank": rank, "n_columns": int(w.shape[1]),
                    "dropped": int(w.shape[1] - rank),
                    "truncated_condition_number": float(s_r[0] / s_r[-1]),
                    "rtol": float(rtol), "sigma": float(np.sqrt(sigma2))})


def estimate(
    method: str, w_base: np.ndarray, tau: np.ndarray, n_joints: int, **options: Any
) -> Estimate:
    """Dispatch to ``ols``, ``wls`` (``iterations``), ``ridge`` (``epsilon``) or ``svd``
    (``rtol``); options that do not apply to the method are refused."""
    given = method_options(method, options)
    function = {"ols": ols, "wls": wls, "ridge": ridge, "svd": truncated_svd}[method]
    return function(w_base, tau, n_joints, **given)


METHOD_OPTIONS = {"ols": (), "wls": ("iterations",), "ridge": ("epsilon",), "svd": ("rtol",)}


def method_options(method: str, options: dict[str, Any]) -> dict[str, Any]:
    """The options given (not None) for ``method``; ValueError for an unknown method or an
    option that does not apply to it."""
    if method not in METHOD_OPTIONS:
        raise InputError(f"unknown estimation method '{method}' (known: {', '.join(METHODS)})",
                         value=method)
    given = {k: v for k, v in options.items() if v is not None}
    extra = sorted(set(given) - set(METHOD_OPTIONS[method]))
    if extra:
        raise InputError(f"option '{extra[0]}' does not apply to method '{method}'",
                         value=extra[0])
    return given
