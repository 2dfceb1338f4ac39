"""Benchmark the identification stage on the HUBO arm.

1. Noise-free data with exact derivatives (paper Table III trajectory): base parameter
   recovery and the torque error on a different validation trajectory, per estimator.
2. Torque noise only: Monte Carlo standard deviation of every base estimate against
   the Cramer-Rao bound sigma^2 (W^T W)^-1.
3. Position and torque noise with numerically estimated derivatives: bias and RMS
   error per estimator (rigid body only, and with friction + rotor inertia), and the
   effect of the cut-off.
4. Time to identify from 10 000 samples.

Writes docs/benchmarks/identification.md and docs/benchmarks/identification.json.

    /tmp/venv/bin/python scripts/bench_identification.py [--quick] [--out DIR] [--quiet] [--json]
"""

from __future__ import annotations

import os

# One BLAS thread: on a shared 2-core machine OpenBLAS's threads fight over the cores
# and the tall least-squares solves get up to 10x slower (see section 4). Set
# HUBO_BENCH_BLAS_THREADS to change it.
os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
from bench_common import (  # noqa: E402
    add_output_options,
    machine_info,
    progress,
    report_results,
)

from hubo_arm.robot import Robot, load_robot
from hubo_arm.stages.excite import table3_trajectory
from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure, true_friction
from identification.estimation.estimators import estimate, truncated_svd
from identification.io.atomic import atomic_write_json, atomic_write_text
from identification.io.json_file import to_jsonable
from identification.logs.data import ExperimentData, prepare, regression_system
from identification.logs.measurement import simulate_measurement
from identification.regressor.base_parameters import BaseParameters, compute_base_parameters
from identification.regressor.observation import ColumnSet, observation_matrix, stack_torques
from identification.trajectories.fourier import FourierTrajectory, centred_offsets

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("ols", "wls", "ridge", "svd")


def validation_trajectory(robot: Robot, seed: int = 7, fraction: float = 0.6) -> FourierTrajectory:
    """An arbitrary 5-harmonic, 10 s trajectory within the excitation limits (paper Fig. 8)."""
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi / 10.0
    a, b = rng.standard_normal((2, 5, robot.nv))
    t = np.linspace(0.0, 10.0, 2001)
    span = FourierTrajectory(np.zeros(robot.nv), a, b, omega).zero_mean_positions(t)
    scale = fraction * (robot.q_exc_upper - robot.q_exc_lower) / np.ptp(span, axis=0)
    shape = FourierTrajectory(np.zeros(robot.nv), a * scale, b * scale, omega)
    q0 = centred_offsets(shape, robot.q_exc_lower, robot.q_exc_upper, t)
    return FourierTrajectory(q0, a * scale, b * scale, omega)


def relative_errors(values: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """|estimate - truth| / |truth| per parameter."""
    return np.abs(values - truth) / np.abs(truth)


# ---------------------------------------------------------------- 0. classification


def paper_chain_model(robot: Robot, rng: np.random.Generator) -> pin.Model:
    """The paper's kinematics (yaw, pitch, roll at the shoulder, then elbow pitch, wrist yaw,
    wrist pitch) with HUBO's lengths, every shoulder frame at the point where the three
    shoulder axes meet (as D-H frames are), and random physically valid inertias."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, pin.neutral(robot.model))
    origin = {name: data.oMi[j].translation.copy() for j, name in
              enumerate(robot.model.names) if j > 0}
    shoulder = np.array([origin["LSP"][0], origin["LSR"][1], origin["LSR"][2]])
    chain = [("LSY", pin.JointModelRZ(), shoulder), ("LSP", pin.JointModelRY(), shoulder),
             ("LSR", pin.JointModelRX(), shoulder), ("LEP", pin.JointModelRY(), origin["LEP"]),
             ("LWY", pin.JointModelRZ(), origin["LWY"]), ("LWP", pin.JointModelRY(), origin["LWP"])]
    model = pin.Model()
    parent, previous = 0, np.zeros(3)
    for name, joint, position in chain:
        parent = model.addJoint(parent, joint, pin.SE3(np.eye(3), position - previous), name)
        a = rng.standard_normal((3, 3))
        inertia = 0.01 * (a @ a.T + np.eye(3))
        model.appendBodyToJoint(parent, pin.Inertia(rng.uniform(0.2, 1.5),
                                                    0.05 * rng.standard_normal(3), inertia),
                                pin.SE3.Identity())
        previous = position
    model.gravity = pin.Motion(np.array([0, 0, -9.81, 0, 0, 0]))
    return model


def groups(base: BaseParameters) -> dict[str, Any]:
    """Two readings of the paper's three groups.

    ``column_test``: the test the paper states (zero column: unidentifiable; removing the
    column keeps the rank: in combination; else fully identifiable). ``base_reading``: the
    reading its lists follow (base column: identifiable; regrouped non-zero column:
    combination; zero column: unidentifiable).
    """
    test = base.classification()
    nonzero = np.any(base.beta != 0.0, axis=0)
    regrouped = [base.column_names[i] for c, i in enumerate(base.dependent_indices) if nonzero[c]]
    zero = [base.column_names[i] for c, i in enumerate(base.dependent_indices) if not nonzero[c]]
    return {
        "n_base": base.n_base,
        "column_test": {kind: [n for n in base.column_names if test[n] == kind]
                        for kind in ("identifiable", "combination", "unidentifiable")},
        "base_reading": {"identifiable": base.names, "combination": regrouped,
                         "unidentifiable": zero},
        "expressions": dict(zip(base.names, base.expressions(), strict=True)),
    }


def classification(robot: Robot, rng: np.random.Generator) -> dict[str, Any]:
    hubo = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    paper = paper_chain_model(robot, rng)
    limits = np.full(paper.nv, np.pi)
    paper_base = compute_base_parameters(paper, -limits, limits)
    return {"hubo_chain": groups(hubo), "paper_chain": groups(paper_base),
            "paper_chain_joints": ["LSY", "LSP", "LSR", "LEP", "LWY", "LWP"]}


# ---------------------------------------------------------------- 1. noise-free


def noise_free(robot: Robot, base: BaseParameters, excite, check) -> dict[str, Any]:
    truth = base.project(robot.parameters())
    data = simulate_measurement(robot.model, excite, robot.joint_names, rate=100.0,
                                with_derivatives=True)
    w_full = observation_matrix(robot.model, robot.data, data.q, data.dq, data.ddq)
    w = base.base_regressor(w_full)
    tau = stack_torques(data.tau)
    vdata = simulate_measurement(robot.model, check, robot.joint_names, rate=100.0,
                                 with_derivatives=True)
    w_check = observation_matrix(robot.model, robot.data, vdata.q, vdata.dq, vdata.ddq)
    out: dict[str, Any] = {"n_samples": data.n_samples, "n_base": base.n_base,
                           "peak_torque": float(np.abs(data.tau).max()),
                           "peak_torque_validation": float(np.abs(vdata.tau).max()),
                           "methods": {}}
    for method in METHODS:
        est = estimate(method, w, tau, robot.nv)
        theta = base.standard_from_base(est.base_values)
        rel = relative_errors(est.base_values, truth)
        out["methods"][method] = {
            "max_relative_error": float(rel.max()),
            "worst_parameter": base.names[int(np.argmax(rel))],
            "max_fit_error": float(np.abs(w @ est.base_values - tau).max()),
            "max_validation_error": float(np.abs(w_check @ theta - stack_torques(vdata.tau)).max()),
            "condition_number": est.condition_number,
            **({"epsilon": est.extras["epsilon"]} if method == "ridge" else {}),
        }
    # eq. 25 as the paper writes it: truncated SVD of the full, rank-deficient W,
    # the minimum-norm full vector, then its base projection
    full = truncated_svd(w_full, tau, robot.nv, rtol=1e-10)
    projected = base.project(full.base_values)
    out["methods"]["svd_full_W"] = {
        "rank": full.extras["rank"],
        "max_relative_error": float(relative_errors(projected, truth).max()),
        "max_validation_error": float(np.abs(w_check @ full.base_values
                                             - stack_torques(vdata.tau)).max()),
    }
    return out


# ---------------------------------------------------------------- 2. Cramer-Rao


def cramer_rao(robot: Robot, base: BaseParameters, excite, runs: int, sigma: float,
               rng: np.random.Generator) -> dict[str, Any]:
    truth = base.project(robot.parameters())
    data = simulate_measurement(robot.model, excite, robot.joint_names, rate=100.0,
                                with_derivatives=True)
    w = base.base_regressor(observation_matrix(robot.model, robot.data, data.q, data.dq,
                                               data.ddq))
    tau = stack_torques(data.tau)
    crb_std = np.sqrt(np.diag(sigma**2 * np.linalg.inv(w.T @ w)))
    out: dict[str, Any] = {"sigma": sigma, "n_samples": data.n_samples, "methods": {}}
    for method in METHODS:
        n_runs = runs if method in ("ols", "svd") else max(runs // 2, 100)
        values, stds = [], []
        started = time.perf_counter()
        for _ in range(n_runs):
            est = estimate(method, w, tau + sigma * rng.standard_normal(tau.shape), robot.nv)
            values.append(est.base_values)
            stds.append(est.base_std)
        seconds = time.perf_counter() - started
        values = np.array(values)
        ratio = values.std(axis=0, ddof=1) / crb_std
        bias = (values.mean(axis=0) - truth) / crb_std
        reported = np.mean(stds, axis=0) / crb_std
        out["methods"][method] = {
            "runs": n_runs,
            "std_over_crb_min": float(ratio.min()),
            "std_over_crb_max": float(ratio.max()),
            "within_20_percent": bool(np.all(np.abs(ratio - 1) < 0.2)),
            "max_abs_bias_over_crb": float(np.abs(bias).max()),
            "reported_std_over_crb_min": float(reported.min()),
            "reported_std_over_crb_max": float(reported.max()),
            "seconds_per_run": seconds / n_runs,
            "ratio": ratio.tolist(),
        }
    out["names"] = base.names
    out["crb_std"] = crb_std.tolist()
    return out


# ---------------------------------------------------------------- 3. differentiation


def position_noise_study(robot: Robot, excite, runs: int, rng: np.random.Generator,
                         sigma_q: float, sigma_tau: float, friction: bool,
                         cutoffs: tuple[float, ...]) -> dict[str, Any]:
    columns = ColumnSet(friction=friction, armature=friction)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    joint_friction = true_friction(robot, friction, friction)
    extra = joint_friction.column_values(columns) if joint_friction else np.zeros(0)
    truth = base.project(np.concatenate([robot.parameters(), extra]))
    rate = 200.0
    results: dict[str, Any] = {"sigma_q": sigma_q, "sigma_tau": sigma_tau, "rate": rate,
                               "periods": 2, "friction_and_armature": friction,
                               "n_base": base.n_base, "cutoffs": {}}
    # a reference scale per parameter: the CRB std with exact derivatives, torque noise only
    exact = simulate_measurement(robot.model, excite, robot.joint_names, rate=rate, periods=2,
                                 friction=joint_friction, with_derivatives=True)
    w_exact = base.base_regressor(observation_matrix(robot.model, robot.data, exact.q,
                                                     exact.dq, exact.ddq, columns))
    crb = np.sqrt(np.diag(sigma_tau**2 * np.linalg.inv(w_exact.T @ w_exact)))
    for cutoff in cutoffs:
        errors: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
        z_scores: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
        for _ in range(runs):
            data = simulate_measurement(robot.model, excite, robot.joint_names, rate=rate,
                                        periods=2, torque_noise=sigma_tau,
                                        position_noise=sigma_q, friction=joint_friction,
                                        rng=rng)
            prepared = prepare(ExperimentData(data.t, data.q, data.tau, data.joint_names),
                               cutoff=cutoff)
            w, tau = regression_system(robot.model, robot.data, prepared, columns)
            w_base = base.base_regressor(w)
            for method in METHODS:
                est = estimate(method, w_base, tau, robot.nv)
                est = est.with_variance_scaled(prepared.variance_inflation)
                errors[method].append(est.base_values - truth)
                z_scores[method].append((est.base_values - truth) / est.base_std)
        entry: dict[str, Any] = {}
        for method in METHODS:
            e = np.array(errors[method])
            bias = e.mean(axis=0)
            rms = np.sqrt(np.mean(e**2, axis=0))
            entry[method] = {
                "bias_over_crb_median": float(np.median(np.abs(bias) / crb)),
                "bias_over_crb_max": float(np.max(np.abs(bias) / crb)),
                "worst_bias_parameter": base.names[int(np.argmax(np.abs(bias) / crb))],
                "rms_over_crb_median": float(np.median(rms / crb)),
                "rms_over_crb_max": float(np.max(rms / crb)),
                "relative_rms_well_determined_median": float(np.median(
                    (rms / np.abs(truth))[np.abs(truth) > 100 * crb])),
                "n_well_determined": int(np.sum(np.abs(truth) > 100 * crb)),
                "reported_std_z_rms": float(np.sqrt(np.mean(np.array(z_scores[method]) ** 2))),
                "bias": bias.tolist(),
                "rms": rms.tolist(),
            }
        results["cutoffs"][str(cutoff)] = entry
    results["names"] = base.names
    results["truth"] = truth.tolist()
    results["crb_std_exact_derivatives"] = crb.tolist()
    results["runs"] = runs
    return results


# ---------------------------------------------------------------- 4. timing


def timing(robot: Robot, excite, folder: Path) -> dict[str, Any]:
    traj = folder / "traj.json"
    traj.write_text(json.dumps(excite.to_dict() | {"joint_names": robot.joint_names}))
    out: dict[str, Any] = {}
    # 10 000 samples: 100 Hz over 10 periods of 10 s
    run_measure(robot, traj, folder / "exact.csv", ideal=True, rate=100.0, periods=10,
                with_derivatives=True, torque_noise=0.05)
    run_measure(robot, traj, folder / "noisy.csv", ideal=True, with_derivatives=False,
                rate=100.0, periods=10, torque_noise=0.05,
                position_noise=1e-4, friction=True, armature=True)
    for label, name, friction in (("exact derivatives", "exact.csv", False),
                                  ("estimated derivatives, friction + armature", "noisy.csv",
                                   True)):
        for method in METHODS:
            best = float("inf")
            for _ in range(3):
                started = time.perf_counter()
                run_identify(robot, folder / name, folder / "params.json", method=method,
                             friction=friction, armature=friction)
                best = min(best, time.perf_counter() - started)
            out.setdefault(label, {})[method] = best
    # the command line as a user runs it (new process: imports included), with one BLAS
    # thread (hubo_arm's default) and with one per core
    cores = str(os.cpu_count() or 1)
    for label, threads in (("cli, 1 BLAS thread", "1"), ("cli, 1 BLAS thread per core", cores)):
        env = dict(os.environ)
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = threads
        times = []
        for _ in range(3):
            started = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hubo_arm", "identify", "--data",
                            str(folder / "exact.csv"), "--out", str(folder / "cli.json"),
                            "--quiet"], check=True, env=env)
            times.append(time.perf_counter() - started)
        out[label] = {"best": min(times), "median": float(np.median(times))}
    out["load_average_after"] = list(os.getloadavg())
    q, dq, ddq = (np.random.default_rng(0).standard_normal((10000, robot.nv)) for _ in range(3))
    started = time.perf_counter()
    observation_matrix(robot.model, robot.data, q, dq, ddq)
    out["observation_matrix_10000_samples"] = time.perf_counter() - started
    started = time.perf_counter()
    compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    out["base_parameters"] = time.perf_counter() - started
    return out


# ---------------------------------------------------------------- report


def fmt(x: float) -> str:
    return f"{x:.3g}"


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The issue's targets, met or not, from this run's numbers."""
    nf = result["noise_free"]["methods"]
    cr = result["cramer_rao"]["methods"]
    tm = result["timing"]
    worst_validation = max(nf[m]["max_validation_error"] for m in METHODS)
    worst_relative = max(nf[m]["max_relative_error"] for m in METHODS)
    ratios = [v for m in ("ols", "svd") for v in (cr[m]["std_over_crb_min"],
                                                  cr[m]["std_over_crb_max"])]
    slowest = max(tm[label][m] for label in ("exact derivatives",
                                             "estimated derivatives, friction + armature")
                  for m in METHODS)

    def verdict(ok: bool) -> str:
        return "met" if ok else "NOT met"

    return [
        f"- Noise-free, exact derivatives: largest validation torque error over the four "
        f"estimators {worst_validation:.2g} N m (target < 1e-9: "
        f"{verdict(worst_validation < 1e-9)}); largest relative base parameter error "
        f"{worst_relative:.2g} (target < 1e-8: {verdict(worst_relative < 1e-8)}).",
        f"- Torque noise only: OLS / SVD Monte Carlo std over the Cramer-Rao bound between "
        f"{min(ratios):.3f} and {max(ratios):.3f} for every base parameter (target within "
        f"20%: {verdict(all(cr[m]['within_20_percent'] for m in METHODS))} for all four "
        "estimators).",
        f"- Identification from 10 000 samples: at most {slowest:.2f} s in-process for any "
        "estimator and data kind.",
    ]


def markdown(result: dict[str, Any]) -> str:
    m = result["machine"]
    nf = result["noise_free"]
    cr = result["cramer_rao"]
    lines = [
        "# Identification benchmark (HUBO arm)",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}), Python {m['python']}, "
        f"Pinocchio {m['pinocchio']}, NumPy {m['numpy']}. Total run time "
        f"{result['seconds']:.0f} s. Produced by `scripts/bench_identification.py`"
        + (" with `--quick`" if result["quick"] else "") + "; raw numbers in "
        "`identification.json`.",
        "",
        "## Summary",
        "",
        *summary_lines(result),
        "",
        "Identification trajectory: the paper's Table III coefficients (5 harmonics, 10 s "
        "period, offsets centred in the excitation limits). Validation trajectory: an "
        "arbitrary 5-harmonic, 10 s trajectory within the same limits (seeded). "
        f"{nf['n_base']} base parameters (rigid body).",
        "",
        "## 0. Classification of the standard parameters",
        "",
        "Counts per group, two readings (see docs/design/identification.md): the column test "
        "the paper states, and the reading its lists follow (base / regrouped / zero column). "
        "'paper chain' is a model with the paper's joint order (shoulder yaw first, all three "
        "shoulder frames at the axes' intersection like D-H frames), HUBO's lengths and random "
        "inertias.",
        "",
        "| model | base parameters | column test: identifiable / combination / unidentifiable "
        "| base reading: base / regrouped / zero |",
        "|---|---|---|---|",
        *[f"| {label} | {c['n_base']} | "
          + " / ".join(str(len(c["column_test"][k])) for k in ("identifiable", "combination",
                                                               "unidentifiable"))
          + " | " + " / ".join(str(len(c["base_reading"][k])) for k in
                               ("identifiable", "combination", "unidentifiable")) + " |"
          for label, c in (("HUBO chain (LSP first)", result["classification"]["hubo_chain"]),
                           ("paper chain (LSY first)", result["classification"]["paper_chain"]))],
        "",
        "Paper chain, zero columns: "
        + ", ".join(result["classification"]["paper_chain"]["base_reading"]["unidentifiable"])
        + ". Regrouped: "
        + ", ".join(result["classification"]["paper_chain"]["base_reading"]["combination"])
        + ". HUBO chain, zero columns: "
        + ", ".join(result["classification"]["hubo_chain"]["base_reading"]["unidentifiable"])
        + ". Regrouped: "
        + ", ".join(result["classification"]["hubo_chain"]["base_reading"]["combination"]) + ".",
        "",
        "## 1. Noise-free data, exact derivatives",
        "",
        f"{nf['n_samples']} samples at 100 Hz (one period); peak torque "
        f"{nf['peak_torque']:.3g} N m (validation {nf['peak_torque_validation']:.3g} N m). "
        "Targets: validation torque error < 1e-9 N m, base parameters to relative error "
        "< 1e-8.",
        "",
        "| estimator | max relative error of base parameters (worst) | max fit error (N m) "
        "| max validation torque error (N m) |",
        "|---|---|---|---|",
    ]
    for method in METHODS:
        r = nf["methods"][method]
        extra = f", GCV epsilon {r['epsilon']:.2g}" if method == "ridge" else ""
        lines.append(f"| {method}{extra} | {fmt(r['max_relative_error'])} "
                     f"({r['worst_parameter']}) | {fmt(r['max_fit_error'])} | "
                     f"{fmt(r['max_validation_error'])} |")
    full = nf["methods"]["svd_full_W"]
    lines += [
        f"| eq. 25 on the full W (rank {full['rank']} of 60, minimum-norm vector, projected "
        f"on the base) | {fmt(full['max_relative_error'])} | | "
        f"{fmt(full['max_validation_error'])} |",
        "",
        f"Condition number of the base regressor on this trajectory: "
        f"{nf['methods']['ols']['condition_number']:.4g}.",
        "",
        "## 2. Torque noise only: Monte Carlo against the Cramer-Rao bound",
        "",
        f"Gaussian torque noise sigma = {cr['sigma']} N m on every joint, exact derivatives, "
        f"{cr['n_samples']} samples. Ratio of the Monte Carlo standard deviation of each base "
        "estimate to the bound sqrt(diag(sigma^2 (W^T W)^-1)); target: every ratio within "
        "20% of 1. Bias in units of the bound; 'reported' is the estimator's own std "
        "(from the residuals) over the bound.",
        "",
        "| estimator | runs | MC std / CRB (min .. max) | all within 20% | max abs bias / CRB "
        "| reported std / CRB (min .. max) |",
        "|---|---|---|---|---|---|",
    ]
    for method in METHODS:
        r = cr["methods"][method]
        lines.append(
            f"| {method} | {r['runs']} | {r['std_over_crb_min']:.3f} .. "
            f"{r['std_over_crb_max']:.3f} | {'yes' if r['within_20_percent'] else 'no'} | "
            f"{r['max_abs_bias_over_crb']:.3f} | {r['reported_std_over_crb_min']:.3f} .. "
            f"{r['reported_std_over_crb_max']:.3f} |")
    for letter, key, title in (
            ("a", "position_noise", "rigid body only"),
            ("b", "position_noise_large", "rigid body only, 10x the position noise"),
            ("c", "position_noise_friction", "with friction and rotor inertia")):
        st = result[key]
        lines += [
            "",
            f"## 3{letter}. Position + torque noise, estimated derivatives ({title})",
            "",
            f"sigma_q = {st['sigma_q']} rad, sigma_tau = {st['sigma_tau']} N m, "
            f"{st['rate']:g} Hz over {st['periods']} periods, {st['runs']} runs per cut-off; "
            "Butterworth order 4 zero-phase, central differences, parallel filtering of "
            "the regressor columns, default trimming and decimation. "
            f"{st['n_base']} base parameters. Errors in units of the Cramer-Rao std with "
            "exact derivatives (torque noise only); 'z RMS' is the RMS of (estimate - truth) "
            "/ reported std (1 means honest error bars).",
            "",
            "| cut-off (Hz) | estimator | abs bias / CRB: median, max (worst) | RMS error / CRB: "
            "median, max | median relative RMS error, parameters with abs(truth) > 100 CRB "
            "(how many) | z RMS |",
            "|---|---|---|---|---|---|",
        ]
        for cutoff, entry in st["cutoffs"].items():
            for method in METHODS:
                r = entry[method]
                lines.append(
                    f"| {cutoff} | {method} | {r['bias_over_crb_median']:.2f}, "
                    f"{r['bias_over_crb_max']:.2f} ({r['worst_bias_parameter']}) | "
                    f"{r['rms_over_crb_median']:.2f}, {r['rms_over_crb_max']:.2f} | "
                    f"{r['relative_rms_well_determined_median']:.2g} "
                    f"({r['n_well_determined']}) | {r['reported_std_z_rms']:.2f} |")
    tm = result["timing"]
    lines += [
        "",
        "## 4. Time to identify from 10 000 samples",
        "",
        "Whole `run_identify` call (read CSV, validate, estimate derivatives when needed, base "
        "parameters, observation matrix, estimate, write params.json), best of 3, seconds.",
        "",
        "| data | " + " | ".join(METHODS) + " |",
        "|---|" + "---|" * len(METHODS),
    ]
    for label in ("exact derivatives", "estimated derivatives, friction + armature"):
        lines.append(f"| {label} | " + " | ".join(f"{tm[label][m]:.2f}" for m in METHODS) + " |")
    lines += [
        "",
        "`hubo-arm identify --data exact.csv` (OLS, exact derivatives) as a new process, "
        "imports included, best / median of 3: one BLAS thread "
        f"{tm['cli, 1 BLAS thread']['best']:.2f} / {tm['cli, 1 BLAS thread']['median']:.2f} s; "
        f"one per core ({m['cores']}) "
        f"{tm['cli, 1 BLAS thread per core']['best']:.2f} / "
        f"{tm['cli, 1 BLAS thread per core']['median']:.2f} s (load average after: "
        f"{', '.join(f'{v:.2f}' for v in tm['load_average_after'])}).",
        "The in-process numbers above use one BLAS thread.",
        "",
        f"Observation matrix alone for 10 000 samples (60 000 x 60): "
        f"{tm['observation_matrix_10000_samples']:.3f} s; base parameter computation "
        f"(200 random states, QR): {tm['base_parameters']:.3f} s.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer Monte Carlo runs")
    parser.add_argument("--out", default=None, help="scratch folder (default: a temporary one)")
    parser.add_argument("--seed", type=int, default=0)
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    started = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    robot = load_robot("hubo_arm")
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    excite = table3_trajectory(robot)
    check = validation_trajectory(robot)
    result: dict[str, Any] = {"machine": machine_info(), "quick": args.quick}
    say("bench_identification: 0. classification")
    result["classification"] = classification(robot, rng)
    say("bench_identification: 1. noise-free")
    result["noise_free"] = noise_free(robot, base, excite, check)
    say("bench_identification: 2. Cramer-Rao Monte Carlo")
    result["cramer_rao"] = cramer_rao(robot, base, excite, 100 if args.quick else 400, 0.05, rng)
    say("bench_identification: 3. position noise")
    runs = 10 if args.quick else 40
    result["position_noise"] = position_noise_study(robot, excite, runs, rng, 1e-4, 0.05,
                                                    False, (2.0, 5.0, 10.0))
    result["position_noise_large"] = position_noise_study(robot, excite, runs, rng, 1e-3, 0.05,
                                                          False, (5.0, 10.0))
    result["position_noise_friction"] = position_noise_study(robot, excite, runs, rng, 1e-4,
                                                             0.05, True, (5.0,))
    say("bench_identification: 4. timing")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(args.out) if args.out else Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        result["timing"] = timing(robot, excite, folder)
    result["seconds"] = time.perf_counter() - started
    docs = ROOT / "docs" / "benchmarks"
    result = to_jsonable(result)
    atomic_write_json(docs / "identification.json", result)
    atomic_write_text(docs / "identification.md", markdown(result))
    report_results(args, result, summary_lines(result) + [
        f"wrote {docs / 'identification.md'} and {docs / 'identification.json'}"])


if __name__ == "__main__":
    main()
