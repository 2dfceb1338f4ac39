"""Particle swarm optimisation (paper eq. 1-2, constriction-factor constants), bounded and
constrained.

Per iteration, for particle i (all particles at once):

    v_i <- c0 v_i + c1 r1 (p_i - x_i) + c2 r2 (p_g - x_i)        (eq. 1)
    x_i <- x_i + v_i                                           (eq. 2)

with r1, r2 uniform in [0, 1) per coordinate, p_i the particle's best, p_g the swarm's
best (global topology). The search space is a box: a position leaving it is clipped to
the wall and that velocity component set to zero; velocities are limited to a fraction
of the box width. Constraints are handled feasible-first (Deb's rules): a feasible point
(violation 0) beats an infeasible one, two feasible points compare by value, two
infeasible points by total violation.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

C0_INERTIA = 0.72894
C1_COGNITIVE = 1.49618
C2_SOCIAL = 1.49618

BatchObjective = Callable[[np.ndarray], "tuple[np.ndarray, np.ndarray] | np.ndarray"]


@dataclass
class SwarmState:
    """What the progress callback sees after each iteration."""

    iteration: int
    evaluations: int
    best_value: float
    best_violation: float
    elapsed: float  # s

    @property
    def feasible(self) -> bool:
        """True when the best point meets every constraint."""
        return self.best_violation <= 0.0


@dataclass
class SwarmResult:
    """The best point found and how the search went."""

    x: np.ndarray
    value: float
    violation: float
    iterations: int
    evaluations: int
    stop_reason: str  # "target", "max_iterations" or "stagnation"
    history_value: list[float] = field(default_factory=list)  # best value per iteration
    history_violation: list[float] = field(default_factory=list)  # its violation
    wall_time: float = 0.0  # s
    evaluations_to_target: int | None = None
    time_to_target: float | None = None  # s

    @property
    def feasible(self) -> bool:
        """True when the best point meets every constraint."""
        return self.violation <= 0.0


def better(
    value_a: np.ndarray, violation_a: np.ndarray, value_b: np.ndarray, violation_b: np.ndarray
) -> np.ndarray:
    """Elementwise: is a strictly better than b under the feasible-first rules?"""
    feasible_a = violation_a <= 0.0
    feasible_b = violation_b <= 0.0
    both_feasible = feasible_a & feasible_b
    both_infeasible = ~feasible_a & ~feasible_b
    return (
        (feasible_a & ~feasible_b)
        | (both_feasible & (value_a < value_b))
        | (both_infeasible & (violation_a < violation_b))
    )


def _as_batch(objective: Callable, vectorized: bool, violation: Callable | None) -> Callable:
    """A function of the (P, d) swarm returning values and violations, each (P,)."""

    def split(output) -> tuple[float, float]:
        if isinstance(output, tuple):
            return float(output[0]), float(output[1])
        return float(output), 0.0

    def batch(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if vectorized:
            output = objective(x)
            if isinstance(output, tuple):
                values, violations = (np.asarray(o, dtype=float).reshape(-1) for o in output)
            else:
                values = np.asarray(output, dtype=float).reshape(-1)
                violations = np.zeros_like(values)
        else:
            pairs = [split(objective(row)) for row in x]
            values = np.array([p[0] for p in pairs])
            violations = np.array([p[1] for p in pairs])
        if violation is not None:
            violations = violations + np.array([float(violation(row)) for row in x])
        values = np.where(np.isnan(values), np.inf, values)
        violations = np.where(np.isnan(violations), np.inf, np.maximum(violations, 0.0))
        return values, violations

    return batch


def swarm_step(
    x: np.ndarray, v: np.ndarray, best_x: np.ndarray, g: int, generator: np.random.Generator,
    coefficients: tuple[float, float, float], v_limit: np.ndarray, lower: np.ndarray,
    upper: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One move of the swarm (eq. 1-2): new positions and velocities (P, d), the velocity
    clipped to ``v_limit`` and zeroed on coordinates that hit the box."""
    c0, c1, c2 = coefficients
    r1 = generator.random(x.shape)
    r2 = generator.random(x.shape)
    v = c0 * v + c1 * r1 * (best_x - x) + c2 * r2 * (best_x[g] - x)  # eq. 1
    v = np.clip(v, -v_limit, v_limit)
    x = x + v  # eq. 2
    outside = (x < lower) | (x > upper)
    v[outside] = 0.0
    return np.clip(x, lower, upper), v


def relative_gain(previous: tuple[float, float], now: tuple[float, float]) -> float:
    """Relative improvement of the best (value, violation) pair: of the violation while
    infeasible, infinite on becoming feasible, then of the value."""
    (value_before, viol_before), (value_now, viol_now) = previous, now
    if viol_now > 0.0:
        return (viol_before - viol_now) / max(abs(viol_before), 1e-300)
    if viol_before > 0.0:
        return math.inf
    return (value_before - value_now) / max(abs(value_before), 1e-300)


def minimize(
    objective: Callable,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    particles: int = 50,
    max_iterations: int = 200,
    target: float | None = None,
    stagnation_iterations: int | None = 50,
    stagnation_tol: float = 1e-6,
    c0: float = C0_INERTIA,
    c1: float = C1_COGNITIVE,
    c2: float = C2_SOCIAL,
    velocity_fraction: float = 0.5,
    rng: np.random.Generator | int | None = 0,
    initial: np.ndarray | None = None,
    violation: Callable[[np.ndarray], float] | None = None,
    vectorized: bool = False,
    progress: Callable[[SwarmState], None] | None = None,
) -> SwarmResult:
    """Minimise ``objective`` over the box [lower, upper] with a particle swarm.

    ``objective(x)`` returns a value or ``(value, violation)`` (violation >= 0, 0 when
    feasible); with ``vectorized=True`` it takes the whole swarm (P, d) and returns
    arrays (P,). ``violation(x)``, if given, adds to the violation. Stops when the best
    point is feasible with value <= ``target``, after ``max_iterations`` iterations
    (the initial swarm is iteration 0), or when the best has not improved by more than
    ``stagnation_tol`` (relative) for ``stagnation_iterations`` iterations.
    """
    lower = np.asarray(lower, dtype=float).reshape(-1)
    upper = np.asarray(upper, dtype=float).reshape(-1)
    if lower.shape != upper.shape or lower.size == 0:
        raise ValueError(f"lower and upper bounds must have the same non-empty shape, "
                         f"got {lower.shape} and {upper.shape}")
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError("search-space bounds must be finite")
    if np.any(upper <= lower):
        j = int(np.flatnonzero(upper <= lower)[0])
        raise ValueError(f"empty search space: upper <= lower at coordinate {j} "
                         f"({upper[j]} <= {lower[j]})")
    if particles < 2:
        raise ValueError(f"a swarm needs at least 2 particles, got {particles}")
    if max_iterations < 0:
        raise ValueError(f"max_iterations must be >= 0, got {max_iterations}")
    generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    batch = _as_batch(objective, vectorized, violation)
    dim = lower.size
    width = upper - lower
    v_limit = velocity_fraction * width

    start = time.perf_counter()
    if initial is None:
        x = generator.uniform(lower, upper, size=(particles, dim))
    else:
        x = np.array(initial, dtype=float).reshape(particles, dim)
        x = np.clip(x, lower, upper)
    v = generator.uniform(-v_limit, v_limit, size=(particles, dim)) * 0.1

    values, violations = batch(x)
    evaluations = particles
    best_x, best_val, best_viol = x.copy(), values.copy(), violations.copy()

    def global_best() -> int:
        feasible = best_viol <= 0.0
        if feasible.any():
            index = np.flatnonzero(feasible)
            return int(index[np.argmin(best_val[index])])
        return int(np.argmin(best_viol))

    g = global_best()
    history_value = [float(best_val[g])]
    history_violation = [float(best_viol[g])]
    result_kw: dict = {"evaluations_to_target": None, "time_to_target": None}

    def reached() -> bool:
        return target is not None and best_viol[g] <= 0.0 and best_val[g] <= target

    def report(iteration: int) -> None:
        if progress is not None:
            progress(SwarmState(iteration, evaluations, float(best_val[g]), float(best_viol[g]),
                                time.perf_counter() - start))

    report(0)
    stop_reason = "max_iterations"
    last_improvement = 0
    iteration = 0
    if reached():
        stop_reason = "target"
    else:
        for iteration in range(1, max_iterations + 1):
            previous = (float(best_val[g]), float(best_viol[g]))
            x, v = swarm_step(x, v, best_x, g, generator, (c0, c1, c2), v_limit, lower, upper)
            values, violations = batch(x)
            evaluations += particles
            improved = better(values, violations, best_val, best_viol)
            best_x[improved] = x[improved]
            best_val[improved] = values[improved]
            best_viol[improved] = violations[improved]
            g = global_best()
            history_value.append(float(best_val[g]))
            history_violation.append(float(best_viol[g]))
            report(iteration)
            if reached():
                stop_reason = "target"
                break
            gain = relative_gain(previous, (float(best_val[g]), float(best_viol[g])))
            if gain > stagnation_tol:
                last_improvement = iteration
            elif (stagnation_iterations is not None
                  and iteration - last_improvement >= stagnation_iterations):
                stop_reason = "stagnation"
                break
    wall = time.perf_counter() - start
    if stop_reason == "target":
        result_kw = {"evaluations_to_target": evaluations, "time_to_target": wall}
    return SwarmResult(
        x=best_x[g].copy(),
        value=float(best_val[g]),
        violation=float(best_viol[g]),
        iterations=iteration,
        evaluations=evaluations,
        stop_reason=stop_reason,
        history_value=history_value,
        history_violation=history_violation,
        wall_time=wall,
        **result_kw,
    )


def local_polish(
    objective: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x: np.ndarray,
    value: float,
    violation: float,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    steps: int,
    samples: int,
    rng: np.random.Generator,
    sigma0: float = 0.02,
    grow: float = 1.3,
    shrink: float = 0.7,
    progress: Callable[[int, float, float], None] | None = None,
) -> tuple[np.ndarray, float, float, list[tuple[float, float]]]:
    """Refine a point by a (1, samples) evolution strategy inside the box (feasible-first).

    Each step draws ``samples`` Gaussian perturbations of the current point (standard
    deviation ``sigma`` per coordinate, starting at ``sigma0`` times the box width),
    clipped to the box, and evaluates them in one batch (``objective`` takes (samples, d)
    and returns values and violations); the best replaces the current point if it is
    better under the feasible-first rules, and ``sigma`` grows by ``grow`` after a
    success and shrinks by ``shrink`` after a failure. Returns the point, its value and
    violation, and the (value, violation) after each step.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    x = np.array(x, dtype=float)
    sigma = sigma0 * (upper - lower)
    history = []
    for step in range(steps):
        candidates = np.clip(x + sigma * rng.standard_normal((samples, x.size)), lower, upper)
        values, violations = objective(candidates)
        values = np.where(np.isnan(values), np.inf, values)
        violations = np.where(np.isnan(violations), np.inf, np.maximum(violations, 0.0))
        feasible = violations <= 0.0
        if feasible.any():
            index = np.flatnonzero(feasible)
            best = int(index[np.argmin(values[index])])
        else:
            best = int(np.argmin(violations))
        if better(values[best:best + 1], violations[best:best + 1], np.array([value]),
                  np.array([violation]))[0]:
            x, value, violation = candidates[best].copy(), float(values[best]), \
                float(violations[best])
            sigma = sigma * grow
        else:
            sigma = sigma * shrink
        history.append((value, violation))
        if progress is not None:
            progress(step + 1, value, violation)
    return x, value, violation, history


def feasible_first_order(values: np.ndarray, violations: np.ndarray) -> np.ndarray:
    """Indices from best to worst under the feasible-first rules (stable on ties)."""
    infeasible = violations > 0.0
    return np.lexsort((np.where(infeasible, violations, values), infeasible))


class CMASearch:
    """CMA-ES (covariance matrix adaptation) from one point inside a box, step by step.

    Coordinates are scaled to the box (0 at ``lower``, 1 at ``upper``); the search starts
    at ``x`` with step ``sigma0`` (fraction of the box width) and the identity covariance.
    :meth:`ask` draws ``samples`` candidates from the current Gaussian, clipped to the box;
    :meth:`tell` takes their values and violations: the best half, ranked feasible-first,
    moves the mean (log weights) and adapts the covariance (rank-one and rank-mu updates)
    and the step (cumulative step-size adaptation), with the constants of Hansen's
    tutorial (arXiv:1604.00772). ``best_x``, ``best_value``, ``best_violation``: the best
    point seen (the start until a candidate beats it under the feasible-first rules).
    """

    def __init__(self, x: np.ndarray, value: float, violation: float, lower: np.ndarray,
                 upper: np.ndarray, *, samples: int, sigma0: float = 0.05) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.width = np.asarray(upper, dtype=float) - self.lower
        self.best_x = np.array(x, dtype=float)
        self.best_value, self.best_violation = float(value), float(violation)
        n = self.n = self.best_x.size
        self.samples = int(samples)
        self.mean = (self.best_x - self.lower) / self.width
        self.sigma = float(sigma0)
        self.mu = max(1, self.samples // 2)
        weights = math.log(self.mu + 0.5) - np.log(np.arange(1, self.mu + 1))
        self.weights = weights / weights.sum()
        mueff = self.mueff = 1.0 / float(np.sum(self.weights**2))
        self.c_sigma = (mueff + 2.0) / (n + mueff + 5.0)
        self.d_sigma = 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) \
            + self.c_sigma
        self.c_c = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
        self.c_1 = 2.0 / ((n + 1.3) ** 2 + mueff)
        self.c_mu = min(1.0 - self.c_1,
                        2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
        self.chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))
        self.p_sigma, self.p_c = np.zeros(n), np.zeros(n)
        self.cov, self.basis, self.scales = np.eye(n), np.eye(n), np.ones(n)
        self.steps = 0
        self._u: np.ndarray | None = None

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """The next ``samples`` candidates (samples, d), inside the box."""
        y = (rng.standard_normal((self.samples, self.n)) * self.scales) @ self.basis.T
        self._u = np.clip(self.mean + self.sigma * y, 0.0, 1.0)
        return self.lower + self._u * self.width

    def tell(self, values: np.ndarray, violations: np.ndarray) -> None:
        """Update from the values and violations (samples,) of the last :meth:`ask`."""
        n, c_sigma, c_c, mueff = self.n, self.c_sigma, self.c_c, self.mueff
        u = self._u
        values = np.where(np.isnan(values), np.inf, np.asarray(values, dtype=float))
        violations = np.where(np.isnan(violations), np.inf,
                              np.maximum(np.asarray(violations, dtype=float), 0.0))
        order = feasible_first_order(values, violations)
        first = int(order[0])
        if better(values[first:first + 1], violations[first:first + 1],
                  np.array([self.best_value]), np.array([self.best_violation]))[0]:
            self.best_x = self.lower + u[first] * self.width
            self.best_value, self.best_violation = float(values[first]), \
                float(violations[first])
        # the steps actually taken (after clipping), best mu first
        selected = (u[order[:self.mu]] - self.mean) / self.sigma
        step_mean = self.weights @ selected
        self.mean = self.mean + self.sigma * step_mean
        whitened = self.basis @ ((self.basis.T @ step_mean) / self.scales)  # C^(-1/2) step
        self.p_sigma = (1.0 - c_sigma) * self.p_sigma \
            + math.sqrt(c_sigma * (2.0 - c_sigma) * mueff) * whitened
        self.steps += 1
        norm = float(np.linalg.norm(self.p_sigma))
        stalled = norm / math.sqrt(1.0 - (1.0 - c_sigma) ** (2 * self.steps)) \
            < (1.4 + 2.0 / (n + 1.0)) * self.chi_n
        self.p_c = (1.0 - c_c) * self.p_c + stalled * math.sqrt(c_c * (2.0 - c_c) * mueff) \
            * step_mean
        cov = ((1.0 - self.c_1 - self.c_mu) * self.cov
               + self.c_1 * (np.outer(self.p_c, self.p_c)
                             + (not stalled) * c_c * (2.0 - c_c) * self.cov)
               + self.c_mu * (selected.T * self.weights) @ selected)
        self.cov = np.triu(cov) + np.triu(cov, 1).T
        self.sigma = min(1.0, self.sigma * math.exp((c_sigma / self.d_sigma)
                                                    * (norm / self.chi_n - 1.0)))
        eigenvalues, self.basis = np.linalg.eigh(self.cov)
        self.scales = np.sqrt(np.maximum(eigenvalues, 1e-20))


def cma_polish(
    objective: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x: np.ndarray,
    value: float,
    violation: float,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    steps: int,
    samples: int,
    rng: np.random.Generator,
    sigma0: float = 0.05,
    progress: Callable[[int, float, float], None] | None = None,
) -> tuple[np.ndarray, float, float, list[tuple[float, float]]]:
    """Refine a point by ``steps`` steps of :class:`CMASearch` (``samples`` candidates per
    step, evaluated in one batch: ``objective`` takes (samples, d) and returns values and
    violations). Returns the best point seen (``x`` itself if none is better), its value
    and violation, and the best (value, violation) after each step.
    """
    search = CMASearch(x, value, violation, lower, upper, samples=samples, sigma0=sigma0)
    history = []
    for step in range(steps):
        search.tell(*objective(search.ask(rng)))
        history.append((search.best_value, search.best_violation))
        if progress is not None:
            progress(step + 1, search.best_value, search.best_violation)
    return search.best_x, search.best_value, search.best_violation, history
