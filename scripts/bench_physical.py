"""Benchmark: OLS against the physically consistent estimate (automatic prior weight).

Part 1, a wrong prior (issue 16): the true robot carries a point mass at its tool
frame that its URDF lacks (UR5 + 2 kg, Panda + 1 kg, HUBO + its 0.25 kg hand), plus
the joint friction and rotor inertia of ``hubo-arm measure --friction --armature``
(``harmonic_drive_friction`` on the robot's gear ratios); the prior is the plain URDF
(zero friction). Data: 10 000 samples of a 5-harmonic rest-to-rest Fourier trajectory
(10 s at 1 kHz) with exact derivatives and Gaussian torque noise at two levels;
columns: rigid body + friction + armature. Held-out: another trajectory (2 000
samples), against the noise-free torque. Per robot and noise level: held-out error
against OLS's, worst link-mass error (kg), share of consistent links, the chosen prior
weight, and the time against OLS's (same run), for the automatic weight and for the
old fixed weights (0.1 and 1e-3 relative to the OLS residual, i.e. weights
``0.1 * dof / n`` and ``1e-3 * dof / n`` in today's units).

Part 2, a good prior with estimated derivatives (the HUBO setup of earlier runs): the
truth is the HUBO CAD model with every link perturbed (seeded, consistent) plus the
friction and rotor inertia; the prior is the unperturbed CAD model. Data: the paper's
Table III trajectory (2 periods, 200 Hz) with torque and position noise, derivatives
estimated as ``hubo-arm identify`` does. Column sets none / friction / friction +
armature; then fixed prior weights against the automatic one.

Writes docs/benchmarks/physical.md and docs/benchmarks/physical.json.

    python scripts/bench_physical.py [--runs N] [--seed S] [--out DIR] [--quiet] [--json]
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from bench_common import (  # noqa: E402
    add_output_options,
    machine_info,
    progress,
    report_results,
)

from hubo_arm.robot import Robot, load_robot  # noqa: E402
from hubo_arm.stages.excite import table3_trajectory  # noqa: E402
from hubo_arm.stages.measure import gear_ratios  # noqa: E402
from identification.io.atomic import atomic_write_json, atomic_write_text  # noqa: E402
from identification.io.json_file import to_jsonable  # noqa: E402
from identification.logs.data import prepare, regression_system  # noqa: E402
from identification.logs.measurement import (  # noqa: E402
    harmonic_drive_friction,
    inverse_dynamics,
    simulate_measurement,
)
from identification.physical import log_cholesky as lc  # noqa: E402
from identification.physical.estimate import FIT_TOLERANCE, physical_estimate  # noqa: E402
from identification.regressor.base_parameters import (  # noqa: E402
    BaseParameters,
    compute_base_parameters,
)
from identification.regressor.observation import ColumnSet, observation_matrix  # noqa: E402
from identification.regressor.parameters import (  # noqa: E402
    set_standard_parameters,
    standard_parameters,
)
from identification.trajectories.fourier import FourierTrajectory, centred_offsets  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAYLOAD_CASES = (  # robot, tool mass (kg), what it is
    ("ur5", 2.0, "2 kg payload at the tool"),
    ("panda", 1.0, "1 kg payload at the tool"),
    ("hubo_arm", 0.25, "0.25 kg hand at the palm"),
)
PAYLOAD_NOISE = (0.05, 0.5)  # torque noise, N m
PAYLOAD_SAMPLES = 10_000
OLD_WEIGHTS = (0.1, 1e-3)  # the old prior weights (relative to the OLS residual)
NOISE_LEVELS = {  # part 2: torque noise (N m), position noise (rad)
    "very low": (0.002, 1e-6),
    "low": (0.02, 1e-5),
    "high": (0.2, 1e-3),
}
COLUMN_SETS = {
    "none": ColumnSet(),
    "friction": ColumnSet(friction=True),
    "friction+armature": ColumnSet(friction=True, armature=True),
}
PRIOR_WEIGHTS = (0.1, 1.0, 10.0, 100.0, 1e3, 1e4)  # part 2 sweep, today's units
ALL_COLUMNS = ColumnSet(friction=True, armature=True)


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


def fourier_trajectory(robot: Robot, seed: int, fraction: float = 0.6,
                       period: float = 10.0) -> FourierTrajectory:
    """An arbitrary 5-harmonic rest-to-rest trajectory within the excitation limits."""
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi / period
    a, b = rng.standard_normal((2, 5, robot.nv))
    t = np.linspace(0.0, period, 2001)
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


def metrics(theta: np.ndarray, truth: np.ndarray, w_val: np.ndarray, tau_val: np.ndarray,
            n: int) -> dict[str, Any]:
    """Held-out RMS, parameter distance, mass errors, consistent links, extras error."""
    truth_std = truth[: 10 * n]
    std_error = (theta[: 10 * n] - truth_std) / parameter_scales(truth_std, n)
    mass_error = np.abs(theta[0 : 10 * n : 10] - truth_std[0::10])
    out = {
        "heldout_rms": float(np.sqrt(np.mean((w_val @ theta - tau_val) ** 2))),
        "parameter_distance": float(np.sqrt(np.mean(std_error**2))),
        "mass_error_max_kg": float(np.max(mass_error)),
        "mass_error_max": float(np.max(mass_error / truth_std[0::10])),
        "consistent_share": (n - len(lc.inconsistent_links(theta, n))) / n,
    }
    extras = truth[10 * n :]
    if extras.size:
        out["extra_error"] = float(np.sqrt(np.mean(((theta[10 * n :] - extras) / extras) ** 2)))
    return out


def physical_entry(w: np.ndarray, tau: np.ndarray, base: BaseParameters, prior: np.ndarray,
                   n: int, truth: np.ndarray, w_val: np.ndarray, tau_val: np.ndarray,
                   weight: float | None, ols_seconds: float) -> dict[str, Any]:
    """Metrics of one physical estimate, with its weight, fit and time."""
    started = time.perf_counter()
    est = physical_estimate(w, tau, base, prior, n, prior_weight=weight)
    seconds = time.perf_counter() - started
    entry = metrics(est.theta, truth, w_val, tau_val, n)
    entry.update(prior_weight=est.prior_weight, fit_excess=est.fit_excess,
                 best_fit_excess=est.best_fit_excess, seconds=seconds,
                 time_vs_ols=seconds / ols_seconds, success=bool(est.success),
                 iterations=est.n_iterations, path_steps=len(est.path),
                 extras_non_negative=bool(np.all(est.theta[10 * n :] >= 0.0)))
    return entry


def ols_entry(w: np.ndarray, tau: np.ndarray, base: BaseParameters, truth: np.ndarray,
              w_val: np.ndarray, tau_val: np.ndarray, n: int) -> tuple[dict, np.ndarray]:
    """Metrics and base estimate of OLS (zeros off the base columns), with its time."""
    started = time.perf_counter()
    base_ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
    seconds = time.perf_counter() - started
    entry = metrics(base.standard_from_base(base_ols), truth, w_val, tau_val, n)
    entry["seconds"] = seconds
    return entry, base_ols


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, standard deviation and worst (max) of every metric over the runs."""
    out: dict[str, Any] = {}
    for method in runs[0]:
        out[method] = {}
        for key in runs[0][method]:
            values = np.array([float(run[method][key]) for run in runs])
            out[method][key] = {"mean": float(values.mean()), "std": float(values.std()),
                                "max": float(values.max()), "min": float(values.min())}
    return out


def payload_case(name: str, mass: float, runs: int, seed: int,
                 say: Callable[[str], None]) -> dict[str, Any]:
    """Part 1 for one robot: both noise levels, ``runs`` noise draws each."""
    robot = load_robot(name)
    n = robot.nv
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, ALL_COLUMNS)
    friction = harmonic_drive_friction(gear_ratios(robot))
    truth = np.concatenate([standard_parameters(robot.model_with_tool_mass(mass)),
                            friction.column_values(ALL_COLUMNS)])
    train = fourier_trajectory(robot, seed + 1)
    t = np.arange(PAYLOAD_SAMPLES) * train.period / PAYLOAD_SAMPLES
    w = observation_matrix(robot.model, robot.data, *train.evaluate(t), ALL_COLUMNS)
    val = fourier_trajectory(robot, seed + 2)
    t_val = np.arange(2000) * val.period / 2000
    w_val = observation_matrix(robot.model, robot.data, *val.evaluate(t_val), ALL_COLUMNS)
    tau_clean, tau_val = w @ truth, w_val @ truth
    prior = np.concatenate([robot.parameters(), np.zeros(len(base.column_names) - 10 * n)])
    dof = w.shape[0] - base.n_base
    out: dict[str, Any] = {
        "robot": name, "tool_mass": mass, "joints": n, "n_base": base.n_base,
        "n_samples": PAYLOAD_SAMPLES, "heldout_torque_rms": float(np.sqrt(np.mean(tau_val**2))),
        "true_masses": truth[0 : 10 * n : 10].tolist(),
        "urdf_masses": prior[0 : 10 * n : 10].tolist(), "results": {},
    }
    for noise in PAYLOAD_NOISE:
        per_run = []
        for i in range(runs):
            rng = np.random.default_rng([seed, i, int(noise * 1e6)])
            tau = tau_clean + noise * rng.standard_normal(tau_clean.shape)
            ols, _ = ols_entry(w, tau, base, truth, w_val, tau_val, n)
            result = {"ols": ols, "cad": metrics(prior, truth, w_val, tau_val, n)}
            result["physical_auto"] = physical_entry(w, tau, base, prior, n, truth, w_val,
                                                     tau_val, None, ols["seconds"])
            for old in OLD_WEIGHTS:
                result[f"physical_old_{old:g}"] = physical_entry(
                    w, tau, base, prior, n, truth, w_val, tau_val, old * dof / n,
                    ols["seconds"])
            for _key, entry in result.items():
                entry["heldout_vs_ols"] = entry["heldout_rms"] / ols["heldout_rms"]
            per_run.append(result)
        out["results"][f"{noise:g}"] = summarise(per_run)
        say(f"bench_physical: {name} + {mass:g} kg, noise {noise:g} N m: done")
    return out


def hubo_good_prior(runs: int, seed: int, say: Callable[[str], None]) -> dict[str, Any]:
    """Part 2: HUBO, perturbed truth, CAD prior, estimated derivatives."""
    robot = load_robot("hubo_arm")
    n = robot.nv
    rng = np.random.default_rng(seed)
    truth_std = true_links(robot, rng)
    truth_model = set_standard_parameters(robot.model, truth_std)
    friction = harmonic_drive_friction(gear_ratios(robot))
    val = fourier_trajectory(robot, seed + 1000)
    t_val = np.arange(0.0, val.period, 0.01)
    q_val, dq_val, ddq_val = val.evaluate(t_val)
    tau_val = inverse_dynamics(truth_model, q_val, dq_val, ddq_val, friction).reshape(-1)
    out: dict[str, Any] = {
        "true_masses": truth_std[0::10].tolist(), "cad_masses": robot.parameters()[0::10].tolist(),
        "true_friction": {k: [round(v, 4) for v in vals]
                          for k, vals in friction.to_dict().items()},
        "heldout_torque_rms": float(np.sqrt(np.mean(tau_val**2))), "results": {},
        "sweep": {},
    }
    bases = {name: compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, cols)
             for name, cols in COLUMN_SETS.items()}
    w_vals = {name: observation_matrix(robot.model, robot.data, q_val, dq_val, ddq_val, cols)
              for name, cols in COLUMN_SETS.items()}
    datasets = {}
    for noise, (sigma_tau, sigma_q) in NOISE_LEVELS.items():
        datasets[noise] = []
        for i in range(runs):
            data = simulate_measurement(
                truth_model, table3_trajectory(robot), robot.joint_names, rate=200.0,
                periods=2, torque_noise=sigma_tau, position_noise=sigma_q, friction=friction,
                rng=np.random.default_rng(seed + 1 + i))
            datasets[noise].append(prepare(data))
    out["n_samples"] = datasets["low"][0].n_samples
    for noise in NOISE_LEVELS:
        out["results"][noise] = {}
        for name, cols in COLUMN_SETS.items():
            base = bases[name]
            truth = np.concatenate([truth_std, friction.column_values(cols)])
            prior = np.concatenate([robot.parameters(),
                                    np.zeros(len(base.column_names) - 10 * n)])
            weights: tuple[float | None, ...] = (None,)
            if name == "friction+armature":
                weights = (None, *PRIOR_WEIGHTS)
            per_run = []
            for prepared in datasets[noise]:
                w, tau = regression_system(robot.model, robot.data, prepared, cols)
                ols, base_ols = ols_entry(w, tau, base, truth, w_vals[name], tau_val, n)
                result = {
                    "cad": metrics(prior, truth, w_vals[name], tau_val, n), "ols_zeros": ols,
                    "ols_prior": metrics(prior_completed(base, base_ols, prior), truth,
                                         w_vals[name], tau_val, n),
                }
                for weight in weights:
                    key = "physical_auto" if weight is None else f"physical_{weight:g}"
                    result[key] = physical_entry(w, tau, base, prior, n, truth, w_vals[name],
                                                 tau_val, weight, ols["seconds"])
                per_run.append(result)
            out["results"][noise][name] = summarise(per_run)
            say(f"bench_physical: HUBO good prior, noise {noise}, columns {name}: done")
    return out


def _cell(stats: dict[str, Any], key: str, fmt: str) -> str:
    if key not in stats:
        return "-"
    return f"{stats[key]['mean']:{fmt}} ({stats[key]['std']:{fmt}})"


PAYLOAD_LABELS = {
    "ols": "OLS",
    "physical_auto": "physical, automatic weight",
    **{f"physical_old_{w:g}": f"physical, old fixed weight {w:g}" for w in OLD_WEIGHTS},
    "cad": "URDF prior itself (reference)",
}


def payload_markdown(report: dict[str, Any]) -> list[str]:
    lines = [
        "## Part 1: a wrong prior (unmodelled tool mass), issue 16",
        "",
        f"Data: {PAYLOAD_SAMPLES} samples of a 5-harmonic Fourier trajectory (10 s at "
        "1 kHz), exact derivatives; columns rigid body + friction + armature; the truth "
        "adds the tool mass to the URDF and the friction / rotor inertia of `hubo-arm measure "
        "--friction --armature`; the prior is the plain URDF. Held-out: another trajectory "
        f"(2000 samples) against the noise-free torque. {report['runs']} noise draws per "
        "line: mean (standard deviation); *worst* columns give the worst draw.",
        "",
        "- *held-out / OLS*: held-out torque RMS divided by OLS's on the same draw "
        "(target <= 1.02);",
        "- *mass error*: the worst link-mass error (kg) against the true robot "
        "(the tool mass belongs to the last link);",
        "- *valid*: share of physically consistent links;",
        "- *weight*: the prior weight used (noise variances per unit of log-det divergence; "
        "the old fixed weights w are `w * dof / n` in these units);",
        "- *fit excess*: residual above OLS's, in noise variances;",
        "- *time / OLS*: wall time of the estimate divided by OLS's (`lstsq` on the base "
        "regressor) in the same draw.",
        "",
    ]
    for case in report["payload"]:
        lines += [
            f"### {case['robot']} + {case['tool_mass']:g} kg ({case['joints']} joints, "
            f"{case['n_base']} base parameters; held-out torque RMS "
            f"{case['heldout_torque_rms']:.3f} N m)",
            "",
            "True link masses " + ", ".join(f"{v:.3f}" for v in case["true_masses"])
            + " kg; URDF " + ", ".join(f"{v:.3f}" for v in case["urdf_masses"]) + " kg.",
            "",
            "| noise (N m) | estimate | held-out RMS (N m) | held-out / OLS | worst | "
            "mass error (kg) | valid | weight | fit excess | time / OLS |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for noise, summary in case["results"].items():
            for key, label in PAYLOAD_LABELS.items():
                s = summary[key]
                physical = key.startswith("physical")
                lines.append(
                    f"| {noise} | {label} | {_cell(s, 'heldout_rms', '.3e')} | "
                    f"{_cell(s, 'heldout_vs_ols', '.4f')} | {s['heldout_vs_ols']['max']:.4f} | "
                    + (f"{_cell(s, 'mass_error_max_kg', '.3f')} | " if key != "ols" else
                       "(not physical) | ")
                    + f"{100 * s['consistent_share']['mean']:.0f} % | "
                    + (f"{s['prior_weight']['mean']:.3g} | {_cell(s, 'fit_excess', '.3g')} | "
                       f"{_cell(s, 'time_vs_ols', '.2f')} |" if physical else "- | - | - |")
                )
        lines.append("")
    return lines


def hubo_markdown(part: dict[str, Any], runs: int) -> list[str]:
    lines = [
        "## Part 2: a good prior, estimated derivatives (HUBO)",
        "",
        "The truth is the HUBO CAD model with every link perturbed (consistent; masses "
        + ", ".join(f"{v:.3f}" for v in part["true_masses"]) + " kg against CAD "
        + ", ".join(f"{v:.3f}" for v in part["cad_masses"]) + " kg) plus friction and rotor "
        f"inertia (fv = {part['true_friction']['fv']} N m s/rad, fc = "
        f"{part['true_friction']['fc']} N m, Ia = {part['true_friction']['Ia']} kg m^2); the "
        "prior is the CAD model. Data: the paper's Table III trajectory, 2 periods at 200 Hz, "
        "derivatives estimated as `hubo-arm identify` does (5 Hz zero-phase low-pass, central "
        f"differences, parallel filtering), {part['n_samples']} samples kept. Held-out: "
        "another rest-to-rest trajectory against the true torque (RMS "
        f"{part['heldout_torque_rms']:.3f} N m). {runs} runs: mean (standard deviation). "
        "*distance*: RMS over the 60 standard parameters of (estimate - truth) / scale (the "
        "true link's m, m r or m r^2); *max mass error*: the largest relative error of a link "
        "mass; *friction error*: RMS relative error of the friction / armature values.",
        "",
    ]
    labels = {"cad": "CAD prior (reference)", "ols_zeros": "OLS, zeros",
              "ols_prior": "OLS, nearest CAD", "physical_auto": "physical (automatic)"}
    for noise, (sigma_tau, sigma_q) in NOISE_LEVELS.items():
        lines += [
            f"### Noise '{noise}': torque {sigma_tau} N m, position {sigma_q} rad",
            "",
            "| columns | estimate | held-out RMS (N m) | distance | max mass error | "
            "valid links | friction error | weight |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name in COLUMN_SETS:
            summary = part["results"][noise][name]
            for key, label in labels.items():
                s = summary[key]
                weight = f"{s['prior_weight']['mean']:.3g}" if "prior_weight" in s else "-"
                lines.append(
                    f"| {name} | {label} | {_cell(s, 'heldout_rms', '.4f')} | "
                    f"{_cell(s, 'parameter_distance', '.3f')} | "
                    f"{_cell(s, 'mass_error_max', '.3f')} | "
                    f"{_cell(s, 'consistent_share', '.2f')} | "
                    f"{_cell(s, 'extra_error', '.3f')} | {weight} |"
                )
        lines.append("")
    lines += [
        "### Fixed prior weights against the automatic one (columns friction+armature)",
        "",
        "| noise | prior weight | held-out RMS (N m) | distance | max mass error | "
        "friction error | fit excess | Newton iterations | seconds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for noise in NOISE_LEVELS:
        summary = part["results"][noise]["friction+armature"]
        for key in ["physical_auto", *[f"physical_{w:g}" for w in PRIOR_WEIGHTS]]:
            s = summary[key]
            label = (f"automatic ({s['prior_weight']['mean']:.3g})" if key == "physical_auto"
                     else key.removeprefix("physical_"))
            lines.append(
                f"| {noise} | {label} | {_cell(s, 'heldout_rms', '.4f')} | "
                f"{_cell(s, 'parameter_distance', '.3f')} | "
                f"{_cell(s, 'mass_error_max', '.3f')} | {_cell(s, 'extra_error', '.3f')} | "
                f"{_cell(s, 'fit_excess', '.3g')} | {s['iterations']['mean']:.0f} | "
                f"{s['seconds']['mean']:.3f} |"
            )
    lines.append("")
    return lines


def write_markdown(path: Path, report: dict[str, Any]) -> None:
    m = report["machine"]
    lines = [
        "# Physically consistent identification: OLS against the physical estimate",
        "",
        f"Run on {m['date_utc']}, {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}), Python {m['python']}, "
        f"Pinocchio {m['pinocchio']}, one BLAS thread; `scripts/bench_physical.py "
        f"--runs {report['runs']} --seed {report['seed']}` "
        f"({report['seconds']:.0f} s in all). The machine is shared: times are ratios "
        "measured in the same draw.",
        "",
        "The physical estimate (`identification.physical.estimate.physical_estimate`, automatic "
        f"weight): the largest prior weight on a path of weights whose fit is within "
        f"{FIT_TOLERANCE:g} noise variance of the best consistent fit (see "
        "docs/design/physical.md).",
        "",
        *payload_markdown(report),
        *hubo_markdown(report["hubo_good_prior"], report["runs"]),
        "## Reading",
        "",
        *report["reading"],
    ]
    atomic_write_text(path, "\n".join(lines) + "\n")


def reading(report: dict[str, Any]) -> list[str]:
    """Plain statements computed from this run's numbers."""
    out = []
    for case in report["payload"]:
        for noise, s in case["results"].items():
            auto = s["physical_auto"]
            old = s[f"physical_old_{OLD_WEIGHTS[0]:g}"]
            out.append(
                f"- {case['robot']} + {case['tool_mass']:g} kg, noise {noise} N m: held-out "
                f"error {auto['heldout_vs_ols']['mean']:.4f} x OLS's (worst draw "
                f"{auto['heldout_vs_ols']['max']:.4f}; old fixed weight "
                f"{old['heldout_vs_ols']['mean']:.3f} x), worst link-mass error "
                f"{auto['mass_error_max_kg']['mean']:.3f} kg, valid links "
                f"{100 * auto['consistent_share']['min']:.0f} % in every draw, weight "
                f"{auto['prior_weight']['min']:.3g} to {auto['prior_weight']['max']:.3g}, "
                f"time {auto['time_vs_ols']['mean']:.1f} x OLS's."
            )
    part = report["hubo_good_prior"]
    for noise in NOISE_LEVELS:
        s = part["results"][noise]["friction+armature"]
        best = min(PRIOR_WEIGHTS,
                   key=lambda w: s[f"physical_{w:g}"]["heldout_rms"]["mean"])
        out.append(
            f"- HUBO good prior, {noise} noise (friction+armature): held-out RMS OLS "
            f"{s['ols_zeros']['heldout_rms']['mean']:.4f} N m, physical (automatic, weight "
            f"{s['physical_auto']['prior_weight']['mean']:.3g}) "
            f"{s['physical_auto']['heldout_rms']['mean']:.4f} N m; best fixed weight "
            f"{best:g}: {s[f'physical_{best:g}']['heldout_rms']['mean']:.4f} N m."
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="noise draws per case (5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the truth and noise (0)")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks"),
                        help="output folder (docs/benchmarks)")
    add_output_options(parser)
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be >= 1, got {args.runs}")
    say = progress(args)
    started = time.perf_counter()
    report: dict[str, Any] = {"machine": machine_info(), "runs": args.runs, "seed": args.seed,
                              "fit_tolerance": FIT_TOLERANCE}
    report["payload"] = [payload_case(name, mass, args.runs, args.seed, say)
                         for name, mass, _ in PAYLOAD_CASES]
    report["hubo_good_prior"] = hubo_good_prior(args.runs, args.seed, say)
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
