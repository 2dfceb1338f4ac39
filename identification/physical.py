"""Physically consistent estimate of the full parameter vector (``--method physical``).

Least squares on the observation matrix, solved in the log-Cholesky parametrisation
(``log_cholesky``): every link has mass > 0 and a positive-definite pseudo-inertia by
construction. Friction coefficients and rotor inertias are kept non-negative by
bounds. The data fix only the base parameters; a prior toward the nominal (CAD)
parameters fixes the rest and keeps the estimate close to the design.

Cost (dimensionless), minimised with ``scipy.optimize.least_squares`` (dogbox, analytic
Jacobian ``W @ d theta / d eta`` by the chain rule)::

    ||sqrt(w) (W theta - tau)||^2 / E_ols
      + prior_weight / n * sum_links [ D(J_k || J0_k) + sum_extras ((x_i - x0_i) / s_i)^2 ]

- ``E_ols`` is the residual energy of the unconstrained least-squares fit (OLS on the
  same columns), so the data term is 1 at the OLS fit and its excess is the relative
  price paid for consistency and for the prior. This is the noise level: like a
  chi-square, the prior's influence shrinks as the data get cleaner or more numerous,
  and ``prior_weight`` means the same on any robot and in any torque units. On
  noise-free data ``E_ols`` is floored at ``RESIDUAL_FLOOR`` times ``||sqrt(w) tau||^2``,
  so the prior is then negligible (the estimate's base projection equals OLS's) yet still
  fixes the unidentifiable directions. The default 0.1 comes from the benchmark
  (docs/benchmarks/physical.md): with the right columns it gave the smallest held-out
  torque error at every noise level tried.
- ``D(J || J0) = tr(J0^-1 J) - log det(J0^-1 J) - 4`` is the log-det (entropic)
  divergence of the link's pseudo-inertia from the nominal one: dimensionless,
  independent of frames and units, infinite on the boundary of the consistent set,
  and convex in the standard parameters, so the whole cost is strictly convex in
  theta and the log-Cholesky solve has no spurious local minimum. For small changes
  ``D`` is about half the squared relative change of J: scaling a whole link by 10 %
  gives D = 0.019.
- A friction or armature value ``x_i`` has scale ``s_i = ||sqrt(w) tau|| / ||sqrt(w) W_i||``,
  the value that alone would explain the whole torque signal: this prior only breaks
  ties (e.g. ``Ia_1`` against the first link's inertia about its axis).

``n`` is the number of links, so ``prior_weight`` weighs the mean per-link divergence
against the data term.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from identification import log_cholesky
from identification.base_parameters import BaseParameters
from identification.log_cholesky import N_LINK
from identification.parameters import standard_parameter_names

EXTRA_PREFIXES = ("fv_", "fc_", "f0_", "Ia_")
RESIDUAL_FLOOR = 1e-12  # relative to the torque energy: the noise-free case


@dataclass
class PhysicalEstimate:
    """A physically consistent full parameter vector and its per-link report."""

    theta: np.ndarray  # full vector over column_names
    base_values: np.ndarray  # base.project(theta)
    links: list[dict]  # per link: link, mass, com, principal_moments, min eig, distance
    success: bool
    cost: float  # data_cost + prior_cost (dimensionless)
    message: str
    data_cost: float = float("nan")  # residual energy / OLS's (>= 1 up to the floor)
    prior_cost: float = float("nan")
    n_evaluations: int = 0
    column_names: list[str] = field(default_factory=list)


def _check_inputs(
    w: np.ndarray,
    tau: np.ndarray,
    base: BaseParameters,
    theta_prior: np.ndarray,
    n_joints: int,
    prior_weight: float,
    weights: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    names = list(base.column_names)
    n_columns = len(names)
    w = np.asarray(w, dtype=float)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    theta_prior = np.asarray(theta_prior, dtype=float).reshape(-1)
    if w.ndim != 2 or w.shape[1] != n_columns:
        raise ValueError(
            f"observation matrix has shape {w.shape}, expected (rows, {n_columns}) "
            "over the base parameters' column names"
        )
    if tau.shape[0] != w.shape[0]:
        raise ValueError(f"{tau.shape[0]} torques for {w.shape[0]} observation rows")
    if theta_prior.shape[0] != n_columns:
        raise ValueError(f"theta_prior has {theta_prior.shape[0]} values, expected {n_columns}")
    if n_joints < 1 or names[: N_LINK * n_joints] != standard_parameter_names(n_joints):
        raise ValueError(f"the first {N_LINK * n_joints} columns must be m_1 ... Izz_{n_joints}")
    for name in names[N_LINK * n_joints :]:
        if not name.startswith(EXTRA_PREFIXES):
            raise ValueError(f"unknown column '{name}' (expected fv_j, fc_j, f0_j or Ia_j)")
    for label, array in (("observation matrix", w), ("torque", tau), ("theta_prior", theta_prior)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{label} has a NaN or infinite value")
    if not (np.isfinite(prior_weight) and prior_weight > 0):
        raise ValueError(f"prior_weight must be positive, got {prior_weight}")
    if weights is None:
        sqrt_w = np.ones(w.shape[0])
    else:
        weights = np.asarray(weights, dtype=float).reshape(-1)
        if weights.shape[0] != w.shape[0]:
            raise ValueError(f"{weights.shape[0]} weights for {w.shape[0]} observation rows")
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError("weights must be finite and non-negative")
        sqrt_w = np.sqrt(weights)
    return w, tau, theta_prior, sqrt_w


def compress(w: np.ndarray, tau: np.ndarray, sqrt_w: np.ndarray) -> np.ndarray:
    """R of a thin QR of ``sqrt(w) [W | tau]``: the same quadratic form in at most p+1 rows.

    ``||sqrt(w) (W theta - tau)||^2 = ||R[:, :-1] theta - R[:, -1]||^2`` exactly.
    """
    return np.linalg.qr(np.hstack([w, tau[:, None]]) * sqrt_w[:, None], mode="r")


def ols_residual_energy(r: np.ndarray) -> float:
    """Residual energy of the unconstrained least-squares fit of the compressed system."""
    theta = np.linalg.lstsq(r[:, :-1], r[:, -1], rcond=None)[0]
    residual = r[:, :-1] @ theta - r[:, -1]
    return float(residual @ residual)


def extra_scales(r: np.ndarray, n_std: int) -> np.ndarray:
    """Prior scale of each friction or armature column (see the module docstring)."""
    tau_norm = float(np.linalg.norm(r[:, -1]))
    scales = np.ones(r.shape[1] - 1 - n_std)
    for i, index in enumerate(range(n_std, r.shape[1] - 1)):
        column_norm = float(np.linalg.norm(r[:, index]))
        if column_norm > 0 and tau_norm > 0:
            scales[i] = tau_norm / column_norm
    return scales


def nominal_links(theta_prior: np.ndarray, n_joints: int) -> np.ndarray:
    """The prior's link parameters made consistent (eigenvalue floor), (n, 10)."""
    return np.array(
        [log_cholesky.nearest_consistent(theta_prior[N_LINK * k : N_LINK * (k + 1)])
         for k in range(n_joints)]
    )


class PhysicalProblem:
    """The least-squares problem of ``physical_estimate`` in the variables
    ``x = [eta_1 .. eta_n, extras]`` (log-Cholesky parameters per link, then the friction
    and armature values): ``cost(x) = ||residuals(x)||^2``."""

    def __init__(
        self,
        w: np.ndarray,
        tau: np.ndarray,
        base: BaseParameters,
        theta_prior: np.ndarray,
        n_joints: int,
        prior_weight: float = 0.1,
        weights: np.ndarray | None = None,
    ):
        w, tau, theta_prior, sqrt_w = _check_inputs(
            w, tau, base, theta_prior, n_joints, prior_weight, weights
        )
        self.base = base
        self.n_joints = n_joints
        self.n_columns = len(base.column_names)
        self.n_std = N_LINK * n_joints
        r = compress(w, tau, sqrt_w)
        self.ols_energy = ols_residual_energy(r)
        tau_energy = float(r[:, -1] @ r[:, -1])
        data_norm = float(np.sqrt(max(self.ols_energy, RESIDUAL_FLOOR * tau_energy))) or 1.0
        self.r_w, self.r_tau = r[:, :-1] / data_norm, r[:, -1] / data_norm
        self.prior_factor = np.sqrt(prior_weight / n_joints)
        self.extra_factor = self.prior_factor / extra_scales(r, self.n_std)
        self.extra_prior = theta_prior[self.n_std :]
        self.nominal = nominal_links(theta_prior, n_joints)
        self.eta_nominal = np.concatenate(
            [log_cholesky.from_dynamic_parameters(b) for b in self.nominal]
        )
        self.u_ref_inv = [
            np.linalg.inv(log_cholesky.upper_factor(self.eta_nominal[self._link(k)])[0])
            for k in range(n_joints)
        ]
        self.x0 = np.concatenate(
            [self.eta_nominal, _initial_extras(r, self.nominal.reshape(-1), self.n_std)]
        )
        self._cache: dict[bytes, tuple[np.ndarray, ...]] = {}

    @staticmethod
    def _link(k: int) -> slice:
        return slice(N_LINK * k, N_LINK * (k + 1))

    def theta(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The full parameter vector at ``x`` and ``d theta / d x``."""
        n_columns, n_std = self.n_columns, self.n_std
        theta = np.empty(n_columns)
        dtheta = np.zeros((n_columns, n_columns))
        for k in range(self.n_joints):
            sl = self._link(k)
            theta[sl] = log_cholesky.to_dynamic_parameters(x[sl])
            dtheta[sl, sl] = log_cholesky.jacobian(x[sl])
        theta[n_std:] = x[n_std:]
        dtheta[n_std:, n_std:] = np.eye(n_columns - n_std)
        return theta, dtheta

    def prior(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The prior's residuals at ``x`` and their Jacobian."""
        n_std = self.n_std
        res = np.empty(self.n_columns)
        jac = np.zeros((self.n_columns, self.n_columns))
        for k in range(self.n_joints):
            sl = self._link(k)
            res[sl], jac[sl, sl] = log_cholesky.divergence_residuals(x[sl], self.u_ref_inv[k])
        res[:n_std] *= self.prior_factor
        jac[:n_std] *= self.prior_factor
        res[n_std:] = self.extra_factor * (x[n_std:] - self.extra_prior)
        jac[n_std:, n_std:] = np.diag(self.extra_factor)
        return res, jac

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._cache:
            self._cache.clear()
            self._cache[key] = (*self.theta(x), *self.prior(x))
        return self._cache[key]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """Data residuals (compressed, relative) then prior residuals."""
        theta, _, res_prior, _ = self._evaluate(x)
        return np.concatenate([self.r_w @ theta - self.r_tau, res_prior])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d residuals / d x by the chain rule: ``W d theta / d x`` on top of the prior's."""
        _, dtheta, _, jac_prior = self._evaluate(x)
        return np.vstack([self.r_w @ dtheta, jac_prior])

    def costs(self, x: np.ndarray) -> tuple[float, float]:
        """(data cost, prior cost) at ``x``."""
        theta, _, res_prior, _ = self._evaluate(x)
        return (float(np.sum((self.r_w @ theta - self.r_tau) ** 2)),
                float(np.sum(res_prior**2)))


def physical_estimate(
    w: np.ndarray,
    tau: np.ndarray,
    base: BaseParameters,
    theta_prior: np.ndarray,
    n_joints: int,
    prior_weight: float = 0.1,
    weights: np.ndarray | None = None,
    tol: float = 1e-12,
    max_evaluations: int = 2000,
) -> PhysicalEstimate:
    """Physically consistent least-squares estimate of the full parameter vector.

    ``w`` (rows, n_columns) is the observation matrix over ``base.column_names``, ``tau``
    the stacked torques (N m), ``theta_prior`` the nominal full vector (friction and
    armature priors are usually 0; an inconsistent nominal link is first moved to the
    nearest consistent one), ``weights`` optional per-row weights, ``prior_weight`` the
    weight of the prior (see the module docstring). Every link of the result has
    mass > 0 and a positive-definite pseudo-inertia; friction and armature values are
    non-negative. Deterministic.
    """
    problem = PhysicalProblem(w, tau, base, theta_prior, n_joints, prior_weight, weights)
    n_std, n_columns = problem.n_std, problem.n_columns
    lower = np.concatenate([np.full(n_std, -np.inf), np.zeros(n_columns - n_std)])
    with np.errstate(over="ignore", invalid="ignore"):
        result = scipy.optimize.least_squares(
            problem.residuals,
            problem.x0,
            jac=problem.jacobian,
            bounds=(lower, np.full(n_columns, np.inf)),
            method="dogbox",
            x_scale=1.0,
            ftol=tol,
            xtol=tol,
            gtol=tol,
            max_nfev=max_evaluations,
        )
    x = result.x.copy()
    x[n_std:] = np.maximum(x[n_std:], 0.0)
    theta = problem.theta(x)[0]
    data_cost, prior_cost = problem.costs(x)
    bad = log_cholesky.inconsistent_links(theta, n_joints)
    success = bool(result.status > 0) and not bad
    message = str(result.message)
    if bad:
        message += "; " + "; ".join(f"link {k}: {why}" for k, why in bad)
    return PhysicalEstimate(
        theta=theta,
        base_values=base.project(theta),
        links=link_report(theta, problem.nominal, n_joints),
        success=success,
        cost=data_cost + prior_cost,
        message=message,
        data_cost=data_cost,
        prior_cost=prior_cost,
        n_evaluations=int(result.nfev),
        column_names=list(base.column_names),
    )


def _initial_extras(r: np.ndarray, theta_std: np.ndarray, n_std: int) -> np.ndarray:
    """Non-negative least-squares friction and armature values given the nominal links."""
    if r.shape[1] - 1 == n_std:
        return np.zeros(0)
    rhs = r[:, -1] - r[:, :n_std] @ theta_std
    return np.maximum(scipy.optimize.lsq_linear(r[:, n_std:-1], rhs, bounds=(0.0, np.inf)).x, 0)


def link_report(theta: np.ndarray, nominal: np.ndarray, n_joints: int) -> list[dict]:
    """Per link (1-based): mass (kg), CoM (m), principal moments about the CoM (kg m^2,
    ascending), the smallest pseudo-inertia eigenvalue, and the distance to the nominal
    link: ``sqrt(D(J || J0))`` (dimensionless; ``divergence_to_nominal`` is D itself).
    """
    out = []
    for k in range(n_joints):
        block = theta[N_LINK * k : N_LINK * (k + 1)]
        ok, reason = log_cholesky.is_physically_consistent(block)
        if ok:
            _, com, inertia_c = log_cholesky.inertia_about_com(block)
            moments = np.linalg.eigvalsh(inertia_c)
            divergence = log_cholesky.log_det_divergence(block, nominal[k])
        else:
            com = np.full(3, np.nan) if block[0] == 0 else block[1:4] / block[0]
            moments = np.full(3, np.nan)
            divergence = float("inf")
        out.append(
            {
                "link": k + 1,
                "mass": float(block[0]),
                "com": [float(v) for v in com],
                "principal_moments": [float(v) for v in moments],
                "min_pseudo_inertia_eigenvalue": float(
                    np.linalg.eigvalsh(log_cholesky.pseudo_inertia(block))[0]
                ),
                "distance_to_nominal": float(np.sqrt(divergence)),
                "divergence_to_nominal": divergence,
                "consistent": ok,
                "reason": reason,
            }
        )
    return out
