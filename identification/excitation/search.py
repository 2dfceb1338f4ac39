"""The search strategy of the excitation optimiser: candidates scaled to the joints'
limits, restarted swarms, and a polish of the best of them (CMA-ES raced between the best
swarms' points, or the simple evolution strategy).

Every evaluation goes through the problem's batch objective, so in its worker pool; every
random choice through the caller's Generator.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from identification.compute.blas import single_blas_thread
from identification.excitation.pso import (
    CMASearch,
    SwarmResult,
    SwarmState,
    better,
    cma_polish,
    local_polish,
    minimize,
)

if TYPE_CHECKING:
    from identification.excitation.problem import ExcitationProblem

DEFAULT_POLISH_FRACTION = 0.7  # last 70 % of the iterations: local polish (benchmark)
DEFAULT_POLISH_SIGMA = 0.05  # first polish step: 5 % of the box width per coordinate
DEFAULT_RESTARTS = 5  # independent swarms sharing the swarm's iterations (benchmark)
POLISH_METHODS = ("cma", "es")  # CMA-ES, or the (1, particles) evolution strategy
DEFAULT_POLISH_METHOD = "cma"  # benchmark
DEFAULT_POLISH_RACE = 2  # the best points of this many swarms start a CMA polish each
DEFAULT_POLISH_RACE_FRACTION = 0.14  # of the polish's iterations, per raced start


def scale_to_limits(problem: ExcitationProblem, z: np.ndarray) -> np.ndarray:
    """Points z (P, dim) with each joint's coefficients scaled by one factor (per point and
    joint) so that the joint just meets its tightest position, velocity or acceleration
    limit on the optimisation grid: the same shape of motion at the largest amplitude the
    limits allow (capped at the search box; a joint that does not move is left as is).

    The three limits are per joint and scale linearly with the joint's coefficients, so
    the scaled point meets all of them (torques and distances are left to the violation).
    Each row depends on that row alone.
    """
    z = np.atleast_2d(np.asarray(z, dtype=float))
    _, q, qd, qdd = problem.signals(z)  # (P, n, T)
    ratio = np.maximum.reduce([(q.max(axis=2) - q.min(axis=2)) / problem._width,
                               np.abs(qd).max(axis=2) / problem._v_lim,
                               np.abs(qdd).max(axis=2) / problem._a_lim])  # (P, n)
    per_joint = z.reshape(z.shape[0], problem.n, problem.free_per_joint)
    bound = problem.upper.reshape(problem.n, problem.free_per_joint)
    magnitude = np.abs(per_joint)
    with np.errstate(divide="ignore", invalid="ignore"):
        # just inside: a point exactly at a limit may round to a violation of 1e-16
        factor = np.where(ratio > 0, (1.0 - 1e-9) / ratio, 1.0)
        box = np.min(np.where(magnitude > 0, bound / magnitude, np.inf), axis=2)
    factor = np.minimum(factor, box)
    factor = np.where(np.isfinite(factor) & (factor > 0), factor, 1.0)
    return (per_joint * factor[:, :, None]).reshape(z.shape)


def search_box(problem: ExcitationProblem, objective: Callable) -> tuple[np.ndarray, np.ndarray]:
    """The box the swarm and the polish search: the objective's own when it has one (e.g.
    with per-joint amplitudes, :class:`.feasibility.FeasibleObjective`), else the problem's."""
    return (getattr(objective, "lower", problem.lower), getattr(objective, "upper", problem.upper))


class ScaledObjective:
    """The problem's batch objective at the points scaled by :func:`scale_to_limits`: the
    swarm and the polish search the shape of the motion, every candidate at its joints'
    limits (the optimum of every criterion here lies there: larger motion, better
    conditioned regressor). Evaluates through the problem, so in its worker pool."""

    def __init__(self, problem: ExcitationProblem) -> None:
        self.problem = problem

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.problem(scale_to_limits(self.problem, z))


def _polished(swarm: SwarmResult, x: np.ndarray, value: float, violation: float,
              evaluations: int, steps: int, target: float | None) -> None:
    """Record a polish's result in the swarm's (in place): its best point, the iterations
    and evaluations it took, and the stop reason."""
    swarm.x, swarm.value, swarm.violation = x, value, violation
    swarm.iterations += steps
    swarm.evaluations += evaluations
    if swarm.stop_reason == "max_iterations":
        swarm.stop_reason = "max_iterations (with polish)"
    else:
        swarm.stop_reason = f"{swarm.stop_reason}, then polish"
    if target is not None and violation <= 0.0 and value <= target:
        swarm.stop_reason = "target"


def polish_swarm(problem: ExcitationProblem, objective: Callable, swarm, steps: int,
            particles: int, rng: np.random.Generator, target: float | None,
            progress: Callable[[SwarmState], None] | None, sigma0: float,
            method: str = DEFAULT_POLISH_METHOD) -> None:
    """Refine the swarm's best point in place (``swarm`` is updated, history extended);
    ``objective`` is the batch objective the swarm used, ``method`` one of
    :data:`POLISH_METHODS` (:func:`identification.excitation.pso.cma_polish` or
    :func:`identification.excitation.pso.local_polish`)."""
    started = time.perf_counter() - swarm.wall_time

    def report(step: int, value: float, violation: float) -> None:
        swarm.history_value.append(value)
        swarm.history_violation.append(violation)
        if progress is not None:
            progress(SwarmState(swarm.iterations + step, problem.evaluations, value, violation,
                                time.perf_counter() - started))

    search = cma_polish if method == "cma" else local_polish
    # one BLAS thread for the search's own small products and eigenvalues: the same
    # rounding with or without the worker pool (which sets it too), so any jobs agree
    with single_blas_thread():
        lower, upper = search_box(problem, objective)
        x, value, violation, _ = search(objective, swarm.x, swarm.value, swarm.violation,
                                        lower, upper, steps=steps,
                                        samples=particles, rng=rng, sigma0=sigma0,
                                        progress=report)
    _polished(swarm, x, value, violation, steps * particles, steps, target)


def raced_polish(problem: ExcitationProblem, objective: Callable, swarm: SwarmResult,
                  starts: list[SwarmResult], steps: int, race_steps: int, particles: int,
                  rng: np.random.Generator, target: float | None,
                  progress: Callable[[SwarmState], None] | None, sigma0: float) -> None:
    """A CMA-ES polish from each of ``starts`` (the best points of the best swarms, in
    the order the swarms ran) for ``race_steps`` iterations each, taking turns; then the
    one with the best point so far alone for the rest of the ``steps`` iterations. One
    iteration is one batch of ``particles`` candidates of one search; ``swarm`` (the best
    swarm) is updated in place as :func:`_polish` does, with the best over the searches
    after each iteration in its history."""
    started = time.perf_counter() - swarm.wall_time
    lower, upper = search_box(problem, objective)
    searches = [CMASearch(s.x, s.value, s.violation, lower, upper,
                          samples=particles, sigma0=sigma0) for s in starts]
    done = 0

    def step(search: CMASearch) -> None:
        nonlocal done
        search.tell(*objective(search.ask(rng)))
        done += 1
        leader = _best_search(searches)
        swarm.history_value.append(leader.best_value)
        swarm.history_violation.append(leader.best_violation)
        if progress is not None:
            progress(SwarmState(swarm.iterations + done, problem.evaluations,
                                leader.best_value, leader.best_violation,
                                time.perf_counter() - started))

    with single_blas_thread():  # as in _polish: the same rounding for any jobs
        for _ in range(race_steps):
            for search in searches:
                step(search)
        winner = _best_search(searches)
        searches = [winner]
        while done < steps:
            step(winner)
    _polished(swarm, winner.best_x, winner.best_value, winner.best_violation,
              steps * particles, steps, target)


def _best_search(searches: list[CMASearch]) -> CMASearch:
    """The search with the best point so far (feasible-first; the first on a tie)."""
    best = searches[0]
    for search in searches[1:]:
        if _beats(search.best_value, search.best_violation, best.best_value,
                  best.best_violation):
            best = search
    return best


def race_plan(steps: int, race: int, race_fraction: float) -> tuple[int, int]:
    """(starts, iterations per start) of the polish race over ``steps`` iterations:
    ``race`` starts for ``round(race_fraction * steps)`` iterations each (at least one),
    fewer starts or iterations when the budget is short; (1, 0): no race."""
    race_steps = max(1, int(round(race_fraction * steps)))
    race = min(int(race), steps // race_steps)
    if race < 2:
        return 1, 0
    return race, race_steps


def _beats(value: float, violation: float, other_value: float, other_violation: float) -> bool:
    """Is (value, violation) strictly better than the other under the feasible-first rules?"""
    return bool(better(np.array([value]), np.array([violation]), np.array([other_value]),
                       np.array([other_violation]))[0])


def restarted_swarm(problem: ExcitationProblem, objective: Callable, particles: int,
                     iterations: int, restarts: int, target: float | None,
                     stagnation_iterations: int | None, rng: np.random.Generator,
                     progress: Callable[[SwarmState], None] | None,
                     ) -> tuple[SwarmResult, list[SwarmResult]]:
    """``restarts`` independent swarms sharing ``iterations + 1`` swarm evaluations of the
    whole swarm (the initial one included; at least two per swarm, so fewer swarms on a
    small budget), one after the other; the best of them, with the history of the best
    so far, and every swarm's own result (in the order they ran). Stops at the first
    swarm that reaches ``target``."""
    generations = iterations + 1
    count = max(1, min(int(restarts), generations // 2))
    sizes = [len(part) for part in np.array_split(np.arange(generations), count)]
    started = time.perf_counter()
    best: SwarmResult | None = None
    runs: list[SwarmResult] = []
    done_iterations = done_evaluations = 0
    history_value: list[float] = []
    history_violation: list[float] = []
    for size in sizes:
        offset = done_iterations + (1 if best is not None else 0)

        def report(state: SwarmState, offset: int = offset,
                   previous: SwarmResult | None = best) -> None:
            if progress is None:
                return
            value, violation = state.best_value, state.best_violation
            if previous is not None and not _beats(value, violation, previous.value,
                                                   previous.violation):
                value, violation = previous.value, previous.violation
            progress(SwarmState(offset + state.iteration, problem.evaluations, value,
                                violation, time.perf_counter() - started))

        initial = getattr(objective, "initial_swarm", problem.initial_swarm)(particles, rng)
        lower, upper = search_box(problem, objective)
        run = minimize(objective, lower, upper, particles=particles,
                       max_iterations=size - 1, target=target,
                       stagnation_iterations=stagnation_iterations, rng=rng,
                       initial=initial, vectorized=True, progress=report)
        runs.append(run)
        for value, violation in zip(run.history_value, run.history_violation, strict=True):
            if history_value and not _beats(value, violation, history_value[-1],
                                            history_violation[-1]):
                value, violation = history_value[-1], history_violation[-1]
            history_value.append(value)
            history_violation.append(violation)
        if best is not None:
            done_iterations += 1  # the new swarm's initial evaluation
        done_iterations += run.iterations
        done_evaluations += run.evaluations
        if best is None or _beats(run.value, run.violation, best.value, best.violation):
            best = run
        if run.stop_reason == "target":
            best = run
            best.evaluations_to_target = done_evaluations
            best.time_to_target = time.perf_counter() - started
            break
    best = dataclasses.replace(best, iterations=done_iterations, evaluations=done_evaluations,
                               history_value=history_value,
                               history_violation=history_violation,
                               wall_time=time.perf_counter() - started)
    if best.stop_reason != "target":
        best.stop_reason = run.stop_reason
    return best, runs
