"""Benchmark the control stage: regressor and controller speed, closed-loop simulation speed,
and the two scenarios of the control issue (identified vs zero start; payload mid-run).

Writes docs/benchmarks/control.md and docs/benchmarks/control.json; the runs and
their comparison plots go to --out (default /tmp/bench_control).

    /tmp/venv/bin/python scripts/bench_control.py [--quick] [--out DIR] [--quiet] [--json]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small dense problems
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tests.helpers

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from bench_common import add_output_options, machine_info, progress, report_results

from control import SlotineLiController, recursive_slotine_li_regressor, slotine_li_regressor
from control.simulation import simulate
from hubo_arm.plots.control import plot_error_comparison, plot_torque_comparison
from hubo_arm.robot import load_robot
from hubo_arm.stages.control import default_trajectory, run_control
from identification.atomic import atomic_write_json, atomic_write_text
from identification.json_file import to_jsonable
from tests.helpers import truth_params

ROOT = Path(__file__).resolve().parents[1]


def per_call_us(fn: Callable[[], Any], calls: int, repeats: int = 5) -> dict[str, float]:
    """Median and best time per call (us) over ``repeats`` batches of ``calls`` calls."""
    fn()
    times, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - start) / calls * 1e6)
        cpu.append((time.process_time() - start_cpu) / calls * 1e6)
    return {"median_us": statistics.median(times), "best_us": min(times),
            "cpu_us": statistics.median(cpu)}


def timing(calls: int) -> dict[str, Any]:
    """Per-call times of the regressors and the controller step, and the simulation speed."""
    out: dict[str, Any] = {}
    for name in ("hubo_arm", "panda"):
        robot = load_robot(name)
        model, data = robot.model, robot.model.createData()
        rng = np.random.default_rng(0)
        q = rng.uniform(robot.q_lower, robot.q_upper)
        qd, qd_r, qdd_r = rng.standard_normal((3, robot.nv))
        entry = {
            "nv": robot.nv,
            "fast_regressor": per_call_us(
                lambda: slotine_li_regressor(model, data, q, qd, qd_r, qdd_r), calls),  # noqa: B023
            "recursive_regressor": per_call_us(
                lambda: recursive_slotine_li_regressor(model, data, q, qd, qd_r, qdd_r),  # noqa: B023
                max(calls // 20, 50)),
            "pinocchio_joint_torque_regressor": per_call_us(
                lambda: pin.computeJointTorqueRegressor(model, data, q, qd, qdd_r), calls),  # noqa: B023
            "pinocchio_aba": per_call_us(lambda: pin.aba(model, data, q, qd, qdd_r), calls),  # noqa: B023
        }
        controller = SlotineLiController(model, 1.0, 5.0, 1e-6, robot.parameters(),
                                         tau_max=robot.tau_max)
        zeros = np.zeros(robot.nv)
        entry["controller_step"] = per_call_us(
            lambda: controller.step(q, qd, zeros, zeros, zeros, 1e-3), calls)  # noqa: B023
        params = truth_params(robot)
        base = np.array(params["base_indices"])
        base_ctrl = SlotineLiController(model, 1.0, 5.0, 1e-6,
                                        np.array(params["standard_estimate"])[base],
                                        base_indices=base, tau_max=robot.tau_max)
        entry["n_base"] = len(base)
        entry["controller_step_base"] = per_call_us(
            lambda: base_ctrl.step(q, qd, zeros, zeros, zeros, 1e-3), calls)  # noqa: B023
        out[name] = entry

    robot = load_robot("hubo_arm")
    trajectory, _ = default_trajectory(robot)
    duration = 5.0

    def speed(control_dt: float, plant_only: bool = False) -> dict[str, float]:
        runs, runs_cpu = [], []
        for _ in range(3):
            cls = ZeroTorque if plant_only else SlotineLiController
            controller = cls(robot.model, 0.05, 5.0, 1e-6, robot.parameters(),
                             tau_max=robot.tau_max)
            start, start_cpu = time.perf_counter(), time.process_time()
            simulate(robot.model, controller, trajectory, duration, dt=1e-3,
                     control_dt=control_dt)
            runs.append(duration / (time.perf_counter() - start))
            runs_cpu.append(duration / (time.process_time() - start_cpu))
        return {"real_time_factor_median": statistics.median(runs),
                "real_time_factor_best": max(runs),
                "real_time_factor_cpu": statistics.median(runs_cpu),
                "us_per_step_cpu": 1e3 / statistics.median(runs_cpu)}

    out["simulation"] = {
        "robot": "hubo_arm", "duration_s": duration, "integrator": "RK4 1 kHz",
        "controller": "Slotine-Li 1 kHz, zero-order hold", **speed(1e-3),
        "controller_500hz": speed(2e-3),
        "plant_only": speed(1e-3, plant_only=True),
    }
    return out


class ZeroTorque(SlotineLiController):
    """A controller that costs nothing: zero torque (to time the plant and loop alone)."""

    def step(self, q, qd, q_d, qd_d, qdd_d, dt):
        """Zero torque; s is not computed (qd is returned in its place)."""
        return np.zeros(self.n), qd


def norm_rms(summary: dict[str, Any], key: str) -> float:
    """Norm over joints of a per-joint RMS entry."""
    return float(np.linalg.norm(list(summary[key].values())))


def window_rms(npz_path: Path, t0: float, t1: float, key: str = "e") -> dict[str, float]:
    """Per-joint RMS over [t0, t1] of the tracking error (rad, key "e") or of s (rad/s)."""
    data = np.load(npz_path)
    t = data["t"]
    e = data["q"] - data["q_d"] if key == "e" else data[key]
    mask = (t >= t0) & (t <= t1)
    names = [str(x) for x in data["joint_names"]]
    return {n: float(v) for n, v in zip(names, np.sqrt(np.mean(e[mask] ** 2, axis=0)),
                                        strict=True)}


def scenario_row(summary: dict[str, Any]) -> dict[str, Any]:
    """The numbers of one run reported in the tables."""
    return {
        "convergence_time": summary["convergence_time"],
        "sliding_convergence_time": summary["sliding_convergence_time"],
        "tracking_rms_first_s_norm": norm_rms(summary, "tracking_rms_first_s"),
        "tracking_rms_last_s_norm": norm_rms(summary, "tracking_rms_last_s"),
        "tracking_rms_last_s": summary["tracking_rms_last_s"],
        "peak_torque": summary["peak_torque"],
        "rms_torque": summary["rms_torque"],
        "saturation_total": summary["saturation_total"],
        "parameter_error": summary["parameter_error"],
        "kd": summary["settings"]["kd"],
        "real_time_factor": summary["timing"]["real_time_factor"],
    }


def scenarios(out: Path, duration: float, params: Path | None = None,
              say: Callable[[str], None] = print) -> dict[str, Any]:
    """Scenario 1 (identified vs zero start) and 2 (0.5 kg payload at mid-run).

    ``params``: a params.json from ``hubo-arm identify``; default: the true
    parameters projected on the base (an exact identification). ``say``: progress lines.
    """
    robot = load_robot("hubo_arm")
    if params is None:
        params_path = out / "params_truth_projection.json"
        atomic_write_json(params_path, truth_params(robot))
        label = "true parameters projected on the base (stand-in for hubo-arm identify)"
    else:
        params_path, label = params, f"the parameters of {params}"
    names = robot.joint_names
    result: dict[str, Any] = {"params": label}
    lam5 = np.full(robot.nv, 5.0)

    def run(tag: str, **kwargs: Any) -> tuple[dict[str, Any], Path]:
        folder = out / tag
        summary = run_control(robot, params_path=params_path, duration=duration, seed=0,
                              out_dir=folder, plots=False, **kwargs)
        say(f"bench_control: {tag}: last-second RMS norm "
            f"{norm_rms(summary, 'tracking_rms_last_s'):.4f} rad")
        return summary, folder / "control.npz"

    # Scenario 1: the paper's setting (eq. 62, paper gains with K_D capped, P = 1e-6, q(0) = 0)
    s1: dict[str, Any] = {}
    for variant, extra in (("paper_gains", {}), ("lambda5_P1e-3", {"lam": lam5, "gamma": 1e-3})):
        rows, npz = {}, {}
        for init in ("identified", "zero"):
            summary, path = run(f"s1_{variant}_{init}", init=init, **extra)
            rows[init], npz[init] = scenario_row(summary), np.load(path)
        plot_torque_comparison({f"{k} start": v for k, v in npz.items()},
                               out / f"s1_{variant}_torques.png", names, robot.tau_max)
        plot_error_comparison({f"{k} start": v for k, v in npz.items()},
                              out / f"s1_{variant}_errors.png", names)
        s1[variant] = rows
    result["scenario1"] = s1

    # Scenario 2: 0.5 kg at the palm at mid-run, starting on the trajectory
    t_pay = duration / 2
    s2: dict[str, Any] = {}
    for variant, extra, gamma in (("paper_gains", {}, None),
                                  ("lambda5", {"lam": lam5}, 1e-3)):
        rows, npz = {}, {}
        cases = {
            f"adaptive (P={gamma or 1e-6:g})": {"init": "identified", "gamma": gamma},
            "fixed identified": {"init": "identified", "adapt": False},
            "PD": {"init": "zero", "adapt": False},
        }
        for label, kw in cases.items():
            tag = f"s2_{variant}_" + label.split()[0]
            summary, path = run(tag, payload=(0.5, t_pay), start="desired", **extra, **kw)
            row = scenario_row(summary)
            after = window_rms(path, t_pay, duration)
            before = window_rms(path, t_pay - 2.0, t_pay)
            row["tracking_rms_after_payload_norm"] = float(np.linalg.norm(list(after.values())))
            row["tracking_rms_2s_before_payload_norm"] = float(
                np.linalg.norm(list(before.values())))
            row["sliding_rms_after_payload_norm"] = float(
                np.linalg.norm(list(window_rms(path, t_pay, duration, "s").values())))
            rows[label], npz[label] = row, np.load(path)
        plot_torque_comparison(npz, out / f"s2_{variant}_torques.png", names, robot.tau_max)
        plot_error_comparison(npz, out / f"s2_{variant}_errors.png", names)
        s2[variant] = rows
    result["scenario2"] = s2
    result["payload"] = {"mass_kg": 0.5, "time_s": t_pay, "frame": robot.tool_frame}
    result["duration_s"] = duration
    return result


def fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "never"
    return f"{x:.{digits}g}"


def observations(sc: dict[str, Any]) -> list[str]:
    """Comparisons computed from the scenario numbers (ratios of the table entries)."""
    out = []
    for variant, rows in sc["scenario1"].items():
        ident, zero = rows["identified"], rows["zero"]
        out.append(
            f"- Scenario 1, {variant}: the identified start ends with "
            f"{zero['tracking_rms_last_s_norm'] / ident['tracking_rms_last_s_norm']:.1f}x lower "
            f"last-second tracking error than the zero start, converges at "
            f"{fmt_s(ident['convergence_time'])} against {fmt_s(zero['convergence_time'])}, and "
            f"its peak torque is {max(ident['peak_torque'].values()):.1f} against "
            f"{max(zero['peak_torque'].values()):.1f} N m.")
    for variant, rows in sc["scenario2"].items():
        labels = list(rows)
        adaptive, fixed, pd = (rows[k] for k in labels)
        key = "tracking_rms_after_payload_norm"
        out.append(
            f"- Scenario 2, {variant}: after the payload, tracking error {adaptive[key]:.3f} "
            f"({labels[0]}) against {fixed[key]:.3f} (fixed) and {pd[key]:.3f} rad (PD); "
            f"RMS of s {adaptive['sliding_rms_after_payload_norm']:.3f} against "
            f"{fixed['sliding_rms_after_payload_norm']:.3f} and "
            f"{pd['sliding_rms_after_payload_norm']:.3f} rad/s.")

    def worst_joints(rows: dict[str, Any], suffix: str) -> str:
        """Per run: the joint with the largest last-second tracking RMS."""
        return ", ".join(f"{label}{suffix} {max(rms, key=rms.get)}" for label, rms in
                         ((k, r["tracking_rms_last_s"]) for k, r in rows.items()))

    largest = [f"scenario 1: {worst_joints(sc['scenario1']['paper_gains'], ' start')}",
               f"scenario 2: {worst_joints(sc['scenario2']['paper_gains'], '')}"]
    out += [
        "- With the paper's Lambda = 0.1 on LEP and LWP, a small steady bias in s becomes "
        "a position error ten times larger on those joints (e = s / Lambda). The adaptive "
        "law regulates s, not e, so with the paper's gains compare the s column. Joint "
        "with the largest last-second tracking error, paper gains, "
        + "; ".join(largest) + ". See docs/design/control.md.",
        "- The paper's K_D is capped at 1 kHz (the summary's `kd` is the value used): "
        "see the design note for why the paper's values cannot run as a sampled loop on "
        "HUBO's light wrist.",
    ]
    return out


def fmt_s(x: float | None) -> str:
    return "never" if x is None else f"{x:.3g} s"


def markdown(res: dict[str, Any]) -> str:
    """The benchmark report."""
    m, tm = res["machine"], res["timing"]
    lines = [
        "# Control benchmark",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{x:.2f}' for x in m['load_average_at_start'])}), Python {m['python']}, "
        f"Pinocchio {m['pinocchio']}, numpy {m['numpy']}. Produced by "
        "`scripts/bench_control.py`; raw numbers in `control.json`. Times from Python: wall "
        "clock median (best) of 5 batches, and in brackets the CPU time of this process per "
        "call. Wall-clock numbers include the effect of any other jobs on the machine (see the "
        "load); the CPU time is the cost of the code itself.",
        "",
        "## Targets",
        "",
        *target_lines(res),
        "",
        "## Speed (per call, us)",
        "",
        "| | HUBO (6 DOF) | panda (7 DOF) | target |",
        "|---|---|---|---|",
    ]
    rows = [
        ("fast Slotine-Li regressor", "fast_regressor", "< 15"),
        ("recursive regressor (numpy)", "recursive_regressor", "-"),
        ("controller step, standard (10 n params)", "controller_step", "< 30"),
        ("controller step, base params", "controller_step_base", "-"),
        ("pinocchio computeJointTorqueRegressor", "pinocchio_joint_torque_regressor", "-"),
        ("pinocchio aba", "pinocchio_aba", "-"),
    ]
    for label, key, target in rows:
        cells = [f"{tm[r][key]['median_us']:.1f} ({tm[r][key]['best_us']:.1f}) "
                 f"[cpu {tm[r][key]['cpu_us']:.1f}]" for r in ("hubo_arm", "panda")]
        lines.append(f"| {label} | {cells[0]} | {cells[1]} | {target} |")
    sim = tm["simulation"]
    lines += [
        "",
        f"Closed loop, HUBO, {sim['integrator']}, {sim['controller']}: "
        f"**{sim['real_time_factor_median']:.1f}x** real time (median of 3 runs of "
        f"{sim['duration_s']:g} s; best {sim['real_time_factor_best']:.1f}x; simulated time "
        f"over CPU time {sim['real_time_factor_cpu']:.1f}x; target >= 20x), "
        f"{sim['us_per_step_cpu']:.1f} us per step. Breakdown: the plant alone (RK4, four aba "
        f"calls, recording, zero torque) runs at "
        f"{sim['plant_only']['real_time_factor_median']:.1f}x "
        f"({sim['plant_only']['us_per_step_cpu']:.1f} us per step); with the controller at "
        f"500 Hz (RK4 still 1 kHz) the loop runs at "
        f"{sim['controller_500hz']['real_time_factor_median']:.1f}x.",
        f"Base parameters: HUBO {tm['hubo_arm']['n_base']}, panda {tm['panda']['n_base']}.",
        "",
    ]
    if "scenarios" in res:
        sc = res["scenarios"]
        lines += [
            "## Scenario 1: identified vs zero initial parameters",
            "",
            f"HUBO, {sc['duration_s']:g} s, desired trajectory = the paper's eq. 62 fitted into "
            "the joint limits (LSR, LEP, LWP amplitudes reduced), q(0) = 0 as in the paper, "
            "1 kHz controller with zero-order hold, RK4 at 1 kHz. 'Identified' = "
            f"{sc['params']}. Convergence: ||q - q_d|| < 0.1 rad for good; "
            "sliding: ||s|| < 1 rad/s for good.",
            "",
            "| gains | start | convergence (s) | sliding conv. (s) | RMS 1st s (rad) | "
            "RMS last s (rad) | peak torque (N m) | RMS torque (N m) | saturated samples |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for variant, rows_ in sc["scenario1"].items():
            for init, row in rows_.items():
                lines.append(
                    f"| {variant} | {init} | {fmt(row['convergence_time'])} | "
                    f"{fmt(row['sliding_convergence_time'])} | "
                    f"{row['tracking_rms_first_s_norm']:.3f} | "
                    f"{row['tracking_rms_last_s_norm']:.4f} | "
                    f"{max(row['peak_torque'].values()):.2f} | "
                    f"{np.linalg.norm(list(row['rms_torque'].values())):.2f} | "
                    f"{row['saturation_total']} |")
        lines += [
            "",
            "RMS values are norms over the 6 joints; peak torque the largest over joints.",
            "",
            "## Scenario 2: 0.5 kg grasped at the palm at mid-run",
            "",
            f"Same robot and trajectory, starting on the trajectory, payload at t = "
            f"{sc['payload']['time_s']:g} s.",
            "",
            "| gains | controller | RMS 2 s before (rad) | RMS after payload (rad) | "
            "RMS last s (rad) | RMS of s after payload (rad/s) | peak torque (N m) | "
            "model error at end (N m) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for variant, rows_ in sc["scenario2"].items():
            for label, row in rows_.items():
                lines.append(
                    f"| {variant} | {label} | {row['tracking_rms_2s_before_payload_norm']:.4f} | "
                    f"{row['tracking_rms_after_payload_norm']:.4f} | "
                    f"{row['tracking_rms_last_s_norm']:.4f} | "
                    f"{row['sliding_rms_after_payload_norm']:.4f} | "
                    f"{max(row['peak_torque'].values()):.2f} | "
                    f"{row['parameter_error']['final']:.4f} |")
        lines += [
            "",
            "Model error at end: RMS of Y (theta_hat - theta_plant) over 50 random states, "
            "against the plant with the payload.",
            "",
            "## Reading the numbers",
            "",
        ]
        lines += observations(sc)
        lines.append("")
    return "\n".join(lines) + "\n"


def target_lines(res: dict[str, Any]) -> list[str]:
    """The speed targets of the control issue, met or not (wall-clock medians of this run)."""
    tm, sim = res["timing"], res["timing"]["simulation"]

    def speed(key: str, limit_us: float) -> str:
        cells = []
        for name in ("hubo_arm", "panda"):
            value = tm[name][key]["median_us"]
            verdict = "met" if value < limit_us else "NOT met"
            cells.append(f"{name} {value:.1f} us (cpu {tm[name][key]['cpu_us']:.1f} us, "
                         f"{verdict})")
        return ", ".join(cells)

    factor = sim["real_time_factor_median"]
    return [
        f"- Fast Slotine-Li regressor, target < 15 us: {speed('fast_regressor', 15.0)}.",
        f"- Controller step (standard parameters), target < 30 us: "
        f"{speed('controller_step', 30.0)}.",
        f"- Closed loop, HUBO, RK4 and controller at 1 kHz, target >= 20x real time: "
        f"{factor:.1f}x (best {sim['real_time_factor_best']:.1f}x; "
        f"{'met' if factor >= 20.0 else 'NOT met'}).",
    ]


def summary_lines(res: dict[str, Any]) -> list[str]:
    """The speed targets and the scenario readings of this run."""
    lines = target_lines(res)
    if "scenarios" in res:
        lines += observations(res["scenarios"])
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="speed only, fewer calls")
    parser.add_argument("--speed-only", action="store_true",
                        help="re-measure the speed, keep the scenarios of the last control.json")
    parser.add_argument("--duration", type=float, default=20.0, help="scenario length, s")
    parser.add_argument("--out", default="/tmp/bench_control", help="folder for the runs")
    parser.add_argument("--params", default=None,
                        help="params.json from hubo-arm identify (default: exact identification)")
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    out = Path(args.out)
    res: dict[str, Any] = {"machine": machine_info()}
    say("bench_control: timing ...")
    res["timing"] = timing(500 if args.quick else 3000)
    docs = ROOT / "docs" / "benchmarks"
    if args.speed_only:
        previous = json.loads((docs / "control.json").read_text(encoding="utf-8"))
        res["scenarios"] = previous["scenarios"]
        res["scenarios_machine"] = previous.get("scenarios_machine", previous["machine"])
    elif not args.quick:
        say("bench_control: scenarios ...")
        res["scenarios"] = scenarios(out, args.duration,
                                     Path(args.params) if args.params else None, say)
        res["scenarios_machine"] = res["machine"]
    res = to_jsonable(res)
    atomic_write_json(docs / "control.json", res)
    atomic_write_text(docs / "control.md", markdown(res))
    report_results(args, res, summary_lines(res) + [
        f"wrote {docs / 'control.md'} and {docs / 'control.json'}; runs in {out}"])


if __name__ == "__main__":
    main()
