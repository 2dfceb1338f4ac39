"""Benchmark the control library: regressor and controller speed, closed-loop simulation
speed, and composite against gradient adaptation (model error over time from the exact,
identified and zero starts; the unmodelled 0.25 kg hand; tracking; with and without noise).

Writes docs/benchmarks/control.md and docs/benchmarks/control.json; the identification
data of the 'identified' start go to --out (default /tmp/bench_control).

    python scripts/bench_control.py [--quick] [--duration S] [--out DIR] [--quiet] [--json]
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
from typing import Any

import numpy as np
import pinocchio as pin
from bench_common import add_output_options, machine_info, progress, report_results

from control import (
    JointLimits,
    SlotineLiController,
    gains_from_inertia,
    recursive_slotine_li_regressor,
    slotine_li_regressor,
)
from control.metrics import torque_prediction_error
from control.simulation import simulate
from control.trajectories import sample
from hubo_arm.robot import load_robot
from hubo_arm.stages.control import default_trajectory
from identification.io.atomic import atomic_write_json, atomic_write_text
from identification.io.json_file import to_jsonable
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
        composite = SlotineLiController(model, 1.0, 5.0, 1e-6, robot.parameters(),
                                        tau_max=robot.tau_max, adaptation="composite")
        entry["controller_step_composite"] = per_call_us(
            lambda: composite.step(q, qd, zeros, zeros, zeros, 1e-3), calls)  # noqa: B023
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


HAND_MASS = 0.25  # kg, the pipeline's true robot: a hand the URDF lacks
NOISE = (1e-4, 1e-3)  # rad, rad/s: sensor noise on what the controller sees
CHECK_TIMES = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)  # s, model error read at these times


def identified_estimate(robot, out: Path, say: Callable[[str], None]) -> np.ndarray:
    """10 n standard values identified as the pipeline does: the true robot (with the hand)
    on the paper's Table III trajectory (inside the limits), 0.05 N m and 1e-4 rad noise,
    derivatives estimated from the positions, ridge estimator."""
    from hubo_arm.hubo.paper import TABLE3_OMEGA_F, table3_coefficients
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.measure import run_measure
    from identification.trajectories.fourier import FourierTrajectory

    a, b = table3_coefficients()
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    traj = FourierTrajectory(q0, a, b, TABLE3_OMEGA_F)
    out.mkdir(parents=True, exist_ok=True)
    traj_path = out / "table3_traj.json"
    atomic_write_json(traj_path, {"robot": robot.name, "joint_names": robot.joint_names,
                                  **traj.to_dict()})
    data = out / "data.csv"
    run_measure(robot, traj_path, data, ideal=True, with_derivatives=False, rate=100.0,
                periods=1, torque_noise=0.05,
                position_noise=1e-4, hand_mass=HAND_MASS, seed=0)
    params = out / "params.json"
    run_identify(robot, data, params, method="ridge", seed=0, armature=False, warn=say)
    doc = json.loads(params.read_text(encoding="utf-8"))
    say(f"bench_control: identified {params} (condition number {doc['condition_number']:.3g})")
    return np.array(doc["standard_estimate"], dtype=float)[:10 * robot.nv]


def adaptation_runs(out: Path, duration: float, say: Callable[[str], None]) -> dict[str, Any]:
    """Gradient against composite adaptation on HUBO (eq. 62 trajectory, q(0) = 0, gains
    from the rule, 1 kHz): the bare URDF plant and the plant with the 0.25 kg hand."""
    robot = load_robot("hubo_arm")
    n = robot.nv
    trajectory, _ = default_trajectory(robot)
    q0 = np.clip(np.zeros(n), robot.q_lower, robot.q_upper)
    poses = np.vstack([q0, sample(trajectory, np.linspace(0.0, duration, 40), n)[0]])
    gains = gains_from_inertia(robot.model, poses, 1e-3)
    limits = JointLimits(robot.q_lower, robot.q_upper, robot.v_max)
    hand_model = robot.model_with_tool_mass(HAND_MASS)
    hand_truth = np.concatenate([np.array(hand_model.inertias[j].toDynamicParameters())
                                 for j in range(1, hand_model.njoints)])
    plants = {"urdf": (robot.model, robot.parameters()), "hand": (hand_model, hand_truth)}
    starts = {"exact": None, "cad": robot.parameters(), "zero": np.zeros(10 * n),
              "identified": identified_estimate(robot, out / "identify", say)}
    cases = [("urdf", start, law) for start in ("exact", "zero")
             for law in ("gradient", "composite")]
    cases += [("hand", start, law) for start in ("cad", "identified", "zero")
              for law in ("fixed", "gradient", "composite")]
    rows = []
    for noisy in (False, True):
        for plant_key, start, law in cases:
            plant, truth = plants[plant_key]
            theta0 = truth if start == "exact" else starts[start]
            ctrl = SlotineLiController(
                robot.model, gains.kd, gains.lam, 1e-6, theta0, tau_max=robot.tau_max,
                adapt=law != "fixed", adaptation="gradient" if law == "fixed" else law)
            began = time.process_time()
            res = simulate(plant, ctrl, trajectory, duration, q0=q0, limits=limits,
                           noise_std=NOISE if noisy else (0.0, 0.0),
                           rng=np.random.default_rng(0), qd_limit=10.0 * robot.v_max)
            cpu = time.process_time() - began
            idx = [int(round(t / 1e-3)) for t in CHECK_TIMES if t <= duration]
            errors = torque_prediction_error(
                robot.model, robot.q_lower, robot.q_upper,
                [(ctrl.standard_estimate(res.theta_hat[k]), truth) for k in idx])
            e = res.q - res.q_d
            last = res.t >= res.t[-1] - 1.0
            rms_last = np.sqrt(np.mean(e[last] ** 2, axis=0))
            row = {
                "plant": plant_key, "start": start, "law": law, "noise": noisy,
                "model_error": {f"{CHECK_TIMES[i]:g}": v for i, v in enumerate(errors)},
                "tracking_rms_last_s_norm": float(np.linalg.norm(rms_last)),
                "tracking_rms_last_s_worst": robot.joint_names[int(np.argmax(rms_last))],
                "tracking_rms_last_s_max": float(rms_last.max()),
                "tracking_rms_first_s_norm": float(np.linalg.norm(
                    np.sqrt(np.mean(e[res.t <= 1.0] ** 2, axis=0)))),
                "peak_torque": float(np.abs(res.tau).max()),
                "saturation_total": int(res.saturation_count.sum()),
                "limit_violations": res.limits.total,
                "real_time_factor_cpu": duration / max(cpu, 1e-9),
            }
            rows.append(row)
            say(f"bench_control: {plant_key} {start} {law} noise={noisy}: model error "
                f"{errors[0]:.4g} -> {errors[-1]:.4g} N m, last-second RMS "
                f"{row['tracking_rms_last_s_norm']:.4g} rad")
    return {
        "duration_s": duration, "hand_mass_kg": HAND_MASS, "noise_std": list(NOISE),
        "gains": {"kd": gains.kd, "lambda": gains.lam, "loop_gain": gains.loop_gain,
                  "P": 1e-6},
        "rows": rows,
    }


def fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "never"
    return f"{x:.{digits}g}"


def find(ad: dict[str, Any], plant: str, start: str, law: str, noise: bool) -> dict[str, Any]:
    """The row of one run."""
    return next(r for r in ad["rows"] if (r["plant"], r["start"], r["law"], r["noise"]) ==
                (plant, start, law, noise))


def observations(ad: dict[str, Any]) -> list[str]:
    """Comparisons computed from the adaptation table (ratios of its entries)."""
    end = f"{max(float(k) for k in ad['rows'][0]['model_error']):g}"
    out = []
    for noise in (False, True):
        tag = "with noise" if noise else "without noise"
        comp, grad = (find(ad, "urdf", "zero", law, noise) for law in ("composite", "gradient"))
        out.append(
            f"- Zero start, bare plant, {tag}: the model error goes from "
            f"{comp['model_error']['0']:.3g} to {comp['model_error'][end]:.3g} N m with the "
            f"composite law and to {grad['model_error'][end]:.3g} N m with the gradient law "
            f"({grad['model_error'][end] / max(comp['model_error'][end], 1e-300):.0f}x).")
        comp, grad = (find(ad, "urdf", "exact", law, noise) for law in ("composite", "gradient"))
        out.append(
            f"- Exact start, {tag}: after {end} s the model error is "
            f"{comp['model_error'][end]:.2g} N m (composite) and "
            f"{grad['model_error'][end]:.2g} N m (gradient).")
        for start in ("cad", "identified"):
            rows = {law: find(ad, "hand", start, law, noise)
                    for law in ("fixed", "gradient", "composite")}
            out.append(
                f"- Hand plant, {start} start, {tag}: model error at the end "
                + ", ".join(f"{law} {r['model_error'][end]:.3g}" for law, r in rows.items())
                + " N m; last-second tracking RMS "
                + ", ".join(f"{law} {r['tracking_rms_last_s_norm']:.3g}"
                            for law, r in rows.items()) + " rad.")
    wins = sum(find(ad, p, s, "composite", z)["model_error"][end]
               < find(ad, p, s, "gradient", z)["model_error"][end]
               for p, s in (("urdf", "exact"), ("urdf", "zero"), ("hand", "cad"),
                            ("hand", "identified"), ("hand", "zero")) for z in (False, True))
    exact = max(find(ad, "urdf", "exact", "composite", z)["model_error"][end]
                for z in (False, True))
    out.append(
        f"- Default adaptation: **composite**. It ends with the smaller model error in {wins} "
        "of the 10 (start, plant, noise) cases, keeps an exact model within "
        f"{exact:.2g} N m with and without noise, and is the only law that learns the hand "
        "or a zero start within the run. It costs about 3-4x the CPU of the gradient law "
        "(still faster than real time). The gradient law stays available "
        "(`adaptation='gradient'`).")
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
        ("controller step, composite (standard)", "controller_step_composite", "-"),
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
    if "adaptation" in res:
        ad = res["adaptation"]
        times = list(ad["rows"][0]["model_error"])
        g = ad["gains"]
        lines += [
            "## Composite against gradient adaptation",
            "",
            f"HUBO, {ad['duration_s']:g} s, the paper's eq. 62 fitted into the joint limits, "
            "q(0) = 0 as in the paper, 1 kHz controller (zero-order hold) and RK4. Gains from "
            "the rule (docs/design/control.md): K_D = "
            f"{', '.join(f'{x:.3g}' for x in g['kd'])} N m s/rad, Lambda = "
            f"{', '.join(f'{x:.3g}' for x in g['lambda'])} 1/s (largest eig(M^-1 K_D) T = "
            f"{g['loop_gain']:.3f}); P (gradient) = P0 (composite) = {g['P']:g}; composite "
            "R = 1e8, filter 2 rad/s, forgetting 0.5 1/s; standard (60) parameters. Plants: "
            "`urdf` = the bare URDF; `hand` = the pipeline's true robot, the URDF plus a "
            f"{ad['hand_mass_kg']:g} kg hand at the palm. Starts: `exact` = the plant's "
            "parameters, `cad` = the URDF's (wrong by the hand), `identified` = ridge "
            "identification from simulated data of the hand plant (Table III trajectory, "
            "0.05 N m and 1e-4 rad noise, derivatives from positions), `zero`. `fixed` = no "
            f"adaptation. Noise: {ad['noise_std'][0]:g} rad and {ad['noise_std'][1]:g} rad/s "
            "(Gaussian) on what the controller measures. Model error: RMS of "
            "Y (theta_hat - theta_plant) over 50 random states (N m), at the times given.",
            "",
            "| plant | start | law | noise | " + " | ".join(f"{t} s" for t in times)
            + " | RMS 1st s (rad) | RMS last s (rad) | worst joint | peak tau (N m) | "
            "saturated | limit violations | x real time |",
            "|---|---|---|---|" + "---|" * (len(times) + 7),
        ]
        for r in ad["rows"]:
            lines.append(
                f"| {r['plant']} | {r['start']} | {r['law']} | {'yes' if r['noise'] else 'no'} | "
                + " | ".join(f"{r['model_error'][t]:.3g}" for t in times)
                + f" | {r['tracking_rms_first_s_norm']:.3g} | "
                f"{r['tracking_rms_last_s_norm']:.3g} | {r['tracking_rms_last_s_worst']} | "
                f"{r['peak_torque']:.3g} | {r['saturation_total']} | {r['limit_violations']} | "
                f"{r['real_time_factor_cpu']:.1f} |")
        lines += ["", "RMS tracking values are norms over the 6 joints; limit violations count "
                  "(joint, 1 ms state) pairs outside the position or speed limits.", "",
                  "## Reading the numbers", ""]
        lines += observations(ad)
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
    if "adaptation" in res:
        lines += observations(res["adaptation"])
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="speed only, fewer calls")
    parser.add_argument("--speed-only", action="store_true",
                        help="re-measure the speed, keep the runs of the last control.json")
    parser.add_argument("--duration", type=float, default=20.0, help="run length, s")
    parser.add_argument("--out", default="/tmp/bench_control", help="folder for the data")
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
        res["adaptation"] = previous["adaptation"]
    elif not args.quick:
        say("bench_control: adaptation runs ...")
        res["adaptation"] = adaptation_runs(out, args.duration, say)
    res = to_jsonable(res)
    atomic_write_json(docs / "control.json", res)
    atomic_write_text(docs / "control.md", markdown(res))
    report_results(args, res, summary_lines(res) + [
        f"wrote {docs / 'control.md'} and {docs / 'control.json'}; runs in {out}"])


if __name__ == "__main__":
    main()
