"""Excite stage: optimise (or take the paper's) excitation trajectory and write ``traj.json``.

The file holds the eq. 18 trajectory (``harmonics``, ``omega_f``, ``q0``, ``a``, ``b``; rad,
rad/s), the criterion and its value, the dense-grid constraint margins, the swarm history
and, for the HUBO arm, the paper's Table III trajectory evaluated on our model
(``paper_table3``). A PNG with the same stem shows the trajectory and the convergence.
The file holds no timings (the same seed writes the same bytes); they are in the summary.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.profile import FourierPreset
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from identification.excitation.check import trajectory_criterion, verify_trajectory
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
from identification.io.json_file import to_jsonable
from identification.io.provenance import check_outputs, inputs_record
from identification.regressor.base_parameters import compute_base_parameters
from identification.trajectories.fourier import FourierTrajectory, centred_offsets

TABLE3_PRESET = "paper-table3"
PRESETS = (TABLE3_PRESET,)
IDENTIFICATION_RATE = 100.0  # Hz, the identification stage's default sample rate
DENSE_FACTOR = 10.0  # the dense verification grid is 10x the identification rate
DEFAULT_MAX_COND = 1e8  # a trajectory whose base regressor is worse than this is refused
MAX_REGRESSOR_VALUES = 10_000_000  # largest stacked regressor (values) the stage builds
MAX_DENSE_SAMPLES = 1_000_000  # largest dense verification grid (samples)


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


def table3_report(robot: Robot, limits: ExcitationLimits, base, n_samples: int) -> dict[str, Any]:
    """The paper's Table III trajectory on our model: criteria, margins, rest violation."""
    preset = _table3_preset(robot)
    trajectory = table3_trajectory(robot)
    margins = verify_trajectory(robot.model, trajectory, limits,
                                DENSE_FACTOR * IDENTIFICATION_RATE, robot.joint_names)
    criteria = {c: trajectory_criterion(robot.model, base, trajectory, n_samples, c)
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
                         ("harmonics", harmonics * n_samples)):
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
                       max_cond: float, what: str) -> float:
    """Condition number of the base regressor, the worse of the identification-rate and
    the ``n_samples`` grids; raise above ``max_cond`` (such data cannot identify the base
    parameters)."""
    n_ident = max(2, int(round(trajectory.period * IDENTIFICATION_RATE)))
    cond = max(trajectory_criterion(robot.model, base, trajectory, n, "cond")
               for n in (n_ident, n_samples))
    if not cond <= max_cond:
        raise HuboArmError(
            f"the {what} trajectory's base regressor is near-singular: condition number "
            f"{cond:.3g} (limit max_cond {max_cond:.3g}); its "
            f"data cannot identify the {base.n_base} base parameters. Raise iterations, "
            "period or accel_limit"
        )
    return cond


def _preset_run(robot: Robot, limits: ExcitationLimits, base, criterion: str, n_samples: int,
                say: Callable[[str], None],
                collision: CollisionChecker | None = None) -> dict[str, Any]:
    """The paper's Table III trajectory, evaluated (no optimisation)."""
    trajectory = table3_trajectory(robot)
    margins = verify_trajectory(robot.model, trajectory, limits,
                                DENSE_FACTOR * IDENTIFICATION_RATE, robot.joint_names,
                                collision)
    n_ident = int(round(trajectory.period * IDENTIFICATION_RATE))
    if not margins["feasible"]:
        say(f"excite: warning: the preset violates {len(margins['violations'])} "
            f"constraint(s), worst: {_describe_worst(margins)}")
    return {
        "trajectory": trajectory, "margins": margins, "history": [],
        "value": trajectory_criterion(robot.model, base, trajectory, n_samples, criterion),
        "value_ident": trajectory_criterion(robot.model, base, trajectory, n_ident, criterion),
        "extra": {"evaluations": 0, "iterations": 0, "stop_reason": "preset",
                  "target_reached": None},
        "timing": {"wall_time": 0.0},
    }


def _optimised_run(
    robot: Robot, limits: ExcitationLimits, base, *, harmonics: int, period: float,
    particles: int, iterations: int | None, target: float | None, criterion: str, seed: int,
    n_samples: int, say: Callable[[str], None], collision: CollisionChecker | None = None,
    jobs: int = 1, restarts: int = DEFAULT_RESTARTS, scale_to_limits: bool = True,
) -> dict[str, Any]:
    """Run the swarm; raise when no feasible trajectory comes out."""
    iteration_cap = default_iterations() if iterations is None else iterations
    last = [0.0]

    def on_iteration(state: SwarmState) -> None:
        now = time.perf_counter()
        if state.iteration in (0, iteration_cap) or now - last[0] >= 0.5:
            last[0] = now
            best = (f"best {criterion} {state.best_value:.5g}" if state.feasible
                    else f"no feasible point yet (violation {state.best_violation:.3g})")
            say(f"excite: iteration {state.iteration}/{iteration_cap}, {best}, "
                f"{state.evaluations} evaluations, {state.elapsed:.1f} s")

    result: ExcitationResult = optimise_excitation(
        robot.model, limits.q_lower, limits.q_upper, limits.v_max, limits.tau_max,
        accel_max=limits.a_max, harmonics=harmonics, period=period, n_samples=n_samples,
        criterion=criterion, particles=particles, iterations=iteration_cap, target=target,
        seed=seed, identification_rate=IDENTIFICATION_RATE, dense_factor=DENSE_FACTOR,
        base=base, joint_names=robot.joint_names, progress=on_iteration, collision=collision,
        jobs=jobs, restarts=restarts, scale_to_limits=scale_to_limits,
    )
    if not result.feasible:
        if result.stop_reason == "infeasible":
            raise HuboArmError(
                f"no trajectory meeting every limit found after {result.evaluations} "
                f"evaluations (worst: {_describe_worst(result.margins)}); relax the limits "
                "(e.g. accel_limit) or raise iterations"
            )
        raise HuboArmError(
            f"the optimised trajectory fails the dense-grid check: "
            f"{_describe_worst(result.margins)}"
        )
    margins = result.margins
    say(f"excite: {criterion} {result.criterion_value:.5g} after {result.evaluations} "
        f"evaluations ({result.stop_reason}), {result.wall_time:.1f} s; worst margin "
        f"{margins['worst']['relative_margin'] * 100:.2f} % "
        f"({margins['worst']['joint']} {margins['worst']['constraint']})")
    closest = (margins.get("collision") or {}).get("closest")
    if closest is not None:
        say(f"excite: closest approach {closest['distance']:.4g} m "
            f"({closest['pair'][0]} / {closest['pair'][1]} at t = {closest['time']:.3f} s)")
    return {
        "trajectory": result.trajectory, "margins": margins, "history": result.history,
        "value": result.criterion_value,
        "value_ident": result.criterion_value_identification_rate,
        "extra": {"evaluations": result.evaluations, "iterations": result.iterations,
                  "stop_reason": result.stop_reason, "target_reached": result.target_reached,
                  "evaluations_to_target": result.evaluations_to_target,
                  "rest_pose": result.rest_pose,
                  "shrink_evaluations": result.shrink_evaluations,
                  "dense_shrink": result.dense_shrink},
        "timing": {"wall_time": result.wall_time, "time_to_target": result.time_to_target},
    }


@dataclass(frozen=True)
class ExciteSettings:
    """The excitation stage's options.

    ``harmonics`` and ``period`` (s) of the Fourier series; ``particles`` and
    ``iterations`` (None: the default cap) of the swarm; ``target_cond`` stops the swarm at a
    criterion <= it for ``cond`` and ``cond-scaled`` (None or 0: no target; ``logdet`` has
    none); ``preset`` a published trajectory instead of the swarm; ``accel_limit`` in
    rad/s^2; ``n_samples`` points of the optimisation grid; ``max_cond`` refuses a
    trajectory whose base regressor (at the identification rate) is worse conditioned.
    ``collision``: keep every pair of non-adjacent bodies, and every body and obstacle,
    ``min_distance`` (m) apart at every sample (checked again on the dense grid);
    ``obstacles``: a JSON file of boxes, spheres and half-spaces in the base frame (None:
    none); ``jobs``: processes evaluating the swarm (None: all cores; the result does not
    depend on it). ``restarts``: independent swarms sharing the swarm's iterations (the best
    points of the best two are polished by CMA-ES, the better one to the end);
    ``scale_to_limits``: every candidate scaled, joint by joint, to its
    position, velocity and acceleration limits (see ``identification.excitation.problem``).
    ``allow_pairs``: (link, link) pairs let come closer than ``min_distance`` (not
    checked), with those of the obstacle file's ``allowed_pairs``.
    """

    harmonics: int = 5
    period: float = 10.0
    particles: int = 50
    iterations: int | None = None
    target_cond: float | None = 130.0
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


def run_excite(
    robot: Robot | str,
    out_path: str | Path,
    settings: ExciteSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Write ``traj.json`` (and ``<stem>.png``); return a JSON-able summary.

    ``settings`` (default ``ExciteSettings()``) with ``changes`` to its fields applied. A
    trajectory above ``max_cond`` is refused: nothing is written.
    """
    started = time.perf_counter()
    say = progress or (lambda message: None)
    s = with_changes(ExciteSettings, settings, changes)
    harmonics, period, particles, iterations = s.harmonics, s.period, s.particles, s.iterations
    target_cond, criterion, seed, preset = s.target_cond, s.criterion, s.seed, s.preset
    accel_limit, n_samples, plot, max_cond = s.accel_limit, s.n_samples, s.plot, s.max_cond
    check_settings(harmonics, period, particles, iterations, target_cond, criterion, preset,
                   accel_limit, n_samples, max_cond, s.min_distance, s.jobs, s.restarts)
    robot = resolve_robot(robot)
    check_sizes(robot.nv, period, n_samples, particles, harmonics)
    if preset == "paper-table3":
        table3_trajectory(robot)  # fails early on a robot other than the HUBO arm
    out_path = check_out_path(out_path)
    png_path = out_path.with_suffix(".png")
    inputs = [s.obstacles] if s.obstacles is not None else []
    try:
        check_outputs({out_path: (".json",), png_path: (".png",)}, inputs)
        obstacles = load_obstacles(s.obstacles) if s.obstacles is not None else []
        allowed = [*(load_allowed_pairs(s.obstacles) if s.obstacles is not None else []),
                   *(tuple(pair) for pair in s.allow_pairs)]
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    if (obstacles or allowed) and not s.collision:
        raise HuboArmError("obstacles or allowed pairs are given but the distance constraint "
                           "is off (collision = False)")
    collision = (robot.collision_checker(s.min_distance, obstacles, allowed)
                 if s.collision else None)
    jobs = (os.cpu_count() or 1) if s.jobs is None else int(s.jobs)
    if collision is not None:
        say(f"excite: distance constraint {s.min_distance:g} m over {collision.n_pairs} "
            f"pairs ({len(obstacles)} obstacle(s)); {len(collision.excluded)} pair(s) "
            "excluded (in contact at the neutral pose"
            + (": " + ", ".join(" / ".join(e["pair"]) for e in collision.excluded)
               if collision.excluded else "") + ")")

    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, accel_limit, robot.joint_names)
    base = compute_base_parameters(robot.model, limits.q_lower, limits.q_upper, seed=seed)
    say(f"excite: {robot.name}, {robot.nv} joints, {base.n_base} base parameters, "
        f"criterion {criterion}")
    target = target_cond if criterion != "logdet" and target_cond and target_cond > 0 else None

    table3 = None
    if has_table3(robot):
        table3 = table3_report(robot, limits, base, n_samples)
        say(f"excite: paper Table III on our model: cond {table3['criteria']['cond']:.4g}, "
            f"{len(table3['violations'])} constraint violation(s)")

    if preset == "paper-table3":
        run = _preset_run(robot, limits, base, criterion, n_samples, say, collision)
    else:
        run = _optimised_run(robot, limits, base, harmonics=harmonics, period=period,
                             particles=particles, iterations=iterations, target=target,
                             criterion=criterion, seed=seed, n_samples=n_samples, say=say,
                             collision=collision, jobs=jobs, restarts=s.restarts,
                             scale_to_limits=s.scale_to_limits)
    trajectory, margins, value = run["trajectory"], run["margins"], run["value"]
    cond = check_conditioning(robot, base, trajectory, n_samples, max_cond,
                              "preset" if preset else "optimised")

    document: dict[str, Any] = {
        "robot": robot.name,
        "joint_names": robot.joint_names,
        **trajectory.to_dict(),
        "criterion": criterion,
        "criterion_value": value,
        "criterion_samples": n_samples,
        "criterion_value_identification_rate": run["value_ident"],
        "condition_number": cond,
        "max_cond": max_cond,
        "identification_rate": IDENTIFICATION_RATE,
        "target": target,
        "margins": margins,
        "history": _jsonable_history(run["history"]),
        "rest_to_rest": preset is None,
        "preset": preset,
        "seed": seed,
        "particles": particles if preset is None else None,
        "restarts": s.restarts if preset is None else None,
        "scale_to_limits": s.scale_to_limits if preset is None else None,
        "limits": {**limits.to_dict(), "units": {"q": "rad", "v_max": "rad/s",
                                                 "a_max": "rad/s^2", "tau_max": "N m"}},
        "accel_limit": float(accel_limit),
        "base_parameter_names": base.names,
        **run["extra"],
        "paper_table3": table3,
        "collision": _collision_document(collision, margins, s.obstacles),
        "plot": png_path.name if plot else None,
        "inputs": inputs_record(inputs),
    }
    with OutputSet() as outputs:
        outputs.json(out_path, to_jsonable(document))
        if plot:
            from hubo_arm.plots.excitation import plot_excitation

            reference = (table3_trajectory(robot) if table3 is not None and preset is None
                         else None)
            title = (f"{robot.name}: {'paper Table III' if preset else 'optimised'} "
                     f"excitation trajectory, {criterion} = {value:.4g}")
            distances = _distance_curve(collision, trajectory,
                                        (margins.get("collision") or {}).get("closest"))
            outputs.write(png_path, lambda tmp: plot_excitation(
                robot.model, trajectory, robot.joint_names, limits,
                _jsonable_history(run["history"]), tmp, criterion=criterion, target=target,
                title=title, reference=reference, distances=distances))
    say(f"excite: wrote {out_path}" + (f" and {png_path}" if plot else ""))
    return to_jsonable({
        "out": str(out_path),
        "plot": str(png_path) if plot else None,
        "robot": robot.name,
        "criterion": criterion,
        "criterion_value": value,
        "condition_number": cond,
        "feasible": margins["feasible"],
        "worst_margin": margins["worst"],
        "closest_approach": (margins.get("collision") or {}).get("closest"),
        "jobs": jobs,
        "paper_table3_cond": table3["criteria"]["cond"] if table3 else None,
        "total_time": time.perf_counter() - started,
        **run["extra"],
        **run["timing"],
    })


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
                         "cannot be kept apart and are not checked",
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
