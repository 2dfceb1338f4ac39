"""Benchmark: OLS against the physically consistent estimate on noisy HUBO data.

The true robot is the HUBO CAD model with every link perturbed (seeded, physically
consistent: log-Cholesky parameters moved by 0.1 in the logarithms and by 0.1 x the
link's radius of gyration in the lengths), plus the joint friction and rotor inertia
that ``hubo-arm measure --friction --armature`` simulates
(``identification.measurement.harmonic_drive_friction`` on the HUBO gear ratios). The
prior of the physical estimate is the unperturbed CAD model, so it is not the truth.

Data: ``identification.measurement.simulate_measurement`` on the paper's Table III
trajectory (2 periods, 200 Hz) with Gaussian torque and position noise; velocities and
accelerations estimated as the identify stage does (``identification.data.prepare``
and ``regression_system``: zero-phase low-pass, central differences, parallel
filtering). Held-out: a different, arbitrary rest-to-rest trajectory, noise-free.

Per noise level, column set (none / friction / friction + armature; the truth always
has both) and Monte Carlo run: held-out torque RMS against the true torque, the
distance of the full parameter vector to the truth, and the share of physically
consistent links, for OLS (its standard vector with zeros off the base columns, the
paper's convention, and the vector nearest the CAD prior with the same base
projection) and for the physical estimate. Then the physical estimate's sensitivity to
the prior weight.

Writes docs/benchmarks/physical.md and docs/benchmarks/physical.json.

    /tmp/venv/bin/python scripts/bench_physical.py [--runs N] [--seed S] [--out DIR] [--quiet]
        [--json]
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import sys  # noqa: E402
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

from hubo_arm.robot import Robot, load_robot  # noqa: E402
from hubo_arm.stages.excite import table3_trajectory  # noqa: E402
from hubo_arm.stages.measure import gear_ratios  # noqa: E402
from identification import log_cholesky as lc  # noqa: E402
from identification.atomic import atomic_write_json, atomic_write_text  # noqa: E402
from identification.base_parameters import BaseParameters, compute_base_parameters  # noqa: E402
from identification.data import prepare, regression_system  # noqa: E402
from identification.fourier import FourierTrajectory, centred_offsets  # noqa: E402
from identification.json_file import to_jsonable  # noqa: E402
from identification.measurement import (  # noqa: E402
    JointFriction,
    harmonic_drive_friction,
    inverse_dynamics,
    simulate_measurement,
)
from identification.parameters import set_standard_parameters  # noqa: E402
from identification.physical import physical_estimate  # noqa: E402
from identification.regressor import ColumnSet, observation_matrix  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NOISE_LEVELS = {  # torque noise (N m), position noise (rad)
    "very low": (0.002, 1e-6),
    "low": (0.02, 1e-5),
    "high": (0.2, 1e-3),
}
COLUMN_SETS = {
    "none": ColumnSet(),
    "friction": ColumnSet(friction=True),
    "friction+armature": ColumnSet(friction=True, armature=True),
}
PRIOR_WEIGHTS = (1e-4, 1e-3, 1e-2, 0.1, 0.3, 1.0, 10.0)
DEFAULT_PRIOR_WEIGHT = 0.1


def true_links(robot: Robot, rng: np.random.Generator, size: float = 0.1) -> np.ndarray:
    """The CAD links perturbed in log-Cholesky coordinates (always consistent)."""
    theta = robot.parameters()
    blocks = []
    for k in range(robot.nv):
        block = theta[10 * k : 10 * k + 10]
        radius = np.sqrt(0.5 * (block[4] + block[6] + block[9]) / block[0])
        scale = size * np.r_[np.ones(4), np.full(6, radius)]
        blocks.append(lc.to_dynamic_parameters(
            lc.from_dynamic_parameters(block) + scale * rng.standard_normal(10)))
    return np.concatenate(blocks)


def validation_trajectory(robot: Robot, seed: int, fraction: float = 0.6) -> FourierTrajectory:
    """An arbitrary 5-harmonic, 10 s trajectory within the excitation limits."""
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi / 10.0
    a, b = rng.standard_normal((2, 5, robot.nv))
    t = np.linspace(0.0, 10.0, 2001)
    span = FourierTrajectory(np.zeros(robot.nv), a, b, omega).zero_mean_positions(t)
    scale = fraction * (robot.q_exc_upper - robot.q_exc_lower) / np.ptp(span, axis=0)
    shape = FourierTrajectory(np.zeros(robot.nv), a * scale, b * scale, omega)
    q0 = centred_offsets(shape, robot.q_exc_lower, robot.q_exc_upper, t)
    return FourierTrajectory(q0, a * scale, b * scale, omega)


def parameter_scales(theta_true: np.ndarray, n: int) -> np.ndarray:
    """Per standard parameter: m, m r, m r^2 of the true link (r: radius of gyration)."""
    scales = np.empty(10 * n)
    for k in range(n):
        block = theta_true[10 * k : 10 * k + 10]
        r2 = 0.5 * (block[4] + block[6] + block[9]) / block[0]
        scales[10 * k] = block[0]
        scales[10 * k + 1 : 10 * k + 4] = block[0] * np.sqrt(r2)
        scales[10 * k + 4 : 10 * k + 10] = block[0] * r2
    return scales


def prior_completed(base: BaseParameters, base_values: np.ndarray,
                    prior: np.ndarray) -> np.ndarray:
    """The full vector nearest the prior (Euclidean) whose base projection is ``base_values``."""
    k = base.projection
    return prior + np.linalg.pinv(k) @ (base_values - k @ prior)


def metrics(theta: np.ndarray, truth_std: np.ndarray, truth_extra: JointFriction,
            columns: ColumnSet, scales: np.ndarray, w_val: np.ndarray,
            tau_val: np.ndarray, n: int) -> dict[str, Any]:
    """Held-out RMS, parameter distance to the truth, share of consistent links."""
    rms = float(np.sqrt(np.mean((w_val @ theta - tau_val) ** 2)))
    std_error = (theta[: 10 * n] - truth_std) / scales
    consistent = n - len(lc.inconsistent_links(theta, n))
    out = {
        "heldout_rms": rms,
        "parameter_distance": float(np.sqrt(np.mean(std_error**2))),
        "mass_error_max": float(np.max(np.abs(theta[0 : 10 * n : 10] - truth_std[0::10])
                                       / truth_std[0::10])),
        "consistent_share": consistent / n,
    }
    extras = truth_extra.column_values(columns)
    if extras.size:
        out["extra_error"] = float(np.sqrt(np.mean(((theta[10 * n :] - extras) / extras) ** 2)))
    return out


def one_run(robot: Robot, truth_model: pin.Model, truth_std: np.ndarray,
            friction: JointFriction, columns: ColumnSet, base: BaseParameters,
            noise: tuple[float, float], seed: int, w_val: np.ndarray, tau_val: np.ndarray,
            prior_weights: tuple[float, ...]) -> dict[str, Any]:
    n = robot.nv
    rng = np.random.default_rng(seed)
    data = simulate_measurement(truth_model, table3_trajectory(robot), robot.joint_names,
                                rate=200.0, periods=2, torque_noise=noise[0],
                                position_noise=noise[1], friction=friction, rng=rng)
    prepared = prepare(data)
    w, tau = regression_system(robot.model, robot.data, prepared, columns)
    n_extra = len(base.column_names) - 10 * n
    prior = np.concatenate([robot.parameters(), np.zeros(n_extra)])
    scales = parameter_scales(truth_std, n)
    base_ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
    results = {
        "cad": metrics(prior, truth_std, friction, columns, scales, w_val, tau_val, n),
        "ols_zeros": metrics(base.standard_from_base(base_ols), truth_std, friction, columns,
                             scales, w_val, tau_val, n),
        "ols_prior": metrics(prior_completed(base, base_ols, prior), truth_std, friction,
                             columns, scales, w_val, tau_val, n),
    }
    for weight in prior_weights:
        started = time.perf_counter()
        est = physical_estimate(w, tau, base, prior, n, prior_weight=weight)
        seconds = time.perf_counter() - started
        entry = metrics(est.theta, truth_std, friction, columns, scales, w_val, tau_val, n)
        entry.update(seconds=seconds, success=bool(est.success),
                     evaluations=int(est.n_evaluations))
        results[f"physical_{weight:g}"] = entry
    return results


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and standard deviation of every metric over the runs."""
    out: dict[str, Any] = {}
    for method in runs[0]:
        out[method] = {}
        for key in runs[0][method]:
            values = np.array([float(run[method][key]) for run in runs])
            out[method][key] = {"mean": float(values.mean()), "std": float(values.std())}
    return out


def write_markdown(path: Path, report: dict[str, Any]) -> None:
    m = report["machine"]
    lines = [
        "# Physically consistent identification: OLS against the physical estimate",
        "",
        f"Run on {m['date_utc']}, {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}), Python {m['python']}, "
        f"Pinocchio {m['pinocchio']}, one BLAS thread; `scripts/bench_physical.py "
        f"--runs {report['runs']} --seed {report['seed']}` "
        f"({report['seconds']:.0f} s in all).",
        "",
        "Setup (see the script's docstring): HUBO arm; the truth is the CAD model with every "
        "link perturbed (physically consistent; masses "
        + ", ".join(f"{v:.3f}" for v in report["true_masses"]) + " kg against CAD "
        + ", ".join(f"{v:.3f}" for v in report["cad_masses"]) + " kg) plus the friction and "
        "rotor inertia of `hubo-arm measure --friction --armature` "
        f"(fv = {report['true_friction']['fv']} N m s/rad, "
        f"fc = {report['true_friction']['fc']} N m, Ia = {report['true_friction']['Ia']} "
        "kg m^2). The prior is the CAD model. Data: `identification.measurement` on the "
        "paper's Table III trajectory, 2 periods at 200 Hz, derivatives estimated as "
        "`hubo-arm identify` does (5 Hz zero-phase low-pass, central differences, parallel "
        f"filtering), {report['n_samples']} samples kept. Held-out: another rest-to-rest "
        "Fourier trajectory, compared with the true (noise-free) torque, whose RMS is "
        f"{report['heldout_torque_rms']:.3f} N m.",
        "",
        "Metrics, mean (standard deviation) over the Monte Carlo runs:",
        "",
        "- *held-out RMS*: torque error on the held-out trajectory (N m);",
        "- *distance*: RMS over the 60 standard parameters of (estimate - truth) / scale, the "
        "scale being the true link's m, m r or m r^2 (r: its radius of gyration), so 1 means "
        "errors as large as the parameters;",
        "- *max mass error*: the largest relative error of a link mass;",
        "- *valid links*: share of links with mass > 0 and a positive-definite pseudo-inertia;",
        "- *friction error*: RMS relative error of the friction / armature values.",
        "",
        "Estimates: *OLS, zeros*: the OLS base estimate as a standard vector with zeros off "
        "the base columns (the paper's convention, what `identify --method ols` writes); "
        "*OLS, nearest CAD*: the standard vector nearest the CAD prior with the same base "
        "projection (same torques as OLS); *CAD prior*: the nominal parameters themselves "
        "(zero friction), for reference; *physical*: `physical_estimate` with the default "
        f"prior weight {DEFAULT_PRIOR_WEIGHT:g}.",
        "",
    ]
    labels = {"cad": "CAD prior (reference)", "ols_zeros": "OLS, zeros",
              "ols_prior": "OLS, nearest CAD", f"physical_{DEFAULT_PRIOR_WEIGHT:g}": "physical"}

    def cell(stats: dict[str, Any], key: str, fmt: str) -> str:
        if key not in stats:
            return "-"
        return f"{stats[key]['mean']:{fmt}} ({stats[key]['std']:{fmt}})"

    for noise, (sigma_tau, sigma_q) in NOISE_LEVELS.items():
        lines += [
            f"## Noise '{noise}': torque {sigma_tau} N m, position {sigma_q} rad",
            "",
            "| columns | estimate | held-out RMS (N m) | distance | max mass error | "
            "valid links | friction error |",
            "|---|---|---|---|---|---|---|",
        ]
        for name in COLUMN_SETS:
            summary = report["results"][noise][name]
            for key, label in labels.items():
                s = summary[key]
                lines.append(
                    f"| {name} | {label} | {cell(s, 'heldout_rms', '.4f')} | "
                    f"{cell(s, 'parameter_distance', '.3f')} | "
                    f"{cell(s, 'mass_error_max', '.3f')} | "
                    f"{cell(s, 'consistent_share', '.2f')} | "
                    f"{cell(s, 'extra_error', '.3f')} |"
                )
        lines.append("")
    sweep = report["prior_weight_sweep"]
    lines += [
        f"## Prior weight (columns '{sweep['columns']}', the right model)",
        "",
        "'converged': share of runs where `least_squares` met its tolerance within 2000 "
        "evaluations (the estimate is consistent either way).",
        "",
        "| noise | prior weight | held-out RMS (N m) | distance | max mass error | "
        "friction error | converged | evaluations | seconds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for noise in NOISE_LEVELS:
        for weight in PRIOR_WEIGHTS:
            s = sweep["summary"][noise][f"physical_{weight:g}"]
            lines.append(
                f"| {noise} | {weight:g} | {cell(s, 'heldout_rms', '.4f')} | "
                f"{cell(s, 'parameter_distance', '.3f')} | "
                f"{cell(s, 'mass_error_max', '.3f')} | {cell(s, 'extra_error', '.3f')} | "
                f"{s['success']['mean']:.2f} | {s['evaluations']['mean']:.0f} | "
                f"{s['seconds']['mean']:.2f} |"
            )
    lines += ["", "## Reading", ""]
    lines += report["reading"]
    atomic_write_text(path, "\n".join(lines) + "\n")


def reading(report: dict[str, Any]) -> list[str]:
    """Plain statements computed from this run's numbers."""
    out = []
    phys = f"physical_{DEFAULT_PRIOR_WEIGHT:g}"
    for noise in NOISE_LEVELS:
        for name in COLUMN_SETS:
            s = report["results"][noise][name]
            out.append(
                f"- {noise} noise, columns {name}: held-out RMS OLS "
                f"{s['ols_zeros']['heldout_rms']['mean']:.4f} N m, physical "
                f"{s[phys]['heldout_rms']['mean']:.4f} N m; parameter distance OLS (zeros) "
                f"{s['ols_zeros']['parameter_distance']['mean']:.3f}, OLS (nearest CAD) "
                f"{s['ols_prior']['parameter_distance']['mean']:.3f}, physical "
                f"{s[phys]['parameter_distance']['mean']:.3f}; valid links OLS "
                f"{100 * s['ols_zeros']['consistent_share']['mean']:.0f} % / "
                f"{100 * s['ols_prior']['consistent_share']['mean']:.0f} %, physical "
                f"{100 * s[phys]['consistent_share']['mean']:.0f} %."
            )
    for noise in NOISE_LEVELS:
        sweep = report["prior_weight_sweep"]["summary"][noise]
        best_rms = min(PRIOR_WEIGHTS, key=lambda w: sweep[f"physical_{w:g}"]["heldout_rms"]["mean"])
        best_distance = min(
            PRIOR_WEIGHTS, key=lambda w: sweep[f"physical_{w:g}"]["parameter_distance"]["mean"])
        out.append(
            f"- prior weight sweep, {noise} noise: smallest held-out RMS at {best_rms:g}, "
            f"smallest parameter distance at {best_distance:g} (default "
            f"{DEFAULT_PRIOR_WEIGHT:g})."
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10, help="Monte Carlo runs (10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the truth and noise (0)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks"),
                        help="output folder (docs/benchmarks)")
    add_output_options(parser)
    args = parser.parse_args(argv)
    say = progress(args)
    started = time.perf_counter()
    robot = load_robot("hubo_arm")
    rng = np.random.default_rng(args.seed)
    truth_std = true_links(robot, rng)
    truth_model = set_standard_parameters(robot.model, truth_std)
    friction = harmonic_drive_friction(gear_ratios(robot))
    val = validation_trajectory(robot, seed=args.seed + 1000)
    t_val = np.arange(0.0, val.period, 0.01)
    q_val, dq_val, ddq_val = val.evaluate(t_val)
    tau_val = inverse_dynamics(truth_model, q_val, dq_val, ddq_val, friction).reshape(-1)
    report: dict[str, Any] = {
        "machine": machine_info(), "runs": args.runs, "seed": args.seed,
        "true_masses": truth_std[0::10].tolist(), "cad_masses": robot.parameters()[0::10].tolist(),
        "true_friction": {k: [round(v, 4) for v in vals]
                          for k, vals in friction.to_dict().items()},
        "heldout_torque_rms": float(np.sqrt(np.mean(tau_val**2))),
        "noise_levels": NOISE_LEVELS, "results": {},
    }
    bases = {name: compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, cols)
             for name, cols in COLUMN_SETS.items()}
    w_vals = {name: observation_matrix(robot.model, robot.data, q_val, dq_val, ddq_val, cols)
              for name, cols in COLUMN_SETS.items()}
    for noise, levels in NOISE_LEVELS.items():
        report["results"][noise] = {}
        for name, cols in COLUMN_SETS.items():
            runs = [one_run(robot, truth_model, truth_std, friction, cols, bases[name], levels,
                            args.seed + 1 + i, w_vals[name], tau_val, (DEFAULT_PRIOR_WEIGHT,))
                    for i in range(args.runs)]
            report["results"][noise][name] = summarise(runs)
            say(f"bench_physical: noise {noise}, columns {name}: done "
                f"({time.perf_counter() - started:.0f} s)")
    sweep_columns = "friction+armature"
    report["prior_weight_sweep"] = {"columns": sweep_columns, "summary": {}}
    for noise, levels in NOISE_LEVELS.items():
        runs = [one_run(robot, truth_model, truth_std, friction, COLUMN_SETS[sweep_columns],
                        bases[sweep_columns], levels, args.seed + 1 + i,
                        w_vals[sweep_columns], tau_val, PRIOR_WEIGHTS)
                for i in range(args.runs)]
        report["prior_weight_sweep"]["summary"][noise] = summarise(runs)
        say(f"bench_physical: prior weight sweep, noise {noise}: done "
            f"({time.perf_counter() - started:.0f} s)")
    data = simulate_measurement(truth_model, table3_trajectory(robot), robot.joint_names,
                                rate=200.0, periods=2)
    report["n_samples"] = prepare(data).n_samples
    report["seconds"] = time.perf_counter() - started
    report["reading"] = reading(report)
    out = Path(args.out)
    report = to_jsonable(report)
    atomic_write_json(out / "physical.json", report)
    write_markdown(out / "physical.md", report)
    report_results(args, report, report["reading"] + [
        f"wrote {out / 'physical.md'} and {out / 'physical.json'} ({report['seconds']:.0f} s)"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
