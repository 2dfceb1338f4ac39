"""Physically consistent estimate of the full parameter vector (``--method physical``).

Every link of the estimate has mass > 0 and a positive-definite pseudo-inertia (the
log-det divergence is the barrier, ``physical_problem``); friction and rotor inertia
are >= 0.
The data fix only the base parameters, and some of those only weakly; a prior toward
the nominal (CAD) parameters fixes the rest. The two are kept apart:

1. *Fit first.* The estimate fits the data as well as physical consistency allows: its
   residual exceeds the best consistent fit's by at most ``FIT_TOLERANCE`` noise
   variances (``physical_problem``: chi-square units, the noise estimated from the OLS
   residual). When the OLS base estimate belongs to some consistent robot, the best
   consistent fit *is* the OLS fit, so the estimate predicts torques like OLS.
2. *Prior second.* Among the consistent estimates that fit that well, it is the one
   closest to the prior (log-det divergence per link): the prior decides only what the
   data do not, the regressor's null space and its weakly excited directions.

This is the Lagrangian form ``chi2 + lambda * divergence`` with the weight ``lambda``
chosen from the data (the discrepancy principle): a path of decreasing weights
``lambda_0, lambda_0 / sqrt(10), ...`` is solved, each warm-started from the previous
one (the central path of the divergence as a barrier), and the largest weight whose fit
is within ``FIT_TOLERANCE`` of the best on the path is kept and reported. The path
stops as soon as a weight fits within the tolerance of OLS's fit (no consistent
estimate fits better than OLS), or when the fit stops improving (the best
consistent fit is worse than OLS's: its value is then the plateau). An explicit
``prior_weight`` overrides the choice; the path then runs down to it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from identification.physical import log_cholesky
from identification.physical.log_cholesky import N_LINK
from identification.physical.problem import (
    RESIDUAL_FLOOR,
    PhysicalProblem,
    SolveResult,
    check_inputs,
)
from identification.regressor.base_parameters import BaseParameters

__all__ = ["FIT_TOLERANCE", "PATH_STEP", "RESIDUAL_FLOOR", "PhysicalEstimate",
           "PhysicalProblem", "check_inputs", "link_report", "physical_estimate"]

FIT_TOLERANCE = 1.0  # noise variances the fit may lose to the best consistent fit
PATH_STEP = float(np.sqrt(10.0))  # ratio of successive weights on the path
PLATEAU = 0.1  # the fit improved by less over the last two steps (a factor 10 in weight)
MAX_PATH_STEPS = 60
FAR = 1e3  # while the fit is this many tolerances off, the weight falls by 10 per step


@dataclass
class PhysicalEstimate:
    """A physically consistent full parameter vector, its per-link report and how the
    prior weight was chosen."""

    theta: np.ndarray  # full vector over column_names
    base_values: np.ndarray  # base.project(theta)
    links: list[dict]  # per link: link, mass, com, principal_moments, min eig, distance
    success: bool
    cost: float  # chi2 + prior_weight * prior_cost at the estimate
    message: str
    prior_weight: float = float("nan")  # the weight used (chosen or given)
    prior_weight_automatic: bool = True
    fit_excess: float = float("nan")  # chi2 - chi2 of OLS (noise variances, >= 0)
    best_fit_excess: float = float("nan")  # the smallest fit_excess on the path
    prior_cost: float = float("nan")  # sum of link divergences (+ the extras' term)
    noise_variance: float = float("nan")  # OLS residual energy / (rows - n_base), N^2 m^2
    degrees_of_freedom: int = 0
    n_iterations: int = 0  # Newton iterations over the whole path
    path: list[dict] = field(default_factory=list)  # weight, fit_excess, prior_cost, ...
    column_names: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        """The prior-weight record for a report (JSON-able scalars)."""
        return {
            "prior_weight": self.prior_weight,
            "prior_weight_automatic": self.prior_weight_automatic,
            "fit_excess": self.fit_excess,
            "best_fit_excess": self.best_fit_excess,
            "fit_tolerance": FIT_TOLERANCE,
            "prior_cost": self.prior_cost,
            "noise_variance": self.noise_variance,
            "degrees_of_freedom": self.degrees_of_freedom,
            "n_iterations": self.n_iterations,
            "path_steps": len(self.path),
        }


def _step_record(problem: PhysicalProblem, weight: float, result: SolveResult) -> dict:
    return {
        "weight": float(weight),
        "fit_excess": problem.excess(result.theta),
        "prior_cost": problem.prior(result.theta),
        "iterations": int(result.iterations),
        "converged": bool(result.converged),
    }


def physical_estimate(
    w: np.ndarray | None,
    tau: np.ndarray | None,
    base: BaseParameters,
    theta_prior: np.ndarray,
    n_joints: int,
    prior_weight: float | None = None,
    weights: np.ndarray | None = None,
    tol: float = 1e-9,
    max_iterations: int = 200,
    *,
    factor: np.ndarray | None = None,
    n_rows: int | None = None,
) -> PhysicalEstimate:
    """Physically consistent estimate of the full parameter vector (see the module docstring).

    ``w`` (rows, n_columns) is the observation matrix over ``base.column_names``, ``tau``
    the stacked torques (N m), ``theta_prior`` the nominal full vector (friction and
    armature priors are usually 0; an inconsistent nominal link is first moved to the
    nearest consistent one), ``weights`` optional per-row weights. ``prior_weight``:
    ``None`` chooses it from the data (reported in ``PhysicalEstimate.prior_weight``),
    a positive value is used as given (noise variances per unit of divergence).
    ``tol`` (noise variances) and ``max_iterations`` apply to each Newton solve of the
    path. Deterministic. Instead of ``(w, tau, weights)`` (then None), the compressed data
    ``factor`` and ``n_rows`` (see ``PhysicalProblem``), e.g. from a streamed reduction:
    ``factor = system.physical_factor(base.projection)``, ``n_rows = system.rows``.
    """
    if prior_weight is not None and not (np.isfinite(prior_weight) and prior_weight > 0):
        raise ValueError(f"prior_weight must be positive, got {prior_weight}")
    problem = PhysicalProblem(w, tau, base, theta_prior, n_joints, weights, factor=factor,
                              n_rows=n_rows)
    weight = max(problem.excess(problem.theta0), 1.0)
    if prior_weight is not None:
        weight = max(weight, float(prior_weight))
    theta = problem.theta0
    path: list[dict] = []
    solutions: list[np.ndarray] = []
    while True:
        problem.prior_weight = weight
        result = problem.solve(theta, tol, max_iterations)
        theta = result.theta
        path.append(_step_record(problem, weight, result))
        solutions.append(theta)
        if _path_done(path, prior_weight):
            break
        weight = weight / (PATH_STEP**2 if path[-1]["fit_excess"] > FAR * FIT_TOLERANCE
                           else PATH_STEP)
        if prior_weight is not None and weight < prior_weight:
            weight = float(prior_weight)
    best = min(step["fit_excess"] for step in path)
    # every solution is strictly inside the consistent set (Cholesky); the check below
    # (principal moments, triangle inequalities) guards against rounding at its boundary
    consistent = [not log_cholesky.inconsistent_links(t, n_joints) for t in solutions]
    if prior_weight is None:
        chosen = next((i for i, step in enumerate(path)
                       if step["fit_excess"] <= max(best, 0.0) + FIT_TOLERANCE
                       and consistent[i]), 0)
    else:
        chosen = len(path) - 1
    theta = solutions[chosen]
    step = path[chosen]
    problem.prior_weight = step["weight"]
    bad = log_cholesky.inconsistent_links(theta, n_joints)
    success = step["converged"] and not bad
    how = "automatic" if prior_weight is None else "given"
    message = (f"prior weight {step['weight']:.6g} ({how}), fit {step['fit_excess']:.4g} "
               f"noise variances above OLS's, best consistent fit {best:.4g}, "
               f"{len(path)} path steps")
    if not step["converged"]:
        message += f"; the solve at that weight stopped after {step['iterations']} iterations"
    if bad:
        message += "; " + "; ".join(f"link {k}: {why}" for k, why in bad)
    return PhysicalEstimate(
        theta=theta,
        base_values=base.project(theta),
        links=link_report(theta, problem.nominal, n_joints),
        success=success,
        cost=problem.value(theta),
        message=message,
        prior_weight=step["weight"],
        prior_weight_automatic=prior_weight is None,
        fit_excess=step["fit_excess"],
        best_fit_excess=best,
        prior_cost=step["prior_cost"],
        noise_variance=problem.noise_variance,
        degrees_of_freedom=problem.degrees_of_freedom,
        n_iterations=sum(s["iterations"] for s in path),
        path=path,
        column_names=list(base.column_names),
    )


def _path_done(path: list[dict], prior_weight: float | None) -> bool:
    """Whether the weight path can stop (see the module docstring)."""
    if prior_weight is not None:
        return path[-1]["weight"] <= prior_weight
    if path[-1]["fit_excess"] <= FIT_TOLERANCE or len(path) >= MAX_PATH_STEPS:
        return True
    return len(path) >= 3 and path[-3]["fit_excess"] - path[-1]["fit_excess"] < PLATEAU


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
