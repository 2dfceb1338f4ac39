"""Physically consistent estimate of the full parameter vector (``--method physical``).

Every link of the estimate has mass > 0 and a positive-definite pseudo-inertia (the
symmetrised log-det divergence to the prior is the barrier, ``problem``); friction and
rotor inertia are >= 0.
The data fix only the base parameters, and some of those only weakly; a prior toward
the nominal (CAD) parameters fixes the rest. The estimate minimises
``chi2 + lambda * divergence`` (``problem``) at a weight ``lambda`` found on a path of
decreasing weights ``lambda_0, lambda_0 / sqrt(10), ...`` (each solve warm-started from
the previous one: the central path of the divergence as a barrier). Which weight of the
path is kept (``weight_rule`` in the result):

- ``held-out blocks`` (automatic, when ``blocks`` are given): the largest weight whose
  prediction of held-out blocks of the log is within one standard error of the best
  (``selection``), and whose fit is at most ``max(FIT_TOLERANCE, b)`` noise variances
  worse than the best consistent fit on the path, ``b`` being that best fit's own excess
  over OLS. The held-out blocks measure what this log can see, model error included;
  the fit bound keeps the estimate at the data where the residual is white: when a
  rigid body fits as well as OLS (``b`` ~ 0) a loss of one noise variance is already
  visible in the fit although held-out blocks, noisy themselves, cannot resolve it;
  when no rigid body fits (``b`` large: the residual holds effects no model has, or
  noise in weakly excited directions) a loss of the order of ``b`` is no evidence.
  Then plausibility: when the masses at that weight are not plausible
  (``plausibility.masses_plausible``: a link outside 0.3x-3x of its prior's, or the total
  off by more than 25 %), the weight kept is the best-predicting one within the fit
  bound whose masses are plausible, if there is one (``plausibility_step`` says what
  was done). Within the bound the fit is no evidence against the prior, and on real
  logs the held-out error keeps falling a little as the weight falls while the masses
  run away in directions the data hardly see (KUKA: design note); beyond the bound the
  data decide, and an implausible estimate is kept and flagged.
- ``fit tolerance`` (automatic, without blocks: a run too short to cut): the largest
  weight within the same fit bound, ``max(FIT_TOLERANCE, b)`` noise variances above the
  best consistent fit ``b`` (among the estimates that fit equally well, the one closest
  to the prior), for the same reason: on a short run OLS fits the noise in weakly
  excited directions, no consistent estimate follows it (``b`` >> 1), and a loss of
  the order of ``b`` is no evidence. A fixed tolerance of one noise variance there let
  the masses run away (simulated KUKA, ``pipeline --quick``: 41.9 kg against the true
  14.4; now 13.6). On real logs, whose residual is model error, give blocks (design
  note).
- ``given``: ``prior_weight`` (noise variances per unit of divergence), the path run
  down to it.

The path stops when a weight fits within ``FIT_TOLERANCE`` of OLS (no consistent
estimate fits better), when the fit stops improving (a plateau), when the held-out
error has risen for two steps past its minimum, or when a solve does not converge (the
weights below are then not candidates). The estimate is the converged solve at the
chosen weight; if there is none, ``SolverError`` names the solver's status: a solve
that did not converge is never returned as an estimate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from identification.errors import InputError, SolverError
from identification.physical import log_cholesky
from identification.physical.blocks import block_factor, check_blocks
from identification.physical.log_cholesky import N_LINK
from identification.physical.plausibility import masses_plausible
from identification.physical.problem import (
    RESIDUAL_FLOOR,
    PhysicalProblem,
    SolveResult,
    check_inputs,
)
from identification.physical.selection import HeldOutPrediction, one_standard_error
from identification.regressor.base_parameters import BaseParameters
from identification.streaming.reduction import ReducedSystem

__all__ = ["FIT_TOLERANCE", "PATH_STEP", "RESIDUAL_FLOOR", "PhysicalEstimate",
           "PhysicalProblem", "check_inputs", "link_report", "physical_estimate"]

FIT_TOLERANCE = 1.0  # noise variances the fit may lose to the best consistent fit
PATH_STEP = float(np.sqrt(10.0))  # ratio of successive weights on the path
PLATEAU = 0.1  # the fit improved by less over the last two steps (a factor 10 in weight)
MAX_PATH_STEPS = 60
FAR = 1e3  # while the fit is this many tolerances off, the weight falls by 10 per step
RISEN_STEPS = 2  # the held-out error rose this many steps past its minimum: stop
FLAT = 0.1  # ... or fell by less than this many standard errors over as many steps
RULE_BLOCKS = "held-out blocks"
RULE_TOLERANCE = "fit tolerance"
RULE_GIVEN = "given"


@dataclass
class PhysicalEstimate:
    """A physically consistent full parameter vector, its per-link report and how the
    prior weight was chosen."""

    theta: np.ndarray  # full vector over column_names
    base_values: np.ndarray  # base.project(theta)
    links: list[dict]  # per link: link, mass, com, principal_moments, min eig, distance
    success: bool  # the solve at the chosen weight converged (always, else SolverError)
    cost: float  # chi2 excess + prior_weight * prior_cost at the estimate
    message: str
    prior_weight: float = float("nan")  # the weight used (chosen or given)
    prior_weight_automatic: bool = True
    weight_rule: str = RULE_TOLERANCE  # held-out blocks | fit tolerance | given
    solver_status: str = "converged"  # of the solve at the chosen weight
    solver_iterations: int = 0  # Newton iterations of that solve
    fit_excess: float = float("nan")  # chi2 - chi2 of OLS (noise variances, >= 0)
    best_fit_excess: float = float("nan")  # the smallest fit_excess on the path
    prior_cost: float = float("nan")  # sum of link divergences (+ the extras' term)
    noise_variance: float = float("nan")  # OLS residual energy / (rows - n_base), N^2 m^2
    degrees_of_freedom: int = 0
    n_iterations: int = 0  # Newton iterations over the whole path (folds included)
    n_blocks: int = 0  # held-out blocks (0: none); the standard error is over their joints
    heldout_error: float = float("nan")  # total held-out energy at the weight (noise var.)
    heldout_best: float = float("nan")  # the smallest total on the path
    heldout_best_weight: float = float("nan")
    heldout_standard_error: float = float("nan")  # of the difference (noise variances)
    fit_limit: float = float("nan")  # the largest fit excess the weight may have (automatic rules)
    plausibility_step: str = ""  # blocks: what the mass plausibility of the choice did
    path_stop: str = ""  # why the path ended
    path: list[dict] = field(default_factory=list)  # weight, fit_excess, prior_cost, ...
    column_names: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        """The record of the weight choice and the solve (JSON-able scalars)."""
        return {
            "prior_weight": self.prior_weight,
            "prior_weight_automatic": self.prior_weight_automatic,
            "weight_rule": self.weight_rule,
            "solver_status": self.solver_status,
            "solver_iterations": self.solver_iterations,
            "fit_excess": self.fit_excess,
            "best_fit_excess": self.best_fit_excess,
            "fit_tolerance": FIT_TOLERANCE,
            "prior_cost": self.prior_cost,
            "noise_variance": self.noise_variance,
            "degrees_of_freedom": self.degrees_of_freedom,
            "n_iterations": self.n_iterations,
            "path_steps": len(self.path),
            "path_stop": self.path_stop,
            "heldout_blocks": self.n_blocks,
            "heldout_error": _finite_or_none(self.heldout_error),
            "heldout_best": _finite_or_none(self.heldout_best),
            "heldout_best_weight": _finite_or_none(self.heldout_best_weight),
            "heldout_standard_error": _finite_or_none(self.heldout_standard_error),
            "fit_limit": _finite_or_none(self.fit_limit),
            "plausibility_step": self.plausibility_step,
        }


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _step_record(problem: PhysicalProblem, weight: float, result: SolveResult) -> dict:
    masses = result.theta[0 : problem.n_std : N_LINK]
    return {
        "weight": float(weight),
        "fit_excess": problem.excess(result.theta),
        "prior_cost": problem.prior(result.theta),
        "masses": [float(m) for m in masses],  # kg per link
        "masses_plausible": masses_plausible(result.theta, problem.prior_vector,
                                             problem.n_joints),
        "iterations": int(result.iterations),
        "converged": bool(result.converged),
        "status": result.status,
    }


def _check_weight(prior_weight: float | None) -> None:
    if prior_weight is not None and not (np.isfinite(prior_weight) and prior_weight > 0):
        raise InputError(f"prior_weight must be positive, got {prior_weight}",
                         value=prior_weight)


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
    blocks: Sequence[Any] | None = None,
) -> PhysicalEstimate:
    """Physically consistent estimate of the full parameter vector (see the module docstring).

    ``w`` (rows, n_columns) is the observation matrix over ``base.column_names``, ``tau``
    the stacked torques (N m), ``theta_prior`` the nominal full vector (friction and
    armature priors are usually 0; an inconsistent nominal link is first moved to the
    nearest consistent one), ``weights`` optional per-row weights. Instead of
    ``(w, tau, weights)`` (then None), the compressed data ``factor`` and ``n_rows``
    (``PhysicalProblem``), e.g. ``factor = system.physical_factor(base.projection)``,
    ``n_rows = system.rows`` of a streamed reduction.

    ``blocks``: held-out blocks whose rows together are the system's (``blocks``:
    ReducedSystems or ``(factor, n_rows)`` pairs, in the same weighted units), at least
    two; with them the automatic weight is chosen by held-out prediction. ``prior_weight``:
    ``None`` chooses it, a positive value is used as given (noise variances per unit of
    divergence). ``tol`` (noise variances) and ``max_iterations`` apply to each Newton
    solve. Deterministic. Raises ``SolverError`` when no solve converged at a weight that
    could be kept.
    """
    _check_weight(prior_weight)
    if not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 1):
        raise InputError(f"max_iterations must be a whole number >= 1, got {max_iterations!r}",
                         value=max_iterations)
    problem = PhysicalProblem(w, tau, base, theta_prior, n_joints, weights, factor=factor,
                              n_rows=n_rows)
    heldout = None
    if blocks is not None and prior_weight is None:
        parts = [block_factor(b, base.projection) for b in blocks]
        check_blocks(parts, problem.factor, problem.n_rows)
        systems = [b if isinstance(b, ReducedSystem) else None for b in blocks]
        heldout = HeldOutPrediction(parts, base, theta_prior, n_joints,
                                    problem.noise_variance, problem.n_rows, systems)
    rule = RULE_GIVEN if prior_weight is not None else (
        RULE_BLOCKS if heldout is not None else RULE_TOLERANCE)
    path, solutions, table, stop = _run_path(problem, heldout, prior_weight, tol,
                                             max_iterations)
    return _result(problem, base, n_joints, rule, path, solutions, table, stop,
                   max_iterations, heldout.n_blocks if heldout is not None else 0)


def _run_path(problem: PhysicalProblem, heldout: HeldOutPrediction | None,
              prior_weight: float | None, tol: float, max_iterations: int,
              ) -> tuple[list[dict], list[np.ndarray], list[np.ndarray], str]:
    """The weight path: records, solutions, held-out energies per step and why it ended."""
    weight = max(problem.excess(problem.theta0), 1.0)
    if prior_weight is not None:
        weight = max(weight, float(prior_weight))
    theta = problem.theta0
    path: list[dict] = []
    solutions: list[np.ndarray] = []
    table: list[np.ndarray] = []
    while True:
        problem.prior_weight = weight
        result = problem.solve(theta, tol, max_iterations)
        theta = result.theta
        record = _step_record(problem, weight, result)
        if heldout is not None:
            energies, folds = heldout.energies(weight, tol, max_iterations)
            record["heldout"] = float(energies.sum())
            record["heldout_blocks"] = [float(e) for e in energies]
            record["fold_iterations"] = int(sum(f.iterations for f in folds))
            unconverged = [k + 1 for k, f in enumerate(folds) if not f.converged]
            if unconverged and record["converged"]:  # the held-out fold that failed
                record["converged"] = False
                record["status"] = (f"fold {unconverged[0]}: "
                                    f"{folds[unconverged[0] - 1].status}")
            table.append(energies)
        path.append(record)
        solutions.append(theta)
        stop = _path_done(path, table, prior_weight)
        if stop:
            return path, solutions, table, stop
        far = heldout is None and record["fit_excess"] > FAR * FIT_TOLERANCE
        weight = weight / (PATH_STEP**2 if far else PATH_STEP)
        if prior_weight is not None and weight < prior_weight:
            weight = float(prior_weight)


def _path_done(path: list[dict], table: list[np.ndarray], prior_weight: float | None) -> str:
    """Why the weight path can stop here ('' to go on; see the module docstring)."""
    last = path[-1]
    if prior_weight is not None:
        return "at the given weight" if last["weight"] <= prior_weight else ""
    if not last["converged"]:
        return f"the solve at weight {last['weight']:.4g} did not converge ({last['status']})"
    if last["fit_excess"] <= FIT_TOLERANCE:
        return f"the fit is within {FIT_TOLERANCE:g} noise variance of OLS's"
    if len(path) >= MAX_PATH_STEPS:
        return f"{MAX_PATH_STEPS} steps"
    if table:
        totals = np.array([float(np.sum(e)) for e in table])
        if len(totals) - 1 - int(np.argmin(totals)) >= RISEN_STEPS:
            return f"the held-out error rose for {RISEN_STEPS} steps past its minimum"
        chosen, best, se = one_standard_error(np.array(table))
        if (best - chosen >= RISEN_STEPS and len(totals) > RISEN_STEPS
                and totals[-1 - RISEN_STEPS] - totals[-1] < FLAT * se):
            return "the held-out error stopped improving"
    if len(path) >= 3 and path[-3]["fit_excess"] - last["fit_excess"] < PLATEAU:
        return "the fit stopped improving (plateau)"
    return ""


def _result(problem: PhysicalProblem, base: BaseParameters, n_joints: int, rule: str,
            path: list[dict], solutions: list[np.ndarray], table: list[np.ndarray],
            stop: str, max_iterations: int, n_blocks: int) -> PhysicalEstimate:
    """The estimate at the weight the rule keeps among the converged steps."""
    # every solution is strictly inside the consistent set (Cholesky); the check
    # (principal moments, triangle inequalities) guards against rounding at its boundary
    usable = [step["converged"] and not log_cholesky.inconsistent_links(t, n_joints)
              for step, t in zip(path, solutions, strict=True)]
    if rule == RULE_GIVEN:
        candidates = [len(path) - 1] if usable[-1] else []
    else:
        candidates = [i for i, ok in enumerate(usable) if ok]
        candidates = candidates[: next((i for i, ok in enumerate(usable) if not ok),
                                       len(usable))]
    if not candidates:
        last = path[-1]
        raise SolverError(
            f"physical estimate: the Newton solve at prior weight {last['weight']:.6g} "
            f"ended with status '{last['status']}' after {last['iterations']} iterations "
            f"(limit {max_iterations}); no converged estimate to keep",
            value=last["status"], limit=max_iterations)
    fits = [path[i]["fit_excess"] for i in candidates]
    best_fit = min(fits)
    se = best_heldout = best_weight = chosen_heldout = float("nan")
    # the automatic rules' fit bound: at most max(FIT_TOLERANCE, best_fit) above the best
    # consistent fit
    fit_limit = (float("nan") if rule == RULE_GIVEN
                 else max(best_fit, 0.0) + max(FIT_TOLERANCE, best_fit))
    plausible_step = ""
    if rule == RULE_BLOCKS:
        sub = np.array([table[i] for i in candidates])
        pick, best, se = one_standard_error(sub)
        bound = next(k for k, f in enumerate(fits) if f <= fit_limit)
        pick = max(pick, bound)
        pick, plausible_step = _plausible_pick(
            pick, [f <= fit_limit for f in fits], [solutions[i] for i in candidates],
            sub.sum(axis=1), problem.prior_vector, n_joints,
            [path[i]["weight"] for i in candidates])
        chosen = candidates[pick]
        best_heldout = float(sub[best].sum())
        best_weight = path[candidates[best]]["weight"]
        chosen_heldout = float(sub[pick].sum())
    elif rule == RULE_TOLERANCE:
        chosen = next(i for i, f in zip(candidates, fits, strict=True) if f <= fit_limit)
    else:
        chosen = candidates[-1]
    theta = solutions[chosen]
    step = path[chosen]
    problem.prior_weight = step["weight"]
    how = "given" if rule == RULE_GIVEN else f"automatic, {rule}"
    message = (f"prior weight {step['weight']:.6g} ({how}), fit {step['fit_excess']:.4g} "
               f"noise variances above OLS's (best consistent fit on the path "
               f"{best_fit:.4g})")
    if rule == RULE_BLOCKS:
        message += (f", held-out error {chosen_heldout - best_heldout:.4g} above the best "
                    f"on the path (standard error {se:.4g}) over {n_blocks} blocks, fit "
                    f"bound {fit_limit:.4g}")
        if plausible_step:
            message += f"; {plausible_step}"
    elif rule == RULE_TOLERANCE:
        message += f", fit bound {fit_limit:.4g}"
    message += f"; solver {step['status']}, {len(path)} path steps ({stop})"
    return PhysicalEstimate(
        theta=theta,
        base_values=base.project(theta),
        links=link_report(theta, problem.nominal, n_joints),
        success=True,
        cost=problem.value(theta),
        message=message,
        prior_weight=step["weight"],
        prior_weight_automatic=rule != RULE_GIVEN,
        weight_rule=rule,
        solver_status=step["status"],
        solver_iterations=int(step["iterations"]),
        fit_excess=step["fit_excess"],
        best_fit_excess=best_fit,
        prior_cost=step["prior_cost"],
        noise_variance=problem.noise_variance,
        degrees_of_freedom=problem.degrees_of_freedom,
        n_iterations=int(sum(s["iterations"] + s.get("fold_iterations", 0) for s in path)),
        n_blocks=n_blocks,
        heldout_error=chosen_heldout,
        heldout_best=best_heldout,
        heldout_best_weight=best_weight,
        heldout_standard_error=se,
        fit_limit=fit_limit,
        plausibility_step=plausible_step,
        path_stop=stop,
        path=path,
        column_names=list(base.column_names),
    )


def _plausible_pick(pick: int, within: list[bool], solutions: list[np.ndarray],
                    heldout: np.ndarray, prior: np.ndarray, n_joints: int,
                    weights: list[float]) -> tuple[int, str]:
    """The held-out choice ``pick`` among the candidates (steps in order of decreasing
    weight), or, when its masses are not plausible (``plausibility.masses_plausible``), the
    plausible candidate within the fit bound (``within[k]``: its fit excess is at most the
    bound; the path's fit need not fall monotonically) with the smallest held-out error
    ``heldout``; and what was done (one phrase; "" when ``pick`` was plausible). Within the
    fit bound a loss of fit is no evidence against the prior, so the prior's plausibility
    range decides among those; beyond it the data do."""
    if masses_plausible(solutions[pick], prior, n_joints):
        return pick, ""
    plausible = [k for k in range(len(solutions))
                 if within[k] and masses_plausible(solutions[k], prior, n_joints)]
    if not plausible:
        return pick, (f"the masses at weight {weights[pick]:.4g} are not plausible and no "
                      "weight within the fit bound has plausible masses: kept")
    k = min(plausible, key=lambda i: float(heldout[i]))
    change = float(heldout[k] - heldout[pick])
    return k, (f"the masses at weight {weights[pick]:.4g} are not plausible: kept the "
               f"best-predicting weight within the fit bound whose masses are "
               f"({weights[k]:.4g}, held-out error {abs(change):.4g} "
               f"{'above' if change >= 0 else 'below'} that of {weights[pick]:.4g})")


def link_report(theta: np.ndarray, nominal: np.ndarray, n_joints: int) -> list[dict]:
    """Per link (1-based): mass (kg), CoM (m), principal moments about the CoM (kg m^2,
    ascending), the smallest pseudo-inertia eigenvalue, and the distance to the nominal
    link: ``sqrt(S(J, J0))``, S the prior's symmetrised log-det divergence (dimensionless;
    ``divergence_to_nominal`` is S itself).
    """
    out = []
    for k in range(n_joints):
        block = theta[N_LINK * k : N_LINK * (k + 1)]
        ok, reason = log_cholesky.is_physically_consistent(block)
        if ok:
            _, com, inertia_c = log_cholesky.inertia_about_com(block)
            moments = np.linalg.eigvalsh(inertia_c)
            divergence = log_cholesky.symmetric_divergence(block, nominal[k])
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
