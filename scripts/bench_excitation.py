"""Benchmark the excitation optimiser on the HUBO arm.

Compares our particle swarm with scipy's differential evolution and random search at
the same number of objective evaluations (5 seeds each): final criterion, evaluations
and wall time to reach cond < 130 (the paper's target) and tighter thresholds; the
paper's Table III trajectory on the same model; the cost of one objective evaluation.

Writes docs/benchmarks/excitation.md and docs/benchmarks/excitation.json.
Run: python scripts/bench_excitation.py [--quick] [--quiet] [--json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small dense problems

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.optimize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench_common import add_output_options, machine_info, progress, report_results  # noqa: E402

from hubo_arm.robot import load_robot  # noqa: E402
from hubo_arm.stages.excite import table3_report  # noqa: E402
from identification.atomic import atomic_write_json, atomic_write_text  # noqa: E402
from identification.base_parameters import compute_base_parameters  # noqa: E402
from identification.excitation import (  # noqa: E402
    DEFAULT_ACCEL_LIMIT,
    ExcitationLimits,
    ExcitationProblem,
    verify_trajectory,
)
from identification.pso import minimize  # noqa: E402

THRESHOLDS = (130.0, 20.0, 15.0, 12.0)
INFEASIBLE_OFFSET = 1e6  # scalar encoding of feasible-first for DE and random search


class Recorder:
    """Wraps the problem: records every evaluation's (value, violation) and its time."""

    def __init__(self, problem: ExcitationProblem):
        self.problem = problem
        self.values: list[float] = []
        self.violations: list[float] = []
        self.times: list[float] = []
        self.start = time.perf_counter()

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values, violations = self.problem(z)
        now = time.perf_counter() - self.start
        self.values.extend(values.tolist())
        self.violations.extend(violations.tolist())
        self.times.extend([now] * len(values))
        return values, violations

    def scalar(self, z_columns: np.ndarray) -> np.ndarray:
        """Feasible-first as one number (for DE: x comes as (dim, S))."""
        values, violations = self(np.atleast_2d(z_columns.T))
        return np.where(violations <= 0, np.minimum(values, INFEASIBLE_OFFSET - 1),
                        INFEASIBLE_OFFSET * (1.0 + violations))

    def best_feasible(self) -> float:
        feasible = [v for v, h in zip(self.values, self.violations, strict=True) if h <= 0]
        return min(feasible) if feasible else float("inf")

    def first_below(self, threshold: float) -> tuple[int | None, float | None]:
        for i, (v, h) in enumerate(zip(self.values, self.violations, strict=True)):
            if h <= 0 and v < threshold:
                return i + 1, self.times[i]
        return None, None


def run_pso(problem, budget_iterations, particles, seed, smart_init: bool):
    rec = Recorder(problem)
    rng = np.random.default_rng(seed)
    initial = problem.initial_swarm(particles, rng) if smart_init else None
    res = minimize(rec, problem.lower, problem.upper, particles=particles,
                   max_iterations=budget_iterations, stagnation_iterations=None, rng=rng,
                   initial=initial, vectorized=True)
    return rec, res.x


def run_de(problem, budget_iterations, particles, seed):
    rec = Recorder(problem)
    rng = np.random.default_rng(seed)
    initial = problem.initial_swarm(particles, rng)
    bounds = list(zip(problem.lower, problem.upper, strict=True))
    res = scipy.optimize.differential_evolution(
        rec.scalar, bounds, init=initial, maxiter=budget_iterations, polish=False, tol=0.0,
        atol=0.0, seed=rng, vectorized=True, updating="deferred")
    return rec, res.x


def run_random(problem, budget_iterations, particles, seed):
    rec = Recorder(problem)
    rng = np.random.default_rng(seed)
    best, best_value = None, np.inf
    for _ in range(budget_iterations + 1):
        z = problem.initial_swarm(particles, rng)
        values, violations = rec(z)
        values = np.where(violations <= 0, values, np.inf)
        i = int(np.argmin(values))
        if values[i] < best_value:
            best, best_value = z[i], values[i]
    return rec, best


def evaluation_cost(problem, repeats: int = 8) -> dict:
    rng = np.random.default_rng(0)
    z = problem.initial_swarm(50, rng)
    problem(z)
    per_eval = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        problem(z)
        per_eval.append((time.perf_counter() - t0) / len(z))
    # the part spent in Pinocchio's regressor
    _, q, qd, qdd = problem.kinematics(z[:1])
    t0 = time.perf_counter()
    for _ in range(50):
        problem.regressor(q[0], qd[0], qdd[0])
    regressor = (time.perf_counter() - t0) / 50
    return {"median_ms": 1e3 * statistics.median(per_eval), "min_ms": 1e3 * min(per_eval),
            "regressor_ms": 1e3 * regressor, "joints": problem.n,
            "samples": problem.n_samples, "base_columns": len(problem.base_indices)}


def summarise(method: str, runs: list[tuple[Recorder, np.ndarray]], problem, limits, robot,
              particles: int):
    finals = [rec.best_feasible() for rec, _ in runs]
    first = []
    for rec, _ in runs:
        batch = [v for v, h in zip(rec.values[:particles], rec.violations[:particles],
                                   strict=True) if h <= 0]
        first.append(min(batch) if batch else float("inf"))
    out = {"method": method, "final": finals, "first_batch": first,
           "final_mean": statistics.mean(finals),
           "final_std": statistics.stdev(finals) if len(finals) > 1 else 0.0,
           "final_min": min(finals), "final_max": max(finals),
           "evaluations": [len(rec.values) for rec, _ in runs],
           "wall_time": [rec.times[-1] for rec, _ in runs], "thresholds": {}}
    for threshold in THRESHOLDS:
        hits = [rec.first_below(threshold) for rec, _ in runs]
        reached = [h for h in hits if h[0] is not None]
        out["thresholds"][str(threshold)] = {
            "reached": len(reached), "runs": len(runs),
            "evaluations": [h[0] for h in hits], "time": [h[1] for h in hits],
            "evaluations_mean": statistics.mean(h[0] for h in reached) if reached else None,
            "time_mean": statistics.mean(h[1] for h in reached) if reached else None,
        }
    dense_ok = []
    for _, z in runs:
        traj = problem.trajectory(z)
        dense_ok.append(verify_trajectory(robot.model, traj, limits, 1000.0)["feasible"])
    out["dense_grid_feasible"] = dense_ok
    return out


def fmt(value, digits=3):
    return "-" if value is None else f"{value:.{digits}g}"


def markdown(report: dict) -> str:
    s = report["settings"]
    cost = report["evaluation_cost"]
    m = report["machine"]
    lines = [
        "# Excitation trajectory optimisation: benchmark",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}, after the run "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_after'])}), Python {m['python']}, "
        f"numpy {m['numpy']}, scipy {m['scipy']}, Pinocchio {m['pinocchio']}. Produced by "
        "`scripts/bench_excitation.py`" + (" with `--quick`" if s["quick"] else "")
        + "; the raw numbers are in `excitation.json`.",
        "",
        f"Problem: HUBO arm, {s['joints']} joints, {s['base_columns']} base parameters, "
        f"{s['harmonics']} harmonics, period {s['period']} s, rest-to-rest "
        f"({s['dimension']} free coefficients), criterion `cond` (eq. 19) on {s['samples']} "
        f"samples, limits: excitation position limits, URDF velocity and effort limits, "
        f"|qdd| <= {s['accel_limit']} rad/s^2. Budget per run: {s['evaluations']} objective "
        f"evaluations ({s['particles']} particles x {s['iterations'] + 1} iterations), "
        f"seeds {s['seeds']}.",
        "",
        "## Cost of one objective evaluation",
        "",
        f"{cost['joints']} joints, {cost['samples']} samples: median "
        f"**{cost['median_ms']:.2f} ms** per evaluation (best {cost['min_ms']:.2f} ms), of "
        f"which {cost['regressor_ms']:.2f} ms are the {cost['samples']} calls to "
        "`pin.computeJointTorqueRegressor`.",
        "",
        "## Methods at the same number of evaluations",
        "",
        "Final criterion: best feasible cond after the whole budget, mean +- standard "
        "deviation (min .. max) over the seeds. Threshold columns: runs that reached it, and "
        "the mean evaluations / wall time to the first feasible point below it.",
        "",
        "| method | final cond | " + " | ".join(f"cond < {t:g}" for t in THRESHOLDS)
        + " | wall time per run (s) | dense-grid feasible |",
        "|---|---|" + "---|" * len(THRESHOLDS) + "---|---|",
    ]
    for m in report["methods"]:
        cells = []
        for t in THRESHOLDS:
            th = m["thresholds"][str(t)]
            cells.append(f"{th['reached']}/{th['runs']}: {fmt(th['evaluations_mean'], 4)} ev, "
                         f"{fmt(th['time_mean'], 2)} s")
        lines.append(
            f"| {m['label']} | {m['final_mean']:.3g} +- {m['final_std']:.2g} "
            f"({m['final_min']:.3g} .. {m['final_max']:.3g}) | " + " | ".join(cells)
            + f" | {statistics.mean(m['wall_time']):.1f} | "
            f"{sum(m['dense_grid_feasible'])}/{len(m['dense_grid_feasible'])} |")
    t3 = report["paper_table3"]
    lines += [
        "",
        "## The paper's Table III trajectory on our model",
        "",
        f"Offsets centre its motion in the excitation limits. Criteria on {s['samples']} "
        f"samples: cond **{t3['criteria']['cond']:.4g}**, cond-scaled "
        f"{t3['criteria']['cond-scaled']:.4g}, logdet {t3['criteria']['logdet']:.4g}. "
        f"Constraint violations on the dense grid: {len(t3['violations'])}. It is not "
        "rest-to-rest: |qd(0)| up to "
        f"{max(abs(v) for v in t3['rest_violation']['qd_start_per_joint']):.3g} rad/s and "
        f"|qdd(0)| up to {max(abs(v) for v in t3['rest_violation']['qdd_start_per_joint']):.3g}"
        " rad/s^2. Peak |qd| "
        f"{max(t3['peaks']['velocity']):.3g} rad/s, peak |qdd| "
        f"{max(t3['peaks']['acceleration']):.3g} rad/s^2.",
        "",
        "## Reading",
        "",
    ]
    lines += reading_lines(report)
    return "\n".join(lines) + "\n"


def reading_lines(report: dict) -> list[str]:
    """The summary bullets, computed from the report's numbers."""
    by = {m["method"]: m for m in report["methods"]}
    particles = report["settings"]["particles"]
    t3 = report["paper_table3"]
    cost = report["evaluation_cost"]
    def mean(values):  # JSON stores inf (no feasible point) as null
        values = [float("inf") if v is None else v for v in values]
        return statistics.mean(values)

    pso_first = mean(by["pso"]["first_batch"])
    uniform_first = mean(by["pso-uniform"]["first_batch"])
    return [
        f"- Starting batch ({particles} evaluations): best feasible cond {pso_first:.3g} on "
        f"average from the feasible-scaled sampling, {uniform_first:.3g} from a uniform "
        f"sampling of the box (inf: no feasible point). The paper's Table III trajectory has "
        f"cond {t3['criteria']['cond']:.4g} on our model, so the paper's target (130) is met "
        "by the first batch of every method that starts from the scaled sampling.",
        f"- At the full budget: PSO {by['pso']['final_mean']:.3g}, PSO from a uniform start "
        f"{by['pso-uniform']['final_mean']:.3g}, differential evolution "
        f"{by['de']['final_mean']:.3g}, random search {by['random']['final_mean']:.3g} "
        "(mean over the seeds).",
        f"- One evaluation ({cost['joints']} joints, {cost['samples']} samples) costs "
        f"{cost['median_ms']:.2f} ms (target under 2 ms: "
        f"{'met' if cost['median_ms'] < 2.0 else 'NOT met'}) at the load average given above; "
        f"{cost['regressor_ms']:.2f} ms of it is Pinocchio's regressor.",
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, 30 iterations")
    parser.add_argument("--from-json", default=None,
                        help="only re-render the markdown from a saved excitation.json")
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
    seeds = [0, 1] if args.quick else [0, 1, 2, 3, 4]
    iterations = 30 if args.quick else 100
    particles = 50

    machine = machine_info() | {"scipy": scipy.__version__}
    robot = load_robot("hubo_arm")
    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, DEFAULT_ACCEL_LIMIT,
                                    robot.joint_names)
    base = compute_base_parameters(robot.model, limits.q_lower, limits.q_upper)
    problem = ExcitationProblem(robot.model, limits, base=base)
    cost = evaluation_cost(problem)
    say(f"one evaluation: {cost['median_ms']:.2f} ms")

    methods = [
        ("pso", "PSO (ours, feasible-scaled start)", lambda s: run_pso(
            problem, iterations, particles, s, True)),
        ("pso-uniform", "PSO, uniform start in the box", lambda s: run_pso(
            problem, iterations, particles, s, False)),
        ("de", "scipy differential_evolution (same start)", lambda s: run_de(
            problem, iterations, particles, s)),
        ("random", "random search (same sampling)", lambda s: run_random(
            problem, iterations, particles, s)),
    ]
    results = []
    for key, label, run in methods:
        runs = []
        for seed in seeds:
            rec, z = run(seed)
            runs.append((rec, z))
            say(f"{key} seed {seed}: best {rec.best_feasible():.4g}, "
                f"{len(rec.values)} evaluations, {rec.times[-1]:.1f} s")
        summary = summarise(key, runs, problem, limits, robot, particles)
        summary["label"] = label
        results.append(summary)

    t3 = table3_report(robot, limits, base, problem.n_samples)
    machine["load_average_after"] = list(os.getloadavg())
    report = {
        "machine": machine,
        "settings": {"joints": robot.nv, "base_columns": base.n_base, "harmonics": 5,
                     "period": 10.0, "dimension": problem.dim, "samples": problem.n_samples,
                     "accel_limit": DEFAULT_ACCEL_LIMIT, "particles": particles,
                     "iterations": iterations, "evaluations": particles * (iterations + 1),
                     "seeds": seeds, "quick": args.quick},
        "evaluation_cost": cost,
        "methods": results,
        "paper_table3": {k: t3[k] for k in ("criteria", "violations", "rest_violation",
                                            "peaks", "feasible")},
    }
    from identification.json_file import to_jsonable

    cleaned = to_jsonable(report)
    atomic_write_json(args.out + ".json", cleaned)
    atomic_write_text(args.out + ".md", markdown(report))
    report_results(args, cleaned, reading_lines(report)
                   + [f"wrote {args.out}.md and {args.out}.json"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
