"""Benchmark payload identification on simulated arms carrying 0.2-2 kg at the tool.

For each arm (HUBO and example-robot-data's UR5 by default) and noise seed: the unloaded arm
runs the toolkit's optimised excitation (``hubo-arm excite`` defaults without the distance
constraint, which the simulated arm does not need; 3 periods) and is
identified from its log by ``hubo-arm identify``'s defaults (the stage); the same arm then
carries a box of 0.2, 0.5, 1 and 2 kg at its tool frame (centre of mass off the frame,
inertia of a solid 10 x 8 x 12 cm box) on the same motion, with friction 5 % higher per kg
of payload (a load presses the gears), and the payload is estimated from that log and
the unloaded model (``identification.payload``), friction re-fitted and not. Both logs look
like a real robot's (as in ``bench_real_data.py``): 83 Hz with +-4 ms jitter, motor
currents through drive gains with 0.5 % noise of each joint's peak, 1e-4 rad encoder
noise, 0.01 rad/s measured velocities, friction with a hard Coulomb sign and an offset,
2 s idle before and after. With a known mass: the same logs read with gains 4 % too low,
the unloaded model identified with them, and the gains' common scale estimated.

Reports the payload mass error (target <= 3 % at 2 kg, <= 10 % at 0.2 kg), the centre of
mass error, whether the inertia was seen, the drive-gain scale error (target <= 2 %) and the
time of the payload step against identify's, on the same machine in the same run.

Writes docs/benchmarks/payload.md and docs/benchmarks/payload.json.

    python scripts/bench_payload.py [--robots hubo_arm ur5] [--seeds 3] [--quick]
                                    [--quiet] [--json]
"""

from __future__ import annotations

# first: one BLAS thread and this worktree on the path, before numpy
from bench_common import (
    ROOT,
    add_output_options,
    machine_info,
    machine_text,
    progress,
    write_results,
)

# isort: split
import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.robot import Robot, load_robot
from hubo_arm.stages.excite import run_excite
from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import gear_ratios
from identification.io.json_file import to_jsonable
from identification.logs.log_import import import_logs
from identification.logs.measurement import (
    JointFriction,
    harmonic_drive_friction,
    inverse_dynamics,
    simulate_log,
    write_columns,
)
from identification.logs.velocity_source import choose_velocity_source
from identification.payload.fit import estimate_payload
from identification.payload.gains import drive_gain_scale
from identification.payload.inertia import PayloadInertia, attach_payload
from identification.payload.system import reduce_loaded
from identification.regressor.observation import ColumnSet
from identification.trajectories.trajectory_file import load_any_trajectory

RATE = 1 / 0.012  # Hz: 12 ms median step
JITTER = 0.004  # s
IDLE = 2.0  # s before and after each run
PERIODS = 3
NOISE_LEVELS = (0.005, 0.02)  # fraction of each joint's peak torque on the unloaded run
POSITION_NOISE = 1e-4  # rad
VELOCITY_NOISE = 0.01  # rad/s
TORQUE_CONSTANT = 0.1  # N m per A on the motor side: drive gain = 0.1 x gear ratio
OFFSET_FRACTION = 0.3  # f0_j = +-0.3 fc_j
FRICTION_PER_KG = 0.05  # the loaded arm's fv and fc: 5 % higher per kg of payload
GAIN_ERROR = 1.04  # known-mass case: the true gains are 1.04 x the given ones
MASSES = (0.2, 0.5, 1.0, 2.0)  # kg
COM = np.array([0.02, -0.01, 0.06])  # m, in the tool frame
BOX = np.array([0.10, 0.08, 0.12])  # m: a solid box's sides
TARGETS = {0.2: 10.0, 2.0: 3.0}  # % mass error, worst seed
GAIN_TARGET = 2.0  # % drive-gain scale error, worst seed


def box(mass: float) -> PayloadInertia:
    """A solid box of ``mass`` kg with sides ``BOX``, its centre at ``COM``."""
    a, b, c = BOX
    moments = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    return PayloadInertia(mass, COM.copy(), np.diag(moments))


def true_friction(robot: Robot, payload_mass: float = 0.0) -> JointFriction:
    """Harmonic-drive viscous and Coulomb friction (hard sign) and an offset; fv and fc
    ``FRICTION_PER_KG`` higher per kg of payload."""
    base = harmonic_drive_friction(gear_ratios(robot), armature=False)
    signs = np.where(np.arange(robot.nv) % 2 == 0, 1.0, -1.0)
    load = 1.0 + FRICTION_PER_KG * payload_mass
    return JointFriction(load * base.viscous, load * base.coulomb, np.zeros(robot.nv),
                         offset=OFFSET_FRACTION * signs * base.coulomb)


def write_log(model, robot: Robot, trajectory, friction: JointFriction, gains: np.ndarray,
              sigma: np.ndarray, path: Path, seed: int) -> None:
    columns = simulate_log(model, trajectory, robot.joint_names, rate=RATE, periods=PERIODS,
                           torque_noise=sigma, position_noise=POSITION_NOISE,
                           velocity_noise=VELOCITY_NOISE, friction=friction, jitter=JITTER,
                           idle_before=IDLE, idle_after=IDLE, drive_gains=gains,
                           rng=np.random.default_rng(seed))
    write_columns(path, columns)


def columns_of(params: dict[str, Any]) -> ColumnSet:
    """The column set of an identify run (its params.json)."""
    return ColumnSet(friction_model=params["friction_model"],
                     coulomb_speed=params["coulomb_speed"], armature=params["armature"])


def identify(robot: Robot, path: Path, gains: np.ndarray, out: Path) -> tuple[dict, float, float]:
    """``hubo-arm identify`` defaults on one log: params.json, wall and CPU seconds."""
    wall, cpu = time.perf_counter(), time.process_time()
    run_identify(robot, str(path), out, drive_gains=[float(g) for g in gains])
    return (json.loads(out.read_text()), time.perf_counter() - wall,
            time.process_time() - cpu)


def payload_step(robot: Robot, path: Path, gains: np.ndarray, params: dict[str, Any],
                 refits: tuple[bool, ...]) -> tuple[dict[bool, Any], float, float]:
    """Read the loaded log as identify does, fold it, estimate the payload (each re-fit
    choice); the wall and CPU seconds of the whole step with the first choice."""
    wall, cpu = time.perf_counter(), time.process_time()
    logs = import_logs([path], robot.joint_names, drive_gains=gains)
    segments, _ = choose_velocity_source(logs.segments, params["cutoff"], "auto")
    system = reduce_loaded(robot.model, segments, columns_of(params), cutoff=params["cutoff"])
    theta = np.array(params["standard_estimate"])
    std = (params["base_indices"], [p["std"] for p in params["base_parameters"]])
    out = {refits[0]: estimate_payload(robot.model, system, robot.tool_frame, theta,
                                       refit_friction=refits[0], unloaded_std=std,
                                       unloaded_rms=params["residual_rms"])}
    seconds = (time.perf_counter() - wall, time.process_time() - cpu)
    for refit in refits[1:]:
        out[refit] = estimate_payload(robot.model, system, robot.tool_frame, theta,
                                      refit_friction=refit, unloaded_std=std,
                                      unloaded_rms=params["residual_rms"])
    return out, *seconds


def errors(found, truth: PayloadInertia) -> dict[str, Any]:
    """Mass (%), centre of mass (mm) and inertia errors, and the errors in stds."""
    p = found.payload
    out = {"mass": p.mass, "mass_std": found.mass_std,
           "mass_error_pct": 100.0 * (p.mass - truth.mass) / truth.mass,
           "mass_z": (p.mass - truth.mass) / found.mass_std,
           "com": p.com, "com_std": found.com_std,
           "com_error_mm": 1e3 * float(np.linalg.norm(p.com - truth.com)),
           "com_z_max": float(np.max(np.abs(p.com - truth.com) / found.com_std)),
           "inertia_identified": found.inertia_identified, "inertia_wald": found.inertia_wald,
           "projected": found.projected, "consistent": found.consistent}
    if found.inertia_identified:
        out["inertia_error_pct"] = float(100.0 * np.abs(p.inertia - truth.inertia).max()
                                         / np.abs(truth.inertia).max())
    if found.friction is not None:
        out["friction_change_pct_max"] = float(max(abs(v) for v in
                                                   found.friction["change_percent"]
                                                   if v is not None))
    return out


def peak_torque(robot: Robot, trajectory, friction: JointFriction) -> np.ndarray:
    """N m per joint: each joint's peak torque on the unloaded run."""
    t = np.linspace(0.0, trajectory.period, 2000)
    q, dq, ddq = trajectory.evaluate(t)
    return np.abs(inverse_dynamics(robot.model, q, dq, ddq, friction)).max(0)


def one_robot(name: str, seeds: int, masses: tuple[float, ...], noises: tuple[float, ...],
              folder: Path, say) -> dict[str, Any]:
    robot = load_robot(name)
    say(f"{name}: optimising the excitation (hubo-arm excite defaults, seed 0, no distance "
        "constraint)")
    # no distance constraint: the simulated arm's self-contact is not the benchmark's
    # subject (excite checks contact even so; the file is written with the warning)
    run_excite(robot, folder / f"{name}_traj.json", seed=0, plot=False, collision=False,
               allow_limit_violation=True)
    trajectory, _ = load_any_trajectory(folder / f"{name}_traj.json")
    gains = TORQUE_CONSTANT * gear_ratios(robot)
    given = gains / GAIN_ERROR
    unloaded_friction = true_friction(robot)
    peak = peak_torque(robot, trajectory, unloaded_friction)
    runs = []
    for noise in noises:
        sigma = noise * peak
        for seed in range(seeds):
            unloaded = folder / f"{name}_unloaded.csv"
            write_log(robot.model, robot, trajectory, unloaded_friction, gains, sigma,
                      unloaded, 1000 * seed)
            params, id_wall, id_cpu = identify(robot, unloaded, gains, folder / "params.json")
            params_off, _, _ = identify(robot, unloaded, given, folder / "params_off.json")
            for mass in masses:
                truth = box(mass)
                loaded = folder / f"{name}_loaded.csv"
                write_log(attach_payload(robot.model, robot.tool_frame, truth), robot,
                          trajectory, true_friction(robot, mass), gains, sigma, loaded,
                          1000 * seed + 1 + int(100 * mass))
                found, wall, cpu = payload_step(robot, loaded, gains, params, (False, True))
                off, _, _ = payload_step(robot, loaded, given, params_off, (False, True))
                scales = {refit: drive_gain_scale(off[refit], mass) for refit in off}
                runs.append({
                    "noise": noise, "seed": seed, "mass": mass,
                    "kept": errors(found[False], truth), "refit": errors(found[True], truth),
                    **{key: {**scale.to_dict(),
                             "error_pct": 100.0 * (scale.scale - GAIN_ERROR) / GAIN_ERROR,
                             "z": (scale.scale - GAIN_ERROR) / scale.std}
                       for key, scale in (("gain_kept", scales[False]),
                                          ("gain_refit", scales[True]))},
                    "seconds": {"identify_wall": id_wall, "identify_cpu": id_cpu,
                                "payload_wall": wall, "payload_cpu": cpu},
                    "residual_rms": {"unloaded_model": found[False].residual_rms_unloaded,
                                     "with_payload": found[False].residual_rms},
                    "lines": {"kept": found[False].lines() + [scales[False].line()],
                              "refit": found[True].lines() + [scales[True].line()]},
                })
                say(f"{name} noise {100 * noise:g} % seed {seed} {mass:g} kg: mass "
                    f"{found[False].payload.mass:.4g} +- {found[False].mass_std:.2g} kg "
                    f"(re-fit {found[True].payload.mass:.4g}), gain scale "
                    f"{scales[False].scale:.4f} (true {GAIN_ERROR})")
    return {"robot": name, "tool_frame": robot.tool_frame, "joint_names": robot.joint_names,
            "peak_torque": peak, "drive_gains": gains, "runs": runs,
            "table": aggregate(runs, masses, noises)}


def aggregate(runs: list[dict], masses: tuple[float, ...], noises: tuple[float, ...]
              ) -> list[dict[str, Any]]:
    """Per noise level and mass: mean and worst (over seeds) errors, targets."""
    table = []
    for noise in noises:
        for mass in masses:
            mine = [r for r in runs if r["mass"] == mass and r["noise"] == noise]

            def stat(group: str, key: str, kind: str, rows: list[dict] = mine) -> float:
                values = np.abs([r[group][key] for r in rows])
                return float(values.mean() if kind == "mean" else values.max())

            target = TARGETS.get(mass)
            row: dict[str, Any] = {"noise": noise, "mass": mass, "seeds": len(mine),
                                   "mass_target_pct": target}
            for group in ("kept", "refit"):
                row[group] = {
                    "mass_error_pct_mean": stat(group, "mass_error_pct", "mean"),
                    "mass_error_pct_worst": stat(group, "mass_error_pct", "max"),
                    "mass_z_worst": stat(group, "mass_z", "max"),
                    "com_error_mm_mean": stat(group, "com_error_mm", "mean"),
                    "com_error_mm_worst": stat(group, "com_error_mm", "max"),
                    "inertia_identified": sum(bool(r[group]["inertia_identified"])
                                              for r in mine),
                    "gain_scale_error_pct_mean": stat(f"gain_{group}", "error_pct", "mean"),
                    "gain_scale_error_pct_worst": stat(f"gain_{group}", "error_pct", "max"),
                }
                row[group]["mass_target_met"] = (
                    None if target is None else row[group]["mass_error_pct_worst"] <= target)
                row[group]["gain_target_met"] = (row[group]["gain_scale_error_pct_worst"]
                                                 <= GAIN_TARGET)
            table.append(row)
    return table


def fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{float(x):.{digits}g}"


def markdown(result: dict[str, Any]) -> str:
    m = result["machine"]
    lines = [
        "# Payload benchmark: a payload's inertia and the drive gains from loaded logs",
        "",
        f"Run {machine_text(m)}; shared), Python "
        f"{m['python']}, numpy {m['numpy']}, Pinocchio {m['pinocchio']}; "
        f"{result['seconds']:.0f} s, seeds 0-{result['seeds'] - 1}. "
        "`python scripts/bench_payload.py`; raw numbers in `payload.json`.",
        "",
        "## Setting",
        "",
        "- Arms: " + ", ".join(f"{r['robot']} (payload at `{r['tool_frame']}`)"
                               for r in result["robots"]) + ". Unloaded: the nominal URDF "
        "with harmonic-drive friction (fv = 0.01 N, fc = 0.008 N for gear ratio N, hard "
        "Coulomb sign) and an offset f0 = +-0.3 fc.",
        f"- Payload: a solid box of {BOX[0] * 100:g} x {BOX[1] * 100:g} x {BOX[2] * 100:g} cm, "
        f"centre of mass ({', '.join(f'{v:g}' for v in COM)}) m in the tool frame, "
        f"{', '.join(f'{v:g}' for v in result['masses'])} kg; the loaded arm's fv and fc "
        f"{100 * FRICTION_PER_KG:g} % higher per kg.",
        f"- Logs (unloaded and loaded, the same optimised excitation: `hubo-arm excite` "
        f"defaults, seed 0, no distance constraint; {PERIODS} periods, "
        "different noise): 83.3 Hz +- 4 ms jitter, currents through drive gains (0.1 N m/A x "
        "gear ratio) with noise of "
        + " or ".join(f"{100 * v:g} %" for v in result["noises"])
        + " of each joint's peak torque on the unloaded run (column `noise`), "
        f"{POSITION_NOISE:g} rad encoder noise, {VELOCITY_NOISE:g} rad/s measured velocities, "
        f"{IDLE:g} s idle before and after.",
        "- Unloaded model: `hubo-arm identify` defaults (ridge, viscous-Coulomb-offset "
        "friction, 5 Hz filter, velocity source auto, min-speed auto). Payload: "
        "`identification.payload` (the loaded log read and streamed like identify's, "
        "weighted least squares, point-mass fallback by the Wald test, log-Cholesky refit "
        "when not a physical body), friction re-fitted (`refit`) or kept (`no refit`).",
        f"- Known mass: the same logs read with gains {100 * (1 - 1 / GAIN_ERROR):.2f} % too "
        f"low (the true gains are {GAIN_ERROR} x the given ones), the unloaded model "
        "identified with them, the gains' scale = known mass / mass found.",
        "",
        "## Results (mean and worst over seeds)",
        "",
        "`kept`: the unloaded model's friction (the default); `refit`: friction re-fitted on "
        "the loaded log. Gain scale: the known-mass case.",
        "",
        "| arm | noise | mass (kg) | mass error %, kept: mean | worst | refit: worst | target "
        "| worst error / std, kept | CoM error mm, kept: mean | worst | inertia seen, kept | "
        "gain scale error %, kept: mean | worst | refit: worst | target 2 % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for robot in result["robots"]:
        for row in robot["table"]:
            kept, refit = row["kept"], row["refit"]
            met = [g["mass_target_met"] for g in (kept, refit)]
            target = ("-" if row["mass_target_pct"] is None else
                      f"<= {row['mass_target_pct']:g}: kept {'met' if met[0] else 'missed'}, "
                      f"refit {'met' if met[1] else 'missed'}")
            gains = [g["gain_target_met"] for g in (kept, refit)]
            lines.append(
                f"| {robot['robot']} | {100 * row['noise']:g} % | {row['mass']:g} | "
                f"{fmt(kept['mass_error_pct_mean'])} | {fmt(kept['mass_error_pct_worst'])} | "
                f"{fmt(refit['mass_error_pct_worst'])} | {target} | "
                f"{fmt(kept['mass_z_worst'])} | {fmt(kept['com_error_mm_mean'])} | "
                f"{fmt(kept['com_error_mm_worst'])} | "
                f"{kept['inertia_identified']} of {row['seeds']} | "
                f"{fmt(kept['gain_scale_error_pct_mean'])} | "
                f"{fmt(kept['gain_scale_error_pct_worst'])} | "
                f"{fmt(refit['gain_scale_error_pct_worst'])} | "
                f"kept {'met' if gains[0] else 'missed'}, refit "
                f"{'met' if gains[1] else 'missed'} |")
    lines += ["", "## Time (same run, same machine)", "",
              "| arm | identify, wall s (median) | payload step, wall s (median) | ratio | "
              "identify CPU s | payload CPU s |", "|---|---|---|---|---|---|"]
    for robot in result["robots"]:
        s = [r["seconds"] for r in robot["runs"]]
        iw = float(np.median([x["identify_wall"] for x in s]))
        pw = float(np.median([x["payload_wall"] for x in s]))
        ic = float(np.median([x["identify_cpu"] for x in s]))
        pc = float(np.median([x["payload_cpu"] for x in s]))
        lines.append(f"| {robot['robot']} | {iw:.2f} | {pw:.2f} | {pw / iw:.2f} | {ic:.2f} | "
                     f"{pc:.2f} |")
    first = result["robots"][0]["runs"][-1]
    long_log = result.get("long_log")
    if long_log:
        lines.append(
            f"| hubo_arm, one log of {long_log['samples']} samples at "
            f"{long_log['rate_hz']:g} Hz | {long_log['identify_wall']:.2f} | "
            f"{long_log['payload_wall']:.2f} | "
            f"{long_log['payload_wall'] / long_log['identify_wall']:.2f} | "
            f"{long_log['identify_cpu']:.2f} | {long_log['payload_cpu']:.2f} |")
    lines += ["", "The payload step reads the loaded log, streams it over every column of the "
              "unloaded model (identify streams the base columns only) and solves a system of "
              "10 + friction unknowns; identify also computes the base parameters and the "
              "velocity-noise statistics.", "",
              f"## What the user reads ({result['robots'][0]['robot']}, "
              f"{100 * first['noise']:g} % noise, seed {first['seed']}, {first['mass']:g} kg)",
              "", "Friction kept (the default):", "", "```", *first["lines"]["kept"], "```", "",
              "Friction re-fitted:", "", "```", *first["lines"]["refit"], "```", "",
              "## Reading", "", *result["reading"], "", result["verdict"], ""]
    return "\n".join(lines)


def reading(result: dict[str, Any]) -> list[str]:
    """Findings computed from the numbers of this run."""
    rows = [(robot["robot"], row) for robot in result["robots"] for row in robot["table"]]
    runs = [run for robot in result["robots"] for run in robot["runs"]]
    heavy = [row for _, row in rows if row["mass"] == max(result["masses"])]
    light = [row for _, row in rows if row["mass"] == min(result["masses"])]

    def worst(group: list[dict], key: str) -> str:
        return fmt(max(row[key]["mass_error_pct_worst"] for row in group))

    def z(key: str) -> str:
        return fmt(max(abs(run[key]["mass_z"]) for run in runs))

    def inertia(key: str) -> str:
        seen = [run[key]["inertia_error_pct"] for run in runs if run[key]["inertia_identified"]]
        heavy_seen = [run[key]["inertia_error_pct"] for run in runs
                      if run[key]["inertia_identified"] and run["mass"] == max(result["masses"])]
        return (f"seen in {len(seen)} of {len(runs)} runs, median error {fmt(np.median(seen))} "
                f"% of the largest moment (at {max(result['masses']):g} kg: "
                f"{fmt(np.median(heavy_seen))} %)" if seen else f"seen in 0 of {len(runs)} runs")

    return [
        f"- The loaded arm's friction is {100 * FRICTION_PER_KG:g} % higher per kg. With it "
        f"re-fitted the model is right and the errors are noise: mass errors up to {z('refit')} "
        "standard deviations (they include the unloaded model's uncertainty, carried through "
        "from params.json), the inertia " + inertia("refit") + ".",
        f"- With the unloaded friction kept, the friction change is misfit: mass errors up to "
        f"{z('kept')} standard deviations, and the misfit shows as an inertia: "
        + inertia("kept") + ". The loaded residual then exceeds the unloaded fit's, which the "
        "estimate points out (see above): re-fit the friction then.",
        f"- Mass error, worst seed: at {max(result['masses']):g} kg {worst(heavy, 'kept')} % "
        f"kept, {worst(heavy, 'refit')} % re-fitted; at {min(result['masses']):g} kg "
        f"{worst(light, 'kept')} % and {worst(light, 'refit')} %: at small payloads the three "
        "extra unknowns per joint of the re-fit cost about what the small friction change "
        "does.",
        "- The drive-gain scale from a known mass is the mass error itself (scale = known / "
        "found), so its target holds where the mass is found within 2 %.",
    ]


def long_log_timing(say) -> dict[str, Any]:
    """Identify and the payload step on one long log (HUBO, 500 Hz, 1e5 samples)."""
    robot = load_robot("hubo_arm")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        run_excite(robot, folder / "traj.json", seed=0, plot=False, collision=False,
                   allow_limit_violation=True)
        trajectory, _ = load_any_trajectory(folder / "traj.json")
        gains = TORQUE_CONSTANT * gear_ratios(robot)
        friction = true_friction(robot)
        sigma = NOISE_LEVELS[0] * peak_torque(robot, trajectory, friction)
        periods = 20
        for name, model in (("unloaded", robot.model),
                            ("loaded", attach_payload(robot.model, robot.tool_frame, box(1.0)))):
            columns = simulate_log(model, trajectory, robot.joint_names, rate=500.0,
                                   periods=periods, torque_noise=sigma,
                                   position_noise=POSITION_NOISE, velocity_noise=VELOCITY_NOISE,
                                   friction=friction, jitter=0.0002, drive_gains=gains,
                                   rng=np.random.default_rng(5))
            write_columns(folder / f"{name}.csv", columns)
        say("long log: identify and the payload step on 1e5 samples")
        params, id_wall, id_cpu = identify(robot, folder / "unloaded.csv", gains,
                                           folder / "params.json")
        _, wall, cpu = payload_step(robot, folder / "loaded.csv", gains, params, (False,))
        samples = len(columns["t"])
    return {"samples": samples, "rate_hz": 500.0, "identify_wall": id_wall,
            "identify_cpu": id_cpu, "payload_wall": wall, "payload_cpu": cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", nargs="+", default=["hubo_arm", "ur5"],
                        help="arms (load_robot names or URDF paths)")
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds per arm")
    parser.add_argument("--quick", action="store_true",
                        help="one seed, 0.2 and 2 kg, the lower noise only")
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    started = time.perf_counter()
    seeds = 1 if args.quick else args.seeds
    masses = (0.2, 2.0) if args.quick else MASSES
    noises = NOISE_LEVELS[:1] if args.quick else NOISE_LEVELS
    with tempfile.TemporaryDirectory() as scratch:
        robots = [one_robot(name, seeds, masses, noises, Path(scratch), say)
                  for name in args.robots]
    long_log = None if args.quick else long_log_timing(say)
    result: dict[str, Any] = {"machine": machine_info(), "seeds": seeds, "masses": masses,
                              "noises": noises, "long_log": long_log,
                              "quick": args.quick, "robots": robots,
                              "seconds": time.perf_counter() - started}
    rows = [row for robot in robots for row in robot["table"]]
    verdicts = []
    for group, label in (("kept", "friction kept (default)"), ("refit", "friction re-fitted")):
        met = all(r[group]["mass_target_met"] is not False for r in rows)
        gains_met = all(r[group]["gain_target_met"] for r in rows)
        misses = [f"{r['mass']:g} kg at {100 * r['noise']:g} % noise"
                  for r in rows if not r[group]["gain_target_met"]]
        verdicts.append(
            f"{label}: mass targets (<= 10 % at 0.2 kg, <= 3 % at 2 kg, worst seed) "
            f"{'met' if met else 'missed'} on every arm and noise; drive-gain scale (<= 2 %, "
            "worst seed) " + ("met at every mass." if gains_met else
                              f"missed at {', '.join(misses)}."))
    result["verdict"] = " ".join(verdicts)
    result = to_jsonable(result)
    result["reading"] = reading(result)
    docs = ROOT / "docs" / "benchmarks"
    write_results(args, docs / "payload", result, markdown, [result["verdict"]])


if __name__ == "__main__":
    main()
