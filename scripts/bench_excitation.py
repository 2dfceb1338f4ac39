"""Benchmark the excitation optimiser on HUBO, UR5 and Panda.

- Seed robustness: the issue's default (swarm + local polish) and the default (every
  candidate scaled to the joints' limits, five swarms, a CMA-ES polish raced between the
  best two), or the swarm alone
  (``--methods``), several seeds per robot, for the criteria cond and logdet, and cond on
  extra seeds (``--extra-seeds``); best, median and worst of the final criterion in one
  fixed set of base columns per robot (those of
  ``compute_base_parameters(model, excitation limits, seed=0)``), and the wall time.
- Cost of one evaluation over its 200 ``pin.computeJointTorqueRegressor`` calls (CPU time
  of this thread, so that other processes on a shared machine do not count).
- Cost of the distance constraint: evaluations per second with and without it.
- ``jobs=2`` over ``jobs=1`` (same result, checked bit for bit), beside what two processes
  of plain regressor calls gain at the same moments, and the serial fraction of a run.

Writes docs/benchmarks/excitation.md and docs/benchmarks/excitation.json.
Run: python scripts/bench_excitation.py [--quick] [--parts PARTS] [--robots ur5] [--quiet] [--json]
The parallel part alone, kept with the other parts of the saved JSON:
    python scripts/bench_excitation.py --parts jobs
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as the CLI does

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
import scipy  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_common import add_output_options, machine_info, progress, report_results  # noqa: E402

from hubo_arm.robot import load_robot  # noqa: E402
from identification.excitation.check import trajectory_criterion  # noqa: E402
from identification.excitation.collision import (  # noqa: E402
    DEFAULT_MIN_DISTANCE,
    build_collision_checker,
    convex_collision_model,
)
from identification.excitation.criteria import criteria_from_grams  # noqa: E402
from identification.excitation.feasibility import FeasibleObjective  # noqa: E402
from identification.excitation.gram import sparse_gram_of_rows  # noqa: E402
from identification.excitation.optimiser import optimise_excitation  # noqa: E402
from identification.excitation.problem import (  # noqa: E402
    DEFAULT_ACCEL_LIMIT,
    ExcitationLimits,
    ExcitationProblem,
)
from identification.excitation.search import (  # noqa: E402
    DEFAULT_POLISH_FRACTION,
    DEFAULT_POLISH_METHOD,
    DEFAULT_POLISH_RACE,
    DEFAULT_POLISH_RACE_FRACTION,
    DEFAULT_POLISH_SIGMA,
    DEFAULT_RESTARTS,
)
from identification.io.atomic import atomic_write_json, atomic_write_text  # noqa: E402
from identification.io.json_file import to_jsonable  # noqa: E402
from identification.regressor.base_parameters import compute_base_parameters  # noqa: E402

ROBOTS = ("hubo_arm", "ur5", "panda")
PARTICLES = 50


def setup(name: str) -> dict:
    robot = load_robot(name)
    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, DEFAULT_ACCEL_LIMIT,
                                    robot.joint_names)
    base = compute_base_parameters(robot.model, limits.q_lower, limits.q_upper, seed=0)
    geometry = (robot.collision_model if name == "hubo_arm"
                else convex_collision_model(robot.collision_model))
    checker = build_collision_checker(robot.model, geometry, min_distance=DEFAULT_MIN_DISTANCE)
    return {"robot": robot, "limits": limits, "base": base, "checker": checker}


# the strategies compared: changes to the library's ExcitationSettings
METHODS = {
    "swarm-only": {"polish_fraction": 0.0, "scale_to_limits": False, "restarts": 1},
    "before": {"polish_fraction": 0.3, "polish_method": "es", "scale_to_limits": False,
               "restarts": 1},
    "default": {},
}
METHOD_LABELS = {
    "swarm-only": "swarm only",
    "before": "swarm + polish (before)",
    "default": f"scaled, {DEFAULT_RESTARTS} swarm(s) + {DEFAULT_POLISH_METHOD.upper()} polish "
               "(default)",
}


def seed_range(text: str) -> list[int]:
    """'0-4' or '0,1,2' -> a list of seeds ('' -> none)."""
    if not text:
        return []
    if "-" in text:
        first, last = (int(v) for v in text.split("-"))
        return list(range(first, last + 1))
    return [int(v) for v in text.split(",")]


def spread_stats(runs: list[dict], criterion: str) -> dict:
    finals = [r[criterion] for r in runs]
    return {"seeds": [r["seed"] for r in runs], "best": min(finals),
            "median": statistics.median(finals), "worst": max(finals),
            "worst_over_best": max(finals) / min(finals) if criterion == "cond" else None,
            "worst_minus_best": max(finals) - min(finals),
            "median_wall_time": statistics.median(r["wall_time"] for r in runs),
            "all_feasible": all(r["feasible"] for r in runs)}


def run_seeds(case: dict, criterion: str, methods: list[str], seeds: list[int],
              extra: list[int], iterations: int, say) -> list[dict]:
    """One row per method: runs on ``seeds`` (the table) and ``extra`` seeds (the check that
    the spread holds beyond them), the methods taking turns on each seed (so they see the
    same load on a shared machine); statistics of the table seeds and of all of them."""
    robot, base = case["robot"], case["base"]
    runs: dict[str, list[dict]] = {method: [] for method in methods}
    for seed in [*seeds, *extra]:
        for method in methods:
            started = time.perf_counter()
            result = optimise_excitation(
                robot.model, robot.q_exc_lower, robot.q_exc_upper, robot.v_max, robot.tau_max,
                particles=PARTICLES, iterations=iterations, stagnation_iterations=None,
                criterion=criterion, seed=seed, base=base, **METHODS[method])
            wall = time.perf_counter() - started
            traj = result.trajectory
            run = {"seed": seed, "wall_time": wall, "feasible": result.feasible,
                   "evaluations": result.evaluations,
                   "cond": trajectory_criterion(robot.model, base, traj, 200, "cond"),
                   "logdet": trajectory_criterion(robot.model, base, traj, 200, "logdet")}
            runs[method].append(run)
            say(f"{robot.name} {criterion} {method}: seed {seed} cond {run['cond']:.4g} "
                f"logdet {run['logdet']:.4g} {wall:.1f} s")
    rows = []
    for method in methods:
        table = [r for r in runs[method] if r["seed"] in seeds]
        row = {"criterion": criterion, "method": method, "settings": METHODS[method],
               "runs": runs[method], **spread_stats(table, criterion)}
        if extra:
            row["all_seeds"] = spread_stats(runs[method], criterion)
        rows.append(row)
    return rows


def raw_regressor_time(robot, q, qd, qdd, clock=time.perf_counter) -> float:
    """Time (s, of ``clock``) per trajectory of the bare regressor calls."""
    model, data = robot.model, robot.model.createData()
    started = clock()
    for i in range(q.shape[0]):
        qi, qdi, qddi = q[i], qd[i], qdd[i]
        for k in range(qi.shape[0]):
            pin.computeJointTorqueRegressor(model, data, qi[k], qdi[k], qddi[k])
    return (clock() - started) / q.shape[0]


OLD_COMMIT = "bcdcd29"  # main before the evaluation work of issue 12, for comparison
CLOCK = time.thread_time  # CPU time of this thread: preemption by other work not counted


def old_problem_class():
    """``ExcitationProblem`` of ``OLD_COMMIT`` (from git), or None when unavailable."""
    import importlib.util
    import subprocess
    import tempfile

    try:
        text = subprocess.run(["git", "show", f"{OLD_COMMIT}:identification/excitation/problem.py"],
                              cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(tempfile.mkdtemp()) / "old_excitation.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("old_excitation", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_excitation"] = module
    try:
        spec.loader.exec_module(module)
    except Exception:  # noqa: BLE001 - an old file that no longer imports: no comparison
        return None
    return module.ExcitationProblem


def evaluation_costs(case: dict, repeats: int) -> dict:
    """Per evaluation: raw regressor calls, without and with the distance constraint, on
    the initial swarm (random, many samples within the margin) and near a feasible point
    (the polish phase). Interleaved, best of ``repeats``, in CPU time of this thread."""
    robot, limits, base, checker = case["robot"], case["limits"], case["base"], case["checker"]
    plain = ExcitationProblem(robot.model, limits, base=base)
    with_distance = ExcitationProblem(robot.model, limits, base=base, collision=checker)
    # the same checker without the broad phase (every pair, Pinocchio's margin check)
    by_pairs = ExcitationProblem(robot.model, limits, base=base,
                                 collision=dataclasses.replace(checker, use_bounds=False))
    rng = np.random.default_rng(0)
    initial = plain.initial_swarm(PARTICLES, rng)
    _, violations = with_distance(initial)
    # a clear point: the least violating of the swarm, shrunk towards the rest pose until
    # it keeps every threshold (feasible first)
    clear = FeasibleObjective(with_distance).point(initial[int(np.argmin(violations))])
    near = np.clip(clear + 0.01 * (plain.upper - plain.lower)
                   * rng.standard_normal((PARTICLES, plain.dim)), plain.lower, plain.upper)
    # short interleaved repeats (10 trajectories each), best of each: on a shared machine
    # the fastest of many short runs is the least disturbed
    few = initial[:10]
    _, q, qd, qdd = plain.kinematics(few)
    old_class = old_problem_class()
    problems = [("plain", plain, few), ("distance_initial", with_distance, initial[:10]),
                ("distance_near", with_distance, near[:10]),
                ("distance_near_by_pairs", by_pairs, near[:10])]
    pinocchio_path = ExcitationProblem(robot.model, limits, base=base)
    pinocchio_path._batch_regressor = None  # one Pinocchio call per sample, as before
    problems += [("pinocchio_path", pinocchio_path, few), ("plain_swarm", plain, initial)]
    if old_class is not None:
        problems.append(("previous", old_class(robot.model, limits, base=base), few))
    parts = ("batch_regressor", "torques", "gram", "eigenvalues")
    best = {key: np.inf for key in ("raw_regressor", *(p[0] for p in problems), *parts)}
    for _ in range(repeats):
        best["raw_regressor"] = min(best["raw_regressor"],
                                    raw_regressor_time(robot, q, qd, qdd, CLOCK))
        for key, problem, z in problems:
            started = CLOCK()
            problem(z)
            best[key] = min(best[key], (CLOCK() - started) / len(z))
        for key, seconds in evaluation_parts(plain, q, qd, qdd).items():
            best[key] = min(best[key], seconds)
    return {
        "joints": robot.nv, "samples": plain.n_samples, "pairs": checker.n_pairs,
        "excluded_pairs": checker.excluded, "reduced_thresholds": checker.reduced,
        "ms": {k: 1e3 * v for k, v in best.items()}, "clock": "thread CPU time",
        "evaluation_over_regressor": best["plain"] / best["raw_regressor"],
        "swarm_evaluation_over_regressor": best["plain_swarm"] / best["raw_regressor"],
        "pinocchio_path_over_regressor": best["pinocchio_path"] / best["raw_regressor"],
        "previous_over_regressor": (best["previous"] / best["raw_regressor"]
                                    if "previous" in best else None),
        "previous_commit": OLD_COMMIT if "previous" in best else None,
        "evaluations_per_s": {k: 1.0 / v for k, v in best.items()
                              if k not in ("raw_regressor", "previous")},
        "distance_cost_initial": best["distance_initial"] / best["plain"],
        "distance_cost_near": best["distance_near"] / best["plain"],
        "distance_cost_near_by_pairs": best["distance_near_by_pairs"] / best["plain"],
        "near_candidates_per_trajectory": _candidates(checker, plain, near[:10]),
        "parts_over_regressor": {k: best[k] / best["raw_regressor"] for k in parts},
    }


def _candidates(checker, problem: ExcitationProblem, z: np.ndarray) -> float | None:
    """Per trajectory, the (sample, pair) items the broad phase leaves to exact distances."""
    if checker.bounds is None:
        return None
    _, q, _, _ = problem.kinematics(z)
    sample, _ = checker.bounds.candidates(q.reshape(-1, q.shape[2]), checker._grid_thresholds)
    return sample.size / len(z)


def evaluation_parts(problem: ExcitationProblem, q, qd, qdd) -> dict[str, float]:
    """Seconds per trajectory of the evaluation's unavoidable steps, each alone on the
    same trajectories: the base columns of all of them by the batch regressor, the
    torques from them, their Gram matrices and the eigenvalues (the criterion)."""
    count, t, n = q.shape
    started = CLOCK()
    rows = problem.base_rows(q, qd, qdd)
    done = CLOCK()
    seconds = {"batch_regressor": done - started}
    np.matmul(problem._theta_base, rows)
    started = CLOCK()
    seconds["torques"] = started - done
    grams = np.empty((count, rows.shape[1], rows.shape[1]))
    for i in range(count):
        sparse_gram_of_rows(rows, slice(i * t, (i + 1) * t), problem._supports, grams[i])
    done = CLOCK()
    seconds["gram"] = done - started
    criteria_from_grams(grams, problem.criterion, t)
    seconds["eigenvalues"] = CLOCK() - done
    return {k: v / count for k, v in seconds.items()}


_CAPACITY_MODEL = None


def _regressor_calls(n: int) -> int:
    model = _CAPACITY_MODEL
    data = model.createData()
    q = np.linspace(-1.0, 1.0, model.nv)
    for _ in range(n):
        pin.computeJointTorqueRegressor(model, data, q, q, q)
    return n


def machine_parallelism(model: pin.Model, repeats: int = 3) -> float:
    """Speed-up two processes get right now on 2 x 20000 calls of Pinocchio's regressor
    (2.0 on two idle cores)."""
    global _CAPACITY_MODEL
    _CAPACITY_MODEL = model
    n = 20_000
    best1 = best2 = np.inf
    with multiprocessing.get_context("fork").Pool(2) as pool:
        for _ in range(repeats):
            started = time.perf_counter()
            _regressor_calls(n)
            _regressor_calls(n)
            best1 = min(best1, time.perf_counter() - started)
            started = time.perf_counter()
            pool.map(_regressor_calls, [n, n])
            best2 = min(best2, time.perf_counter() - started)
    return best1 / best2


def _excite(case: dict, iterations: int, jobs: int):
    robot, base, checker = case["robot"], case["base"], case["checker"]
    return optimise_excitation(
        robot.model, robot.q_exc_lower, robot.q_exc_upper, robot.v_max, robot.tau_max,
        particles=PARTICLES, iterations=iterations, stagnation_iterations=None,
        seed=0, base=base, collision=checker, jobs=jobs, identification_rate=20.0)


def serial_fraction(case: dict, iterations: int) -> dict:
    """CPU time of a jobs=1 run outside the work the pool shares (the swarm's and the
    polish's batch evaluations, the dense-grid distances): what Amdahl's law keeps serial."""
    import identification.excitation.problem as excitation

    shared = {"s": 0.0}
    originals = {name: getattr(excitation.ExcitationProblem, name)
                 for name in ("__call__", "collision_distances")}

    def timed(function):
        def wrapper(*args, **kwargs):
            started = CLOCK()
            try:
                return function(*args, **kwargs)
            finally:
                shared["s"] += CLOCK() - started
        return wrapper

    try:
        for name, function in originals.items():
            setattr(excitation.ExcitationProblem, name, timed(function))
        started = CLOCK()
        _excite(case, iterations, 1)
        total = CLOCK() - started
    finally:
        for name, function in originals.items():
            setattr(excitation.ExcitationProblem, name, function)
    fraction = (total - shared["s"]) / total
    return {"cpu_s": total, "parallel_cpu_s": shared["s"], "serial_fraction": fraction,
            "amdahl_limit_2": 1.0 / (fraction + (1.0 - fraction) / 2.0)}


def jobs_speedup(case: dict, iterations: int, repeats: int, say=lambda _m: None) -> dict:
    """Wall time of jobs=1 and jobs=2 runs, interleaved; before each pair, what two
    processes of plain regressor calls gain right now (the machine's share for us)."""
    import resource

    def children_cpu() -> float:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # reaped workers
        return usage.ru_utime + usage.ru_stime

    times = {1: [], 2: []}
    results = {}
    capacity = []
    cpu = {"1": [], "2_main": [], "2_worker": []}
    for repeat in range(repeats):
        capacity.append(machine_parallelism(case["robot"].model))
        for jobs in (1, 2):
            cpu_main, cpu_children = time.process_time(), children_cpu()
            started = time.perf_counter()
            results[jobs] = _excite(case, iterations, jobs)
            times[jobs].append(time.perf_counter() - started)
            if jobs == 1:
                cpu["1"].append(time.process_time() - cpu_main)
            else:
                cpu["2_main"].append(time.process_time() - cpu_main)
                cpu["2_worker"].append(children_cpu() - cpu_children)
        say(f"jobs repeat {repeat + 1}/{repeats}: jobs=1 {times[1][-1]:.2f} s, jobs=2 "
            f"{times[2][-1]:.2f} s, two processes of regressor calls {capacity[-1]:.2f}x")
    identical = all(np.array_equal(getattr(results[1].trajectory, k),
                                   getattr(results[2].trajectory, k)) for k in ("q0", "a", "b"))
    identical = identical and results[1].margins == results[2].margins
    paired = [t1 / t2 for t1, t2 in zip(times[1], times[2], strict=True)]
    return {"robot": case["robot"].name, "iterations": iterations, "with_distance": True,
            "wall_time": {str(k): min(v) for k, v in times.items()},
            "wall_times": {str(k): v for k, v in times.items()},
            "speedup": min(times[1]) / min(times[2]), "identical": identical,
            "paired_speedups": paired,
            "speedup_over_machine": statistics.median(
                s / c for s, c in zip(paired, capacity, strict=True)),
            "evaluations": results[1].evaluations,
            "machine_parallelism": capacity,
            "cpu_s": cpu,
            # jobs=1 CPU time over the busier process of the jobs=2 run: the speed-up two
            # idle cores would give if no process ever waited for the other
            "cpu_bound_speedup": statistics.median(
                c1 / max(m, w) for c1, m, w in zip(cpu["1"], cpu["2_main"], cpu["2_worker"],
                                                   strict=True)),
            "serial": serial_fraction(case, iterations)}


def dip_between_samples(case: dict, seeds: list[int], iterations: int) -> dict:
    """How far a distance falls between the 200 grid samples: grid vs 1 kHz minimum."""
    robot, base, checker = case["robot"], case["base"], case["checker"]
    dips = []
    for seed in seeds:
        result = optimise_excitation(
            robot.model, robot.q_exc_lower, robot.q_exc_upper, robot.v_max, robot.tau_max,
            particles=PARTICLES, iterations=iterations, seed=seed, base=base,
            collision=checker)
        traj = result.trajectory
        grid = np.linspace(0.0, traj.period, 200, endpoint=False)
        dense = np.linspace(0.0, traj.period, 10001)
        on_grid = checker.clearances(traj.evaluate(grid)[0]).min()
        on_dense = checker.clearances(traj.evaluate(dense)[0]).min()
        dips.append({"seed": seed, "grid_clearance": float(on_grid),
                     "dense_clearance": float(on_dense), "dip": float(on_grid - on_dense),
                     "feasible": result.feasible, "cond": result.criterion_value,
                     "closest": result.margins["collision"]["closest"]})
    return {"robot": robot.name, "runs": dips, "max_dip": max(d["dip"] for d in dips)}


def fmt(v, d=4):
    return "-" if v is None else f"{v:.{d}g}"


def markdown(report: dict) -> str:
    m, s = report["machine"], report["settings"]
    lines = [
        "# Excitation trajectory optimisation: benchmark",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}, after the run "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_after'])}; the machine was shared, "
        "so absolute times are noisy: compare the ratios, measured in the same run), Python "
        f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, Pinocchio {m['pinocchio']}. "
        "Produced by `scripts/bench_excitation.py`" + (" with `--quick`" if s["quick"] else "")
        + "; the raw numbers are in `excitation.json`."
        + (f" Parts re-run then: {', '.join(m['parts_rerun'])}; the others come from the run "
           f"of {m['earlier_run']['date_utc']} (load average at start "
           f"{', '.join(f'{v:.2f}' for v in m['earlier_run']['load_average_at_start'])})."
           if m.get("parts_rerun") else "")
        + (" The parts were run at different times: " + "; ".join(
            f"{part} {run['date_utc']} (load average "
            f"{', '.join(f'{v:.2f}' for v in run['load_average_at_start'])} at start)"
            for part, run in m["part_runs"].items()) + "." if m.get("part_runs") else "")
        + (f" {m['note']}" if m.get("note") else ""),
        "",
        f"Problem: 5 harmonics, period 10 s, rest-to-rest, 200 samples, |qdd| <= "
        f"{s['accel_limit']} rad/s^2, excitation position limits, URDF velocity and effort "
        f"limits. Budget per run: {s['particles']} particles x {s['iterations'] + 1} "
        f"iterations = {s['particles'] * (s['iterations'] + 1)} evaluations (no stagnation "
        f"stop). Methods (changes to the library's `ExcitationSettings`): 'swarm only' "
        "(no polish); 'swarm + polish (before)': the default of the issue, the swarm then the "
        "last 30 % of the iterations on a local polish of its best point by a (1, 50) "
        "evolution strategy (same evaluations per iteration, first step "
        f"{100 * s['polish_sigma']:.0f} % of the box); 'default': every candidate scaled, "
        "joint by joint, to its position, velocity and acceleration limits before it is "
        f"evaluated (`scale_to_limits`), {s.get('restarts', 1)} independent swarm(s) sharing "
        f"the first {100 - 100 * s['polish_fraction']:.0f} % of the iterations (`restarts`), "
        + (f"then the last {100 * s['polish_fraction']:.0f} % on a CMA-ES polish "
           "(`polish_method='cma'`, first step "
           f"{100 * s['polish_sigma']:.0f} % of the box, 50 candidates per iteration), raced: "
           f"the best points of the best {s.get('polish_race', DEFAULT_POLISH_RACE)} swarms "
           "each start a search, the searches take turns for "
           f"{100 * s.get('polish_race_fraction', DEFAULT_POLISH_RACE_FRACTION):.0f} % of the "
           "polish's iterations each, then the one with the best point so far takes the "
           "rest (`polish_race`, `polish_race_fraction`)"
           if s.get("polish_method", "es") == "cma" else
           f"the best point then polished for the last {100 * s['polish_fraction']:.0f} % "
           "by the evolution strategy")
        + ". Seeds "
        f"{s['seeds']}" + (f"; for cond also seeds {s['extra_seeds']} (below)"
                           if s.get("extra_seeds") else "") + ".",
        "",
        "## As good on every seed",
        "",
        "Each criterion is optimised by its own runs (cond runs report cond, logdet runs "
        "report logdet = -log det(Wb^T Wb / n), lower is better) and measured on 200 samples "
        "in one fixed set of base columns per robot: those chosen by "
        "`compute_base_parameters(model, excitation limits, seed=0)` (the stage's default "
        "seed). Wall time: median per run, one process, no distance constraint; the methods "
        "take turns on each seed, so they share the machine's load.",
        "",
        "| robot | base columns | criterion | method | best | median | worst | worst / best "
        "(cond) or worst - best (logdet) | median wall time (s) | dense-grid feasible |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for robot in report["seed_robustness"]:
        for row in robot["rows"]:
            spread = (f"{row['worst_over_best']:.3f}" if row["criterion"] == "cond"
                      else f"{row['worst_minus_best']:.3g}")
            table = ([r for r in row["runs"] if r["seed"] in row["seeds"]] if "seeds" in row
                     else row["runs"])
            lines.append(
                f"| {robot['robot']} | {robot['base_columns']} | {row['criterion']} | "
                f"{method_label(row)} | {row['best']:.4g} | {row['median']:.4g} | "
                f"{row['worst']:.4g} | {spread} | {row['median_wall_time']:.1f} | "
                f"{sum(r['feasible'] for r in table)}/{len(table)} |")
    extra = [(robot, row) for robot in report["seed_robustness"] for row in robot["rows"]
             if row.get("all_seeds")]
    if extra:
        lines += ["", "### Beyond the reported seeds", "",
                  f"cond over seeds {s['seeds']} and {s['extra_seeds']} together (the same "
                  "runs as above plus the extra seeds; same columns):", "",
                  "| robot | method | seeds | best | median | worst | worst / best | "
                  "median wall time (s) |", "|---|---|---|---|---|---|---|---|"]
        for robot, row in extra:
            a = row["all_seeds"]
            lines.append(f"| {robot['robot']} | {method_label(row)} | {len(a['seeds'])} | "
                         f"{a['best']:.4g} | {a['median']:.4g} | {a['worst']:.4g} | "
                         f"{a['worst_over_best']:.3f} | {a['median_wall_time']:.1f} |")
    first_cost = report["evaluation_cost"][0]
    lines += ["", "## Cost of one evaluation", "",
              "Per evaluation (one trajectory, 200 samples), best of 60 interleaved repeats "
              "on 10 trajectories, in "
              + first_cost.get("clock", "wall time")
              + (" (the CPU time of the benchmark's thread does not count the time other "
                 "processes of the shared machine take the core)"
                 if "clock" in first_cost else "")
              + "; 'raw' is the loop of 200 "
              "`pin.computeJointTorqueRegressor` calls alone. 'initial swarm': the random "
              "starting points, many of which pass "
              "within the minimum distance at many samples (exact distances computed there); "
              "'near a clear point': small perturbations of a collision-free trajectory, "
              "as in the polish phase (the margin check alone at most samples). 'previous': "
              "the evaluation of commit "
              + (first_cost.get("previous_commit") or "5ce8855")
              + " (before this work) on the same swarm, "
              f"measured in the same loop. Minimum distance {DEFAULT_MIN_DISTANCE} m, meshes "
              "as convex hulls.", "",
              "| robot | joints | pairs | raw regressor (ms) | evaluation (ms) | evaluation / "
              "raw | whole swarm / raw | Pinocchio path / raw | previous evaluation / raw | "
              "with distance, initial swarm (ms) | with "
              "distance, near a clear point (ms) | the same, every pair (no broad phase) | "
              "items left to exact distances (near) | evaluations/s without / with (near) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in report["evaluation_cost"]:
        ms = c["ms"]
        lines.append(
            f"| {c['robot']} | {c['joints']} | {c['pairs']} | {ms['raw_regressor']:.3f} | "
            f"{ms['plain']:.3f} | **{c['evaluation_over_regressor']:.2f}** | "
            f"{fmt(c.get('swarm_evaluation_over_regressor'), 3)} | "
            f"{fmt(c.get('pinocchio_path_over_regressor'), 3)} | "
            f"{fmt(c.get('previous_over_regressor'), 3)} | "
            f"{ms['distance_initial']:.3f} ({c['distance_cost_initial']:.1f}x) | "
            f"{ms['distance_near']:.3f} ({c['distance_cost_near']:.1f}x) | "
            + (f"{ms['distance_near_by_pairs']:.3f} ({c['distance_cost_near_by_pairs']:.1f}x)"
               if "distance_near_by_pairs" in ms else "-") + " | "
            + fmt(c.get("near_candidates_per_trajectory"), 3) + " | "
            f"{c['evaluations_per_s']['plain']:.0f} / "
            f"{c['evaluations_per_s']['distance_near']:.0f} |")
    if all("parts_over_regressor" in c for c in report["evaluation_cost"]):
        lines += ["", "Where an evaluation's time goes: its unavoidable steps, each timed alone "
                  "on the same trajectories in the same loop, over the raw regressor calls "
                  "(the rest of the evaluation: the Fourier signals, the limit checks, the "
                  "torques):", "",
                  "| robot | batch regressor (base columns) | torques | "
                  "Gram matrix | eigenvalues | sum | evaluation |", "|---|---|---|---|---|---|---|"]
        for c in report["evaluation_cost"]:
            p = c["parts_over_regressor"]
            lines.append(f"| {c['robot']} | {p['batch_regressor']:.2f} | "
                         f"{p['torques']:.2f} | {p['gram']:.2f} | {p['eigenvalues']:.2f} | "
                         f"{sum(p.values()):.2f} | {c['evaluation_over_regressor']:.2f} |")
    lines += ["", "Pairs excluded (in contact at the neutral pose) or with a reduced threshold "
              "(closer than the minimum distance at the neutral pose):", ""]
    for c in report["evaluation_cost"]:
        excluded = ", ".join(f"{e['pair'][0]} / {e['pair'][1]} ({e['distance']:.3f} m)"
                             for e in c["excluded_pairs"]) or "none"
        reduced = ", ".join(f"{e['pair'][0]} / {e['pair'][1]} ({e['threshold']:.4f} m)"
                            for e in c["reduced_thresholds"]) or "none"
        lines.append(f"- {c['robot']}: excluded {excluded}; reduced {reduced}.")
    j = report["jobs"]
    lines += ["", "## Parallel evaluation", "",
              f"{j['robot']}, {j['evaluations']} evaluations with the distance constraint "
              "(dense-grid check at 200 Hz): "
              f"jobs=1 {j['wall_time']['1']:.2f} s, jobs=2 {j['wall_time']['2']:.2f} s, "
              f"speed-up **{j['speedup']:.2f}** (best of {len(j['machine_parallelism'])} "
              "interleaved repeats); trajectories and dense-grid margins bit-identical: "
              f"{j['identical']}. What two processes could get at the same moments: 2 x "
              "20 000 calls of `pin.computeJointTorqueRegressor` ran "
              + ", ".join(f"{v:.2f}" for v in j.get("machine_parallelism", []))
              + "x faster in 2 processes than in one (2.0 on two idle cores), measured "
              "before each repeat"
              + ("; the paired speed-ups were "
                 + ", ".join(f"{v:.2f}" for v in j["paired_speedups"])
                 + f", a median {j['speedup_over_machine']:.2f} of what the plain calls got"
                 if j.get("paired_speedups") else "") + "."]
    if j.get("cpu_bound_speedup"):
        lines += ["", "CPU time (not disturbed by the other work as much as wall time): the "
                  f"jobs=1 runs took {statistics.median(j['cpu_s']['1']):.2f} s, the jobs=2 "
                  f"runs {statistics.median(j['cpu_s']['2_main']):.2f} s in the calling "
                  f"process and {statistics.median(j['cpu_s']['2_worker']):.2f} s in the "
                  "worker (medians): on two idle cores, and without the waits between the "
                  f"processes, jobs=2 would be **{j['cpu_bound_speedup']:.2f}x** faster "
                  "(jobs=1 CPU time over the busier process's)."]
    if j.get("serial"):
        sf = j["serial"]
        lines += ["", f"Serial part of the jobs=1 run (CPU time outside the batch evaluations "
                  f"and the dense-grid distances, which the workers share): "
                  f"{100 * sf['serial_fraction']:.1f} % of {sf['cpu_s']:.2f} s, so Amdahl's "
                  f"law allows at most {sf['amdahl_limit_2']:.2f}x with 2 processes. Re-run "
                  "this part alone (on a quiet machine): `python scripts/bench_excitation.py "
                  "--parts jobs`."]
    d = report["dip"]
    lines += ["", "## Distances between the grid samples", "",
              f"{d['robot']}, optimised with the distance constraint: smallest clearance "
              "(distance minus threshold) on the 200-sample grid and on the 1 kHz grid:", "",
              "| seed | grid (m) | 1 kHz (m) | dip (m) | dense-grid feasible | closest pair |",
              "|---|---|---|---|---|---|"]
    for r in d["runs"]:
        closest = r["closest"]
        lines.append(f"| {r['seed']} | {r['grid_clearance']:.4f} | {r['dense_clearance']:.4f} "
                     f"| {r['dip']:.4f} | {r['feasible']} | {' / '.join(closest['pair'])} at "
                     f"{closest['time']:.2f} s ({closest['distance']:.4f} m) |")
    margin_mm = report["settings"]["grid_margin"] * 1000
    lines += ["", f"Largest dip {d['max_dip'] * 1000:.2f} mm; the grid margin added to every "
              f"threshold on the optimisation grid is {margin_mm:.0f} mm.", "", "## Reading", ""]
    lines += reading_lines(report)
    return "\n".join(lines) + "\n"


def method_label(row: dict) -> str:
    """The table's name of a row's method (older reports: by their polish fraction)."""
    if "method" in row:
        return METHOD_LABELS.get(row["method"], row["method"])
    return "swarm + polish" if row.get("polish_fraction", 0) > 0 else "swarm only"


def reading_lines(report: dict) -> list[str]:
    out = []
    for robot in report["seed_robustness"]:
        rows = {(r["criterion"], r.get("method")): r for r in robot["rows"]}
        for criterion in ("cond", "logdet"):
            a, b = rows.get((criterion, "before")), rows.get((criterion, "default"))
            if a is None or b is None:
                continue
            if criterion == "cond":
                out.append(
                    f"- {robot['robot']} cond: worst/best {a['worst_over_best']:.3f} (before) "
                    f"-> {b['worst_over_best']:.3f} (default), median {a['median']:.4g} -> "
                    f"{b['median']:.4g}, worst {a['worst']:.4g} -> {b['worst']:.4g}, median "
                    f"wall time {a['median_wall_time']:.1f} -> {b['median_wall_time']:.1f} s"
                    + (f"; over {len(b['all_seeds']['seeds'])} seeds "
                       f"{a['all_seeds']['worst_over_best']:.3f} -> "
                       f"{b['all_seeds']['worst_over_best']:.3f}"
                       if a.get("all_seeds") and b.get("all_seeds") else "") + ".")
                if a.get("all_seeds") and b.get("all_seeds"):
                    aa, bb = a["all_seeds"], b["all_seeds"]
                    out.append(
                        f"- {robot['robot']} cond over {len(bb['seeds'])} seeds: the default's "
                        f"worst {bb['worst']:.4g} against the previous default's best "
                        f"{aa['best']:.4g}, median {aa['median']:.4g} and worst {aa['worst']:.4g}.")
            else:
                out.append(f"- {robot['robot']} logdet: {a['best']:.4g} .. {a['worst']:.4g} "
                           f"(before) -> {b['best']:.4g} .. {b['worst']:.4g} (default).")
    for c in report["evaluation_cost"]:
        out.append(f"- {c['robot']}: one evaluation costs {c['evaluation_over_regressor']:.2f}x "
                   f"its 200 regressor calls; the distance constraint multiplies it by "
                   f"{c['distance_cost_near']:.1f} near a clear point.")
    j = report["jobs"]
    out.append(f"- jobs=2 over jobs=1: {j['speedup']:.2f}x, identical result: "
               f"{j['identical']}; two processes of plain regressor calls got "
               f"{max(j.get('machine_parallelism') or [math.nan]):.2f}x at best meanwhile"
               + (f"; Amdahl limit of the run's serial part {j['serial']['amdahl_limit_2']:.2f}x"
                  if j.get("serial") else "") + ".")
    spreads = {r["robot"]: row for r in report["seed_robustness"] for row in r["rows"]
               if row["criterion"] == "cond" and row.get("method", "default") == "default"}
    met = [k for k, row in spreads.items() if row["worst_over_best"] <= 1.15]
    met_all = [k for k, row in spreads.items()
               if row.get("all_seeds", row)["worst_over_best"] <= 1.15]
    n_all = max((len(row.get("all_seeds", row)["seeds"]) for row in spreads.values()),
                default=0)
    def met_text(names: list[str]) -> str:
        missed = [k for k in spreads if k not in names]
        return "met on " + (", ".join(names) or "none") + (
            "; not on " + ", ".join(missed) if missed else "")

    out.append("- Targets: worst cond within 15 % of the best on the reported seeds: "
               + met_text(met) + f"; over all {n_all} seeds: " + met_text(met_all)
               + " (same evaluations per run as before). "
               "One evaluation <= 1.15x its regressor calls: "
               + ("met" if all(c["evaluation_over_regressor"] <= 1.15
                               for c in report["evaluation_cost"]) else "not met")
               + " (" + ", ".join(f"{c['evaluation_over_regressor']:.2f}"
                                  for c in report["evaluation_cost"])
               + "). jobs=2 >= 1.7x: "
               + ("met" if j["speedup"] >= 1.7 else "not shown on this shared machine (see "
                  "above: compare with what plain regressor calls got)") + ".")
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, 20 iterations")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--seeds", default="0-4", help="seeds of the seed table (0-4)")
    parser.add_argument("--extra-seeds", default="5-9",
                        help="more seeds, cond only, to check that the spread holds ('' none)")
    parser.add_argument("--methods", default="before,default",
                        help=f"methods of the seed table ({', '.join(METHODS)})")
    parser.add_argument("--from-json", default=None,
                        help="only re-render the markdown from a saved excitation.json")
    parser.add_argument("--parts", default="cost,jobs,dip,seeds",
                        help="parts to run (cost, jobs, dip, seeds; 'jobs' is the parallel "
                        "part); the others are taken from --merge")
    parser.add_argument("--merge", default=None,
                        help="a saved excitation.json whose parts not run are kept (default "
                        "with --parts: the output's own .json, when it exists)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "excitation"),
                        help="output path without suffix")
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    if args.from_json:
        import json

        report = json.loads(Path(args.from_json).read_text())
        atomic_write_text(args.out + ".md", markdown(report))
        report_results(args, report, reading_lines(report) + [f"wrote {args.out}.md"])
        return 0
    seeds = [0, 1] if args.quick else seed_range(args.seeds)
    extra = [] if args.quick else seed_range(args.extra_seeds)
    methods = args.methods.split(",")
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        parser.error(f"unknown method '{unknown[0]}' (choose from {', '.join(METHODS)})")
    iterations = 20 if args.quick else 100
    parts = set(args.parts.split(","))
    unknown = sorted(parts - {"cost", "jobs", "dip", "seeds"})
    if unknown:
        parser.error(f"unknown part '{unknown[0]}' (choose from cost, jobs, dip, seeds)")
    merge = args.merge
    if merge is None and parts != {"cost", "jobs", "dip", "seeds"} \
            and Path(args.out + ".json").exists():
        merge = args.out + ".json"
    if merge is None and parts != {"cost", "jobs", "dip", "seeds"}:
        parser.error(f"--parts {args.parts}: no saved {args.out}.json to take the other parts "
                     "from; give --merge FILE or run every part")
    previous = {}
    if merge:
        import json

        previous = json.loads(Path(merge).read_text())
    machine = machine_info() | {"scipy": scipy.__version__}
    names = args.robots.split(",")
    if not parts & {"cost", "seeds"}:
        names = names[:1]  # the parallel and dip parts use the first robot only
    cases = {name: setup(name) for name in names}
    first = next(iter(cases.values()))

    costs = previous.get("evaluation_cost")
    if "cost" in parts:
        costs = []
        for name, case in cases.items():
            cost = evaluation_costs(case, repeats=5 if args.quick else 60)
            costs.append({"robot": name, **cost})
            say(f"{name}: evaluation {cost['evaluation_over_regressor']:.2f}x regressor, "
                f"distance x{cost['distance_cost_near']:.1f} near / "
                f"x{cost['distance_cost_initial']:.1f} initial")
    jobs = previous.get("jobs")
    if "jobs" in parts:
        jobs = jobs_speedup(first, 5 if args.quick else 30, repeats=2 if args.quick else 5,
                            say=say)
        say(f"jobs 2 speed-up {jobs['speedup']:.2f}, identical {jobs['identical']}")
    dip = previous.get("dip")
    if "dip" in parts:
        dip = dip_between_samples(first, seeds, iterations)
        say(f"largest dip between grid samples {dip['max_dip'] * 1000:.2f} mm")
    robustness = previous.get("seed_robustness")
    if "seeds" in parts:
        robustness = []
        for name, case in cases.items():
            rows = []
            for criterion in ("cond", "logdet"):
                rows += run_seeds(case, criterion, methods, seeds,
                                  extra if criterion == "cond" else [], iterations, say)
            robustness.append({"robot": name, "base_columns": case["base"].n_base,
                               "base_column_names": case["base"].names, "rows": rows})
        # robots not run this time keep their rows from --merge
        kept = [r for r in previous.get("seed_robustness") or [] if r["robot"] not in cases]
        order = {name: i for i, name in enumerate(ROBOTS)}
        robustness = sorted(kept + robustness, key=lambda r: order.get(r["robot"], len(order)))

    machine["load_average_after"] = list(os.getloadavg())
    if previous and parts != {"cost", "jobs", "dip", "seeds"}:
        machine["earlier_run"] = {k: previous["machine"].get(k) for k in
                                  ("date_utc", "load_average_at_start", "load_average_after")}
        machine["parts_rerun"] = sorted(parts)
    report = {
        "machine": machine,
        "settings": {"accel_limit": DEFAULT_ACCEL_LIMIT, "particles": PARTICLES,
                     "iterations": iterations, "seeds": seeds, "quick": args.quick,
                     "polish_fraction": DEFAULT_POLISH_FRACTION,
                     "polish_sigma": DEFAULT_POLISH_SIGMA, "restarts": DEFAULT_RESTARTS,
                     "polish_method": DEFAULT_POLISH_METHOD,
                     "polish_race": DEFAULT_POLISH_RACE,
                     "polish_race_fraction": DEFAULT_POLISH_RACE_FRACTION,
                     "extra_seeds": extra, "methods": methods,
                     "min_distance": DEFAULT_MIN_DISTANCE,
                     "grid_margin": first["checker"].grid_margin},
        "parts_run_last": sorted(parts),
        "seed_robustness": robustness,
        "evaluation_cost": costs,
        "jobs": jobs,
        "dip": dip,
    }
    cleaned = to_jsonable(report)
    atomic_write_json(args.out + ".json", cleaned)
    atomic_write_text(args.out + ".md", markdown(report))
    report_results(args, cleaned, reading_lines(report)
                   + [f"wrote {args.out}.md and {args.out}.json"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
