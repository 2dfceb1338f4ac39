"""The zoo: every serial arm example-robot-data ships (grippers locked) through the command
line as a new user would run it: ``excite --iterations 20``, ``pipeline --quick`` and the
full ``pipeline``. Per arm and run: pass/fail (and the first failing step's one line), the
excitation's and identification's condition numbers, the held-out torque error against
the simulated noise, control from both starts (saturation, limit violations, divergence,
the model error at the end) and the wall time, with the CPU named.

Also (``--broad-phase``) the cost of the distance constraint per excitation evaluation on
HUBO, UR5 and Panda: one evaluation with it over one without, with the broad phase and
without it (every pair by Pinocchio's margin check), in thread CPU time, interleaved, best
of the repeats (ratios of the same run; the shared machine's absolute times are noisy);
and over a real optimisation (the batches ``excite --iterations 40`` evaluates, replayed
in order with and without the constraint and its memory of exact distances:
:func:`run_costs`).

Writes docs/benchmarks/zoo.md and docs/benchmarks/zoo.json; the runs' folders go to --work.
``--parts cost`` runs the cost part alone and keeps every other number of the zoo.json it
updates (the cost part then quotes its own run: CPU, date, load average).

    python scripts/bench_zoo.py [--robots ur5,panda] [--quick-only] [--skip-excite]
                                [--skip-pipeline] [--broad-phase] [--parts runs,cost]
                                [--seed 0] [--work DIR] [--quiet] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_common import add_output_options, machine_info, progress, report_results  # noqa: E402

from identification.io.atomic import atomic_write_json, atomic_write_text  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# every serial arm of example-robot-data 6.0 (hubo_arm.robot.KNOWN_ROBOTS), and HUBO
ROBOTS = ("hubo_arm", "ur3", "ur5", "ur10", "panda", "kinova", "talos_left_arm", "xarm7",
          "z1", "so100", "so101", "baxter_left_arm", "tiago_arm")
RUNS = ("excite", "quick", "full")
BROAD_PHASE_ROBOTS = ("hubo_arm", "ur5", "panda")


def broad_phase_costs(name: str, repeats: int = 20, particles: int = 50) -> dict[str, Any]:
    """One excitation evaluation with the distance constraint over one without (the
    stage's problem: identify's columns, the stage's collision checker), on the random
    initial swarm and near a clear point (small steps from a trajectory shrunk until it
    keeps every distance, as in the polish), with and without the broad phase."""
    import dataclasses

    import numpy as np

    from hubo_arm.robot import load_robot
    from hubo_arm.stages.excite import ExciteSettings
    from identification.excitation.feasibility import FeasibleObjective, choose_rest_pose
    from identification.excitation.problem import (
        DEFAULT_ACCEL_LIMIT,
        ExcitationLimits,
        ExcitationProblem,
    )

    robot = load_robot(name)
    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, DEFAULT_ACCEL_LIMIT,
                                    robot.joint_names)
    columns = ExciteSettings().columns()
    checker = robot.collision_checker()
    rest = choose_rest_pose(robot.model, limits, checker, 0.01)
    checker.fit_margins(rest)
    make = lambda collision: ExcitationProblem(robot.model, limits, columns=columns,  # noqa: E731
                                               collision=collision, rest_pose=rest)
    plain, with_distance = make(None), make(checker)
    by_pairs = make(dataclasses.replace(checker, use_bounds=False))
    rng = np.random.default_rng(0)
    initial = plain.initial_swarm(particles, rng)
    _, violations = with_distance(initial)
    clear = FeasibleObjective(with_distance).point(initial[int(np.argmin(violations))])
    near = np.clip(clear + 0.01 * (plain.upper - plain.lower)
                   * rng.standard_normal((particles, plain.dim)), plain.lower, plain.upper)
    cases = {"plain": (plain, initial[:10]), "initial": (with_distance, initial[:10]),
             "near": (with_distance, near[:10]), "initial_by_pairs": (by_pairs, initial[:10]),
             "near_by_pairs": (by_pairs, near[:10])}
    best = dict.fromkeys(cases, math.inf)
    for _ in range(repeats):
        for key, (problem, z) in cases.items():
            if problem.collision is not None:  # one batch alone: from an empty memory
                problem.collision.forget()
            started = time.thread_time()
            problem(z)
            best[key] = min(best[key], (time.thread_time() - started) / len(z))
    return {"robot": name, "pairs": checker.n_pairs, "columns": columns.model,
            "armature": columns.armature, "repeats": repeats,
            "ms": {k: 1e3 * v for k, v in best.items()},
            "ratio": {k: best[k] / best["plain"] for k in cases if k != "plain"}}


RUN_ITERATIONS = 40  # the optimisation whose batches the run costs replay (issue 27's budget)
RUN_REPEATS = 2  # replays of its batches (each from an empty memory)


def recorded_run(name: str, iterations: int = RUN_ITERATIONS, seed: int = 0):
    """The stage's optimisation (``excite --iterations N --seed S`` with every other
    default, in this process, jobs 1): its excitation problem and, in order, every batch
    its swarm, polish and shrinking evaluate with the distance constraint."""
    import tempfile

    import numpy as np

    from hubo_arm.stages.excite import run_excite
    from identification.excitation import problem as module

    batches: list = []
    owner: dict[str, Any] = {}
    original = module.ExcitationProblem.evaluate

    def recording(self, z):
        if self.collision is not None and owner.setdefault("problem", self) is self:
            batches.append(np.array(z, dtype=float))
        return original(self, z)

    module.ExcitationProblem.evaluate = recording
    outcome = "feasible"
    try:
        with tempfile.TemporaryDirectory() as folder:
            run_excite(name, Path(folder) / "traj.json", iterations=iterations, seed=seed,
                       jobs=1, plot=False)
    except Exception as exc:  # noqa: BLE001 - the batches are what is measured
        outcome = f"failed: {str(exc).splitlines()[0]}"
    finally:
        module.ExcitationProblem.evaluate = original
    return owner["problem"], batches, outcome


def run_costs(name: str, iterations: int = RUN_ITERATIONS, seed: int = 0,
              repeats: int = RUN_REPEATS) -> dict[str, Any]:
    """The distance constraint's cost over a real optimisation: the batches of
    :func:`recorded_run` replayed in order, each evaluated without the constraint, with
    it (its memory starting empty and kept along the run, as in the stage) and with it
    without the memory, interleaved (the order turned each batch), thread CPU time; per
    repeat the ratio of the times per evaluation over the whole run and its first and
    last thirds of batches (cold and warm memory), and the exact distances per
    trajectory."""
    import dataclasses
    import pickle

    import numpy as np

    from identification.excitation.collision import CollisionChecker

    problem, batches, outcome = recorded_run(name, iterations, seed)
    blob = pickle.dumps(problem)  # a copy's checker: memory empty

    def fresh(variant: str):
        copy = pickle.loads(blob)
        if variant == "plain":
            copy.collision = None
        elif variant == "no_memory":
            copy.collision = dataclasses.replace(copy.collision, use_memory=False)
        return copy

    sizes = np.array([len(z) for z in batches], dtype=float)
    n = len(batches)
    thirds = {"whole": np.arange(n), "first": np.arange(n)[: n // 3],
              "last": np.arange(n)[n - n // 3:]}
    counted = {"count": 0}
    original = CollisionChecker._exact_round

    def counting(self, flat, sample, *args):
        counted["count"] += sample.size
        return original(self, flat, sample, *args)

    variants = ("plain", "memory", "no_memory")
    rows, same = [], True
    CollisionChecker._exact_round = counting
    try:
        for _ in range(repeats):
            problems = {v: fresh(v) for v in variants}
            seconds = {v: np.zeros(n) for v in variants}
            exact = {v: np.zeros(n) for v in variants}
            for i, z in enumerate(batches):
                out = {}
                for v in variants[i % 3:] + variants[:i % 3]:
                    counted["count"] = 0
                    started = time.thread_time()
                    out[v] = problems[v].evaluate(z)
                    seconds[v][i] = time.thread_time() - started
                    exact[v][i] = counted["count"]
                same = same and all(np.array_equal(a, b) for a, b in
                                    zip(out["memory"], out["no_memory"], strict=True))
            rows.append({
                part: {"ms_plain": 1e3 * seconds["plain"][idx].sum() / sizes[idx].sum(),
                       "ratio": seconds["memory"][idx].sum() / seconds["plain"][idx].sum(),
                       "ratio_no_memory": (seconds["no_memory"][idx].sum()
                                           / seconds["plain"][idx].sum()),
                       "exact_per_trajectory": exact["memory"][idx].sum() / sizes[idx].sum(),
                       "exact_per_trajectory_no_memory": (exact["no_memory"][idx].sum()
                                                          / sizes[idx].sum())}
                for part, idx in thirds.items()})
            memory = problems["memory"].collision.memory
    finally:
        CollisionChecker._exact_round = original
    return {"robot": name, "iterations": iterations, "seed": seed, "outcome": outcome,
            "batches": n, "evaluations": int(sizes.sum()), "repeats": rows,
            "same_values": bool(same),
            "memory_cells": len(memory) if memory is not None else 0,
            "memory_pairs": len(memory.tables) if memory is not None else 0}


def _command(args: list[str], timeout: float) -> tuple[int, str, str, float]:
    """Run ``hubo-arm ARGS`` (this interpreter): exit code, stdout, last stderr line, s."""
    started = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, "-m", "hubo_arm", *args], capture_output=True,
                              text=True, timeout=timeout, check=False)
        code, out, err = done.returncode, done.stdout, done.stderr
    except subprocess.TimeoutExpired as exc:
        code, out, err = -1, "", f"timed out after {exc.timeout:.0f} s"
    lines = [line for line in err.splitlines() if line.strip() and "warning" not in line]
    return code, out, (lines[-1] if lines else ""), time.perf_counter() - started


def excite_run(robot: str, folder: Path, seed: int, timeout: float) -> dict[str, Any]:
    """``excite --iterations 20`` with every other default."""
    out = folder / "excite20.json"
    code, stdout, err, seconds = _command(
        ["excite", "--robot", robot, "--iterations", "20", "--seed", str(seed), "--no-plot",
         "--quiet", "--json", "--out", str(out)], timeout)
    row: dict[str, Any] = {"passed": code == 0, "seconds": seconds,
                           "error": None if code == 0 else err}
    if code == 0:
        summary = json.loads(stdout)
        row |= {"condition_number": summary.get("condition_number"),
                "evaluations": summary.get("evaluations"),
                "closest": (summary.get("closest_approach") or {}).get("distance")}
        doc = json.loads(out.read_text())
        row["rest_pose"] = doc.get("rest_pose")
        row["shrink_evaluations"] = doc.get("shrink_evaluations")
    return row


def _control(stage: dict[str, Any]) -> dict[str, Any]:
    """What a control step's manifest entry says: ran or diverged, saturation, limits."""
    status = stage.get("status", "not run")
    summary = stage.get("summary") or {}
    limits = summary.get("limit_violations") or {}
    error = (summary.get("parameter_error") or {})
    return {"status": status, "passed": status == "done",
            "diverged": "diverged" in status,
            "saturation": summary.get("saturation_total"),
            "limit_violations": limits.get("total"),
            "first_violation": limits.get("message") if limits.get("total") else None,
            "model_error_start": error.get("initial"), "model_error_end": error.get("final"),
            "convergence_time": summary.get("convergence_time")}


def pipeline_run(robot: str, folder: Path, seed: int, quick: bool,
                 timeout: float) -> dict[str, Any]:
    """``pipeline [--quick]``; the numbers from its pipeline.json."""
    out = folder / ("quick" if quick else "full")
    if out.exists():
        shutil.rmtree(out)
    code, _, err, seconds = _command(
        ["pipeline", "--robot", robot, "--out", str(out), "--seed", str(seed), "--quiet",
         *(["--quick"] if quick else [])], timeout)
    row: dict[str, Any] = {"passed": code == 0, "seconds": seconds,
                           "error": None if code == 0 else err}
    manifest_path = out / "pipeline.json"
    if not manifest_path.is_file():
        return row
    manifest = json.loads(manifest_path.read_text())
    stages = manifest.get("stages", {})
    failed = [f"{name}: {entry['status']}" for name, entry in stages.items()
              if not str(entry.get("status", "")).startswith(("done", "skipped: Table"))]
    row["failed_steps"] = failed
    row["passed"] = code == 0 and manifest.get("status") == "done" and not failed
    excite = (stages.get("excite") or {}).get("summary") or {}
    identify = (stages.get("identify") or {}).get("summary") or {}
    validate = (stages.get("validate") or {}).get("summary") or {}
    measure = (stages.get("measure_excitation") or {}).get("summary") or {}
    noise = measure.get("torque_noise")
    held_out = (validate.get("overall") or {}).get("rms_error")
    row |= {
        "excite_condition_number": excite.get("condition_number"),
        "identify_condition_number": identify.get("condition_number"),
        "n_base": identify.get("n_base"), "samples_kept": identify.get("n_samples"),
        "samples": measure.get("n_samples"),
        "held_out_rms": held_out, "torque_noise": noise,
        "held_out_over_noise": (held_out / noise if held_out is not None and noise else None),
        "control_identified": _control(stages.get("control_identified") or {}),
        "control_zero": _control(stages.get("control_zero") or {}),
        "step_seconds": {name: entry.get("seconds") for name, entry in stages.items()},
    }
    return row


def _number(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}g}"


def _control_cell(entry: dict[str, Any] | None) -> str:
    if not entry or entry.get("status") == "not run":
        return "-"
    if entry.get("diverged"):
        return "DIVERGED"
    if str(entry.get("status", "")).startswith("skipped"):
        return "skipped"
    if not entry.get("passed"):
        return "fail"
    return (f"sat {entry.get('saturation')}, lim {entry.get('limit_violations')}, "
            f"err {_number(entry.get('model_error_end'), 2)}")


TARGET = 2.0  # issue 27: an evaluation with the distance constraint over one without


def _broad_phase_lines(rows: list[dict[str, Any]], machine: dict[str, Any] | None = None
                       ) -> list[str]:
    lines = ["## Cost of the distance constraint per excitation evaluation", ""]
    if machine is not None:  # the cost part run on its own (--parts cost)
        after = machine.get("load_average_after")
        lines += [f"Run {machine['date_utc']} on {machine['cpu']} ({machine['cores']} cores, "
                  f"shared; load average {machine['load_average_at_start'][0]:.1f} at start"
                  + (f", {after[0]:.1f} at the end" if after else "")
                  + "), `python scripts/bench_zoo.py --parts cost`.", ""]
    lines += ["One evaluation (200 samples; the stage's problem: identify's columns, the "
              "minimum distance 0.02 m, meshes as convex hulls) with the distance constraint "
              "over one without, best of the interleaved repeats in thread CPU time: on the "
              "random initial swarm and near a clear point (the polish phase), with the broad "
              "phase (the default: the bounds, then exact distances coarse to fine along each "
              "trajectory, items that cannot raise its shortfall left out; its memory of "
              "exact distances emptied before each timed call, so a batch timed again is "
              "not helped by its own distances) and with every pair by Pinocchio's margin "
              f"check. Target (issue 27): <= {TARGET:g}x.", ""]
    within = [row["robot"] for row in rows
              if max(row["ratio"]["initial"], row["ratio"]["near"]) <= TARGET]
    missed = [f"{row['robot']} ({row['ratio']['initial']:.2f}x / {row['ratio']['near']:.2f}x)"
              for row in rows if row["robot"] not in within]
    if rows:
        lines += [("Within the target on both columns: " + (", ".join(within) or "none")
                   + ("; not: " + ", ".join(missed) if missed else "") + "."), ""]
    lines += ["| robot | pairs | without (ms) | initial swarm | near a clear point | "
              "initial, no broad phase | near, no broad phase |",
              "|---|---|---|---|---|---|---|"]
    for row in rows:
        r = row["ratio"]
        lines.append(f"| {row['robot']} | {row['pairs']} | {row['ms']['plain']:.3f} | "
                     f"{r['initial']:.2f}x | {r['near']:.2f}x | {r['initial_by_pairs']:.2f}x "
                     f"| {r['near_by_pairs']:.2f}x |")
    return lines + [""]


def _range(values: list[float]) -> str:
    low, high = min(values), max(values)
    return f"{low:.2f}x" if f"{low:.2f}" == f"{high:.2f}" else f"{low:.2f}-{high:.2f}x"


def _run_cost_lines(rows: list[dict[str, Any]]) -> list[str]:
    if not rows:
        return []
    first = rows[0]
    lines = ["### Over a real optimisation", "",
             f"The batches that `excite --iterations {first['iterations']} --seed "
             f"{first['seed']}` (every other default, jobs 1) evaluates, recorded in order "
             "(its swarms, polish and shrinking), then replayed: each batch without the "
             "constraint, with it (the memory of exact distances starting empty and kept "
             "along the run, as in the stage) and with it without the memory, interleaved, "
             "thread CPU time. The ratio of the times per evaluation over the whole run and "
             "over its first and last thirds of batches (cold and warm memory); a range "
             f"over the {len(first['repeats'])} replays. A cache makes the same batch "
             "evaluated again unfairly cheap: these columns, not the single-batch ones "
             "above, say what the memory gives (the single batches above start from an "
             "empty memory each time). Exact: exact distances per trajectory (whole run). "
             f"Target (issue 27): <= {TARGET:g}x.", "",
             "| robot | run | evaluations (batches) | without (ms) | whole run | first third "
             "| last third | no memory: whole / first / last | exact, memory / none | "
             "same values |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def get(reps: list[dict[str, Any]], part: str, key: str) -> list[float]:
        return [r[part][key] for r in reps]

    for row in rows:
        reps = row["repeats"]
        lines.append(
            f"| {row['robot']} | {row['outcome']} | {row['evaluations']} ({row['batches']}) | "
            f"{min(get(reps, 'whole', 'ms_plain')):.3f} | {_range(get(reps, 'whole', 'ratio'))} | "
            f"{_range(get(reps, 'first', 'ratio'))} | {_range(get(reps, 'last', 'ratio'))} | "
            f"{_range(get(reps, 'whole', 'ratio_no_memory'))} / "
            f"{_range(get(reps, 'first', 'ratio_no_memory'))} / "
            f"{_range(get(reps, 'last', 'ratio_no_memory'))} | "
            f"{reps[0]['whole']['exact_per_trajectory']:.1f} / "
            f"{reps[0]['whole']['exact_per_trajectory_no_memory']:.1f} | "
            f"{'yes' if row['same_values'] else 'NO'} |")
    whole = {row["robot"]: max(get(row["repeats"], "whole", "ratio")) for row in rows}
    within = [name for name, ratio in whole.items() if ratio <= TARGET]
    missed = [f"{name} ({ratio:.2f}x)" for name, ratio in whole.items() if ratio > TARGET]
    lines += ["", "Per evaluation over the whole run (what `excite` pays), worst replay: "
              "within the target: " + (", ".join(within) or "none")
              + ("; not: " + ", ".join(missed) if missed else "") + "."]
    return lines + [""]


def markdown(report: dict[str, Any]) -> str:
    """The zoo table and what still fails."""
    machine = report["machine"]
    lines = [
        "# The zoo: every serial arm of example-robot-data through the command line", "",
        f"Run {machine['date_utc']} on {machine['cpu']} ({machine['cores']} cores, shared; "
        f"load average at start {machine['load_average_at_start'][0]:.1f}), seed "
        f"{report['settings']['seed']}, `python scripts/bench_zoo.py`. Each cell is a new "
        "process of `hubo-arm` with every default: `excite --iterations 20`, `pipeline "
        "--quick`, `pipeline`. cond: condition number of the base regressor (the "
        "excitation's at the identification rate; identify's of the samples it kept); "
        "held-out / noise: the validation trajectory's RMS torque error over the simulated "
        "torque noise (1 is the noise floor); control: saturated controller samples, "
        "states outside the position or speed limits, model error at the end (RMS of "
        "Y (theta_hat - theta), N m), from the identified and the zero start.", "",
    ]
    for run, title in (("excite", "excite --iterations 20"), ("quick", "pipeline --quick"),
                       ("full", "pipeline")):
        rows = [(r["robot"], r.get(run)) for r in report["robots"] if r.get(run)]
        if not rows:
            continue
        lines += [f"## {title}", ""]
        dates = {}  # the earlier runs the column's cells come from, by date
        for name, cell in rows:
            if cell.get("from"):
                dates.setdefault(cell["from"]["date_utc"], (cell["from"], []))[1].append(name)
        for date, (earlier, names) in sorted(dates.items()):
            which = "This column" if len(names) == len(rows) else ", ".join(names)
            lines += [f"({which} from the run of {date}, load average at start "
                      f"{earlier['load_average_at_start'][0]:.1f}.)", ""]
        if run == "excite":
            lines += ["| robot | pass | cond | evaluations (shrunk) | closest (m) | time (s) |",
                      "|---|---|---|---|---|---|"]
            for robot, row in rows:
                lines.append(
                    f"| {robot} | {'yes' if row['passed'] else 'NO'} | "
                    f"{_number(row.get('condition_number'))} | {row.get('evaluations', '-')} "
                    f"({row.get('shrink_evaluations', '-')}) | {_number(row.get('closest'))} "
                    f"| {row['seconds']:.1f} |")
        else:
            lines += ["| robot | pass | cond excite / identify | samples kept | held-out / "
                      "noise | control identified | control zero | time (s) |",
                      "|---|---|---|---|---|---|---|---|"]
            for robot, row in rows:
                lines.append(
                    f"| {robot} | {'yes' if row['passed'] else 'NO'} | "
                    f"{_number(row.get('excite_condition_number'))} / "
                    f"{_number(row.get('identify_condition_number'))} | "
                    f"{row.get('samples_kept') or '-'} / {row.get('samples') or '-'} | "
                    f"{_number(row.get('held_out_over_noise'))} | "
                    f"{_control_cell(row.get('control_identified'))} | "
                    f"{_control_cell(row.get('control_zero'))} | {row['seconds']:.1f} |")
        failures = [(robot, row) for robot, row in rows if not row["passed"]]
        if failures:
            lines += ["", "What failed:", ""]
            for robot, row in failures:
                what = "; ".join(row.get("failed_steps") or []) or row.get("error") or "?"
                lines.append(f"- {robot}: {what}")
        lines.append("")
    if report.get("broad_phase"):
        lines += _broad_phase_lines(report["broad_phase"], report.get("broad_phase_machine"))
        lines += _run_cost_lines(report.get("run_costs") or [])
    return "\n".join(lines)


def cost_only(args: argparse.Namespace, say) -> int:
    """``--parts cost``: the cost part alone, into the zoo.json at --out (every other
    number kept, the cost part's own machine, date and load average recorded)."""
    path = Path(args.out + ".json")
    report = json.loads(path.read_text()) if path.is_file() else {
        "machine": machine_info(), "settings": {"seed": args.seed, "runs": [], "robots": []},
        "robots": []}
    machine = machine_info()
    broad, runs = [], []
    for name in BROAD_PHASE_ROBOTS:
        broad.append(broad_phase_costs(name))
        say(f"{name} cost: " + ", ".join(f"{k} {v:.2f}x" for k, v in broad[-1]["ratio"].items()))
    for name in BROAD_PHASE_ROBOTS:
        runs.append(run_costs(name, seed=args.seed))
        say(f"{name} run cost: " + ", ".join(
            f"{part} {r[part]['ratio']:.2f}x" for r in runs[-1]["repeats"]
            for part in ("whole", "first", "last")))
    machine["load_average_after"] = list(os.getloadavg())
    report["broad_phase"], report["broad_phase_machine"] = broad, machine
    report["run_costs"] = runs
    atomic_write_json(str(path), report)
    atomic_write_text(args.out + ".md", markdown(report))
    report_results(args, report, [f"wrote {args.out}.md and {path} (the cost part)"])
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS),
                        help=f"comma-separated robot names (default: all {len(ROBOTS)})")
    parser.add_argument("--quick-only", action="store_true",
                        help="excite and pipeline --quick only (no full pipeline)")
    parser.add_argument("--skip-excite", action="store_true", help="no excite --iterations 20")
    parser.add_argument("--skip-pipeline", action="store_true",
                        help="no pipeline runs (e.g. the broad phase alone)")
    parser.add_argument("--broad-phase", action="store_true",
                        help="also the distance constraint's cost per evaluation (HUBO, UR5, "
                        "Panda)")
    parser.add_argument("--parts", default=None,
                        help="comma-separated parts to run: runs (the zoo's commands, as the "
                        "other options choose) and cost (the distance constraint's cost per "
                        "evaluation, as --broad-phase); 'cost' alone keeps every other number "
                        "of the zoo.json at --out")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=1800.0,
                        help="seconds allowed per command")
    parser.add_argument("--work", default="/tmp/bench_zoo", help="folder for the runs' files")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks" / "zoo"),
                        help="output path without suffix")
    parser.add_argument("--keep-from", default=None,
                        help="a zoo.json whose cells (and broad phase) this run does not "
                        "redo are kept (e.g. --skip-excite after a run of the excite column)")
    parser.add_argument("--from-json", default=None,
                        help="only re-render the markdown from a saved zoo.json")
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    if args.from_json:
        report = json.loads(Path(args.from_json).read_text())
        atomic_write_text(args.out + ".md", markdown(report))
        report_results(args, report, [f"wrote {args.out}.md"])
        return 0
    parts = {x.strip() for x in (args.parts or "").split(",") if x.strip()}
    if parts - {"runs", "cost"}:
        parser.error(f"--parts: unknown part(s) {', '.join(sorted(parts - {'runs', 'cost'}))} "
                     "(choose from runs, cost)")
    if parts == {"cost"}:
        return cost_only(args, say)
    if "cost" in parts:
        args.broad_phase = True
    names = [n.strip() for n in args.robots.split(",") if n.strip()]
    runs = [r for r in RUNS if not (r == "excite" and args.skip_excite)
            and not (r == "full" and args.quick_only)
            and not (r != "excite" and args.skip_pipeline)]
    machine = machine_info()
    # read before the partial files of this run overwrite it (the same zoo.json, usually)
    kept = json.loads(Path(args.keep_from).read_text()) if args.keep_from else None
    rows = []
    for name in names:
        folder = Path(args.work) / name
        folder.mkdir(parents=True, exist_ok=True)
        row: dict[str, Any] = {"robot": name}
        for run in runs:
            if run == "excite":
                row[run] = excite_run(name, folder, args.seed, args.timeout)
            else:
                row[run] = pipeline_run(name, folder, args.seed, run == "quick", args.timeout)
            entry = row[run]
            why = entry.get("error") or entry.get("failed_steps")
            say(f"{name} {run}: {'pass' if entry['passed'] else 'FAIL'} in "
                f"{entry['seconds']:.1f} s" + ("" if entry["passed"] else f" ({why})"))
        rows.append(row)
        partial = {"machine": machine, "settings": {"seed": args.seed, "runs": runs,
                                                    "robots": names, "partial": True},
                   "robots": rows, "broad_phase": []}
        atomic_write_json(args.out + ".json", partial)  # a long run keeps what it has
    broad, run_rows = [], []
    if args.broad_phase:
        for name in BROAD_PHASE_ROBOTS:
            broad.append(broad_phase_costs(name))
            say(f"{name} broad phase: " + ", ".join(f"{k} {v:.2f}x"
                                                    for k, v in broad[-1]["ratio"].items()))
            run_rows.append(run_costs(name, seed=args.seed))
    machine["load_average_after"] = list(os.getloadavg())
    broad_machine = None  # the cost part's own run when it is not this one
    if kept is not None:  # the cells of an earlier run that this one did not redo
        earlier = {row["robot"]: row for row in kept.get("robots", [])}
        def dated(cell: dict[str, Any]) -> dict[str, Any]:  # the run it came from
            return {"from": kept["machine"]} | cell

        for row in rows:
            for run in RUNS:
                if run not in runs and run in earlier.get(row["robot"], {}):
                    row[run] = dated(earlier[row["robot"]][run])
        done = {row["robot"] for row in rows}  # the robots not run now keep their rows
        rows += [{k: dated(v) if k in RUNS else v for k, v in row.items()}
                 for name, row in earlier.items() if name not in done]
        order = list(earlier) + [name for name in names if name not in earlier]
        rows.sort(key=lambda row: order.index(row["robot"]))
        names = [row["robot"] for row in rows]
        if not broad and kept.get("broad_phase"):  # the earlier run's, with its machine
            broad = kept["broad_phase"]
            run_rows = kept.get("run_costs") or []
            broad_machine = kept.get("broad_phase_machine", kept["machine"])
        runs = [r for r in RUNS if any(r in row for row in rows)]
    report = {"machine": machine, "settings": {"seed": args.seed, "runs": runs,
                                               "robots": names},
              "robots": rows, "broad_phase": broad, "run_costs": run_rows}
    if broad_machine is not None:
        report["broad_phase_machine"] = broad_machine
    atomic_write_json(args.out + ".json", report)
    atomic_write_text(args.out + ".md", markdown(report))
    passed = sum(1 for r in rows for run in runs if run in r and r[run]["passed"])
    report_results(args, report, [f"{passed} of {len(rows) * len(runs)} cells pass",
                                  f"wrote {args.out}.md and {args.out}.json"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
