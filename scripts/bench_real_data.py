"""Benchmark identification on simulated logs that look like a real robot's.

The true HUBO arm (nominal URDF plus a 0.25 kg hand) with viscous + Coulomb
friction (hard sign) and a constant offset per joint is logged at about 83 Hz with
steps of 8-16 ms, motor currents through drive gains with 0.5 % current noise,
encoder noise and measured velocities with noise, and idle time before and after
the motion. It is identified on one Fourier run (3 periods of the toolkit's optimised
rest-to-rest excitation; ``--fit-run table3``: the paper's Table III trajectory) and
validated on a point-to-point run with rests (8 random poses). For
every friction model and Coulomb speed: the held-out RMS error per joint over all
samples and over the moving samples, against the noise floor (the measurement noise
itself) and the nominal URDF.

Validation (issue 24): each check log made real-like (logger pauses, a lone row between
two, stale rows), two models identified with different cut-offs and Coulomb speeds are
validated together and alone: the scored sample count must be the same and equal the rows
minus the stale rows, the states identical, and each score equal to the one of a
plain-numpy predictor written here (Pinocchio's regressor times the standard estimate plus
the friction terms, on the same states) to 1e-9. On the KUKA LWR4+ recordings (when
``shared/data/kuka_lwr4`` is there): identified on 2 and 3 with two settings, validated
with the nominal URDF on 1: the same 5027 samples, and each pooled normalised RMS within
5 % of the plain-numpy evaluation on the raw arrays and of the data README's numbers.

Settings selection (issue 26): torque-sensor logs whose truth differs from the model as
real ones do (Stribeck friction, velocities pre-filtered by the controller, with and
without accelerations, 100 Hz and 1 kHz), identified with the defaults (the settings
cross-validated on the log) and with a grid (Coulomb speed 0.001-0.05 rad/s x cut-off
2-20 Hz), all validated on a separate held-out run (target: the default within 2 % of the
grid's best); the same on the KUKA recordings with and without their accelerations; and
the cost of the whole selection against one plain identify at 1e5 samples (target 3 x).

Writes docs/benchmarks/real-data.md and docs/benchmarks/real-data.json.

    python scripts/bench_real_data.py [--seeds 3] [--quick] [--selection-only] [--quiet]
        [--json]
"""

from __future__ import annotations

# first: one BLAS thread and this worktree on the path, before numpy
from bench_common import ROOT, add_output_options, machine_info, progress, report_results

# isort: split
import argparse
import json
import os
import re
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.robot import Robot, load_robot
from hubo_arm.stages.excite import run_excite, table3_trajectory
from hubo_arm.stages.measure import gear_ratios
from identification.estimation.estimators import estimate
from identification.excitation.problem import ExcitationLimits
from identification.io.atomic import atomic_write_json, atomic_write_text
from identification.io.json_file import to_jsonable
from identification.logs.log_import import import_logs
from identification.logs.measurement import (
    JointFriction,
    harmonic_drive_friction,
    inverse_dynamics,
    simulate_log,
    write_columns,
)
from identification.logs.segments import (
    prepare_segments,
    segments_velocity_noise,
    stacked_system,
)
from identification.logs.velocity_source import choose_velocity_source
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.friction import FRICTION_MODELS, default_min_speed
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.regressor.parameters import standard_parameters
from identification.signal.filters import DEFAULT_CUTOFF
from identification.trajectories.fourier import FourierTrajectory
from identification.trajectories.point_to_point import point_to_point
from identification.trajectories.trajectory_file import load_any_trajectory

RATE = 1 / 0.012  # Hz: 12 ms median step
JITTER = 0.004  # s: steps from 8 to 16 ms
IDLE = 2.0  # s before and after each run
CURRENT_NOISE = 0.005  # fraction of each joint's peak current (1 sigma)
POSITION_NOISE = 1e-4  # rad
VELOCITY_NOISE = 0.01  # rad/s, measured velocities
TORQUE_CONSTANT = 0.1  # N m per A on the motor side: drive gain = 0.1 x gear ratio
HAND_MASS = 0.25  # kg
OFFSET_FRACTION = 0.3  # f0_j = +-0.3 fc_j, alternating sign
MOVING_SPEED = 0.05  # rad/s: a joint "moves" faster than this
SPEED_FACTORS = (0.0, 1.0, 3.0, 10.0, 30.0)  # Coulomb speed / velocity noise
METHOD = "ols"  # wls measured no better here (1.27 vs 1.24 worst, before 2026-12-16)
VELOCITY_SOURCE = os.environ.get("BENCH_VELOCITY_SOURCE", "auto")
DEFAULT_LABEL = "viscous-coulomb-offset v_s=3 sigma_v, min-speed auto"


def true_friction(robot: Robot) -> JointFriction:
    """Harmonic-drive viscous and Coulomb friction (hard sign) and an offset."""
    base = harmonic_drive_friction(gear_ratios(robot), armature=False)
    signs = np.where(np.arange(robot.nv) % 2 == 0, 1.0, -1.0)
    return JointFriction(base.viscous, base.coulomb, np.zeros(robot.nv),
                         offset=OFFSET_FRACTION * signs * base.coulomb)


def make_log(robot: Robot, true_model, trajectory, periods: int, friction: JointFriction,
             gains: np.ndarray, sigma_tau: np.ndarray, path: Path, seed: int
             ) -> dict[str, np.ndarray]:
    """Write one simulated log (currents, measured velocities, jitter, idle parts); returns
    its columns."""
    columns = simulate_log(true_model, trajectory, robot.joint_names, rate=RATE, periods=periods,
                           torque_noise=sigma_tau, position_noise=POSITION_NOISE,
                           velocity_noise=VELOCITY_NOISE, friction=friction, jitter=JITTER,
                           idle_before=IDLE, idle_after=IDLE, drive_gains=gains,
                           rng=np.random.default_rng(seed))
    write_columns(path, columns)
    return columns


def true_torque(true_model, trajectory, friction: JointFriction, t: np.ndarray,
                duration: float) -> np.ndarray:
    """Noise-free torques of the true robot at log times ``t`` (idle before and after)."""
    q, dq, ddq = trajectory.evaluate(np.clip(t - IDLE, 0.0, duration))
    still = (t < IDLE) | (t > IDLE + duration)
    dq[still] = 0.0
    ddq[still] = 0.0
    return inverse_dynamics(true_model, q, dq, ddq, friction)


def rms(x: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Per-joint RMS (over ``mask`` where given)."""
    if mask is None:
        return np.sqrt(np.mean(x**2, axis=0))
    return np.array([np.sqrt(np.mean(x[mask[:, j], j] ** 2)) if mask[:, j].any() else np.nan
                     for j in range(x.shape[1])])


def fit_trajectory(robot: Robot, kind: str, folder: Path, say) -> FourierTrajectory:
    """The Fourier run identified on: the toolkit's own optimised rest-to-rest excitation
    (``hubo-arm excite``, seed 0, with the swarm settings its numbers in
    docs/benchmarks/real-data.md were measured with: 150 iterations, stopped at the paper's
    cond < 130; the stage's default is now the pipeline's budget), or the
    paper's Table III coefficients (``table3``: not rest-to-rest, the log starts and stops
    with a velocity step no real arm makes)."""
    if kind == "table3":
        return table3_trajectory(robot)
    path = folder / "excite.json"
    say("optimising the excitation trajectory (seed 0, 150 iterations, target cond 130)")
    run_excite(robot, path, seed=0, plot=False, iterations=None, target_cond=130.0)
    trajectory, _ = load_any_trajectory(path)
    return trajectory


def one_seed(robot: Robot, seed: int, folder: Path, quick: bool, say,
             excite: FourierTrajectory) -> dict[str, Any]:
    """Every friction model and Coulomb speed on one pair of simulated runs."""
    n = robot.nv
    true_model = robot.model_with_tool_mass(HAND_MASS)
    friction = true_friction(robot)
    gains = TORQUE_CONSTANT * gear_ratios(robot)
    limits = ExcitationLimits.build(n, robot.q_exc_lower, robot.q_exc_upper, robot.v_max,
                                    robot.tau_max, 3.0, robot.joint_names)
    check = point_to_point(robot.model, limits, 4 if quick else 8, np.random.default_rng(seed),
                           rest=1.0, speed=0.5)
    periods = 2 if quick else int(os.environ.get("BENCH_PERIODS", "3"))
    # N m: 0.5 % of each joint's peak current on the Table III run, times the gain; the
    # same absolute noise whichever run is identified on (a sensor's noise does not
    # depend on the motion)
    reference = table3_trajectory(robot)
    t_dense = np.linspace(0, reference.period, 2000)
    peak = np.abs(true_torque(true_model, reference, friction, t_dense + IDLE,
                              reference.period)).max(axis=0)
    sigma_tau = CURRENT_NOISE * peak
    fit_path, check_path = folder / f"fit_{seed}.csv", folder / f"check_{seed}.csv"
    make_log(robot, true_model, excite, periods, friction, gains, sigma_tau, fit_path, seed)
    check_columns = make_log(robot, true_model, check, 1, friction, gains, sigma_tau, check_path,
                             seed + 1000)
    fit = import_logs([fit_path], robot.joint_names, drive_gains=gains)
    check_log = import_logs([check_path], robot.joint_names, drive_gains=gains)
    fit_segments, fit_choice = choose_velocity_source(fit.segments, DEFAULT_CUTOFF,
                                                      VELOCITY_SOURCE)
    check_segments, _ = choose_velocity_source(check_log.segments, DEFAULT_CUTOFF,
                                               VELOCITY_SOURCE)
    fit_prep = prepare_segments(fit_segments)
    check_prep = prepare_segments(check_segments, decimate=1)
    sigma_v = segments_velocity_noise(fit_segments, fit_prep)
    p = check_prep.prepared[0]
    measured = p.tau_measured
    moving = np.abs(p.dq) > MOVING_SPEED
    exact = true_torque(true_model, check, friction, p.t, check.period)
    floor = {"all": rms(measured - exact), "moving": rms(measured - exact, moving)}
    true_columns = ColumnSet(friction_model="viscous-coulomb-offset")
    true_theta = np.concatenate([standard_parameters(true_model),
                                 friction.column_values(true_columns)])
    w_true = observation_matrix(robot.model, robot.data, p.q, p.dq, p.ddq, true_columns)
    truth_pred = (w_true @ true_theta).reshape(-1, n)
    w_nom = observation_matrix(robot.model, robot.data, p.q, p.dq, p.ddq, ColumnSet())
    nominal_pred = (w_nom @ standard_parameters(robot.model)).reshape(-1, n)
    out: dict[str, Any] = {
        "seed": seed,
        "velocity_noise_estimate": sigma_v,
        "noise_floor": floor,
        "torque_rms": {"all": rms(measured), "moving": rms(measured, moving)},
        "true_model_on_estimated_states": {"all": rms(truth_pred - measured),
                                           "moving": rms(truth_pred - measured, moving)},
        "nominal_urdf": {"all": rms(nominal_pred - measured),
                         "moving": rms(nominal_pred - measured, moving)},
        "zero_torque": {"all": rms(measured), "moving": rms(measured, moving)},
        "moving_fraction": moving.mean(axis=0),
        "import_summary": {"fit": fit.files[0], "check": check_log.files[0]},
        "velocity_source": fit_choice.to_dict() if fit_choice is not None else None,
        "runs": [],
    }
    configs = []
    for model in FRICTION_MODELS:
        has_coulomb = ColumnSet(friction_model=model).coulomb
        for factor in (SPEED_FACTORS if has_coulomb else (None,)):
            configs.append((model, factor, "auto"))
    configs += [("viscous-coulomb-offset", 3.0, 0.0), ("viscous-coulomb-offset", 3.0, 0.05),
                ("viscous-coulomb-offset", 3.0, 0.1)]
    auto_min_speed = default_min_speed(sigma_v)
    out["default_min_speed"] = auto_min_speed
    for model, factor, min_speed_spec in configs:
        v_s = 0.0 if factor is None else max(float(factor) * float(sigma_v.max()), 0.0)
        min_speed = auto_min_speed if min_speed_spec == "auto" else float(min_speed_spec)
        columns = ColumnSet(friction_model=model, coulomb_speed=v_s)
        base = compute_base_parameters(robot.model, robot.q_exc_lower, robot.q_exc_upper,
                                       columns=columns)
        w, tau, _ = stacked_system(robot.model, robot.data, fit_prep, columns, min_speed)
        est = estimate(METHOD, base.base_regressor(w), tau, n)
        kept = float(np.mean(np.any(w != 0.0, axis=1)))
        theta = base.standard_from_base(est.base_values)
        w_check = observation_matrix(robot.model, robot.data, p.q, p.dq, p.ddq, columns)
        error = (w_check @ theta).reshape(-1, n) - measured
        found = {name: float(v) for name, v in zip(base.names, est.base_values, strict=True)
                 if name[:3] in ("fv_", "fc_", "f0_")}
        out["runs"].append({
            "label": None, "friction_model": model, "speed_factor": factor, "coulomb_speed": v_s,
            "min_speed": min_speed, "min_speed_spec": min_speed_spec,
            "kept_equations": kept, "condition_number": est.condition_number,
            "rms": {"all": rms(error), "moving": rms(error, moving)},
            "friction_found": found,
        })
        out["runs"][-1]["label"] = label(out["runs"][-1])
        say(f"bench_real_data: seed {seed} {model} v_s={v_s:.3g} min_speed={min_speed}: "
            f"moving RMS / floor max {np.nanmax(rms(error, moving) / floor['moving']):.3f}")
    out["validation"] = validation_check(robot, fit_path, check_columns, gains, folder, seed,
                                         say)
    out["true_friction"] = friction.to_dict()
    out["drive_gains"] = gains
    out["current_noise_torque_sigma"] = sigma_tau
    return out


# ---------------------------------------------------------------- validation (issue 24)

PAUSES = ((0.3, 0.25), (0.55, 0.15))  # (where, as a fraction of the rows; seconds): pauses
LONE_ROW = 0.8  # a single row between two 0.2 s pauses, at this fraction of the rows
STALE_EVERY = 53  # the logger writes every 53rd row twice (at a later stamp)
ALT_CUTOFF = 10.0  # Hz: the second model's filter (the first: identify's default)
ALT_SPEED_FACTOR = 10.0  # the second model's Coulomb speed, x the velocity noise
SCORE_TOLERANCE = 1e-9  # relative: validate's score against the plain-numpy one
KUKA = next((folder / "shared" / "data" / "kuka_lwr4" for folder in ROOT.parents
             if (folder / "shared" / "data" / "kuka_lwr4").is_dir()), ROOT / "missing")
KUKA_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
            "ddq_{joint}=accelerations[{index}],tau_{joint}=torques[{index}]")
KUKA_VELOCITIES_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
                       "tau_{joint}=torques[{index}]")
# pooled RMS (N m) on all 5027 rows of measurements_1 with the recorded states, from the
# data's README (an independent script): the URDF's nominal model, this toolkit's default
# identification on recordings 2 and 3, and the same with the accelerations not given
KUKA_README = {"nominal": 1.084, "default": 0.266, "velocities_only": 0.315}
RELATIVE_TARGET = 0.05  # the pooled normalised RMS within 5 % of the independent one


def real_like(columns: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
    """The check log as a real logger writes it: two pauses, a lone row between two more,
    and stale rows (a row written again, midway to the next stamp); and the stale count."""
    t = columns["t"].copy()
    n = t.shape[0]
    for where, seconds in PAUSES:
        t[int(where * n):] += seconds
    lone = int(LONE_ROW * n)
    t[lone:] += 0.2
    t[lone + 1:] += 0.2
    rows = np.arange(STALE_EVERY, n - 1, STALE_EVERY)
    stamps = 0.5 * (t[rows] + t[rows + 1])
    out = {k: np.insert(v, rows + 1, stamps if k == "t" else v[rows])
           for k, v in {**columns, "t": t}.items()}
    return out, int(rows.size)


def plain_prediction(model, params: dict[str, Any], q: np.ndarray, dq: np.ndarray,
                     ddq: np.ndarray) -> np.ndarray:
    """A params.json's torques, written apart from the toolkit: Pinocchio's regressor times
    the standard estimate's rigid part, plus each friction and rotor-inertia column by
    its name (fv dq, fc tanh(dq / v_s) or sign(dq), f0, Ia ddq)."""
    import pinocchio as pin

    nv = model.nv
    theta = np.asarray(params["standard_estimate"], dtype=float)
    data = model.createData()
    tau = np.array([pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
                    @ theta[:10 * nv] for k in range(q.shape[0])])
    speed = float(params.get("coulomb_speed") or 0.0)
    for name, value in zip(params["column_names"][10 * nv:], theta[10 * nv:], strict=True):
        kind, joint = name.split("_")
        j = int(joint) - 1
        if kind == "fv":
            term = dq[:, j]
        elif kind == "fc":
            term = np.tanh(dq[:, j] / speed) if speed > 0 else np.sign(dq[:, j])
        elif kind == "f0":
            term = np.ones(q.shape[0])
        else:  # Ia
            term = ddq[:, j]
        tau[:, j] += value * term
    return tau


def plain_scores(measured: np.ndarray, predicted: np.ndarray, moving: np.ndarray
                 ) -> dict[str, dict[str, float]]:
    """Pooled RMS, normalised RMS, max error and variance explained, over all samples and
    over the moving ones, in plain numpy."""
    out = {}
    for key, mask in (("all", np.ones_like(moving)), ("moving", moving)):
        e, m = (predicted - measured), measured
        centred = sum(float(np.sum((m[mask[:, j], j] - m[mask[:, j], j].mean()) ** 2))
                      for j in range(m.shape[1]) if mask[:, j].any())
        e, m = e[mask], m[mask]
        out[key] = {"rms_error": float(np.sqrt(np.mean(e**2))),
                    "normalised_rms": float(np.sqrt(np.sum(e**2) / np.sum(m**2))),
                    "max_error": float(np.max(np.abs(e))),
                    "variance_explained": 1.0 - float(np.sum(e**2)) / centred}
    return out


def score_difference(report_model: dict[str, Any], plain: dict[str, dict[str, float]]
                     ) -> float:
    """The largest relative difference between validate's pooled metrics and the plain ones."""
    worst = 0.0
    for key in ("all", "moving"):
        got = report_model["overall"] if key == "all" else report_model["moving"]["overall"]
        for name, value in plain[key].items():
            worst = max(worst, abs(got[name] - value) / max(abs(value), 1e-300))
    return worst


def predictions_table(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as table:
        return {k: table[k] for k in table.files}


def joined(table: dict[str, np.ndarray], prefix: str, joints: list[str]) -> np.ndarray:
    return np.column_stack([table[f"{prefix}_{j}"] for j in joints])


def validation_check(robot: Robot, fit_path: Path, check_columns: dict[str, np.ndarray],
                     gains: np.ndarray, folder: Path, seed: int, say) -> dict[str, Any]:
    """Two models identified with different cut-offs and Coulomb speeds, validated on the
    check log made real-like: the same sample count (rows minus stale rows) together and
    alone, the same states, and each score against the plain-numpy predictor's."""
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate

    log, n_stale = real_like(check_columns)
    path = folder / f"check_{seed}_real.csv"
    write_columns(path, log)
    first, second = folder / f"default_{seed}.json", folder / f"alt_{seed}.json"
    run_identify(robot, fit_path, first, drive_gains=gains, cutoff=DEFAULT_CUTOFF,
                 friction_model="viscous-coulomb-offset",
                 coulomb_speed=noise_rule_speed(robot, [fit_path], drive_gains=gains))
    sigma_v = max(json.loads(first.read_text())["velocity_noise"])
    run_identify(robot, fit_path, second, drive_gains=gains, cutoff=ALT_CUTOFF,
                 coulomb_speed=ALT_SPEED_FACTOR * sigma_v)
    both = run_validate(robot, [first, second], path, drive_gains=gains,
                        predictions_path=folder / "both.npz")
    table = predictions_table(folder / "both.npz")
    names = robot.joint_names
    states = {p: joined(table, p, names) for p in ("q", "dq", "ddq", "tau")}
    alone = []
    for params_path in (first, second):
        own = run_validate(robot, params_path, path, drive_gains=gains,
                           predictions_path=folder / "alone.npz")
        mine = predictions_table(folder / "alone.npz")
        alone.append({"n_samples": own.n_samples, "same_states": all(
            np.array_equal(joined(mine, p, names), states[p]) for p in states)})
    moving = np.abs(states["dq"]) > both.moving_speed
    report = both.to_json()
    models = []
    for params_path, entry in zip((first, second), report["models"], strict=True):
        params = json.loads(params_path.read_text())
        plain = plain_prediction(robot.model, params, states["q"], states["dq"],
                                 states["ddq"])
        scores = plain_scores(states["tau"], plain, moving)
        models.append({"name": entry["name"], "cutoff": params["cutoff"],
                       "coulomb_speed": params["coulomb_speed"],
                       "overall": entry["overall"], "moving": entry["moving"]["overall"],
                       "plain": scores, "difference": score_difference(entry, scores),
                       "prediction_difference": float(np.max(np.abs(
                           plain - joined(table, f"pred_{entry['name']}", names))))})
    rows = int(log["t"].shape[0])
    out = {"rows": rows, "stale_rows": n_stale, "n_samples": both.n_samples,
           "model_samples": [m.overall.n_samples // robot.nv for m in both.models],
           "alone": alone, "segments": both.samples["files"][0]["segments"],
           "stale_rows_dropped": both.samples["files"][0]["stale_rows_dropped"],
           "states": both.states["derivatives"], "models": models}
    out["same_samples"] = bool(
        both.n_samples == rows - n_stale and len(set(out["model_samples"])) == 1
        and all(a["n_samples"] == both.n_samples and a["same_states"] for a in alone))
    out["scores_match"] = bool(all(m["difference"] <= SCORE_TOLERANCE for m in models))
    say(f"bench_real_data: seed {seed} validation: {both.n_samples} of {rows} rows scored "
        f"({n_stale} stale), same samples {out['same_samples']}, score vs plain numpy "
        f"{max(m['difference'] for m in models):.2g}")
    return out


def urdf_joint_friction(urdf: Path, joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per joint the URDF's ``<dynamics damping friction>`` (N m s/rad, N m; 0 when absent),
    read with ElementTree (an oracle independent of the toolkit's reader)."""
    import xml.etree.ElementTree as ElementTree

    found = {j.get("name"): j.find("dynamics")  # the robot's own joints, not transmissions'
             for j in ElementTree.parse(urdf).getroot().findall("joint")}
    values = [(float(found[n].get("damping", 0.0)), float(found[n].get("friction", 0.0)))
              if found.get(n) is not None else (0.0, 0.0) for n in joints]
    return np.array([v[0] for v in values]), np.array([v[1] for v in values])


def kuka_check(folder: Path, say) -> dict[str, Any] | None:
    """The KUKA LWR4+ recordings: identified on 2 and 3 with two settings (the defaults;
    the accelerations not given), validated with the nominal URDF on 1: the same samples
    (all 5027 rows), and each pooled normalised RMS against the plain-numpy one on the raw
    arrays; the pooled RMS beside the README's."""
    if not (KUKA / "measurements_1.npz").is_file():
        say("bench_real_data: the KUKA LWR4+ recordings are not here: skipped")
        return None
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate

    robot = load_robot(str(KUKA / "kuka_lwr4.urdf"))
    fit = [KUKA / "measurements_2.npz", KUKA / "measurements_3.npz"]
    settings = {"default": KUKA_MAP, "velocities_only": KUKA_VELOCITIES_MAP}
    paths = {}
    for name, columns in settings.items():
        paths[name] = folder / f"kuka_{name}.json"
        run_identify(robot, fit, paths[name], columns=columns, cutoff=DEFAULT_CUTOFF,
                     friction_model="viscous-coulomb-offset",
                     coulomb_speed=noise_rule_speed(robot, fit, columns=columns))
    result = run_validate(robot, [paths["default"], paths["velocities_only"], "nominal"],
                          KUKA / "measurements_1.npz", columns=KUKA_MAP)
    # the README's nominal is the URDF's inertials alone; validate's nominal also reads the
    # URDF's <dynamics damping friction>: scored again on a copy without those tags
    bare = folder / "kuka_lwr4_inertials_only.urdf"
    bare.write_text(re.sub(r"<dynamics[^>]*/>", "", (KUKA / "kuka_lwr4.urdf").read_text()))
    bare_result = run_validate(load_robot(str(bare)), ["nominal"], KUKA / "measurements_1.npz",
                               columns=KUKA_MAP)
    with np.load(KUKA / "measurements_1.npz") as raw:
        q, dq, ddq, tau = (raw[k] for k in ("positions", "velocities", "accelerations",
                                            "torques"))
    moving = np.abs(dq) > result.moving_speed
    import pinocchio as pin

    data = robot.model.createData()
    rnea = np.array([pin.rnea(robot.model, data, q[k], dq[k], ddq[k])
                     for k in range(q.shape[0])])
    damping, coulomb = urdf_joint_friction(KUKA / "kuka_lwr4.urdf", robot.joint_names)
    models = []
    bare_model = {**bare_result.to_json(), "name": "nominal_inertials_only"}
    for model in [*result.to_json()["models"], bare_model]:
        key = {"kuka_velocities_only": "velocities_only", "kuka_default": "default",
               "nominal_inertials_only": "nominal"}.get(model["name"], "nominal_with_tags")
        if key == "nominal":
            plain = rnea
        elif key == "nominal_with_tags":  # the URDF's tags: viscous, Coulomb with a hard sign
            plain = rnea + damping * dq + coulomb * np.sign(dq)
        else:
            plain = plain_prediction(robot.model, json.loads(paths[key].read_text()), q, dq,
                                     ddq)
        scores = plain_scores(tau, plain, moving)
        got = model["overall"]["normalised_rms"]
        want = scores["all"]["normalised_rms"]
        models.append({"name": model["name"], "setting": key,
                       "n_samples": model["overall"]["n_samples"] // robot.nv,
                       "overall": model["overall"], "plain": scores,
                       "normalised_rms_difference": abs(got - want) / want,
                       "readme_pooled_rms": KUKA_README.get(key),
                       "readme_difference": None if key not in KUKA_README else
                       model["overall"]["rms_error"] / KUKA_README[key] - 1.0})
    out = {"rows": int(q.shape[0]), "n_samples": result.n_samples,
           "states": result.states["derivatives"], "models": models}
    out["same_samples"] = bool(all(m["n_samples"] == q.shape[0] for m in models)
                               and result.n_samples == q.shape[0])
    # the normalised RMS of validate against the plain-numpy one on the raw arrays, and
    # against the README's (the same measured torque: the ratio of normalised RMS is that
    # of the pooled RMS)
    out["within_target"] = bool(all(m["normalised_rms_difference"] <= RELATIVE_TARGET
                                    and (m["readme_difference"] is None
                                         or abs(m["readme_difference"]) <= RELATIVE_TARGET)
                                    for m in models))
    say(f"bench_real_data: KUKA validation: {result.n_samples} of {q.shape[0]} rows, "
        + ", ".join(f"{m['name']} {m['overall']['rms_error']:.4g} N m (README "
                    f"{m['readme_pooled_rms']})" for m in models))
    return out


# ---------------------------------------------------------------- settings selection (issue 26)

GRID_SPEEDS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05)  # rad/s: the issue's grid
GRID_CUTOFFS = (2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0)  # Hz
SELECTION_TARGET = 0.02  # the default within 2 % of the grid's best held-out score
COST_TARGET = 3.0  # the whole selection against one plain identify, at 1e5 samples
STRIBECK = {"static_factor": 1.5, "speed": 0.05, "sign_speed": 0.002}  # fs/fc, rad/s
VELOCITY_FILTER_HZ = 20.0  # the controller's causal first-order low-pass of dq (and ddq)
SELECTION_LOGS = ((100.0, False), (100.0, True), (1000.0, False), (1000.0, True))
# trajectories of further held-out runs (the judge run's is 12): the same models scored on
# each, to show how much the grid's best depends on which run judges
OTHER_CHECK_SEEDS = (13, 14, 15)


def stribeck_torque(dq: np.ndarray, friction: JointFriction) -> np.ndarray:
    """Viscous, Stribeck (static 1.5 x Coulomb, decaying over 0.05 rad/s) with a nearly
    hard sign, and the offset: a friction law no model of the toolkit has (N m)."""
    fc = friction.coulomb
    fs = STRIBECK["static_factor"] * fc
    level = fc + (fs - fc) * np.exp(-(dq / STRIBECK["speed"]) ** 2)
    return (friction.viscous * dq + level * np.tanh(dq / STRIBECK["sign_speed"])
            + (0.0 if friction.offset is None else friction.offset))


def causal_lowpass(x: np.ndarray, rate: float, cutoff: float) -> np.ndarray:
    """A controller's first-order causal low-pass (phase lag included), along axis 0."""
    import scipy.signal

    alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff / rate)
    return scipy.signal.lfilter([alpha], [1.0, alpha - 1.0], x, axis=0,
                                zi=(1.0 - alpha) * x[:1])[0]


def selection_log(robot: Robot, true_model, trajectory, rate: float, periods: int,
                  accelerations: bool, sigma_tau: np.ndarray, path: Path, seed: int) -> None:
    """A torque-sensor log: encoder noise, velocities (and accelerations) pre-filtered by
    the controller, Stribeck friction, rotor inertia."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(periods * trajectory.period * rate))) / rate
    q, dq, ddq = trajectory.evaluate(t)
    friction = true_friction(robot)
    armature = harmonic_drive_friction(gear_ratios(robot)).armature
    tau = (inverse_dynamics(true_model, q, dq, ddq) + stribeck_torque(dq, friction)
           + armature * ddq)
    tau += sigma_tau * rng.standard_normal(tau.shape)
    q_meas = q + POSITION_NOISE * rng.standard_normal(q.shape)
    dq_meas = causal_lowpass(dq + VELOCITY_NOISE * rng.standard_normal(dq.shape), rate,
                             VELOCITY_FILTER_HZ)
    columns: dict[str, np.ndarray] = {"t": t}
    for j, name in enumerate(robot.joint_names):
        columns[f"q_{name}"] = q_meas[:, j]
        columns[f"dq_{name}"] = dq_meas[:, j]
        if accelerations:
            columns[f"ddq_{name}"] = causal_lowpass(np.gradient(dq_meas[:, j], t), rate,
                                                    VELOCITY_FILTER_HZ)
        columns[f"tau_{name}"] = tau[:, j]
    write_columns(path, columns)


def grid_scores(robot: Robot | str, fit: list[Path], check: Path, folder: Path, tag: str,
                estimated: bool, say, check_log: dict[str, Any] | None = None,
                other_checks: list[Path] = (), **log) -> dict[str, Any]:
    """The default (cross-validated) identify and the grid (viscous-coulomb-offset, each
    Coulomb speed x each cut-off where derivatives are estimated), all validated together
    on the held-out run; the identify times of the default and of one plain identify at
    its chosen settings."""
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate

    paths, labels = [], []
    started = time.perf_counter()
    default = run_identify(robot, fit, folder / f"{tag}_default.json", **log)
    cv_seconds = time.perf_counter() - started
    started = time.perf_counter()
    run_identify(robot, fit, folder / f"{tag}_plain.json",
                 cutoff=default.cutoff or DEFAULT_CUTOFF, coulomb_speed=default.coulomb_speed,
                 friction_model=default.friction_model, **log)
    plain_seconds = time.perf_counter() - started
    paths.append(folder / f"{tag}_default.json")
    labels.append({"setting": "default"})
    for cutoff in (GRID_CUTOFFS if estimated else (None,)):
        for speed in GRID_SPEEDS:
            path = folder / f"{tag}_{cutoff}_{speed}.json"
            run_identify(robot, fit, path, coulomb_speed=speed,
                         friction_model="viscous-coulomb-offset",
                         **({} if cutoff is None else {"cutoff": cutoff}), **log)
            paths.append(path)
            labels.append({"setting": "grid", "cutoff": cutoff, "coulomb_speed": speed})
    result = run_validate(robot, paths, check, **(log if check_log is None else check_log))
    scores = [m.overall.normalised_rms for m in result.models]
    grid = [dict(label, score=s) for label, s in zip(labels, scores, strict=True)][1:]
    best = min(grid, key=lambda g: g["score"])
    others = []  # the same models on other held-out runs: how much the judge run decides
    for other in other_checks:
        scored = [m.overall.normalised_rms for m in run_validate(
            robot, paths, other, **(log if check_log is None else check_log)).models]
        cells = [dict(label, score=s) for label, s in zip(labels, scored, strict=True)][1:]
        top = min(cells, key=lambda g: g["score"])
        others.append({"check": other.name, "default": scored[0], "best": top,
                       "ratio_to_best": scored[0] / top["score"]})
    record = default.settings_selection
    out = {"default": {"cutoff": default.cutoff, "coulomb_speed": default.coulomb_speed,
                       "friction_model": default.friction_model, "score": scores[0],
                       "selection": None if record is None else record.to_json()},
           "best": best, "grid": grid, "rows_scored": result.n_samples,
           "other_held_out": others,
           "ratio_to_best": scores[0] / best["score"],
           "within_target": scores[0] <= (1.0 + SELECTION_TARGET) * best["score"],
           "identify_seconds": {"cross_validated": cv_seconds, "plain": plain_seconds,
                                "ratio": cv_seconds / plain_seconds}}
    say(f"bench_real_data: selection {tag}: default {fmt(scores[0])} (cut-off "
        f"{default.cutoff}, v_s {default.coulomb_speed:.3g}, {default.friction_model}), best "
        f"of grid {fmt(best['score'])} (cut-off {best['cutoff']}, v_s {best['coulomb_speed']})"
        f", ratio {out['ratio_to_best']:.4f}; cost {out['identify_seconds']['ratio']:.2f} x")
    return out


def selection_check(robot: Robot, folder: Path, quick: bool, say) -> dict[str, Any]:
    """Issue 26 on simulated torque-sensor logs: Stribeck friction, pre-filtered velocities,
    with and without accelerations, 100 Hz and 1 kHz; fit on a Fourier run, held out on
    another; and the cost at 1e5 samples."""
    true_model = robot.model_with_tool_mass(HAND_MASS)
    reference = table3_trajectory(robot)
    t_dense = np.linspace(0, reference.period, 2000)
    peak = np.abs(true_torque(true_model, reference, true_friction(robot), t_dense + IDLE,
                              reference.period)).max(axis=0)
    sigma_tau = CURRENT_NOISE * peak
    from tests.test_identify import fourier_trajectory

    fit_run = fourier_trajectory(robot, seed=11, harmonics=5, period=10.0, fraction=0.6)
    check_run = fourier_trajectory(robot, seed=12, harmonics=5, period=10.0, fraction=0.6)
    logs = []
    for rate, accelerations in (SELECTION_LOGS[:2] if quick else SELECTION_LOGS):
        tag = f"sim_{rate:g}hz_{'acc' if accelerations else 'vel'}"
        fit, check = folder / f"{tag}_fit.csv", folder / f"{tag}_check.csv"
        selection_log(robot, true_model, fit_run, rate, 2 if quick else 3, accelerations,
                      sigma_tau, fit, 21)
        selection_log(robot, true_model, check_run, rate, 1, accelerations, sigma_tau, check,
                      22)
        others = []
        for seed in OTHER_CHECK_SEEDS:
            others.append(folder / f"{tag}_check{seed}.csv")
            selection_log(robot, true_model, fourier_trajectory(
                robot, seed=seed, harmonics=5, period=10.0, fraction=0.6), rate, 1,
                accelerations, sigma_tau, others[-1], 22 + seed)
        entry = grid_scores(robot, [fit], check, folder, tag, not accelerations, say,
                            other_checks=[] if quick else others)
        logs.append({"log": tag, "rate": rate, "accelerations": accelerations, **entry})
    return {"logs": logs, "cost": selection_cost(folder, say),
            "within_target": all(g["within_target"] for g in logs)}


def selection_cost(folder: Path, say, repeats: int = 5) -> dict[str, Any]:
    """The whole selection (a default identify) against one plain identify at its chosen
    settings, on bench_scale's 1e5-sample log (1 kHz): best of ``repeats`` each,
    alternating, in one process."""
    from bench_scale import write_data_file

    from hubo_arm.stages.identify import run_identify

    path = folder / "n1e5.csv"
    write_data_file(path, 100_000)
    chosen = run_identify("hubo_arm", path, folder / "cost_cv.json")  # warm-up, the choice
    fixed = {"cutoff": chosen.cutoff, "coulomb_speed": chosen.coulomb_speed,
             "friction_model": chosen.friction_model}
    times: dict[str, list[float]] = {"cross_validated": [], "plain": []}
    for _ in range(repeats):
        for name, options in (("plain", fixed), ("cross_validated", {})):
            started = time.perf_counter()
            run_identify("hubo_arm", path, folder / f"cost_{name}.json", **options)
            times[name].append(time.perf_counter() - started)
    best = {k: min(v) for k, v in times.items()}
    out = {"samples": 100_000, "rate": 1000.0, "chosen": fixed, "seconds": times,
           "ratio": best["cross_validated"] / best["plain"],
           "passes": len(chosen.settings_selection.choice("cutoff").candidates),
           "within_target": best["cross_validated"] <= COST_TARGET * best["plain"]}
    say(f"bench_real_data: selection cost at 1e5 samples: {out['ratio']:.2f} x one identify")
    return out


def noise_rule_speed(robot: Robot, paths: list[Path], **log) -> float:
    """The old default Coulomb speed (3 x the velocity noise at the default cut-off)."""
    from hubo_arm.stages.log_reading import LogSettings, data_specs, read_logs
    from identification.regressor.friction import default_coulomb_speed

    logs = read_logs(robot, data_specs(paths), LogSettings(**log), DEFAULT_CUTOFF, None)
    return float(default_coulomb_speed(logs.velocity_noise))


def kuka_selection(folder: Path, say) -> dict[str, Any] | None:
    """Issue 26 on the KUKA LWR4+ recordings: identified on 2 and 3 (two runs: two
    folds), with and without the recorded accelerations, held out on 1 with its recorded
    states: the default against the grid."""
    if not (KUKA / "measurements_1.npz").is_file():
        return None
    robot = load_robot(str(KUKA / "kuka_lwr4.urdf"))
    fit = [KUKA / "measurements_2.npz", KUKA / "measurements_3.npz"]
    check = KUKA / "measurements_1.npz"
    out = {}
    for name, columns in (("accelerations", KUKA_MAP), ("velocities_only",
                                                        KUKA_VELOCITIES_MAP)):
        entry = grid_scores(robot, fit, check, folder, f"kuka_{name}", name != "accelerations",
                            say, check_log={"columns": KUKA_MAP}, columns=columns)
        out[name] = entry
    return out


def fmt(x: Any) -> str:
    """Short number."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{x:.3g}"


def label(run: dict[str, Any]) -> str:
    """Friction model, Coulomb speed and min-speed of a run."""
    text = run["friction_model"]
    if run["speed_factor"] is not None:
        text += (" hard sign" if run["speed_factor"] == 0
                 else f" v_s={fmt(run['speed_factor'])} sigma_v")
    spec = run["min_speed_spec"]
    text += (", min-speed auto" if spec == "auto" else
             ", no min-speed" if not spec else f", min-speed {fmt(spec)}")
    return text


def aggregate(seeds: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per configuration: the mean over seeds of RMS / floor (moving, all), per joint."""
    rows = []
    for k, _run in enumerate(seeds[0]["runs"]):
        moving = np.mean([s["runs"][k]["rms"]["moving"] / s["noise_floor"]["moving"]
                          for s in seeds], axis=0)
        everything = np.mean([s["runs"][k]["rms"]["all"] / s["noise_floor"]["all"]
                              for s in seeds], axis=0)
        rows.append({"label": seeds[0]["runs"][k]["label"],
                     "kept_equations": seeds[0]["runs"][k]["kept_equations"],
                     "moving_over_floor": moving,
                     "all_over_floor": everything, "worst_moving": float(np.max(moving)),
                     "meets_target": bool(np.all(moving <= 1.10))})
    return rows


def markdown(result: dict[str, Any]) -> str:
    """The benchmark page."""
    m = result["machine"]
    first = result["seeds"][0]
    names = result["joint_names"]
    lines = [
        "# Real-data benchmark: identification from logs that look like a real robot's",
        "",
        f"Run {m['date_utc']} on {m['cpu']} ({m['cores']} cores, shared), "
        f"{result['seconds']:.0f} s, seeds {', '.join(str(s['seed']) for s in result['seeds'])}"
        f"{' (quick)' if result['quick'] else ''}. `python scripts/bench_real_data.py`.",
        "",
        "## Setting",
        "",
        f"- True robot: the HUBO arm URDF plus a {HAND_MASS} kg hand at the palm; friction per "
        "joint `fv dq + fc sign(dq) + f0` (hard sign), harmonic-drive values "
        f"(fv = 0.01 N, fc = 0.008 N for gear ratio N) and an offset f0 = +-{OFFSET_FRACTION} fc.",
        f"- Logs: steps 1/{RATE:.4g} Hz +- {JITTER * 1e3:.0f} ms (8-16 ms), {IDLE:g} s idle "
        f"before and after, motor currents through drive gains ({TORQUE_CONSTANT} N m/A x gear "
        f"ratio) with {CURRENT_NOISE * 100:g} % noise (of each joint's peak current on the "
        "Table III run, the same absolute noise for every fit run), encoder "
        f"noise {POSITION_NOISE:g} rad, measured velocities with {VELOCITY_NOISE:g} rad/s noise "
        "(no accelerations).",
        "- Identify: one Fourier run ("
        + ("the toolkit's optimised rest-to-rest excitation, `hubo-arm excite` defaults, "
           "seed 0, as a user would play it on the robot"
           if result.get("fit_run", "table3") == "optimised" else
           "the paper's Table III coefficients, which start and stop with a velocity step")
        + f", {2 if result['quick'] else 3} periods of 10 s), OLS, 5 Hz zero-phase filter with "
        "parallel filtering; each joint's velocity and acceleration from the measured "
        "velocities or from the positions, whichever leaves less noise (velocity source "
        f"`{VELOCITY_SOURCE}`); slow samples, velocity reversals and torque bursts masked "
        "(min-speed). Validate: a point-to-point run through "
        f"{4 if result['quick'] else 8} random poses with 1 s rests (half the velocity and "
        "acceleration limits), predicted from the filtered states and compared with the raw "
        "(resampled) torques.",
        f"- Moving samples: |dq_j| > {MOVING_SPEED} rad/s on the joint "
        f"(fraction of samples per joint: "
        f"{', '.join(fmt(x) for x in first['moving_fraction'])}).",
        "- Noise floor: RMS of measured minus the true robot's exact torque on the same "
        "samples (the measurement noise; no model can do better on average).",
        "",
        "## Held-out error / noise floor on moving samples (mean over seeds; target <= 1.10)",
        "",
        "| model | " + " | ".join(names) + " | worst | all samples, worst | target |",
        "|---|" + "---|" * (len(names) + 3),
    ]
    for row in result["table"]:
        worst_all = fmt(float(np.max(row["all_over_floor"])))
        lines.append(f"| {row['label']} | " + " | ".join(fmt(x) for x in row["moving_over_floor"])
                     + f" | {fmt(row['worst_moving'])} | {worst_all}"
                     f" | {'met' if row['meets_target'] else 'missed'} |")
    for key, text in (("nominal_urdf", "nominal URDF, no friction"),
                      ("zero_torque", "zero torque"),
                      ("true_model_on_estimated_states", "true model on the estimated states")):
        ratios = np.mean([np.asarray(s[key]["moving"]) / np.asarray(s["noise_floor"]["moving"])
                          for s in result["seeds"]], axis=0)
        everything = np.mean([np.asarray(s[key]["all"]) / np.asarray(s["noise_floor"]["all"])
                              for s in result["seeds"]], axis=0)
        lines.append(f"| *{text}* | " + " | ".join(fmt(x) for x in ratios)
                     + f" | {fmt(float(np.max(ratios)))} | {fmt(float(np.max(everything)))} | |")
    lines += [
        "",
        "## Absolute numbers (first seed, N m)",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
        "| noise floor, moving | " + " | ".join(fmt(x) for x in first["noise_floor"]["moving"])
        + " |",
        "| noise floor, all | " + " | ".join(fmt(x) for x in first["noise_floor"]["all"]) + " |",
        "| torque RMS, moving | " + " | ".join(fmt(x) for x in first["torque_rms"]["moving"])
        + " |",
    ]
    default = next(r for r in first["runs"] if r["label"] == DEFAULT_LABEL)
    lines += [
        "| default model, RMS moving | " + " | ".join(fmt(x) for x in default["rms"]["moving"])
        + " |",
        "| default model, RMS / torque RMS, moving | " + " | ".join(
            fmt(a / b) for a, b in zip(default["rms"]["moving"], first["torque_rms"]["moving"],
                                       strict=True)) + " |",
        "| default model, RMS all | " + " | ".join(fmt(x) for x in default["rms"]["all"]) + " |",
        "",
        f"Velocity noise estimated from the log (sigma_v, rad/s, per joint): "
        f"{', '.join(fmt(x) for x in first['velocity_noise_estimate'])}; the default Coulomb "
        f"speed is 3 sigma_v = {fmt(default['coulomb_speed'])} rad/s.",
        "",
        "Friction found by the default model (first seed) against the truth:",
        "",
        "| joint | fv true | fv found | fc true | fc found | f0 true | f0 found |",
        "|---|---|---|---|---|---|---|",
    ]
    truth = first["true_friction"]
    found = default["friction_found"]
    for j, name in enumerate(names):
        lines.append(f"| {name} | {fmt(truth['fv'][j])} | {fmt(found.get(f'fv_{j + 1}'))} | "
                     f"{fmt(truth['fc'][j])} | {fmt(found.get(f'fc_{j + 1}'))} | "
                     f"{fmt(truth['f0'][j])} | {fmt(found.get(f'f0_{j + 1}'))} |")
    default_row = next(r for r in result["table"] if r["label"] == DEFAULT_LABEL)
    truth_ratio = np.mean([np.asarray(s["true_model_on_estimated_states"]["moving"])
                           / np.asarray(s["noise_floor"]["moving"]) for s in result["seeds"]],
                          axis=0)
    excess = np.asarray(default_row["moving_over_floor"]) / truth_ratio
    no_mask = next(r for r in result["table"] if r["label"].endswith("no min-speed"))
    choice = first.get("velocity_source") or {}
    noise_measured = np.asarray(choice.get("velocity_noise_measured", [np.nan]))
    noise_positions = np.asarray(choice.get("velocity_noise_positions", [np.nan]))
    n_positions = sum(1 for v in choice.get("joints", {}).values() if v == "positions")
    without_f0 = [x for r in result["table"] if not r["label"].startswith("viscous-coulomb-offset")
                  and not r["label"].startswith("*") for x in r["moving_over_floor"]]
    optimised = result.get("fit_run", "table3") == "optimised"
    lines += [
        "",
        "## Reading",
        "",
        "- The fit run matters as much as the processing. On the toolkit's own optimised "
        "excitation (rest-to-rest, condition number about 9 against 238 for the Table III "
        "coefficients, see excitation.md) the default model comes to "
        + (f"{default_row['worst_moving']:.3f}" if optimised else "1.012")
        + " x the floor on its worst joint; on the paper's Table III coefficients "
        "(`--fit-run table3`; the same absolute noise), whose log starts and stops with a "
        "velocity step of up to 0.61 rad/s that no real arm makes and whose regressor is "
        "25 times worse conditioned, "
        + ("1.106" if optimised else f"{default_row['worst_moving']:.3f}")
        + " x (both measured on 2026-12-16, 3 seeds). Identify on what `hubo-arm excite` "
        "gives, played through `hubo-arm sample`.",
        "- The friction offset is what matters most: without `f0` every model stays "
        f"{fmt(float(min(without_f0)))}-{fmt(float(max(without_f0)))} x "
        "the noise floor on moving samples; with it the error comes to "
        f"{fmt(float(np.min(default_row['moving_over_floor'])))}-"
        f"{fmt(float(np.max(default_row['moving_over_floor'])))} x.",
        "- Dropping slow samples (min-speed, widened by one cut-off period) is the second: "
        "without it the default model is "
        f"{fmt(float(np.min(no_mask['moving_over_floor'])))}-"
        f"{fmt(float(np.max(no_mask['moving_over_floor'])))} x the floor. Since "
        "2026-12-16 the mask also drops the two samples around every velocity reversal "
        "(a fast reversal passes +-min-speed between two samples, and its Coulomb step, "
        "smeared by the filter, is what the mask is for) and the rows where a joint's "
        "torque above the cut-off exceeds 10 robust sigma (a step the band-limited states "
        "cannot show: a Coulomb step, the velocity step where this benchmark's Fourier run "
        "starts and stops), both widened by one cut-off period like the slow samples.",
        "- Velocity source: measured velocities with 0.01 rad/s noise leave "
        f"{fmt(float(np.max(noise_measured)))} rad/s after the 5 Hz filter; the positions "
        f"with {POSITION_NOISE:g} rad encoder noise, differentiated, leave "
        f"{fmt(float(np.max(noise_positions)))} rad/s (largest joint, estimated from the "
        "log), so `auto` takes the positions on "
        f"{n_positions} of {len(names)} joints. Before (accelerations from the low-passed "
        "measured velocities) the true parameters on the estimated states were 1.04-1.13 x "
        "the floor; now "
        f"{float(np.min(truth_ratio)):.3f}-{float(np.max(truth_ratio)):.3f} x.",
        "- The Coulomb speed (3 sigma_v default) hardly matters on moving samples up to 10 "
        "sigma_v; 3 sigma_v more than halves the error at rest against the hard sign "
        "(column 'all samples'); 30 sigma_v biases the fit.",
        "- Steps of the processing, measured on 2026-12-16 on the Table III fit run (3 seeds, "
        "default row, worst joint): before "
        "1.245 (LWY); velocities from the positions alone 1.33 (LEP: with less velocity "
        "noise the automatic min-speed fell to its 0.01 rad/s floor and fast reversals "
        "slipped through it); + reversal mask 1.171; + torque-burst mask 1.106. "
        "Burst threshold 8 / 10 / 15 / 20 / 30 sigma "
        "(a prototype of the mask): 1.108 / 1.105 / 1.102 / 1.12 / 1.178 worst (10 chosen as "
        "a level white noise does not reach, not as the best here). Not adopted: widening "
        "around the slow samples by 1.5 or 2 cut-off periods (1.185, 1.476: too many "
        "equations lost); resampling the Coulomb column like the currents, sign at the "
        "raw stamps then the same spline (1.171 to 1.154 before the burst mask: small).",
        "- "
        + ("The target (1.10 x on every joint) is met." if default_row["meets_target"] else
           "The target (1.10 x on every joint) is missed by "
           f"{default_row['worst_moving'] - 1.10:.3f}: the worst joint is "
           f"{names[int(np.argmax(default_row['moving_over_floor']))]} at "
           f"{default_row['worst_moving']:.3f} x, the others "
           f"{float(np.sort(default_row['moving_over_floor'])[0]):.3f}-"
           f"{float(np.sort(default_row['moving_over_floor'])[-2]):.3f} x.")
        + " The true parameters on the same estimated states are "
        f"{float(np.min(truth_ratio)):.3f}-{float(np.max(truth_ratio)):.3f} x, so what is "
        "left is the identified parameters' error ("
        f"{fmt(float(100 * (np.min(excess) - 1)))}-{fmt(float(100 * (np.max(excess) - 1)))} % "
        + ("over the truth): torque noise through the 30 s fit." if optimised else
           "over the truth): torque noise through the 30 s fit, and the rows next to the "
           "fit run's velocity steps at its start and end (a window cutting the idle parts "
           "and 0.6 s more takes LEP to 1.098 before the burst mask, but costs the other "
           "joints data)."),
        "- 'All samples' includes the rests, where the true robot holds stiction that no "
        "velocity-driven model predicts: judge a model on moving samples.",
        "",
        *validation_markdown(result),
        *selection_markdown(result),
        result["verdict"],
        "",
    ]
    return "\n".join(lines)


def selection_verdict(selection: dict[str, Any]) -> str:
    """One sentence: the default against the grid on every log, and the cost."""
    logs = selection["logs"] + [dict(v, log=f"KUKA {k}") for k, v in
                                (selection.get("kuka") or {}).items()]
    worst = max(logs, key=lambda g: g["ratio_to_best"])
    cost = selection["cost"]
    others = [o for g in selection["logs"] for o in g.get("other_held_out") or []]
    within = sum(o["ratio_to_best"] <= 1.0 + SELECTION_TARGET for o in others)
    other = (f" (on the simulated logs' {len(others)} other held-out runs: within "
             f"{100 * SELECTION_TARGET:g} % of that run's best {within} times)" if others else "")
    return (f"Settings selection (issue 26): the cross-validated default within "
            f"{100 * SELECTION_TARGET:g} % of the grid's best held-out score on "
            f"{sum(g['within_target'] for g in logs)} of {len(logs)} logs (worst "
            f"{worst['log']}: {100 * (worst['ratio_to_best'] - 1):+.2f} %){other}; the whole "
            f"selection {cost['ratio']:.2f} x one identify at 1e5 samples (target "
            f"{COST_TARGET:g} x: {'met' if cost['within_target'] else 'missed'}).")


def other_cell(others: list[dict[str, Any]]) -> str:
    """The default against each other held-out run's own best of the grid."""
    if not others:
        return "-"
    return ", ".join(f"{100 * (o['ratio_to_best'] - 1):+.2f} % ({fmt(o['best']['coulomb_speed'])})"
                     for o in others)


def selection_markdown(result: dict[str, Any]) -> list[str]:
    """The settings selection section (issue 26)."""
    sel = result["selection"]
    lines = [
        "## Settings chosen by the log itself (issue 26)",
        "",
        "Simulated torque-sensor logs whose truth differs from every model of the toolkit: "
        "the HUBO arm with a 0.25 kg hand, Stribeck friction (static "
        f"{STRIBECK['static_factor']:g} x Coulomb, decaying over {STRIBECK['speed']:g} rad/s, "
        f"nearly hard sign) with viscous friction, offsets and rotor inertia; velocities "
        f"measured with {VELOCITY_NOISE:g} rad/s noise and low-passed by the controller "
        f"(causal first order, {VELOCITY_FILTER_HZ:g} Hz: phase lag), accelerations (when "
        "logged) the controller's filtered difference of them; encoder noise "
        f"{POSITION_NOISE:g} rad, torque noise 0.5 % of each joint's peak. Fit: 3 periods of "
        "a 10 s Fourier run; held out: 1 period of another (the target's judge); the same "
        "models also scored on 1 period of each of three further runs (trajectory seeds "
        f"{', '.join(str(x) for x in OTHER_CHECK_SEEDS)}; not part of the target: they show "
        "how much the grid's best depends on the run that judges). Each log identified with the "
        "defaults (cross-validated settings) and with the grid (viscous-coulomb-offset, "
        f"Coulomb speed {', '.join(f'{v:g}' for v in GRID_SPEEDS)} rad/s x cut-off "
        f"{', '.join(f'{c:g}' for c in GRID_CUTOFFS)} Hz where derivatives are estimated); "
        "all validated together on the held-out run (validate's pooled normalised RMS, "
        "every row, validate's own states). KUKA: identified on recordings 2 and 3 (5 time "
        "blocks of each run: 5 folds), held out on recording 1 with its recorded states.",
        "",
        "| log | chosen cut-off (Hz) | chosen v_s (rad/s) | chosen friction | default score "
        "| best of grid (cut-off, v_s) | default / best - 1 | within 2 % | other held-out "
        "runs: default / their best - 1 (their best v_s) | identify time, "
        "cross-validated / plain |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    logs = sel["logs"] + [dict(v, log=f"KUKA, {k.replace('_', ' ')}") for k, v in
                          (sel.get("kuka") or {}).items()]
    for g in logs:
        d, b = g["default"], g["best"]
        lines.append(
            f"| {g['log']} | {fmt(d['cutoff'])} | {fmt(d['coulomb_speed'])} "
            f"| {d['friction_model']} | {fmt(d['score'])} | {fmt(b['score'])} "
            f"({fmt(b['cutoff'])}, {fmt(b['coulomb_speed'])}) "
            f"| {100 * (g['ratio_to_best'] - 1):+.2f} % | {'yes' if g['within_target'] else 'no'} "
            f"| {other_cell(g.get('other_held_out') or [])} "
            f"| {g['identify_seconds']['ratio']:.2f} |")
    cost = sel["cost"]
    lines += [
        "",
        f"Cost at 1e5 samples (bench_scale's 1 kHz log): the whole selection "
        f"{min(cost['seconds']['cross_validated']):.2f} s against one plain identify at the "
        f"chosen settings {min(cost['seconds']['plain']):.2f} s (best of "
        f"{len(cost['seconds']['plain'])}, alternating, one process): "
        f"**{cost['ratio']:.2f} x** (target {COST_TARGET:g} x: "
        f"{'met' if cost['within_target'] else 'missed'}); {cost['passes']} regressor "
        "passes (one per cut-off candidate) plus the final identify's.",
        "",
        "Cross-validated scores of the settings on each log (the best over the other "
        "settings per candidate; the pooled normalised RMS of the left-out blocks; the "
        "friction model and Coulomb speed at the chosen cut-off on validate's states, the "
        "cut-off on the widest candidate band's, docs/design/identification.md):",
        "",
    ]
    for g in logs:
        record = g["default"]["selection"]
        if record is None:
            continue
        parts = []
        for c in record["choices"]:
            if c["candidates"]:
                parts.append(f"{c['setting']}: " + ", ".join(
                    f"{v if isinstance(v, str) else f'{v:g}'} {fmt(s)}"
                    for v, s in zip(c["candidates"], c["scores"], strict=True)))
        lines.append(f"- {g['log']} ({record['blocks']}): " + "; ".join(parts))
    lines.append("")
    return lines


def validation_markdown(result: dict[str, Any]) -> list[str]:
    """The validation section: sample sets, states and scores (issue 24)."""
    lines = [
        "## Validation: one sample set and one state estimate for every model",
        "",
        "Each seed's point-to-point check log made real-like: two logger pauses (0.25 and "
        f"0.15 s), a lone row between two 0.2 s pauses, one row in {STALE_EVERY} written "
        "twice, the second time at a later stamp (stale rows), on top of the "
        "jitter and the motor currents. Two models identified on the fit log with "
        f"`run_identify`: 5 Hz with Coulomb speed 3 sigma_v (the former defaults, given) and "
        f"{ALT_CUTOFF:g} Hz "
        f"with {ALT_SPEED_FACTOR:g} sigma_v. `run_validate` scores both on one pass and "
        "each alone; 'plain numpy' is the benchmark's own predictor (Pinocchio's regressor "
        "times the standard estimate, plus each friction column by its name) on the states "
        "of the predictions file, scored with the metrics' formulas in numpy.",
        "",
        "| seed | rows | stale | scored | segments | samples per model (together / alone) "
        "| same states | model | cut-off (Hz) | v_s (rad/s) | norm. RMS | norm. RMS moving "
        "| variance explained | difference to plain numpy (pooled metrics, relative) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for seed in result["seeds"]:
        v = seed["validation"]
        for k, m in enumerate(v["models"]):
            head = ([str(seed["seed"]), str(v["rows"]), str(v["stale_rows"]),
                     str(v["n_samples"]), str(v["segments"]),
                     " / ".join(str(x) for x in v["model_samples"]) + " ; "
                     + " / ".join(str(a["n_samples"]) for a in v["alone"]),
                     "yes" if all(a["same_states"] for a in v["alone"]) else "no"]
                    if k == 0 else [""] * 7)
            lines.append("| " + " | ".join(head + [
                m["name"], fmt(m["cutoff"]), fmt(m["coulomb_speed"]),
                fmt(m["overall"]["normalised_rms"]), fmt(m["moving"]["normalised_rms"]),
                f"{m['overall']['variance_explained']:.5f}",
                f"{m['difference']:.2g}"]) + " |")
    kuka = result.get("kuka")
    lines.append("")
    if kuka is None:
        lines += ["The KUKA LWR4+ recordings were not found: not run.", ""]
        return lines
    lines += [
        "KUKA LWR4+ (`shared/data/kuka_lwr4`, real torque-sensor logs): identified on "
        "recordings 2 and 3 with the former defaults, given (5 Hz, Coulomb speed 3 x the "
        "velocity noise; dq_ and ddq_ as recorded) and with the "
        "accelerations not given (states estimated from the velocities, 5 Hz), validated "
        "with the nominal URDF on recording 1 (`nominal`: its inertials and its "
        "<dynamics damping friction> tags, as validate reads it; `nominal_inertials_only`: "
        "a copy without those tags, the README's setting) "
        f"({kuka['rows']} rows; validate's states: {kuka['states']}, the recorded ones). "
        "'Plain numpy' is the benchmark's predictor on the raw arrays of the NPZ (not read "
        "by the toolkit); 'README' the pooled RMS the data's README gives for the same "
        "setting (an independent script, all rows, recorded states).",
        "",
        "| model | samples | pooled RMS (N m) | README | validate / README - 1 | norm. RMS "
        "| norm. RMS, plain numpy | difference | variance explained |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m in kuka["models"]:
        lines.append(f"| {m['name']} | {m['n_samples']} | {fmt(m['overall']['rms_error'])} "
                     f"| {m['readme_pooled_rms'] or '-'} | "
                     + ("-" if m["readme_difference"] is None
                        else f"{100 * m['readme_difference']:+.2f} %") + " "
                     f"| {fmt(m['overall']['normalised_rms'])} "
                     f"| {fmt(m['plain']['all']['normalised_rms'])} "
                     f"| {m['normalised_rms_difference']:.2g} "
                     f"| {m['overall']['variance_explained']:.5f} |")
    lines.append("")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds (runs)")
    parser.add_argument("--quick", action="store_true", help="shorter runs, one seed")
    parser.add_argument("--fit-run", choices=("optimised", "table3"), default="optimised",
                        help="the Fourier run identified on: the toolkit's optimised "
                        "rest-to-rest excitation (default) or the paper's Table III "
                        "coefficients")
    parser.add_argument("--selection-only", action="store_true",
                        help="only the settings selection part (issue 26); writes nothing")
    add_output_options(parser)
    args = parser.parse_args()
    say = progress(args)
    started = time.perf_counter()
    robot = load_robot("hubo_arm")
    seeds = []
    with tempfile.TemporaryDirectory() as scratch:
        selection = selection_check(robot, Path(scratch), args.quick, say)
        selection["kuka"] = kuka_selection(Path(scratch), say)
        if args.selection_only:
            print("\n".join(selection_markdown({"selection": selection})))
            return
        excite = fit_trajectory(robot, args.fit_run, Path(scratch), say)
        for seed in range(1 if args.quick else args.seeds):
            seeds.append(one_seed(robot, seed, Path(scratch), args.quick, say, excite))
        kuka = kuka_check(Path(scratch), say)
    table = aggregate(seeds)
    best = min(table, key=lambda row: row["worst_moving"])
    default = next(r for r in table if r["label"] == DEFAULT_LABEL)
    checks = [s["validation"] for s in seeds]
    validated = all(c["same_samples"] and c["scores_match"] for c in checks) and (
        kuka is None or (kuka["same_samples"] and kuka["within_target"]))
    verdict = (f"Default ({DEFAULT_LABEL}): worst joint "
               f"{default['worst_moving']:.3f} x the noise floor on moving samples: target "
               f"{'met' if default['meets_target'] else 'missed'}. Best configuration: "
               f"{best['label']} ({best['worst_moving']:.3f}). Validation: the same samples "
               "(rows minus stale rows) and states for models of different cut-offs and "
               f"Coulomb speeds, scores equal to the plain-numpy ones to {SCORE_TOLERANCE:g}"
               + ("" if kuka is None else ", the KUKA logs within 5 % of the independent "
                  "evaluation") + f": {'met' if validated else 'missed'}.")
    verdict += " " + selection_verdict(selection)
    result = to_jsonable({"machine": machine_info(), "quick": args.quick,
                          "selection": selection,
                          "fit_run": args.fit_run,
                          "joint_names": robot.joint_names, "seeds": seeds, "table": table,
                          "kuka": kuka,
                          "verdict": verdict, "seconds": time.perf_counter() - started})
    docs = ROOT / "docs" / "benchmarks"
    atomic_write_json(docs / "real-data.json", result)
    atomic_write_text(docs / "real-data.md", markdown(result))
    report_results(args, result, [verdict, f"wrote {docs / 'real-data.md'}"])


if __name__ == "__main__":
    main()
