"""The excitation optimiser: restarted swarms and a polish on an ``ExcitationProblem``,
its workers, and the result verified on a dense grid (``optimise_excitation``)."""


from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from identification.excitation.check import (
    trajectory_criterion,
    verify_trajectory,
)
from identification.excitation.collision import CollisionChecker
from identification.excitation.criteria import (
    CRITERIA,
)
from identification.excitation.feasibility import FeasibleObjective, choose_rest_pose
from identification.excitation.problem import (
    DEFAULT_ACCEL_LIMIT,
    DEFAULT_HARMONICS,
    DEFAULT_PERIOD,
    DEFAULT_SAFETY,
    DEFAULT_SAMPLES,
    ExcitationLimits,
    ExcitationProblem,
)
from identification.excitation.pso import SwarmState, feasible_first_order
from identification.excitation.search import (
    DEFAULT_POLISH_FRACTION,
    DEFAULT_POLISH_METHOD,
    DEFAULT_POLISH_RACE,
    DEFAULT_POLISH_RACE_FRACTION,
    DEFAULT_POLISH_SIGMA,
    DEFAULT_RESTARTS,
    POLISH_METHODS,
    ScaledObjective,
    polish_swarm,
    race_plan,
    raced_polish,
    restarted_swarm,
    scale_to_limits,
)
from identification.regressor.base_parameters import BaseParameters
from identification.regressor.observation import ColumnSet
from identification.trajectories.fourier import (
    FourierTrajectory,
)


@dataclass
class ExcitationResult:
    """An optimised excitation trajectory and how it was found."""

    trajectory: FourierTrajectory
    criterion: str
    criterion_value: float  # on the optimisation grid (n_samples over one period)
    criterion_value_identification_rate: float  # sampled at the identification rate
    n_samples: int
    margins: dict[str, Any]  # verify_trajectory output on the dense grid
    history: list[float]  # best criterion per iteration (inf while infeasible)
    history_violation: list[float]
    evaluations: int
    iterations: int
    wall_time: float  # s
    stop_reason: str
    target: float | None
    target_reached: bool
    evaluations_to_target: int | None
    time_to_target: float | None
    limits: ExcitationLimits
    base_names: list[str] = field(default_factory=list)
    rest_pose: list[float] = field(default_factory=list)  # rad: what the motion shrinks to
    shrink_evaluations: int = 0  # evaluations of candidates shrunk towards the rest pose
    dense_shrink: float = 1.0  # factor the best was shrunk by for the dense-grid check

    @property
    def feasible(self) -> bool:
        """True when every constraint holds on the dense grid."""
        return bool(self.margins["feasible"])


DENSE_SHRINK_STEP = 0.9  # the best shrunk by this factor until the dense check holds
DENSE_SHRINK_MIN = 0.05  # ... down to this fraction of its amplitude


def default_iterations() -> int:
    """Default swarm iteration cap: 150 (50 particles, no target: 7550 evaluations; the
    time it takes per robot is in docs/benchmarks/excitation.md and zoo.md)."""
    return 150


@dataclass(frozen=True)
class ExcitationSettings:
    """Options of :func:`optimise_excitation` (SI units).

    Trajectory: ``harmonics``, ``period`` (s), ``n_samples`` (optimisation grid over one
    period), ``accel_max`` (rad/s^2, one value or one per joint), ``safety`` (limits shrunk
    by this fraction on the grid). Swarm: ``criterion``, ``particles``, ``iterations``
    (None: :func:`default_iterations`), ``target`` (None: none), ``stagnation_iterations``
    (None: never). Polish: the last ``polish_fraction`` of the iterations + 1 batches
    refine the best point (``polish_sigma``: first step, fraction of the box width) with
    ``polish_method``: ``"cma"`` (:class:`identification.excitation.pso.CMASearch`) or ``"es"`` (the
    (1, particles) evolution strategy :func:`identification.excitation.pso.local_polish`). With
    ``"cma"`` and several swarms, the best points of the best ``polish_race`` swarms each
    start a search, taking turns for ``polish_race_fraction`` of the polish's iterations
    each (:func:`race_plan`), and the search with the best point so far takes the rest.
    ``scale_to_limits``: every candidate is scaled, joint by joint, to its position,
    velocity and acceleration limits before it is evaluated (:func:`scale_to_limits`).
    ``restarts``: the swarm's share of the iterations is split between this many
    independent swarms. Checks: the dense grid
    at ``dense_factor * identification_rate`` Hz. ``jobs``: worker processes (the result
    does not depend on it). ``feasible_first``: every candidate is shrunk towards the rest
    pose until it meets every constraint (:mod:`.feasibility`), so any budget ends
    feasible; ``joint_amplitudes``: the search also chooses each joint's amplitude (a
    fraction of its largest; None: with the distance constraint, whose pairs one joint's
    full range may bring together, as UR5's shoulder does; measured in
    docs/design/excitation.md);
    ``rest_pose`` (rad; None: chosen by
    :func:`.feasibility.choose_rest_pose`). ``columns``: the columns the criterion covers
    (identify's: ``ColumnSet`` with friction, offset, rotor inertia; None: rigid body).
    """

    accel_max: float | tuple[float, ...] = DEFAULT_ACCEL_LIMIT
    harmonics: int = DEFAULT_HARMONICS
    period: float = DEFAULT_PERIOD
    n_samples: int = DEFAULT_SAMPLES
    criterion: str = "cond"
    particles: int = 50
    iterations: int | None = None
    target: float | None = None
    stagnation_iterations: int | None = 60
    identification_rate: float = 100.0
    dense_factor: float = 10.0
    safety: float = DEFAULT_SAFETY
    polish_fraction: float = DEFAULT_POLISH_FRACTION
    polish_sigma: float = DEFAULT_POLISH_SIGMA
    polish_method: str = DEFAULT_POLISH_METHOD
    polish_race: int = DEFAULT_POLISH_RACE
    polish_race_fraction: float = DEFAULT_POLISH_RACE_FRACTION
    scale_to_limits: bool = True
    restarts: int = DEFAULT_RESTARTS
    jobs: int = 1
    feasible_first: bool = True
    joint_amplitudes: bool | None = None
    rest_pose: tuple[float, ...] | None = None
    columns: ColumnSet | None = None


def optimise_excitation(
    model: pin.Model,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    tau_max: np.ndarray,
    settings: ExcitationSettings | None = None,
    *,
    seed: int | np.random.Generator = 0,
    base: BaseParameters | None = None,
    joint_names: list[str] | None = None,
    progress: Callable[[SwarmState], None] | None = None,
    collision: CollisionChecker | None = None,
    **changes: Any,
) -> ExcitationResult:
    """Optimise a rest-to-rest Fourier trajectory with the particle swarm.

    ``settings`` (default ``ExcitationSettings()``) with ``changes`` to its fields applied.
    ``target`` (None: no target) stops the swarm once the best point is feasible with a
    criterion <= target (the paper uses cond < 130). Every result is verified
    on a dense grid at ``dense_factor * identification_rate`` Hz; check ``.feasible``.
    ``collision`` adds the distance constraint (and its dense check). ``jobs`` worker
    processes evaluate the swarm (the result does not depend on it). The last
    ``polish_fraction`` of the iterations refine the best swarms' best points by CMA-ES,
    raced (see :class:`ExcitationSettings`), or the best one with
    :func:`identification.excitation.pso.local_polish` (``polish_method="es"``); the same number of
    evaluations per iteration; skipped when the swarm reaches ``target``.
    """
    settings = settings if settings is not None else ExcitationSettings()
    known = {f.name for f in dataclasses.fields(ExcitationSettings)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(f"unknown excitation setting '{unknown[0]}' "
                         f"(known: {', '.join(sorted(known))})")
    s = dataclasses.replace(settings, **changes)
    accel_max, harmonics, period, n_samples = s.accel_max, s.harmonics, s.period, s.n_samples
    criterion, particles, iterations, target = s.criterion, s.particles, s.iterations, s.target
    stagnation_iterations, identification_rate = s.stagnation_iterations, s.identification_rate
    dense_factor, safety, polish_fraction, jobs = s.dense_factor, s.safety, \
        s.polish_fraction, s.jobs
    started = time.perf_counter()
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion '{criterion}' (choose from {', '.join(CRITERIA)})")
    if dense_factor < 10:
        raise ValueError(f"dense_factor must be >= 10, got {dense_factor}")
    if not identification_rate > 0:
        raise ValueError(f"identification_rate must be positive (Hz), got {identification_rate}")
    if particles < 2:
        raise ValueError(f"particles must be >= 2, got {particles}")
    iterations = default_iterations() if iterations is None else int(iterations)
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    limits = ExcitationLimits.build(model.nv, q_lower, q_upper, v_max, tau_max, accel_max,
                                    joint_names)
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise ValueError(f"period must be positive and finite (s), got {period}")
    if not 0.0 <= polish_fraction < 1.0:
        raise ValueError(f"polish_fraction must be in [0, 1), got {polish_fraction}")
    if s.polish_method not in POLISH_METHODS:
        raise ValueError(f"unknown polish method '{s.polish_method}' "
                         f"(choose from {', '.join(POLISH_METHODS)})")
    race = s.polish_race
    if isinstance(race, bool) or int(race) != race or race < 1:
        raise ValueError(f"polish_race must be an integer >= 1, got {race}")
    if not 0.0 < s.polish_race_fraction <= 0.5:
        raise ValueError(f"polish_race_fraction must be in (0, 0.5], got "
                         f"{s.polish_race_fraction}")
    restarts = s.restarts
    if isinstance(restarts, bool) or int(restarts) != restarts or restarts < 1:
        raise ValueError(f"restarts must be an integer >= 1, got {restarts}")
    rest = None
    if s.feasible_first or s.rest_pose is not None:
        rest = choose_rest_pose(model, limits, collision, safety, joint_names, s.rest_pose,
                                seed=seed if isinstance(seed, (int, np.integer)) else 0)
        if collision is not None:  # grid margins the rest pose keeps (the caller's intact)
            collision = copy.copy(collision)
            collision.fit_margins(rest)
    problem = ExcitationProblem(model, limits, harmonics=harmonics, period=float(period),
                                n_samples=n_samples, criterion=criterion, base=base,
                                safety=safety, collision=collision, rest_pose=rest,
                                columns=s.columns)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    # the polish's share of the iterations + 1 batches (the initial swarm's included)
    polish_steps = min(iterations, int(round(polish_fraction * (iterations + 1))))
    if s.feasible_first:
        amplitudes = (collision is not None if s.joint_amplitudes is None
                      else bool(s.joint_amplitudes))
        objective = FeasibleObjective(problem, scale_to_limits if s.scale_to_limits else None,
                                      amplitudes=amplitudes)
    else:
        objective = ScaledObjective(problem) if s.scale_to_limits else problem
    with problem.parallel(jobs):
        swarm, runs = restarted_swarm(problem, objective, particles,
                                       iterations - polish_steps, restarts, target,
                                       stagnation_iterations, rng, progress)
        race, race_steps = race_plan(polish_steps, min(s.polish_race, len(runs)),
                                     s.polish_race_fraction) \
            if s.polish_method == "cma" else (1, 0)
        if polish_steps and swarm.stop_reason != "target" and race > 1:
            order = feasible_first_order(np.array([r.value for r in runs]),
                                         np.array([r.violation for r in runs]))
            starts = [runs[i] for i in sorted(order[:race])]
            raced_polish(problem, objective, swarm, starts, polish_steps, race_steps,
                          particles, rng, target, progress, s.polish_sigma)
        elif polish_steps and swarm.stop_reason != "target":
            polish_swarm(problem, objective, swarm, polish_steps, particles, rng, target, progress,
                    s.polish_sigma, s.polish_method)
        if s.feasible_first:
            best = objective.point(swarm.x)
        else:
            best = scale_to_limits(problem, swarm.x)[0] if s.scale_to_limits else swarm.x
        trajectory = problem.trajectory(best)
        # the dense-grid distances in the workers too (the longest serial part otherwise)
        margins = verify_trajectory(model, trajectory, limits,
                                    dense_factor * identification_rate, joint_names, collision,
                                    problem.collision_distances)
        dense_shrink = 1.0
        while s.feasible_first and not margins["feasible"] and dense_shrink > DENSE_SHRINK_MIN:
            # a peak between the grid's samples: the same motion, a little smaller
            dense_shrink *= DENSE_SHRINK_STEP
            trajectory = problem.trajectory(best * dense_shrink)
            margins = verify_trajectory(model, trajectory, limits,
                                        dense_factor * identification_rate, joint_names,
                                        collision, problem.collision_distances)
    value = trajectory_criterion(model, problem.base, trajectory, n_samples, criterion,
                                 problem.columns)
    n_ident = max(2, int(round(trajectory.period * identification_rate)))
    value_ident = trajectory_criterion(model, problem.base, trajectory, n_ident, criterion,
                                       problem.columns)
    history = [v if h <= 0 else math.inf
               for v, h in zip(swarm.history_value, swarm.history_violation, strict=True)]
    return ExcitationResult(
        trajectory=trajectory,
        criterion=criterion,
        criterion_value=value,
        criterion_value_identification_rate=value_ident,
        n_samples=n_samples,
        margins=margins,
        history=history,
        history_violation=list(swarm.history_violation),
        evaluations=swarm.evaluations,
        iterations=swarm.iterations,
        wall_time=time.perf_counter() - started,
        stop_reason=swarm.stop_reason if swarm.feasible else "infeasible",
        target=target,
        target_reached=swarm.stop_reason == "target",
        evaluations_to_target=swarm.evaluations_to_target,
        time_to_target=swarm.time_to_target,
        limits=limits,
        base_names=problem.base.names,
        rest_pose=problem.rest_pose.tolist(),
        shrink_evaluations=getattr(objective, "shrink_evaluations", 0),
        dense_shrink=dense_shrink,
    )
