"""Benchmark identification and validation at scale: N = 1e4 .. 1e7 samples (HUBO arm, 6 joints).

For each N a data file is written (1 kHz, a 10 s Fourier trajectory repeated, torque and
position noise, friction and rotor inertia; CSV up to 1e6 samples, NPZ for 1e7), then a
fresh process runs the streaming library path end to end and reports its wall times and
peak RSS:

- identify: read_data (identification.io.table_reader) -> base parameters ->
  streaming.reduce_segments (filter, derivatives, regressor, parallel filtering,
  decimation, incremental QR) -> reduced_estimators.check_conditioning + estimate (ols);
- validate: read_data -> streaming.predict_segment (predicted torques kept, as for plots);
- the stages themselves (path "stage"): ``run_identify`` (log import, velocity noise, plans,
  the speed mask, the stream, ols, params.json) and ``run_validate`` (report.json, no
  plots) on the same file, which use the streaming library since issue 12.

Times are divided by the time of N ``pin.computeJointTorqueRegressor`` calls measured in
the same process (min(N, 1e5) calls before and after, scaled to N). The old dense path
(prepare + regression_system + estimators) is run at the sizes it can take, for the same
ratio and memory. Accuracy: streaming against dense estimates at 1e4 and 1e5 samples, and
QR against the normal equations on an ill-conditioned problem. The CSV reader's rate is
compared with ``numpy.loadtxt`` on the 1e6-row file. The CLI start-up: ``hubo-arm --help``
and each ``hubo-arm <stage> --help`` against ``python -c "import pinocchio"``.

Writes docs/benchmarks/scale.md and docs/benchmarks/scale.json.

    python scripts/bench_scale.py [--max-n 1e7] [--dense-max-n 1e5] [--sizes N,...] [--merge]
        [--accuracy] [--repeats R] [--out DIR] [--quiet] [--json]
    python scripts/bench_scale.py --cli-only   # the CLI start-up alone (hubo-arm --help)
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from bench_common import add_output_options, machine_info, progress, report_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this worktree's packages, not an installed copy
RATE = 1000.0
PIN_CALLS_MAX = 100_000
COLUMNS = {"friction": True, "armature": True}


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB): VmHWM, which starts afresh at exec
    (``ru_maxrss`` would carry the parent's peak over into a child)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ---------------------------------------------------------------- data files


def write_data_file(path: Path, n: int, seed: int = 0) -> None:
    """N samples at 1 kHz: one exact period of a Fourier trajectory (with friction and rotor
    inertia) repeated, plus fresh Gaussian noise on every sample (0.05 N m, 1e-4 rad)."""
    from hubo_arm.robot import load_robot
    from identification.logs.data import ExperimentData, write_data
    from identification.logs.measurement import harmonic_drive_friction, simulate_measurement
    from tests.test_identify import fourier_trajectory

    robot = load_robot("hubo_arm")
    period = simulate_measurement(robot.model, fourier_trajectory(robot, seed=5),
                                  robot.joint_names, rate=RATE,
                                  friction=harmonic_drive_friction([100.0] * robot.nv))
    rng = np.random.default_rng(seed)
    reps = -(-n // period.n_samples)
    t = np.arange(n) / RATE
    q = np.tile(period.q, (reps, 1))[:n]
    q += 1e-4 * rng.standard_normal(q.shape)
    tau = np.tile(period.tau, (reps, 1))[:n]
    tau += 0.05 * rng.standard_normal(tau.shape)
    write_data(path, ExperimentData(t, q, tau, robot.joint_names, source=str(path)))


# ---------------------------------------------------------------- measurements (child)


def pin_seconds(robot: Any, n: int) -> float:
    """Seconds for ``n`` regressor calls (min(n, PIN_CALLS_MAX) timed, scaled)."""
    import pinocchio as pin

    m = min(n, PIN_CALLS_MAX)
    rng = np.random.default_rng(1)
    q = rng.uniform(robot.q_lower, robot.q_upper, (m, robot.nv))
    v = rng.standard_normal((m, robot.nv))
    a = rng.standard_normal((m, robot.nv))
    model, data = robot.model, robot.data
    started = time.perf_counter()
    for k in range(m):
        pin.computeJointTorqueRegressor(model, data, q[k], v[k], a[k])
    return (time.perf_counter() - started) * n / m


def child(path: Path, mode: str) -> dict[str, Any]:
    """One measurement in this (fresh) process; returns times (s) and peak RSS (MB)."""
    from hubo_arm.robot import load_robot
    from identification.logs.data import read_data
    from identification.regressor.base_parameters import compute_base_parameters
    from identification.regressor.observation import ColumnSet
    from identification.streaming import reduced_estimators
    from identification.streaming.stream import predict_segment, reduce_segments

    robot = load_robot("hubo_arm")
    columns = ColumnSet(**COLUMNS)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    import scipy.signal  # noqa: F401  (imports are not part of the work)

    if mode.startswith("stage-"):
        if mode.endswith("-1t"):  # the identify stream without its filter thread
            import identification.streaming.stream as streaming

            streaming.THREADED = False
            mode = mode[:-3]
        return stage_child(robot, path, mode)
    out: dict[str, Any] = {"rss_start_mb": peak_rss_mb()}
    started = time.perf_counter()
    data = read_data(path, robot.joint_names)
    out["read_s"] = time.perf_counter() - started
    n_rows = data.n_samples
    out["n"] = n_rows
    pin_before = pin_seconds(robot, n_rows)
    started = time.perf_counter()
    if mode == "identify":
        system, infos = reduce_segments(robot.model, [data], base, columns)
        out["reduce_s"] = time.perf_counter() - started
        cond = reduced_estimators.check_conditioning(system, 1e4)
        est = reduced_estimators.estimate("ols", system).with_variance_scaled(
            infos[0].variance_inflation)
        out["n_kept"] = system.n_samples
        out["condition_number"] = cond
        out["values"] = est.base_values.tolist()
    elif mode == "validate":
        theta = base.standard_from_base(base.project(np.concatenate(
            [robot.parameters(), np.zeros(len(base.column_names) - 10 * robot.nv)])))
        result = predict_segment(robot.model, data, theta, columns, keep_series=True)
        out["rms_error"] = result.measured.score(robot.joint_names).overall.rms_error
    elif mode == "dense":
        from identification.estimation.estimators import check_conditioning, estimate
        from identification.logs.data import prepare, regression_system

        prepared = prepare(data)
        w, tau = regression_system(robot.model, robot.data, prepared, columns)
        wb = base.base_regressor(w)
        del w
        check_conditioning(wb, 1e4)
        est = estimate("ols", wb, tau, robot.nv).with_variance_scaled(
            prepared.variance_inflation)
        out["values"] = est.base_values.tolist()
    out["work_s"] = time.perf_counter() - started
    out["wall_s"] = out["work_s"] + out["read_s"]
    pin_after = pin_seconds(robot, n_rows)
    out["pin_s"] = 0.5 * (pin_before + pin_after)
    out["pin_s_spread"] = [pin_before, pin_after]
    out["ratio"] = out["wall_s"] / out["pin_s"]
    out["ratio_without_read"] = out["work_s"] / out["pin_s"]
    out["peak_rss_mb"] = peak_rss_mb()
    out["raw_signal_mb"] = n_rows * 13 * 8 / 1e6
    return out


def stage_child(robot: Any, path: Path, mode: str) -> dict[str, Any]:
    """``run_identify`` (ols, viscous-coulomb friction and rotor inertia, default min_speed)
    or ``run_validate`` with its parameters, timed whole (the read is inside)."""
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate

    params = path.with_suffix(".params.json")
    out: dict[str, Any] = {"rss_start_mb": peak_rss_mb(), "read_s": 0.0}
    # the reference before and after (their mean), as for the streaming rows: on the shared
    # machine one measurement alone moved the ratio by up to 40 %
    per_call_before = pin_seconds(robot, PIN_CALLS_MAX) / PIN_CALLS_MAX
    started = time.perf_counter()
    if mode == "stage-identify":
        summary = run_identify(robot, path, params, method="ols", friction_model="viscous-coulomb",
                               armature=True, max_cond=1e4)
        out["n"] = summary.n_samples
        out["residual_rms"] = list(summary.residual_rms)
    else:
        report = run_validate(robot, params, path)
        out["n"] = report.n_samples
        out["rms_error"] = report.overall.rms_error
    out["work_s"] = time.perf_counter() - started
    n_rows = int(json.loads(params.read_text())["import"]["rows"]) \
        if params.is_file() else out["n"]
    pin_after = pin_seconds(robot, n_rows)
    pin_before = per_call_before * n_rows
    pin_s = 0.5 * (pin_before + pin_after)
    out.update(wall_s=out["work_s"], pin_s=pin_s, pin_s_spread=[pin_before, pin_after],
               ratio=out["work_s"] / pin_s, ratio_without_read=out["work_s"] / pin_s,
               peak_rss_mb=peak_rss_mb(), raw_signal_mb=n_rows * 13 * 8 / 1e6)
    return out


def run_child(path: Path, mode: str) -> dict[str, Any]:
    """``child`` in a fresh Python process (clean peak RSS)."""
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{ROOT / 'scripts'}")
    done = subprocess.run([sys.executable, str(Path(__file__)), "--child", mode, str(path)],
                          capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    if done.returncode:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr else "failed"}
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- accuracy


def accuracy() -> dict[str, Any]:
    """Streaming vs dense estimates (all methods) at 1e4 and 1e5 samples, 1 kHz and 100 Hz;
    QR vs normal equations on a 1%-motion (condition ~1e7) noise-free problem."""
    from hubo_arm.robot import load_robot
    from identification.estimation import estimators as dense
    from identification.logs.data import prepare, regression_system
    from identification.logs.measurement import harmonic_drive_friction, simulate_measurement
    from identification.regressor.base_parameters import compute_base_parameters
    from identification.regressor.observation import ColumnSet, observation_matrix, stack_torques
    from identification.streaming import reduced_estimators as reduced
    from identification.streaming.reduction import reduce_dense
    from identification.streaming.stream import reduce_segments
    from identification.trajectories.fourier import FourierTrajectory
    from tests.test_identify import fourier_trajectory

    robot = load_robot("hubo_arm")
    columns = ColumnSet(**COLUMNS)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    trajectory = fourier_trajectory(robot, seed=5)
    out: dict[str, Any] = {"streaming_vs_dense": []}
    for rate, periods in ((100.0, 10), (1000.0, 1), (1000.0, 10)):
        exp = simulate_measurement(robot.model, trajectory, robot.joint_names, rate=rate,
                                   periods=periods, torque_noise=0.05, position_noise=1e-4,
                                   friction=harmonic_drive_friction([100.0] * robot.nv),
                                   rng=np.random.default_rng(2))
        prepared = prepare(exp)
        w, tau = regression_system(robot.model, robot.data, prepared, columns)
        wb = base.base_regressor(w)
        del w
        system, _ = reduce_segments(robot.model, [exp], base, columns)
        row: dict[str, Any] = {"rate": rate, "n": exp.n_samples, "n_kept": system.n_samples}
        for method in ("ols", "wls", "ridge", "svd"):
            a = dense.estimate(method, wb, tau, robot.nv)
            b = reduced.estimate(method, system)
            row[method] = float(np.linalg.norm(b.base_values - a.base_values)
                                / np.linalg.norm(a.base_values))
            row[method + "_std"] = float(np.linalg.norm(b.base_std - a.base_std)
                                         / np.linalg.norm(a.base_std))
        out["streaming_vs_dense"].append(row)
    rigid = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    good = fourier_trajectory(robot, seed=21)
    truth = rigid.project(robot.parameters())
    out["normal_equations"] = []
    for scale in (1.0, 0.1, 0.01, 0.003):
        poor = FourierTrajectory(good.q0, scale * good.a, scale * good.b, good.omega_f)
        exp = simulate_measurement(robot.model, poor, robot.joint_names, rate=50.0,
                                   with_derivatives=True)
        w = rigid.base_regressor(observation_matrix(robot.model, robot.data, exp.q, exp.dq,
                                                    exp.ddq))
        tau = stack_torques(exp.tau)

        def err(values: np.ndarray) -> float:
            return float(np.linalg.norm(values - truth) / np.linalg.norm(truth))

        out["normal_equations"].append({
            "motion_scale": scale,
            "condition_number": dense.condition_number(w),
            "dense_svd": err(dense.ols(w, tau, robot.nv).base_values),
            "reduction_qr": err(reduced.ols(reduce_dense(w, tau, robot.nv)).base_values),
            "normal_equations": err(reduced.normal_equations_ols(w, tau)),
        })
    return out


def reader_rate(path: Path, repeats: int = 2) -> dict[str, Any]:
    """Seconds to read the CSV with the table reader and with numpy.loadtxt (same file,
    alternating, best of ``repeats`` each, after one untimed read to warm the page cache)."""
    from identification.io.table_reader import read_csv

    np.loadtxt(path, delimiter=",", skiprows=1, max_rows=10)
    path.read_bytes()
    ours, theirs = [], []
    rows = 0
    for _ in range(repeats):
        started = time.perf_counter()
        np.loadtxt(path, delimiter=",", skiprows=1)
        theirs.append(time.perf_counter() - started)
        started = time.perf_counter()
        table = read_csv(path)
        ours.append(time.perf_counter() - started)
        rows = len(table.columns["t"])
        del table
    return {"rows": rows, "reader_s": min(ours), "loadtxt_s": min(theirs),
            "size_mb": path.stat().st_size / 1e6, "ratio": min(ours) / min(theirs)}


# ---------------------------------------------------------------- report


def cli_startup(repeats: int = 7) -> dict[str, Any]:
    """Wall time of ``hubo-arm --help`` and of every ``hubo-arm <stage> --help`` against
    ``python -c "import pinocchio"``, each in a fresh process, interleaved; best and median
    of ``repeats`` (s), and the ratios of the best and of the medians."""
    import statistics

    from hubo_arm.cli import build_parser

    subcommands = next(action for action in build_parser()._actions  # noqa: SLF001
                       if isinstance(action, argparse._SubParsersAction))  # noqa: SLF001
    stages = sorted(subcommands.choices)
    commands = {"import pinocchio": [sys.executable, "-c", "import pinocchio"],
                "hubo-arm --help": [sys.executable, "-m", "hubo_arm", "--help"]}
    for stage in stages:
        commands[f"hubo-arm {stage} --help"] = [sys.executable, "-m", "hubo_arm", stage, "--help"]
    times: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(repeats):
        for name, command in commands.items():
            started = time.perf_counter()
            subprocess.run(command, cwd=ROOT, capture_output=True, check=True)
            times[name].append(time.perf_counter() - started)
    reference_best = min(times["import pinocchio"])
    reference_median = statistics.median(times["import pinocchio"])
    rows = {name: {"best_s": min(t), "median_s": statistics.median(t),
                   "ratio_best": min(t) / reference_best,
                   "ratio_median": statistics.median(t) / reference_median}
            for name, t in times.items()}
    return {"repeats": repeats, "commands": rows, "date_utc": machine_info()["date_utc"]}


def markdown(result: dict[str, Any]) -> str:
    """The benchmark page."""
    m = result["machine"]
    lines = [
        "# Identification and validation at scale",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, load average at start "
        f"{m['load_average_at_start'][0]:.1f}: the machine is shared, absolute times are noisy; "
        "the ratios are measured in the same process). `python scripts/bench_scale.py`"
        + ("; rows of other sizes from earlier runs (see the run column), merged with "
           "`--sizes ... --merge`" if result.get("earlier_machine") else "") + ".",
        "",
        "Data: HUBO arm, 6 joints, 1 kHz, a 10 s Fourier trajectory repeated, noise 0.05 N m and "
        "1e-4 rad, friction and rotor inertia columns (54 base parameters, the largest "
        "regressor), estimated derivatives (5 Hz cut-off, decimation 20). CSV up to 1e6 samples, "
        "NPZ at 1e7. Each measurement runs in a fresh process; *ratio* = wall time (read "
        "included) / time of N `pin.computeJointTorqueRegressor` calls in the same process "
        "(the mean of a measurement before and one after the work; stage rows before 08:20 "
        "UTC of 2026-12-16 took the one after only); peak RSS includes the interpreter, "
        "Pinocchio and SciPy (*start* column).",
        "",
        "Paths: *streaming* is the library called directly (`data.read_data`, then "
        "`reduce_segments` + ols, or `predict_segment`); *stage* is `run_identify` (ols, "
        "viscous-coulomb friction, rotor inertia, default minimum speed: the log import, "
        "velocity noise, kept-velocity pass, speed mask, stream and params.json, all in the "
        "wall time, read included) and `run_validate` on its parameters (report only, no "
        "plots); *stage, 1 thread* is `run_identify` with the stream's filter thread off "
        "(`identification.streaming.stream.THREADED = False`: W's blocks filtered and folded "
        "in the "
        "main thread; the numbers are the same bit for bit); *dense (old)* is the in-memory "
        "path the stage used before (prepare + regression_system + estimators).",
        "",
        "| N | stage | path | wall (s) | read (s) | N pin calls (s) | ratio | ratio without "
        "read | peak RSS (MB) | start RSS (MB) | raw signals (MB) | run (UTC) | ratios of the "
        "repeats |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in result["runs"]:
        r = row["result"]
        if "error" in r:
            lines.append(f"| {row['n']:.0e} | {row['stage']} | {row['path']} | failed: "
                         f"{r['error']} | | | | | | | | |")
            continue
        lines.append(
            f"| {row['n']:.0e} | {row['stage']} | {row['path']} | {r['wall_s']:.2f} | "
            f"{r['read_s']:.2f} | {r['pin_s']:.2f} | **{r['ratio']:.2f}** | "
            f"{r['ratio_without_read']:.2f} | {r['peak_rss_mb']:.0f} | {r['rss_start_mb']:.0f} | "
            f"{r['raw_signal_mb']:.0f} | {row.get('date_utc', '')[11:16]} | "
            f"{', '.join(f'{x:.2f}' for x in r.get('ratios', [])) or '-'} |")
    for note in result.get("notes", []):
        lines += ["", note]
    growth = result.get("rss_growth")
    if growth:
        lines += ["", "Peak RSS growth per sample between the two largest runs of each path: "
                  + ", ".join(f"{k} {v:.0f} bytes/sample" for k, v in growth.items())
                  + ". " + RSS_NOTE]
    if result.get("findings"):
        lines += ["", "## Where the time goes", "", result["findings"]]
    acc = result["accuracy"]
    lines += ["", "## Accuracy", "",
              "Streaming against the dense path (same data; normwise relative difference of the "
              "base estimates, and of their standard deviations):", "",
              "| rate (Hz) | samples | kept | ols | wls | ridge (GCV) | svd | ols std |",
              "|---|---|---|---|---|---|---|---|"]
    for row in acc["streaming_vs_dense"]:
        lines.append(f"| {row['rate']:.0f} | {row['n']} | {row['n_kept']} | {row['ols']:.1e} | "
                     f"{row['wls']:.1e} | {row['ridge']:.1e} | {row['svd']:.1e} | "
                     f"{row['ols_std']:.1e} |")
    lines += ["", "QR reduction against the normal equations (noise-free, exact derivatives, the "
              "motion scaled down; error of the base estimate relative to the truth):", "",
              "| motion scale | condition number | dense SVD | streaming QR | normal equations |",
              "|---|---|---|---|---|"]
    for row in acc["normal_equations"]:
        lines.append(f"| {row['motion_scale']} | {row['condition_number']:.2e} | "
                     f"{row['dense_svd']:.1e} | {row['reduction_qr']:.1e} | "
                     f"{row['normal_equations']:.1e} |")
    reader = result.get("reader")
    if reader:
        lines += ["", "## CSV reader", "",
                  f"{reader['rows']} rows ({reader['size_mb']:.0f} MB): table reader "
                  f"{reader['reader_s']:.2f} s, `numpy.loadtxt` {reader['loadtxt_s']:.2f} s "
                  f"(ratio {reader['ratio']:.2f}; best of two each, alternating, warm page "
                  "cache). Memory: the table plus one 16 MB block (`loadtxt` on the whole file "
                  "holds its own buffers too)."]
    cli = result.get("cli")
    if cli:
        rows = cli["commands"]
        helps = [name for name in rows if name != "import pinocchio"]
        worst = max(helps, key=lambda name: rows[name]["ratio_median"])
        lines += ["", "## A CLI that starts at once", "",
                  f"Wall time of each command in a fresh process, {cli['repeats']} "
                  f"interleaved runs (run {cli['date_utc']}); the ratio is over "
                  '`python -c "import pinocchio"` in the same runs (target <= 1.5). '
                  "`--help` imports no library (tested with `sys.modules` in a subprocess): "
                  "not even Pinocchio, so it starts faster than the reference.", "",
                  "| command | best (s) | median (s) | ratio (best) | ratio (median) |",
                  "|---|---|---|---|---|"]
        for name, row in rows.items():
            lines.append(f"| `{name}` | {row['best_s']:.3f} | {row['median_s']:.3f} | "
                         f"{row['ratio_best']:.2f} | {row['ratio_median']:.2f} |")
        lines += ["", f"Slowest help: `{worst}`, {rows[worst]['ratio_median']:.2f} times the "
                  "reference (median)."]
    lines += ["", f"Total benchmark time {result['seconds']:.0f} s.", ""]
    return "\n".join(lines)


RSS_NOTE = (
    "The raw signals t, q, tau are 104 bytes/sample. The readers (CSV and NPZ) build one "
    "column-major table, and `read_data` and the log import hand its columns on as views "
    "(no stacked, windowed or resampled copies when none is needed); the limit check and "
    "the velocity noise work one joint at a time; validate accumulates every metric in the "
    "stream (the stage keeps no series without plots; the *streaming* validate rows keep "
    "the predicted and low-passed torques, 96 bytes/sample, as for plots).")


# "Where the time goes" and "Targets" on the benchmark page (from the runs it describes)
FINDINGS = (
    'Profiled with cProfile and tracemalloc on `run_identify` / `run_validate` at 1e5 and 1e6'
    ' samples (the machine is shared: load average 1-4 on its 2 cores during these runs, so '
    'the splits are indicative). Before the issue-12 work (main, 04:17-04:24 UTC: stage '
    'identify 6.00 / 5.06 and validate 5.39 / 4.56 times the Pinocchio calls at 1e5 / 1e6; '
    "peak RSS at 1e6 578 / 638 MB, growth 225 / 308 bytes per sample; the *streaming* rows' "
    '`read_data` peaked at 1505 MB):'
    '\n\n'
    '- **Memory.** The peak was the log import (tracemalloc: 399 bytes per sample at 1e6): '
    'the table read, the stacked q and tau, their windowed copies (made even when the window '
    'kept every row) and the "resampled" copies of an already uniform log. Now the table\'s '
    'columns go on as views (`table_reader.side_by_side`), nothing is copied when no window, '
    'gap, jitter or unwrapping needs it, and the table is freed as soon as nothing uses it: '
    '161 bytes per sample during the import (the table, row numbers and one 16 MB block), 112'
    ' after. The limit check and the velocity noise work one joint at a time (their '
    'temporaries were 120 and 150 bytes per sample above the signals, now 48 and 32). '
    'Validate kept three full series (predicted, low-passed torque, velocities: 144 bytes per'
    ' sample) for its metrics: every metric is now accumulated in the stream '
    '(`MetricsAccumulator` with a per-joint mask for the moving samples, merged per file), '
    'and a series is kept only when plots are drawn. NPZ files are read into one column-major'
    ' table too (memory: the table plus one array).\n- **Time, identify (earlier steps).** At '
    "1e6 the stage had spent 4.8 s in the log import (3.7 s in `loadtxt`'s C parser), 7.7 s "
    'in the stream and 2.7 s would be the Pinocchio calls. Then: the CSV reader makes one '
    "pass instead of three and no longer copies each 16 MB block twice; the regressor's 159 "
    'base entries per sample are copied into the filter block in runs of 256 rows (0.68 -> '
    "0.20 microseconds per sample); and W's blocks are filtered and folded in a second thread"
    ' while the main thread calls Pinocchio (one consumer, in order: bit-identical factors, '
    "tested).\n- **Time, identify: W's filter (this run).** W's 159 base entries and the 6 "
    'torques were low-passed by lfilter (`ba` form) over every sample, forward and backward: '
    'about 10-15 ns per sample and channel and pass, 1.2 times the Pinocchio calls when no '
    'second core was free, though only every 20th sample (the kept rows) is used. Now '
    '`block_filter.SampledFiltFilt` does both passes as block matrix products over all '
    'channels at once, for second-order sections (well-conditioned states, where the `ba` '
    "form's state jump was off by up to 6e-7 of the signal): a block of 260 samples is "
    "reduced by one product to 22 numbers per channel (the forward and backward states' "
    "inputs, the 13 kept rows' inputs, the last forward output), only the 4 states per "
    'channel and pass are carried from block to block, and only the kept rows are formed. On '
    '165 channels: 3.6-4 ns per sample and channel for everything, against 15-23 ns for '
    "lfilter's two passes (same process, loaded machine). In the 1e5 profile (one thread) W's"
    " filter took 0.10 s where lfilter's passes took 0.61 s (Pinocchio calls about 0.6 s); at"
    ' 1e6, 0.49 s. The positions keep a per-channel recursion (`BlockFiltFilt`, now '
    '`sosfilt`: every sample is needed and they are differentiated twice, which multiplies '
    "round-off by 4 / dt^2, so they get the dense path's own numbers bit for bit). The dense "
    'path (`data.lowpass`) is `sosfiltfilt` with the same padding; the sampled rows equal it '
    'to 2e-13 of the signal at 1 kHz, 5 Hz, order 4, decimation 20 (as close to an '
    'extended-precision filter as `sosfiltfilt` itself, 1.1e-13 against 1.2e-13; the old `ba`'
    ' filtfilt was 3e-10 off), and the streamed estimates equal the dense ones to 6e-14 '
    '(accuracy table below, was 6e-11). Old against new in the same session, alternating '
    'fresh processes (08:00-08:10 UTC, load 1-3): stage identify at 1e5 median ratio 4.28 -> '
    '3.46 (5 runs each; wall 1.16 -> 1.01 s), one thread 4.21 -> 3.37; at 1e6 4.61 -> 3.42 (3'
    ' runs; wall 12.8 -> 9.9 s), one thread 4.13 -> 3.43 (wall 11.7 -> 10.6 s).\n- **Time, '
    'validate.** The friction and rotor-inertia torques are added per joint instead of '
    'multiplying the (mostly zero) extra columns (0.34 s at 1e5 before, now negligible); the '
    "kept-velocity pass is gone (the moving mask comes from the stream's own velocities). "
    'Validate needs every sample, so its filters stay per-channel recursions; `sosfilt` is '
    '10-30 % slower per sample than `lfilter` on 6 channels (about 0.1 s at 1e6), within the '
    'noise: old against new at 1e6, alternating fresh processes (08:17-08:21 UTC, load '
    '2.6-2.8), wall 10.07, 9.05, 9.80 s against 9.09, 9.56, 10.77 s (the ratios, 2.06-2.82 '
    'against 2.86-3.57, moved mostly with the Pinocchio reference, 2.7-4.4 s in the same '
    'runs: hence the reference is now measured before and after the work, as for the '
    'streaming rows).\n- **Time: the batch regressor (10:15 run).** After the filter, the '
    'regressor was the largest part: in the 1e6 profile (one thread, 10.1 s) 4.2 s, of which '
    'about 3 s were the Pinocchio calls and the rest the copies of their results '
    '(`rigid[k] = ...`, 0.6 microseconds per sample, and the gather of the 143 rigid base '
    'entries, 0.35-0.5). The stream now computes its channels with '
    '`identification.regressor.batch.BatchEntries`: the regressor of a whole block of samples '
    'at once, a compiled straight-line numpy program of the recursion (see '
    '`docs/design/excitation.md`), each channel written straight into its column of the '
    'column-major filter block, so there are no copies; about 0.35 times the Pinocchio calls '
    'on 4096-sample chunks. The first samples of each stream are checked against Pinocchio '
    "(the structural zeros, and the channels to 1e-9; a disagreement hands the stream to "
    "Pinocchio's regressor). Validate's torques come from `BatchTorques` (W theta without "
    "forming W). Models with joints the batch regressor does not take keep Pinocchio, one "
    "sample at a time (tested to give the same estimates to 1e-12). The *streaming* identify "
    'at 1e6 went from 3.09 to 1.63 times the Pinocchio calls (without the read 2.01 -> 0.62).'
    '\n- **Memory: the burst mask.** The stage at 1e7 peaked at 2.65 GB (254 bytes per '
    'sample) in the dense low-pass of all the torques for the burst mask (`sosfiltfilt` '
    'pads and copies the whole (N, 6) array several times); it now filters one joint at a '
    'time (the same numbers bit for bit): 1.69 GB, 156 bytes per sample; 350 MB at 1e6 '
    '(was 470).'
    '\n- **What is left, and why.** At 1e6 with a CSV the parse is now the largest part: '
    "`loadtxt` about 200 ns per number, 1.0-1.2 times the Pinocchio calls. numpy's other "
    'parsers were 10-60 % slower (`numpy.fromstring` on a whole block, checked per line, was '
    'measured at 10:05 UTC: 0.20 s against 0.17 s for a 16 MB block), and no faster parser is '
    "among the allowed packages: pandas 3.1's `read_csv`, C engine, measured in a separate "
    "environment at 08:36 UTC, parsed the same 1e6-row file in 0.63 s against `loadtxt`'s "
    '2.72 s, best of three each, the same numbers bit for bit; with the stage now at about 2 '
    'times the Pinocchio calls that is not worth a new dependency of some 60 MB. An NPZ reads '
    'in 0.1-0.2 times. Computing the regressor only at decimated samples would need the '
    "states, not W's columns, filtered: a different estimator (parallel filtering exists "
    'because W is nonlinear in q and dq), so not done.'
    '\n\n'
    '**Targets.** Re-measured at 10:15-10:23 UTC (load average 1-2: the Pinocchio reference '
    'moved between 2.9 and 5.2 s for 1e6 calls within these minutes), three fresh processes '
    'per row at 1e4-1e6 (all three ratios in the last column; the row shows the lowest), one '
    'at 1e7: stage identify 2.35 (median 2.40) at 1e5, 1.67 (median 2.39) at 1e6 with a CSV, '
    '1.07 at 1e7 from an NPZ; one thread 1.96 / 1.64 / 0.94; validate 2.07 / 2.00 / 0.74 '
    '(medians 2.08 and 2.04). The run of 09:57 UTC, on a quieter machine, gave the same '
    'picture: identify 2.12 / 2.16 (medians 2.18 and 2.18), validate 1.98 / 1.97. So every '
    'stage ratio is below the target of 3 at 1e5 and above, in the median too (at 08:23, '
    'before the batch regressor, the medians were 2.57 / 3.30 for identify and 3.02 / 2.89 '
    'for validate). Peak RSS at 1e6: 350 MB identify, 334 MB validate (target <= 1 GB); growth'
    ' per sample of the stages 156-158 bytes (target about 200). At 1e4 the fixed costs '
    '(base parameters, plans, the file hash, the compiled program: 42 ms for Panda, cached '
    'per model) still show: 3.6-4.8 times.'
)


def rss_growth(runs: list[dict[str, Any]]) -> dict[str, float]:
    """Peak RSS growth (bytes per sample) between the two largest runs of each stage and
    streamed path (N of the file, not of the kept samples)."""
    out = {}
    for path in ("streaming", "stage", "stage, 1 thread"):
        for stage in ("identify", "validate"):
            rows = [r for r in runs if r["path"] == path and r["stage"] == stage
                    and "error" not in r["result"]]
            if len(rows) >= 2:
                a, b = rows[-2], rows[-1]
                out[f"{stage} ({path})"] = ((b["result"]["peak_rss_mb"]
                                             - a["result"]["peak_rss_mb"]) * 2**20
                                            / (b["n"] - a["n"]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=float, default=1e7, help="largest N (default 1e7)")
    parser.add_argument("--dense-max-n", type=float, default=1e5,
                        help="largest N for the old dense path (default 1e5)")
    parser.add_argument("--sizes", default=None,
                        help="comma-separated N to run (default: 1e4, 1e5, 1e6, 1e7 up to --max-n)")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other sizes, the accuracy and reader results of the "
                        "existing docs/benchmarks/scale.json (re-measure only --sizes)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="runs of each measurement (fresh processes); the row keeps the one "
                        "with the lowest ratio and lists all ratios (default 1)")
    parser.add_argument("--accuracy", action="store_true",
                        help="with --merge: re-measure the accuracy tables too (they are "
                        "kept otherwise)")
    parser.add_argument("--out", default=None, help="scratch folder (default: a temporary one)")
    parser.add_argument("--cli-only", action="store_true",
                        help="only measure the CLI start-up (kept with the other results of "
                        "scale.json)")
    parser.add_argument("--render", action="store_true",
                        help="only rewrite docs/benchmarks/scale.md from scale.json (and "
                        "the findings text in both from this script)")
    parser.add_argument("--child", nargs=2, metavar=("MODE", "PATH"), help=argparse.SUPPRESS)
    add_output_options(parser)
    args = parser.parse_args()
    if args.child:
        mode, target = args.child
        if mode.startswith("write:"):
            write_data_file(Path(target), int(mode.split(":")[1]))
            print(json.dumps({"written": target}))
        else:
            print(json.dumps(child(Path(target), mode)))
        return
    if args.render:
        from identification.io.atomic import atomic_write_json, atomic_write_text

        docs = ROOT / "docs" / "benchmarks"
        result = json.loads((docs / "scale.json").read_text())
        result["findings"] = FINDINGS
        result["rss_growth"] = rss_growth(result["runs"])
        atomic_write_json(docs / "scale.json", result)
        atomic_write_text(docs / "scale.md", markdown(result))
        return
    say = progress(args)
    started = time.perf_counter()
    if args.cli_only:
        from identification.io.atomic import atomic_write_json, atomic_write_text

        docs = ROOT / "docs" / "benchmarks"
        result = json.loads((docs / "scale.json").read_text())
        say("bench_scale: CLI start-up")
        result["cli"] = cli_startup()
        atomic_write_json(docs / "scale.json", result)
        atomic_write_text(docs / "scale.md", markdown(result))
        report_results(args, result["cli"], [f"wrote {docs / 'scale.md'}"])
        return
    result: dict[str, Any] = {"machine": machine_info(), "runs": [], "notes": []}
    sizes = [n for n in (10_000, 100_000, 1_000_000, 10_000_000) if n <= args.max_n]
    if args.sizes:
        sizes = [int(float(v)) for v in args.sizes.split(",")]
    docs = ROOT / "docs" / "benchmarks"
    previous: dict[str, Any] = {}
    if args.merge and (docs / "scale.json").is_file():
        previous = json.loads((docs / "scale.json").read_text())
        result["runs"] = [r for r in previous.get("runs", []) if r["n"] not in sizes]
        result["earlier_machine"] = previous.get("machine")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.out) if args.out else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        for n in sizes:
            path = folder / (f"data_{n}.npz" if n >= 10_000_000 else f"data_{n}.csv")
            say(f"bench_scale: writing {path.name}")
            written = run_child(path, f"write:{n}")  # in its own process: RSS stays low here
            if "error" in written:
                raise SystemExit(f"bench_scale: could not write {path}: {written['error']}")
            runs = [("identify", "streaming", "identify"), ("validate", "streaming", "validate"),
                    ("identify", "stage", "stage-identify"),
                    ("identify", "stage, 1 thread", "stage-identify-1t"),
                    ("validate", "stage", "stage-validate")]
            if n <= args.dense_max_n:
                runs.append(("identify", "dense (old)", "dense"))
            for stage, label, mode in runs:
                say(f"bench_scale: N = {n:.0e}, {stage} ({label})")
                tries = [run_child(path, mode) for _ in range(max(1, args.repeats))]
                good = [t for t in tries if "error" not in t]
                r = min(good, key=lambda t: t["ratio"]) if good else tries[0]
                if len(good) > 1:  # best of the repeats; all ratios kept
                    r = {**r, "ratios": [t["ratio"] for t in good]}
                result["runs"].append({"n": n, "stage": stage, "path": label, "result": r,
                                       "date_utc": result["machine"]["date_utc"]})
                say(f"bench_scale:   {json.dumps({k: v for k, v in r.items() if k != 'values'})}")
            if n == 1_000_000:
                say("bench_scale: CSV reader rate")
                result["reader"] = reader_rate(path)
            path.unlink()
    result["runs"].sort(key=lambda r: r["n"])
    if "reader" not in result and "reader" in previous:
        result["reader"] = previous["reader"]
    if max(r["n"] for r in result["runs"]) < 1e7:
        result["notes"].append(f"N = 1e7 not run in this benchmark (--max-n {args.max_n:.0e}).")
    result["rss_growth"] = rss_growth(result["runs"])
    result["findings"] = FINDINGS
    say("bench_scale: CLI start-up")
    result["cli"] = cli_startup()
    if "accuracy" in previous and not args.accuracy:
        result["accuracy"] = previous["accuracy"]
    else:
        say("bench_scale: accuracy")
        result["accuracy"] = accuracy()
    result["seconds"] = time.perf_counter() - started
    from identification.io.atomic import atomic_write_json, atomic_write_text
    from identification.io.json_file import to_jsonable

    result = to_jsonable(result)
    atomic_write_json(docs / "scale.json", result)
    atomic_write_text(docs / "scale.md", markdown(result))
    summary = [f"N={r['n']:.0e} {r['stage']} {r['path']}: ratio {r['result'].get('ratio', 0):.2f}, "
               f"peak RSS {r['result'].get('peak_rss_mb', 0):.0f} MB" for r in result["runs"]]
    report_results(args, result, summary + [f"wrote {docs / 'scale.md'}"])


if __name__ == "__main__":
    main()
