"""The convex problem behind ``physical.physical_estimate`` at one prior weight, and its solver.

Variables: the full parameter vector ``theta`` (standard parameters of every link, then
the friction and armature values). Cost (dimensionless, chi-square units)::

    f(theta) = excess(theta) + prior_weight * prior(theta),   extras >= 0 (f0 signed),
    excess(theta) = chi2(theta) - chi2(OLS) = ||A (theta - theta_ols)||^2,
    prior(theta)  = sum_links S(J_k, J0_k) + sum_extras ((x_i - x0_i) / s_i)^2.

- ``chi2(theta) = ||sqrt(w) (W theta - tau)||^2 / sigma^2``: residual energy in units of the
  torque noise variance ``sigma^2 = E_ols / (rows - n_base)``, estimated from the residual
  ``E_ols`` of ordinary least squares on the same columns; ``excess`` is how much worse
  than OLS ``theta`` fits (1 = one noise variance). ``A`` is the R factor of a QR of
  ``sqrt(w) [W_base | tau]`` times the base projection, divided by sigma (the same
  quadratic form in p + 1 rows; ``compress_base``), so an iteration costs the same for
  any number of samples, and a streamed reduction gives the same factor. On noise-free
  data ``E_ols`` is floored at ``RESIDUAL_FLOOR`` times the torque energy.
- ``S(J, J0) = [D(J || J0) + D(J0 || J)] / 2 = [tr(J0^-1 J) + tr(J^-1 J0)] / 2 - 4``: the
  symmetrised log-det divergence of a link's pseudo-inertia ``J`` (linear in the link's
  ten parameters) from the nominal one, ``D(J || J0) = tr(J0^-1 J) - log det(J0^-1 J) - 4``
  (``log_cholesky.symmetric_divergence``). It is convex in theta (``tr(J^-1 J0)`` is) and
  infinite on the boundary of the consistent set, so it is also the barrier that keeps
  every link a rigid body: ``f`` is strictly convex on the open set of consistent theta
  with extras >= 0. Symmetric in scale, ``S(s J0, J0) = 2 (s + 1/s - 2)``: a link 3x too
  light is as far from its prior as one 3x too heavy, as the plausibility range
  (0.3x-3x) judges them. The one-sided ``D`` grows only like ``-4 log s`` as a link
  vanishes (``D(s J0 || J0) = 4 (s - 1 - log s)``: 3x light 1.7, 3x heavy 3.6), so the
  prior itself preferred emptying a light link to growing another (design note). To
  second order ``S`` equals ``D`` (the weight keeps its meaning near the prior).
- ``s_i = ||sqrt(w) tau|| / ||sqrt(w) W_i||``: the friction or armature value that alone
  would explain the whole torque (a tie breaker, e.g. ``Ia_1`` against ``Izz_1``).

``solve`` minimises ``f`` by damped Newton steps in theta (exact gradient and Hessian;
Hessian of ``tr(J^-1 J0)``: ``tr(F_i F_j G) + tr(F_j F_i G)``, ``F_i = J^-1 E_i``,
``G = J^-1 J0``), projected on ``extras >= 0`` with
the extras held at 0 whose gradient pushes them below (projected Newton), and a
backtracking line search that keeps every pseudo-inertia positive definite. Each step
is solved as a least-squares problem in the square roots of the data and prior
Hessians, never by forming the Hessian (whose condition number reaches 1e20 on clean
data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from identification.errors import InputError
from identification.physical import log_cholesky
from identification.physical.log_cholesky import N_LINK
from identification.regressor.base_parameters import BaseParameters
from identification.regressor.parameters import standard_parameter_names

EXTRA_PREFIXES = ("fv_", "fc_", "f0_", "Ia_")
SIGNED_PREFIXES = ("f0_",)  # a constant friction offset may have either sign
RESIDUAL_FLOOR = 1e-12  # relative to the torque energy: the noise-free case
# noise variances: a predicted decrease left when rounding stops the line search that
# no choice on the weight path can see (the fit bound is at least one noise variance,
# the held-out standard errors of the order of one or more)
STALL_TOLERANCE = 0.05
# d J / d theta10: pseudo_inertia is linear in the ten parameters
BASIS = np.array([log_cholesky.pseudo_inertia(e) for e in np.eye(N_LINK)])  # (10, 4, 4)


def check_inputs(
    w: np.ndarray,
    tau: np.ndarray,
    base: BaseParameters,
    theta_prior: np.ndarray,
    n_joints: int,
    weights: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validated arrays ``(w, tau, theta_prior, sqrt_weights)``; InputError naming the fault."""
    names = list(base.column_names)
    n_columns = len(names)
    w = np.asarray(w, dtype=float)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    theta_prior = np.asarray(theta_prior, dtype=float).reshape(-1)
    if w.ndim != 2 or w.shape[1] != n_columns:
        raise InputError(
            f"observation matrix has shape {w.shape}, expected (rows, {n_columns}) "
            "over the base parameters' column names"
        )
    if tau.shape[0] != w.shape[0]:
        raise InputError(f"{tau.shape[0]} torques for {w.shape[0]} observation rows")
    if theta_prior.shape[0] != n_columns:
        raise InputError(f"theta_prior has {theta_prior.shape[0]} values, expected {n_columns}")
    if n_joints < 1 or names[: N_LINK * n_joints] != standard_parameter_names(n_joints):
        raise InputError(f"the first {N_LINK * n_joints} columns must be m_1 ... Izz_{n_joints}")
    for name in names[N_LINK * n_joints :]:
        if not name.startswith(EXTRA_PREFIXES):
            raise InputError(f"unknown column '{name}' (expected fv_j, fc_j, f0_j or Ia_j)")
    for label, array in (("observation matrix", w), ("torque", tau), ("theta_prior", theta_prior)):
        if not np.all(np.isfinite(array)):
            raise InputError(f"{label} has a NaN or infinite value")
    if weights is None:
        sqrt_w = np.ones(w.shape[0])
    else:
        weights = np.asarray(weights, dtype=float).reshape(-1)
        if weights.shape[0] != w.shape[0]:
            raise InputError(f"{weights.shape[0]} weights for {w.shape[0]} observation rows")
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise InputError("weights must be finite and non-negative")
        sqrt_w = np.sqrt(weights)
    return w, tau, theta_prior, sqrt_w


def check_factor(
    factor: np.ndarray,
    n_rows: int | None,
    base: BaseParameters,
    theta_prior: np.ndarray,
    n_joints: int,
    dense: tuple,
) -> tuple[np.ndarray, int, np.ndarray]:
    """Validated ``(factor, n_rows, theta_prior)`` of a compressed problem."""
    if any(x is not None for x in dense):
        raise InputError("give either the observation matrix and torques or a factor, not both")
    r = np.asarray(factor, dtype=float)
    if r.ndim != 2 or r.shape[1] < 2:
        raise InputError(f"factor has shape {r.shape}, expected (k, n_columns + 1)")
    _, _, theta_prior, _ = check_inputs(r[:, :-1], r[:, -1], base, theta_prior, n_joints, None)
    if isinstance(n_rows, bool) or not isinstance(n_rows, (int, np.integer)) or n_rows < 1:
        raise InputError(f"n_rows must be the whole number of equations >= 1, got {n_rows!r}")
    return r, int(n_rows), theta_prior


def compress(w: np.ndarray, tau: np.ndarray, sqrt_w: np.ndarray) -> np.ndarray:
    """R of a thin QR of ``sqrt(w) [W | tau]``: the same quadratic form in at most p+1 rows.

    ``||sqrt(w) (W theta - tau)||^2 = ||R[:, :-1] theta - R[:, -1]||^2`` exactly.
    """
    return np.linalg.qr(np.hstack([w, tau[:, None]]) * sqrt_w[:, None], mode="r")


def compress_base(w: np.ndarray, tau: np.ndarray, sqrt_w: np.ndarray,
                  base: BaseParameters) -> np.ndarray:
    """``compress`` through the base columns: ``[R_b K | Q_b^T tau; 0 | rho]`` from a QR of
    ``sqrt(w) [W_base | tau]``, with ``K = base.projection`` (``W = W_base K``).

    The full W holds the dependent directions only as round-off (singular values near
    1e-14 of the largest), which a least-squares solve on ``compress(w, ...)`` may fit,
    lowering the OLS residual energy by a few percent; here they are exactly absent, so
    the OLS energy is that of the base regression, and the factor is the one a streamed
    reduction gives (``reduction.ReducedSystem.physical_factor``).
    """
    p = base.n_base
    r = np.linalg.qr(np.hstack([base.base_regressor(w), tau[:, None]]) * sqrt_w[:, None],
                     mode="r")
    out = np.zeros((r.shape[0], w.shape[1] + 1))
    out[:, :-1] = r[:, :p] @ base.projection
    out[:, -1] = r[:, p]
    return out


def ols_solution(r: np.ndarray) -> tuple[np.ndarray, float]:
    """Minimum-norm least-squares solution of the compressed system and its residual energy."""
    theta = np.linalg.lstsq(r[:, :-1], r[:, -1], rcond=None)[0]
    residual = r[:, :-1] @ theta - r[:, -1]
    return theta, float(residual @ residual)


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


@dataclass
class SolveResult:
    """The minimiser found by ``PhysicalProblem.solve`` at one prior weight."""

    theta: np.ndarray
    iterations: int
    converged: bool  # the Newton decrement fell below the tolerance
    decrement: float = 0.0  # half the last Newton decrement (noise variances)
    status: str = "converged"  # converged | iteration limit | line search stalled

    def describe(self) -> str:
        """One line: the status, iterations and the last Newton decrement."""
        return (f"{self.status} after {self.iterations} Newton iterations "
                f"(predicted decrease {self.decrement:.3g} noise variances)")


class PhysicalProblem:
    """``f = excess + prior_weight * prior`` of the module docstring, its derivatives and
    its solver. ``prior_weight`` may change between solves (the data are compressed once).

    The data are ``(w, tau, weights)``, or already compressed: ``factor`` (k, n_columns + 1)
    with ``||factor [theta; -1]|| = ||sqrt(w) (W theta - tau)||`` for every theta (e.g.
    ``reduction.ReducedSystem.physical_factor``) and ``n_rows``, the number of equations
    it stands for (``w`` and ``tau`` then None). ``noise_variance`` (weighted N^2 m^2):
    the unit of ``excess`` if given (a fold of a cross-validation shares the whole
    problem's), else estimated from the OLS residual.
    """

    def __init__(
        self,
        w: np.ndarray | None,
        tau: np.ndarray | None,
        base: BaseParameters,
        theta_prior: np.ndarray,
        n_joints: int,
        weights: np.ndarray | None = None,
        *,
        factor: np.ndarray | None = None,
        n_rows: int | None = None,
        noise_variance: float | None = None,
    ):
        if factor is None:
            w, tau, theta_prior, sqrt_w = check_inputs(w, tau, base, theta_prior, n_joints,
                                                       weights)
            rows = int(np.count_nonzero(sqrt_w))
            r = compress_base(w, tau, sqrt_w, base)
        else:
            r, rows, theta_prior = check_factor(factor, n_rows, base, theta_prior, n_joints,
                                                (w, tau, weights))
        self.base = base
        self.n_joints = n_joints
        self.n_columns = len(base.column_names)
        self.n_std = N_LINK * n_joints
        self.n_rows = rows
        self.degrees_of_freedom = max(self.n_rows - base.n_base, 1)
        self.factor = r  # ||r [theta; -1]||^2: the weighted residual energy (N^2 m^2)
        self.theta_ols, self.ols_energy = ols_solution(r)
        tau_energy = float(r[:, -1] @ r[:, -1])
        floored = max(self.ols_energy, RESIDUAL_FLOOR * tau_energy)
        # noise variance per row in the weighted units; 1 if there is no torque at all
        self.noise_variance = floored / self.degrees_of_freedom if floored > 0 else 1.0
        if noise_variance is not None:  # a fold of a larger problem keeps its units
            if not (np.isfinite(noise_variance) and noise_variance > 0):
                raise InputError(f"noise_variance must be positive, got {noise_variance}",
                                 value=noise_variance)
            self.noise_variance = float(noise_variance)
        self.a = r[:, :-1] / np.sqrt(self.noise_variance)
        self.data_hessian = 2.0 * self.a.T @ self.a
        self.chi2_ols = self.ols_energy / self.noise_variance
        self.extra_inverse_scales = 1.0 / extra_scales(r, self.n_std)
        # which extras must stay >= 0 (viscous, Coulomb, rotor inertia; not the offset)
        self.nonnegative = np.array([not name.startswith(SIGNED_PREFIXES)
                                     for name in base.column_names[self.n_std:]], dtype=bool)
        self.prior_vector = theta_prior  # the prior as given (full vector)
        self.extra_prior = theta_prior[self.n_std :]
        self.nominal = nominal_links(theta_prior, n_joints)
        self.j0 = np.array([log_cholesky.pseudo_inertia(b) for b in self.nominal])
        # tr(J0^-1 J) = trace_weights[k] @ theta_k
        self.trace_weights = np.einsum("kab,iba->ki", np.linalg.inv(self.j0), BASIS)
        self.theta0 = np.concatenate(
            [self.nominal.reshape(-1),
             _initial_extras(r, self.nominal.reshape(-1), self.n_std, self.nonnegative)]
        )
        self.prior_weight = 1.0

    def pseudo_inertias(self, theta: np.ndarray) -> np.ndarray:
        """The (n, 4, 4) pseudo-inertias of the links of ``theta``."""
        links = np.asarray(theta[: self.n_std]).reshape(self.n_joints, N_LINK)
        return np.einsum("ki,iab->kab", links, BASIS)

    def excess(self, theta: np.ndarray) -> float:
        """``chi2(theta) - chi2(OLS)``: how much worse than OLS ``theta`` fits (noise variances)."""
        d = self.a @ (np.asarray(theta) - self.theta_ols)
        return float(d @ d)

    def divergences(self, theta: np.ndarray) -> np.ndarray:
        """``S(J_k, J0_k)`` per link (inf where a link is not consistent)."""
        j = self.pseudo_inertias(theta)
        links = np.asarray(theta[: self.n_std]).reshape(self.n_joints, N_LINK)
        out = np.full(self.n_joints, np.inf)
        ok = np.linalg.eigvalsh(j)[:, 0] > 0
        if np.any(ok):
            back = np.einsum("kaa->k", np.linalg.solve(j[ok], self.j0[ok]))  # tr(J^-1 J0)
            forth = np.einsum("ki,ki->k", self.trace_weights[ok], links[ok])  # tr(J0^-1 J)
            out[ok] = 0.5 * (forth + back) - 4.0
        return out

    def prior(self, theta: np.ndarray) -> float:
        """The unweighted prior term: link divergences plus the extras' squares."""
        extras = self.extra_inverse_scales * (theta[self.n_std :] - self.extra_prior)
        return float(np.sum(self.divergences(theta)) + extras @ extras)

    def value(self, theta: np.ndarray) -> float:
        """``f(theta)`` at the current prior weight (inf outside the consistent set)."""
        if not self.feasible(theta):
            return np.inf
        return self.excess(theta) + self.prior_weight * self.prior(theta)

    def feasible(self, theta: np.ndarray) -> bool:
        """Every pseudo-inertia positive definite (Cholesky succeeds) and extras >= 0."""
        if np.any(theta[self.n_std :][self.nonnegative] < 0):
            return False
        try:
            np.linalg.cholesky(self.pseudo_inertias(theta))
        except np.linalg.LinAlgError:
            return False
        return True

    def _prior_derivatives(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gradient of the unweighted prior, its link Hessian blocks (n, 10, 10) and the
        diagonal Hessian of the extras' term."""
        n_std = self.n_std
        grad = np.empty(self.n_columns)
        j_inv = np.linalg.inv(self.pseudo_inertias(theta))
        f = np.einsum("kab,ibc->kiac", j_inv, BASIS)  # F_i = J^-1 E_i per link
        fg = np.einsum("kiab,kbc->kiac", f, j_inv @ self.j0)  # F_i G, G = J^-1 J0
        # d tr(J^-1 J0) / d theta_i = -tr(F_i G); its Hessian tr(F_i F_j G) + tr(F_j F_i G)
        grad[:n_std] = 0.5 * (self.trace_weights - np.einsum("kiaa->ki", fg)).reshape(-1)
        h = np.einsum("kiab,kjba->kij", f, fg)
        link_hess = 0.5 * (h + np.transpose(h, (0, 2, 1)))
        inv2 = self.extra_inverse_scales**2
        grad[n_std:] = 2.0 * inv2 * (theta[n_std:] - self.extra_prior)
        return grad, link_hess, 2.0 * inv2

    def gradient_hessian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gradient and Hessian of ``f`` at a feasible ``theta``."""
        weight, n_std = self.prior_weight, self.n_std
        prior_grad, link_hess, extra_hess = self._prior_derivatives(theta)
        grad = self.data_hessian @ (theta - self.theta_ols) + weight * prior_grad
        hess = self.data_hessian.copy()
        for k in range(self.n_joints):
            sl = slice(N_LINK * k, N_LINK * (k + 1))
            hess[sl, sl] += weight * link_hess[k]
        hess[n_std:, n_std:] += np.diag(weight * extra_hess)
        return grad, hess

    def newton_step(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Projected Newton step at ``theta``: (step, gradient, Newton decrement).

        Extras at 0 whose gradient is positive stay at 0. The step solves the Newton
        system as the least-squares problem ``[sqrt(2) A; sqrt(w) L] d ~ -[..]`` (``L^T L``
        the prior's Hessian), which keeps the square root of the Hessian's condition
        number: the data fix some directions to 1e-10 and leave others to the prior.
        """
        weight, n_std = self.prior_weight, self.n_std
        prior_grad, link_hess, extra_hess = self._prior_derivatives(theta)
        data_residual = self.a @ (theta - self.theta_ols)
        grad = 2.0 * self.a.T @ data_residual + weight * prior_grad
        free = np.ones(self.n_columns, dtype=bool)
        free[n_std:] = ~((theta[n_std:] <= 0.0) & (grad[n_std:] > 0.0) & self.nonnegative)
        root = np.sqrt(weight)
        square_root = np.zeros((self.n_columns, self.n_columns))  # L with L^T L = hessian
        scaled_grad = np.empty(self.n_columns)  # L^-T prior_grad
        for k in range(self.n_joints):
            sl = slice(N_LINK * k, N_LINK * (k + 1))
            # link_hess = V diag(e) V^T = L^T L with L = diag(sqrt(e)) V^T (eigh: near the
            # boundary of the consistent set the block is too ill-conditioned for Cholesky)
            values, vectors = np.linalg.eigh(0.5 * (link_hess[k] + link_hess[k].T))
            values = np.maximum(values, 1e-14 * max(float(values[-1]), 1e-300))
            square_root[sl, sl] = np.sqrt(values)[:, None] * vectors.T
            scaled_grad[sl] = (vectors.T @ prior_grad[sl]) / np.sqrt(values)
        extra_root = np.sqrt(extra_hess)
        square_root[n_std:, n_std:] = np.diag(extra_root)
        scaled_grad[n_std:] = prior_grad[n_std:] / extra_root
        rows = np.vstack([np.sqrt(2.0) * self.a, root * square_root])[:, free]
        rhs = np.concatenate([np.sqrt(2.0) * data_residual, root * scaled_grad])
        keep = np.concatenate([np.ones(self.a.shape[0], dtype=bool), free])
        step = np.zeros(self.n_columns)
        step[free] = -np.linalg.lstsq(rows[keep], rhs[keep], rcond=None)[0]
        return step, grad, -float(grad[free] @ step[free])

    def solve(self, theta_start: np.ndarray, tol: float = 1e-9,
              max_iterations: int = 200, stall_tol: float = STALL_TOLERANCE) -> SolveResult:
        """Minimise ``f`` at the current prior weight from a feasible ``theta_start``.

        Converged when half the Newton decrement ``g^T H^-1 g / 2`` (the predicted
        decrease of ``f``, in noise variances) is below ``tol``, or below ``stall_tol``
        (or 1e-9 times ``f``) when rounding makes the line search shorten the step
        (clean data, where the data term's curvature is 1e10 times the prior's; or a
        short run whose Hessian is so ill-conditioned that the decrement itself is
        rounding: TIAGo's quick pipeline stalled at 0.006 noise variances with steps of
        5e-10).
        """
        theta = np.array(theta_start, dtype=float)
        n_std = self.n_std
        value = self.value(theta)
        if not np.isfinite(value):
            raise InputError("the start of the solve is not physically consistent")
        for iteration in range(1, max_iterations + 1):
            step, grad, decrement = self.newton_step(theta)
            stall = 2.0 * max(stall_tol, 1e-9 * value)  # rounding level of the decrement
            if decrement <= 2.0 * tol:
                return SolveResult(theta, iteration - 1, True, 0.5 * decrement)
            t = 1.0
            for _ in range(60):
                trial = theta + t * step
                trial[n_std:] = np.where(self.nonnegative, np.maximum(trial[n_std:], 0.0),
                                         trial[n_std:])
                trial_value = self.value(trial)
                if trial_value <= value + 1e-4 * float(grad @ (trial - theta)):
                    break
                t *= 0.5
            else:  # no decrease along the step: rounding level
                return _stalled(theta, iteration, decrement, stall)
            if value - trial_value <= 0.0 or (t < 1.0 and decrement <= stall):
                # near the optimum a full Newton step is accepted unless rounding interferes
                return _stalled(trial if trial_value <= value else theta, iteration,
                                decrement, stall)
            theta, value = trial, trial_value
        _, _, decrement = self.newton_step(theta)
        if decrement <= 2.0 * tol:
            return SolveResult(theta, max_iterations, True, 0.5 * decrement)
        return SolveResult(theta, max_iterations, False, 0.5 * decrement, "iteration limit")


def _stalled(theta: np.ndarray, iterations: int, decrement: float, stall: float) -> SolveResult:
    """The result when the line search cannot decrease f: converged at the rounding level
    (``decrement <= stall``) or stalled."""
    converged = decrement <= stall
    return SolveResult(theta, iterations, converged, 0.5 * decrement,
                       "converged" if converged else "line search stalled")


def _initial_extras(r: np.ndarray, theta_std: np.ndarray, n_std: int,
                    nonnegative: np.ndarray) -> np.ndarray:
    """Least-squares friction and armature values given the nominal links, >= 0 where
    ``nonnegative`` (the offsets f0 keep their sign)."""
    if r.shape[1] - 1 == n_std:
        return np.zeros(0)
    rhs = r[:, -1] - r[:, :n_std] @ theta_std
    lower = np.where(nonnegative, 0.0, -np.inf)
    x = scipy.optimize.lsq_linear(r[:, n_std:-1], rhs, bounds=(lower, np.inf)).x
    return np.where(nonnegative, np.maximum(x, 0.0), x)
