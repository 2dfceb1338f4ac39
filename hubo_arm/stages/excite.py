"""Excite stage: optimise (or take the paper's) excitation trajectory and write ``traj.json``.

The steps of ``run_excite``: check the settings and the output paths, set the problem up
(limits, base parameters, the distance constraint, the paper's Table III on our model),
run the swarm (or evaluate the preset), check the result's conditioning, then write
``traj.json`` from the ``ExciteResult`` and the PNG of the same stem. The file holds the
eq. 18 trajectory (``harmonics``, ``omega_f``, ``q0``, ``a``, ``b``; rad, rad/s), the
criterion and its value, the dense-grid constraint margins, the swarm history and, for the
HUBO arm, the paper's Table III trajectory evaluated on our model (``paper_table3``); no
timings (the same seed writes the same bytes): those are the result's only.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import (
    check_trajectory_for,
    clearance_checker,
    violations_record,
    warn_always,
)
from hubo_arm.profile import FourierPreset
from hubo_arm.results.excite import ExciteResult
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from hubo_arm.software import software_versions
from identification.errors import DataError, InputError, LimitError, SolverError
from identification.estimation.estimators import DEFAULT_MAX_CONDITION, equilibrated_condition
from identification.estimation.estimators import check_conditioning as identify_check
from identification.excitation.check import (
    trajectory_criterion,
    trajectory_regressor,
    verify_trajectory,
)
from identification.excitation.collision import (
    DEFAULT_MIN_DISTANCE,
    CollisionChecker,
    load_allowed_pairs,
    load_obstacles,
)
from identification.excitation.criteria import CRITERIA
from identification.excitation.optimiser import (
    ExcitationResult,
    default_iterations,
    optimise_excitation,
)
from identification.excitation.problem import DEFAULT_ACCEL_LIMIT, DEFAULT_SAMPLES, ExcitationLimits
from identification.excitation.pso import SwarmState
from identification.excitation.search import DEFAULT_RESTARTS
from identification.io.atomic import OutputSet
from identification.io.provenance import check_outputs, inputs_record
from identification.regressor.base_parameters import BaseParameters, compute_base_parameters
from identification.regressor.friction import FRICTION_MODELS
from identification.regressor.observation import ColumnSet
from identification.trajectories.fourier import FourierTrajectory, centred_offsets

TABLE3_PRESET = "paper-table3"
PRESETS = (TABLE3_PRESET,)
IDENTIFICATION_RATE = 100.0  # Hz, the identification stage's default sample rate
DENSE_FACTOR = 10.0  # the dense verification grid is 10x the identification rate
DEFAULT_MAX_COND = 1e8  # a trajectory whose base regressor is worse than this is refused
# The swarm's budget: a fixed number of iterations, no target. A target (the paper stops at
# cond < 130) ends the search when a robot-specific number is met (on our HUBO model the
# random initial swarm is already below 130, so the swarm would stop at iteration 0); a
# budget gives every robot the same search. ``target_cond`` sets one.
DEFAULT_ITERATIONS = 100
PAPER_TARGET_COND = 130.0  # the paper's stopping rule, for reference
MAX_REGRESSOR_VALUES = 10_000_000  # largest stacked regressor (values) the stage builds
MAX_DENSE_SAMPLES = 1_000_000  # largest dense verification grid (samples)
# the columns the criterion covers by default: identify's (hubo_arm.stages.identify)
DEFAULT_FRICTION_MODEL = "viscous-coulomb-offset"


def _jsonable_history(values: list[float]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def _describe_worst(margins: dict[str, Any]) -> str:
    worst = min(margins["violations"], key=lambda v: v["relative"])
    if worst["constraint"] == "distance":
        return (f"{worst['pair'][0]} and {worst['pair'][1]} come {worst['distance']:.4g} m "
                f"apart at t = {worst['time']:.3f} s (minimum {worst['threshold']:.4g} m)")
    units = margins["units"][worst["constraint"]]
    return (f"{worst['joint']} {worst['constraint'].replace('_', ' ')} exceeds its limit by "
            f"{-worst['margin']:.4g} {units}")


def table3_report(robot: Robot, limits: ExcitationLimits, base, n_samples: int,
                  columns: ColumnSet | None = None) -> dict[str, Any]:
    """The paper's Table III trajectory on our model: criteria (over ``columns``, None: the
    rigid body's), margins, rest violation."""
    preset = _table3_preset(robot)
    trajectory = table3_trajectory(robot)
    margins = verify_trajectory(robot.model, trajectory, limits,
                                DENSE_FACTOR * IDENTIFICATION_RATE, robot.joint_names)
    criteria = {c: trajectory_criterion(robot.model, base, trajectory, n_samples, c, columns)
                for c in CRITERIA}
    a, b, omega_f = preset.a, preset.b, preset.omega_f
    k = np.arange(1, a.shape[0] + 1)[:, None]
    return {
        "q0": trajectory.q0.tolist(),
        "q0_rule": "middle of the motion's range at the middle of the excitation limits",
        "omega_f": omega_f,
        "criteria": criteria,
        "n_samples": n_samples,
        "feasible": margins["feasible"],
        "violations": margins["violations"],
        "rest_violation": {
            "qd_start_per_joint": a.sum(axis=0).tolist(),  # rad/s, sum_k a_k
            "qdd_start_per_joint": (omega_f * (k * b).sum(axis=0)).tolist(),  # rad/s^2
        },
        "margins": margins["margins"],
        "peaks": margins["peaks"],
    }


def has_table3(robot: Robot) -> bool:
    """True when the robot's profile has the paper's Table III for exactly its joints."""
    return robot.profile.fourier_preset(TABLE3_PRESET, robot.joint_names) is not None


def _table3_preset(robot: Robot) -> FourierPreset:
    preset = robot.profile.fourier_preset(TABLE3_PRESET, robot.joint_names)
    if preset is None:
        raise HuboArmError(
            f"preset '{TABLE3_PRESET}' is the HUBO arm's trajectory (all 6 joints); robot "
            f"'{robot.name}' with joints {', '.join(robot.joint_names)} has none"
        )
    return preset


def table3_trajectory(robot: Robot) -> FourierTrajectory:
    """Table III (chain order) with offsets centring its motion in the excitation limits."""
    preset = _table3_preset(robot)
    shape = FourierTrajectory(np.zeros(robot.nv), preset.a, preset.b, preset.omega_f)
    t = np.linspace(0.0, shape.period, 10001)
    q0 = centred_offsets(shape, robot.q_exc_lower, robot.q_exc_upper, t)
    return FourierTrajectory(q0, preset.a, preset.b, preset.omega_f)


def check_settings(
    harmonics: int, period: float, particles: int, iterations: int | None,
    target_cond: float | None, criterion: str, preset: str | None, accel_limit: float,
    n_samples: int, max_cond: float, min_distance: float = DEFAULT_MIN_DISTANCE,
    jobs: int | None = None, restarts: int = DEFAULT_RESTARTS,
) -> None:
    """Raise a one-line HuboArmError naming the first bad setting."""
    if isinstance(min_distance, bool) or not isinstance(min_distance, (int, float)) or not (
            math.isfinite(min_distance) and 0 <= min_distance <= 1.0):
        raise HuboArmError(f"min_distance must be between 0 and 1 m, got {min_distance}")
    if jobs is not None and (isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1):
        raise HuboArmError(f"jobs must be an integer >= 1 (or None: all cores), got {jobs}")
    if criterion not in CRITERIA:
        raise HuboArmError(f"unknown criterion '{criterion}' (choose from {', '.join(CRITERIA)})")
    if preset is not None and preset not in PRESETS:
        raise HuboArmError(f"unknown preset '{preset}' (choose from {', '.join(PRESETS)})")
    if isinstance(harmonics, bool) or int(harmonics) != harmonics or harmonics < 1:
        raise HuboArmError(f"harmonics must be an integer >= 1, got {harmonics}")
    if not (math.isfinite(period) and period > 0):
        raise HuboArmError(f"period must be positive (s), got {period}")
    if not (math.isfinite(accel_limit) and accel_limit > 0):
        raise HuboArmError(f"acceleration limit must be positive (rad/s^2), got {accel_limit}")
    if particles < 2:
        raise HuboArmError(f"particles must be >= 2, got {particles}")
    if n_samples < 2:
        raise HuboArmError(f"samples per period must be >= 2, got {n_samples}")
    if iterations is not None and iterations < 0:
        raise HuboArmError(f"iterations must be >= 0, got {iterations}")
    if isinstance(restarts, bool) or int(restarts) != restarts or restarts < 1:
        raise HuboArmError(f"restarts must be an integer >= 1, got {restarts}")
    if target_cond is not None and not (math.isfinite(target_cond) and target_cond >= 0):
        raise HuboArmError(f"target_cond must be >= 0 (0: no target), got {target_cond}")
    if math.isnan(max_cond) or max_cond <= 1:
        raise HuboArmError(f"max_cond must be > 1, got {max_cond}")
    if preset is None and harmonics > n_samples // 2:
        raise HuboArmError(
            f"harmonics {harmonics}: at most samples / 2 = {n_samples // 2} (the optimisation "
            f"grid of {n_samples} samples per period cannot resolve a higher harmonic, "
            "Nyquist); raise --samples or lower --harmonics")
    if preset is None and harmonics < 2:
        raise HuboArmError(
            f"harmonics must be >= 2: with {harmonics} harmonic the rest constraints "
            "(qd = qdd = 0 at both ends) leave no motion"
        )


def check_sizes(nv: int, period: float, n_samples: int, particles: int = 1,
                harmonics: int = 1) -> None:
    """Refuse grids too large to build (the regressors are (samples nv, 10 nv), the swarm's
    trajectories (particles, samples, nv), the basis signals (samples, harmonics))."""
    per_sample = 10 * nv * nv
    if n_samples * per_sample > MAX_REGRESSOR_VALUES:
        raise HuboArmError(
            f"n_samples {n_samples}: the regressor would have {n_samples * per_sample:.3g} "
            f"values (at most {MAX_REGRESSOR_VALUES:.0e}); use at most "
            f"{MAX_REGRESSOR_VALUES // per_sample} samples"
        )
    for label, count in (("particles", particles * n_samples * nv),
                         ("harmonics", harmonics * n_samples),
                         ("harmonics (the rest-to-rest basis)", (2 * harmonics) ** 2)):
        if count > MAX_REGRESSOR_VALUES:
            raise HuboArmError(
                f"{label}: the swarm's sampled signals would have {count:.3g} values "
                f"(at most {MAX_REGRESSOR_VALUES:.0e}) with n_samples {n_samples}"
            )
    grids = ((f"{IDENTIFICATION_RATE:g} Hz identification", period * IDENTIFICATION_RATE,
              MAX_REGRESSOR_VALUES // per_sample),
             (f"{IDENTIFICATION_RATE * DENSE_FACTOR:g} Hz verification",
              period * IDENTIFICATION_RATE * DENSE_FACTOR, MAX_DENSE_SAMPLES))
    for label, count, largest in grids:
        if count > largest:
            raise HuboArmError(
                f"period {period:g} s: the {label} grid would have {count:.3g} samples "
                f"(at most {largest}); use a shorter period"
            )


def check_out_path(out_path: str | Path) -> Path:
    """The output path, which must name a ``.json`` file (its plot is ``<stem>.png``)."""
    out_path = Path(out_path)
    if out_path.exists() and out_path.is_dir():
        raise HuboArmError(f"{out_path}: is a folder, expected a file name such as traj.json")
    if out_path.suffix.lower() != ".json":
        raise HuboArmError(
            f"out_path {out_path}: the trajectory is a JSON file; give a name ending in .json "
            f"(the plot is written next to it as <name>.png)"
        )
    return out_path


def check_conditioning(robot: Robot, base, trajectory: FourierTrajectory, n_samples: int,
                       max_cond: float, what: str, columns: ColumnSet | None = None) -> float:
    """Condition number of the base regressor (over ``columns``), the worse of the
    identification-rate and the ``n_samples`` grids; raise above ``max_cond`` (such data
    cannot identify the base parameters)."""
    n_ident = max(2, int(round(trajectory.period * IDENTIFICATION_RATE)))
    cond = max(trajectory_criterion(robot.model, base, trajectory, n, "cond", columns)
               for n in (n_ident, n_samples))
    if not cond <= max_cond:
        raise HuboArmError(
            f"the {what} trajectory's base regressor is near-singular: condition number "
            f"{cond:.3g} (limit max_cond {max_cond:.3g}); its "
            f"data cannot identify the {base.n_base} base parameters. Raise iterations, "
            "period or accel_limit"
        )
    return cond


def warn_if_identify_refuses(robot: Robot, base, trajectory: FourierTrajectory,
                             columns: ColumnSet | None) -> str | None:
    """A warning (stderr; returned) when identify's own check at its default limit
    (``estimators.check_conditioning``: rank, then the condition number as it is and with
    unit columns) refuses the trajectory's base regressor at the identification rate;
    it names the least excited combination."""
    n_ident = max(2, int(round(trajectory.period * IDENTIFICATION_RATE)))
    w = trajectory_regressor(robot.model, base, trajectory, n_ident, columns)
    try:
        cond = identify_check(w, DEFAULT_MAX_CONDITION, list(base.names))
    except DataError as exc:
        message = (f"identify will refuse this trajectory's data ({exc}); raise --iterations "
                   "or --period, or widen the joints' ranges")
        warn_always(message)
        return message
    if cond > DEFAULT_MAX_CONDITION:
        message = (f"this trajectory's base regressor has condition number {cond:.3g}, above "
                   f"identify's limit {DEFAULT_MAX_CONDITION:.3g}: identify accepts it only "
                   f"because with unit columns it is {equilibrated_condition(w):.3g}, and "
                   "warns; raise --iterations or --period for a better-excited one")
        warn_always(message)
        return message
    return None


@dataclass
class ExcitationRun:
    """What the swarm (or the preset) gave: the trajectory, its dense-grid margins, the
    swarm's history, the criterion on the optimisation grid and at the identification
    rate, the swarm's counts and stop reason (``extra``) and its timings (s)."""

    trajectory: FourierTrajectory
    margins: dict[str, Any]
    history: list[float]
    value: float
    value_ident: float
    extra: dict[str, Any]
    timing: dict[str, Any] = field(default_factory=dict)


def _preset_run(robot: Robot, limits: ExcitationLimits, base, criterion: str, n_samples: int,
                say: Callable[[str], None], collision: CollisionChecker | None = None,
                columns: ColumnSet | None = None) -> ExcitationRun:
    """The paper's Table III trajectory, evaluated (no optimisation)."""
    trajectory = table3_trajectory(robot)
    margins = verify_trajectory(robot.model, trajectory, limits,
                                DENSE_FACTOR * IDENTIFICATION_RATE, robot.joint_names,
                                collision)
    n_ident = int(round(trajectory.period * IDENTIFICATION_RATE))
    if not margins["feasible"]:
        say(f"excite: warning: the preset violates {len(margins['violations'])} "
            f"constraint(s), worst: {_describe_worst(margins)}")
    return ExcitationRun(
        trajectory, margins, [],
        trajectory_criterion(robot.model, base, trajectory, n_samples, criterion, columns),
        trajectory_criterion(robot.model, base, trajectory, n_ident, criterion, columns),
        {"evaluations": 0, "iterations": 0, "stop_reason": "preset", "target_reached": None,
         "evaluations_to_target": None},
        {"wall_time": 0.0})


def _progress_line(criterion: str, cap: int, say: Callable[[str], None]
                   ) -> Callable[[SwarmState], None]:
    """The swarm's progress: its first and last iteration and one line per 0.5 s."""
    last = [0.0]

    def on_iteration(state: SwarmState) -> None:
        now = time.perf_counter()
        if state.iteration in (0, cap) or now - last[0] >= 0.5:
            last[0] = now
            best = (f"best {criterion} {state.best_value:.5g}" if state.feasible
                    else f"no feasible point yet (violation {state.best_violation:.3g})")
            say(f"excite: iteration {state.iteration}/{cap}, {best}, "
                f"{state.evaluations} evaluations, {state.elapsed:.1f} s")

    return on_iteration


def _refuse_infeasible(result: ExcitationResult) -> None:
    """SolverError when the swarm found no trajectory meeting every limit, or its result
    fails the dense-grid check."""
    if result.feasible:
        return
    if result.stop_reason == "infeasible":
        raise SolverError(
            f"no trajectory meeting every limit found after {result.evaluations} "
            f"evaluations (worst: {_describe_worst(result.margins)}); relax the limits "
            "(e.g. accel_limit) or raise iterations")
    raise LimitError(f"the optimised trajectory fails the dense-grid check: "
                     f"{_describe_worst(result.margins)}")


def _optimised_run(robot: Robot, setup: ExcitationSetup, s: ExciteSettings,
                   say: Callable[[str], None]) -> ExcitationRun:
    """Run the swarm; raise when no feasible trajectory comes out."""
    limits = setup.limits
    cap = default_iterations() if s.iterations is None else s.iterations
    result: ExcitationResult = optimise_excitation(
        robot.model, limits.q_lower, limits.q_upper, limits.v_max, limits.tau_max,
        accel_max=limits.a_max, harmonics=s.harmonics, period=s.period, n_samples=s.n_samples,
        criterion=s.criterion, particles=s.particles, iterations=cap, target=setup.target,
        seed=s.seed, identification_rate=IDENTIFICATION_RATE, dense_factor=DENSE_FACTOR,
        base=setup.base, joint_names=robot.joint_names,
        progress=_progress_line(s.criterion, cap, say), collision=setup.collision,
        jobs=setup.jobs, restarts=s.restarts, scale_to_limits=s.scale_to_limits,
        columns=setup.columns,
    )
    _refuse_infeasible(result)
    margins = result.margins
    say(f"excite: {s.criterion} {result.criterion_value:.5g} after {result.evaluations} "
        f"evaluations ({result.stop_reason}), {result.wall_time:.1f} s; worst margin "
        f"{margins['worst']['relative_margin'] * 100:.2f} % "
        f"({margins['worst']['joint']} {margins['worst']['constraint']})")
    closest = (margins.get("collision") or {}).get("closest")
    if closest is not None:
        say(f"excite: closest approach {closest['distance']:.4g} m "
            f"({closest['pair'][0]} / {closest['pair'][1]} at t = {closest['time']:.3f} s)")
    return ExcitationRun(
        result.trajectory, margins, result.history, result.criterion_value,
        result.criterion_value_identification_rate,
        {"evaluations": result.evaluations, "iterations": result.iterations,
         "stop_reason": result.stop_reason, "target_reached": result.target_reached,
         "evaluations_to_target": result.evaluations_to_target,
         "rest_pose": tuple(float(x) for x in result.rest_pose),
         "shrink_evaluations": result.shrink_evaluations,
         "dense_shrink": result.dense_shrink},
        {"wall_time": result.wall_time, "time_to_target": result.time_to_target})


@dataclass(frozen=True)
class ExciteSettings:
    """The excitation stage's options, checked when made.

    ``harmonics`` and ``period`` (s) of the Fourier series; ``particles`` and
    ``iterations`` (None: the optimiser's default cap) of the swarm, by default the
    pipeline's budget; ``target_cond`` stops the swarm at a criterion <= it for ``cond`` and
    ``cond-scaled`` (None or 0, the default: no target; the paper's is 130; ``logdet`` has
    none); ``preset`` a published trajectory instead of the swarm;
    ``accel_limit`` in rad/s^2; ``n_samples`` points of the optimisation grid; ``max_cond``
    refuses a trajectory whose base regressor (at the identification rate) is worse
    conditioned. ``collision``: keep every pair of non-adjacent bodies, and every body and
    obstacle, ``min_distance`` (m) apart at every sample (checked again on the dense grid);
    ``obstacles``: a JSON file of boxes, spheres and half-spaces in the base frame (None:
    none); ``jobs``: processes evaluating the swarm (None: all cores; the result does not
    depend on it). ``restarts``: independent swarms sharing the swarm's iterations (the best
    points of the best two are polished by CMA-ES, the better one to the end);
    ``scale_to_limits``: every candidate scaled, joint by joint, to its
    position, velocity and acceleration limits (see ``identification.excitation.problem``).
    ``allow_pairs``: (link, link) pairs let come closer than ``min_distance`` (not
    checked), with those of the obstacle file's ``allowed_pairs``. ``friction_model`` and
    ``armature``: the columns the criterion covers beyond the rigid body, by default
    identify's (friction ``viscous-coulomb-offset``, rotor inertia; the Coulomb column as
    the hard sign), so the trajectory excites every column identify fits; the pipeline
    passes its identify's.
    """

    harmonics: int = 5
    period: float = 10.0
    particles: int = 50
    iterations: int | None = DEFAULT_ITERATIONS
    target_cond: float | None = None
    criterion: str = "cond"
    seed: int = 0
    preset: str | None = None
    accel_limit: float = DEFAULT_ACCEL_LIMIT
    n_samples: int = DEFAULT_SAMPLES
    plot: bool = True
    max_cond: float = DEFAULT_MAX_COND
    collision: bool = True
    min_distance: float = DEFAULT_MIN_DISTANCE
    obstacles: str | None = None
    jobs: int | None = None
    restarts: int = DEFAULT_RESTARTS
    scale_to_limits: bool = True
    allow_pairs: tuple[tuple[str, str], ...] = ()
    friction_model: str = DEFAULT_FRICTION_MODEL
    armature: bool = True
    allow_limit_violation: bool = False  # write a file beyond the robot's limits (warned)

    def __post_init__(self) -> None:
        check_settings(self.harmonics, self.period, self.particles, self.iterations,
                       self.target_cond, self.criterion, self.preset, self.accel_limit,
                       self.n_samples, self.max_cond, self.min_distance, self.jobs,
                       self.restarts)
        if self.friction_model not in FRICTION_MODELS:
            raise InputError(f"unknown friction model '{self.friction_model}' (choose from "
                             f"{', '.join(FRICTION_MODELS)})", value=self.friction_model)

    @classmethod
    def ideal(cls, **changes: Any) -> ExciteSettings:
        """The paper's setting: the criterion over the rigid body's columns only."""
        return cls(**{"friction_model": "none", "armature": False, **changes})

    def columns(self) -> ColumnSet:
        """The columns the criterion covers (the Coulomb column as the hard sign: no data
        say the velocity noise yet)."""
        return ColumnSet(friction_model=self.friction_model, armature=bool(self.armature))


# ----------------------------------------------------------------------------- the steps


def output_paths(out_path: str | Path, s: ExciteSettings) -> tuple[Path, Path]:
    """``traj.json`` and its ``<stem>.png``, checked (neither over the obstacles file)."""
    out_path = check_out_path(out_path)
    png_path = out_path.with_suffix(".png")
    check_outputs({out_path: (".json",), png_path: (".png",)},
                  [s.obstacles] if s.obstacles is not None else [])
    return out_path, png_path


@dataclass
class ExcitationSetup:
    """The problem: the excitation limits, the base parameters the criterion is computed
    in, the distance constraint (None: off), its obstacles and allowed pairs, the
    processes, the swarm's target (None: none) and the paper's Table III on our model
    (None: not this robot)."""

    limits: ExcitationLimits
    base: BaseParameters
    collision: CollisionChecker | None
    obstacles: list
    jobs: int
    target: float | None
    table3: dict[str, Any] | None
    allowed: list = field(default_factory=list)
    columns: ColumnSet = field(default_factory=ColumnSet)


def _collision_checker(robot: Robot, s: ExciteSettings, say: Callable[[str], None]
                       ) -> tuple[CollisionChecker | None, list, list]:
    """The distance constraint of the settings (None: off), its obstacles and the pairs
    allowed to come closer (the obstacle file's ``allowed_pairs`` and ``allow_pairs``)."""
    obstacles = load_obstacles(s.obstacles) if s.obstacles is not None else []
    allowed = [*(load_allowed_pairs(s.obstacles) if s.obstacles is not None else []),
               *(tuple(pair) for pair in s.allow_pairs)]
    if (obstacles or allowed) and not s.collision:
        raise InputError("obstacles or allowed pairs are given but the distance constraint "
                         "is off (collision = False)", file=s.obstacles)
    if not s.collision:
        return None, obstacles, allowed
    collision = robot.collision_checker(s.min_distance, obstacles, allowed_pairs=allowed)
    reasons: dict[str, list[str]] = {}
    for entry in collision.excluded:
        reasons.setdefault(entry.get("reason", "excluded"), []).append(" / ".join(entry["pair"]))
    say(f"excite: distance constraint {s.min_distance:g} m over {collision.n_pairs} "
        f"pairs ({len(obstacles)} obstacle(s)); {len(collision.excluded)} pair(s) excluded"
        + "".join(f" ({reason}: {', '.join(pairs)})" for reason, pairs in reasons.items())
        + (f"; {len(allowed)} pair(s) allowed" if allowed else ""))
    return collision, obstacles, allowed


def excitation_setup(robot: Robot, s: ExciteSettings, say: Callable[[str], None]
                     ) -> ExcitationSetup:
    """The limits, base parameters, distance constraint and Table III of the problem."""
    collision, obstacles, allowed = _collision_checker(robot, s, say)
    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, s.accel_limit, robot.joint_names)
    columns = s.columns()
    base = compute_base_parameters(robot.model, limits.q_lower, limits.q_upper, columns,
                                   seed=s.seed)
    say(f"excite: {robot.name}, {robot.nv} joints, {base.n_base} base parameters "
        f"(friction {columns.model}{', rotor inertia' if columns.armature else ''}), "
        f"criterion {s.criterion}")
    target = (s.target_cond if s.criterion != "logdet" and s.target_cond and s.target_cond > 0
              else None)
    table3 = None
    if has_table3(robot):
        table3 = table3_report(robot, limits, base, s.n_samples, columns)
        say(f"excite: paper Table III on our model: cond {table3['criteria']['cond']:.4g}, "
            f"{len(table3['violations'])} constraint violation(s)")
    jobs = (os.cpu_count() or 1) if s.jobs is None else int(s.jobs)
    return ExcitationSetup(limits, base, collision, obstacles, jobs, target, table3, allowed,
                           columns)


def excite_result(robot: Robot, s: ExciteSettings, setup: ExcitationSetup, run: ExcitationRun,
                  cond: float, out_path: Path, png_path: Path) -> ExciteResult:
    """The result of the steps, as traj.json holds it."""
    optimised = s.preset is None
    return ExciteResult(
        software=software_versions(),
        robot=robot.name, joint_names=robot.joint_names, **run.trajectory.to_dict(),
        criterion=s.criterion, criterion_value=run.value, criterion_samples=s.n_samples,
        criterion_value_identification_rate=run.value_ident, condition_number=cond,
        max_cond=s.max_cond, identification_rate=IDENTIFICATION_RATE, target=setup.target,
        margins=run.margins, history=_jsonable_history(run.history), rest_to_rest=optimised,
        preset=s.preset, seed=s.seed, particles=s.particles if optimised else None,
        restarts=s.restarts if optimised else None,
        scale_to_limits=s.scale_to_limits if optimised else None,
        limits={**setup.limits.to_dict(), "units": {"q": "rad", "v_max": "rad/s",
                                                    "a_max": "rad/s^2", "tau_max": "N m"}},
        accel_limit=float(s.accel_limit), base_parameter_names=setup.base.names,
        column_names=tuple(setup.columns.names(robot.nv)), **run.extra,
        paper_table3=setup.table3,
        collision=_collision_document(setup.collision, run.margins, s.obstacles),
        plot=png_path.name if s.plot else None,
        inputs=inputs_record(([s.obstacles] if s.obstacles is not None else [])
                              + [robot.urdf_path]),
        path=out_path, jobs=setup.jobs,
        wall_time=run.timing.get("wall_time"), time_to_target=run.timing.get("time_to_target"),
    )


def write_excite(result: ExciteResult, robot: Robot, setup: ExcitationSetup,
                 run: ExcitationRun, s: ExciteSettings) -> None:
    """traj.json and, with ``s.plot``, its PNG: both or neither."""
    with OutputSet() as outputs:
        outputs.json(result.path, result.to_json())
        if not s.plot:
            return
        from hubo_arm.plots.excitation import plot_excitation

        reference = (table3_trajectory(robot) if setup.table3 is not None and s.preset is None
                     else None)
        title = (f"{robot.name}: {'paper Table III' if s.preset else 'optimised'} "
                 f"excitation trajectory, {s.criterion} = {run.value:.4g}")
        distances = _distance_curve(setup.collision, run.trajectory,
                                    (run.margins.get("collision") or {}).get("closest"))
        outputs.write(result.plot_path, lambda tmp: plot_excitation(
            robot.model, run.trajectory, robot.joint_names, setup.limits,
            _jsonable_history(run.history), tmp, criterion=s.criterion, target=setup.target,
            title=title, reference=reference, distances=distances))


def run_excite(
    robot: Robot | str,
    out_path: str | Path,
    settings: ExciteSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> ExciteResult:
    """Write ``traj.json`` (and ``<stem>.png``); return its result.

    ``settings`` (default ``ExciteSettings()``) with ``changes`` to its fields applied. A
    trajectory above ``max_cond`` is refused: nothing is written.
    """
    started = time.perf_counter()
    say = progress or (lambda message: None)
    s = with_changes(ExciteSettings, settings, changes)
    robot = resolve_robot(robot)
    check_sizes(robot.nv, s.period, s.n_samples, s.particles, s.harmonics)
    if s.preset == TABLE3_PRESET:
        table3_trajectory(robot)  # fails early on a robot other than the HUBO arm
    out_path, png_path = output_paths(out_path, s)
    setup = excitation_setup(robot, s, say)
    run = (_preset_run(robot, setup.limits, setup.base, s.criterion, s.n_samples, say,
                       setup.collision, setup.columns)
           if s.preset == TABLE3_PRESET else _optimised_run(robot, setup, s, say))
    cond = check_conditioning(robot, setup.base, run.trajectory, s.n_samples, s.max_cond,
                              "preset" if s.preset else "optimised", setup.columns)
    warn_if_identify_refuses(robot, setup.base, run.trajectory, setup.columns)
    allowed = check_for_robot(robot, run.trajectory, s, setup, out_path)
    result = excite_result(robot, s, setup, run, cond, out_path, png_path)
    if allowed:
        result = replace(result, limit_violations={"allowed_by": "--allow-limit-violation",
                                                   "violations": violations_record(allowed)})
    write_excite(result, robot, setup, run, s)
    say(f"excite: wrote {out_path}" + (f" and {png_path}" if s.plot else ""))
    return replace(result, total_time=time.perf_counter() - started)


def check_for_robot(robot: Robot, trajectory: FourierTrajectory, s: ExciteSettings,
                    setup: ExcitationSetup, out_path: Path) -> list:
    """The check of every file meant for the robot (``input_checks.check_trajectory_for``):
    its position, velocity, acceleration (``accel_limit``) and effort limits and clearances
    (the distance constraint's, else contact); LimitError unless ``allow_limit_violation``,
    which warns and returns the violations for the file."""
    collision = clearance_checker(robot, None, setup.obstacles,
                                  s.min_distance if s.collision else 0.0, setup.allowed)
    return check_trajectory_for(robot, trajectory, str(out_path), s.allow_limit_violation,
                                accel_limit=s.accel_limit, collision=collision)


def _collision_document(collision: CollisionChecker | None, margins: dict[str, Any],
                        obstacles_path: str | None) -> dict[str, Any] | None:
    """What traj.json records of the distance constraint (None when it is off)."""
    if collision is None:
        return None
    checked = margins.get("collision") or {}
    return {
        "min_distance": collision.min_distance, "units": "m",
        "grid_margin": collision.grid_margin,
        "pairs": [list(p) for p in collision.pair_names],
        "excluded": collision.excluded,
        "excluded_note": "pairs in contact at the neutral pose (the model's own overlaps) "
                         "cannot be kept apart, nor can the fixed base and an obstacle "
                         "(neither moves): not checked; each entry says why",
        "reduced_thresholds": collision.reduced,
        "allowed": collision.allowed,
        "obstacles": [o.to_dict() for o in collision.obstacles],
        "obstacles_file": obstacles_path,
        "closest": checked.get("closest"),
        "worst": checked.get("worst"),
    }


def _distance_curve(collision: CollisionChecker | None, trajectory: FourierTrajectory,
                    closest: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """The smallest distance over the checked pairs along the trajectory, for the plot,
    with the closest approach marked: the dense grid's (``closest``, as in traj.json and
    the report) when given, else this curve's own."""
    if collision is None or collision.n_pairs == 0:
        return None
    t = np.linspace(0.0, trajectory.period, 501)
    distances = collision.distances(trajectory.evaluate(t)[0])
    k, j = (int(i) for i in np.unravel_index(int(np.argmin(distances)), distances.shape))
    mark = (float(t[k]), float(distances[k, j]), collision.pair_names[j])
    if closest is not None:
        mark = (float(closest["time"]), float(closest["distance"]), tuple(closest["pair"]))
    return {"t": t, "distance": distances.min(axis=1), "min_distance": collision.min_distance,
            "closest": mark}
