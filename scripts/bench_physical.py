"""Benchmark: the physically consistent estimate on robots with model error and on real logs.

Part 1, simulated arms whose torques hold effects that no estimator's model contains.
The estimators fit rigid bodies + ``viscous-coulomb-offset`` friction (smooth sign,
``COULOMB_SPEED``) + rotor inertia; the prior is the plain URDF (zero friction):

- kinova + 1 kg payload, with model error: Stribeck friction (the Coulomb level rises
  to 1.6 x at rest, Stribeck speed 0.15 rad/s), a load-dependent Coulomb term (5 % of
  the joint's rigid-body torque), a torque-sensor offset per joint that drifts linearly
  over the run (up to 3 % of the joint's largest torque) on top of a constant one;
- ur5 + 2 kg, panda + 1 kg, hubo_arm + 0.25 kg hand (the tool mass only).

Friction and rotor inertia of every arm: ``harmonic_drive_friction`` on its gear ratios.
Data: 10 000 samples of a 5-harmonic Fourier trajectory (one 10 s period at 1 kHz), exact
derivatives, Gaussian torque noise at two levels. Held-out: another trajectory (2 000
samples) against the noise-free true torque (every effect, no sensor offset). Per case:
held-out error against OLS's (the unconstrained estimate; target <= 1.02), the worst
link-mass ratio to the truth ``max(m / m_true, m_true / m)`` (target <= 3.33, i.e.
0.3x-3x), the total-mass error (target within 10 %), the solver status, the prior weight
and the time against OLS's (same run). Estimators: the default (held-out blocks: 5
contiguous time blocks of the run), the held-out minimum of its path, and the rule
without blocks (the largest weight within the fit bound; a run too short to cut).

Part 2, the real KUKA LWR4+ logs (``shared/data/kuka_lwr4``, skipped when absent):
identify on measurements_2 + 3 (and, through the stages, on measurements_2 alone and on
measurements_3 alone), validate on measurements_1, (a) through the stages
(``run_identify`` / ``run_validate``, default settings, the arrays written as the
toolkit's 1-D columns in a temporary NPZ): ridge and physical; (b) the same regression
in memory (measured derivatives, the stage's default friction model and slow-sample
mask), to compare the weight rules on one system: held-out blocks = the runs, 5 time
blocks per run, and the fit tolerance (no blocks); (c) where the consistency cost comes
from: the problem of runs 2 + 3 with rotor inertia solved at given weights with one
family of constraints released (the signs of Ia, fv, fc; one link's pseudo-inertia;
all of them). Every link mass against the URDF's, the total, the held-out RMS (N m)
against the default ridge estimate's (or OLS's).

Writes docs/benchmarks/physical.md and docs/benchmarks/physical.json.

    python scripts/bench_physical.py [--runs N] [--seed S] [--out DIR] [--kuka DIR]
                                     [--quiet] [--json]
"""

from __future__ import annotations

import os
from dataclasses import dataclass

os.environ["OPENBLAS_NUM_THREADS"] = os.environ.get("HUBO_BENCH_BLAS_THREADS", "1")
os.environ["OMP_NUM_THREADS"] = os.environ["OPENBLAS_NUM_THREADS"]

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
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
from hubo_arm.stages.identify import run_identify  # noqa: E402
from hubo_arm.stages.measure import gear_ratios  # noqa: E402
from hubo_arm.stages.validate import run_validate  # noqa: E402
from identification.io.atomic import atomic_write_json, atomic_write_text  # noqa: E402
from identification.io.json_file import to_jsonable  # noqa: E402
from identification.logs.measurement import harmonic_drive_friction  # noqa: E402
from identification.physical.blocks import DEFAULT_BLOCKS, dense_blocks  # noqa: E402
from identification.physical.estimate import PATH_STEP, physical_estimate  # noqa: E402
from identification.physical.plausibility import (  # noqa: E402
    MASS_RATIO_RANGE,
    TOTAL_MASS_TOLERANCE,
    plausibility_report,
)
from identification.physical.problem import PhysicalProblem, nominal_links  # noqa: E402
from identification.regressor.base_parameters import compute_base_parameters  # noqa: E402
from identification.regressor.friction import (  # noqa: E402
    default_coulomb_speed,
    default_min_speed,
    speed_mask,
)
from identification.regressor.observation import ColumnSet, observation_matrix  # noqa: E402
from identification.regressor.parameters import standard_parameters  # noqa: E402
from identification.streaming.reduction import reduce_dense  # noqa: E402
from identification.trajectories.fourier import FourierTrajectory, centred_offsets  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COULOMB_SPEED = 0.01  # rad/s, the estimators' smooth sign (and the truth's Coulomb term)
COLUMNS = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=COULOMB_SPEED,
                    armature=True)
SIM_CASES = (  # robot, tool mass (kg), model error, what it is
    ("kinova", 1.0, True, "1 kg payload; Stribeck and load-dependent Coulomb friction, "
     "torque-sensor offset drift"),
    ("ur5", 2.0, False, "2 kg payload at the tool"),
    ("panda", 1.0, False, "1 kg payload at the tool"),
    ("hubo_arm", 0.25, False, "0.25 kg hand at the palm"),
)
NOISE = (0.05, 0.5)  # torque noise, N m
SAMPLES = 10_000
HELDOUT_SAMPLES = 2_000
STRIBECK_RATIO = 1.6  # Coulomb level at rest over the sliding one
STRIBECK_SPEED = 0.15  # rad/s
LOAD_COULOMB = 0.05  # Coulomb torque per N m of rigid-body torque
OFFSET = 0.2  # N m, constant sensor offset (uniform +-)
DRIFT = 0.03  # of the joint's largest torque, linear over the run (uniform +-)
TARGET_HELDOUT = 1.02
TARGET_RATIO = 1.0 / MASS_RATIO_RANGE[0]
TARGET_TOTAL_SIM = 0.10
ESTIMATORS = {"physical": "physical, held-out blocks (default)",
              "physical_min": "physical, held-out minimum",
              "physical_tolerance": "physical, without blocks (fit bound alone)"}
KUKA_RIDGE_README = 0.266  # N m, the data's README (ridge, 2026-12-16 main)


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


def rigid_torque(model: pin.Model, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                 ) -> np.ndarray:
    """rnea per sample (n, nv), N m."""
    data = model.createData()
    return np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(q.shape[0])])


class SimulatedArm:
    """The true robot of a case: URDF + tool mass, friction, rotor inertia, model error."""

    def __init__(self, robot: Robot, tool_mass: float, model_error: bool):
        self.model = robot.model_with_tool_mass(tool_mass)
        self.friction = harmonic_drive_friction(gear_ratios(robot))
        self.model_error = model_error
        self.masses = standard_parameters(self.model)[0::10]

    def torque(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """The joint torque (n, nv), N m, without sensor effects."""
        f = self.friction
        rigid = rigid_torque(self.model, q, dq, ddq)
        coulomb = np.broadcast_to(f.coulomb, dq.shape)
        if self.model_error:
            rest = (STRIBECK_RATIO - 1.0) * f.coulomb * np.exp(-((dq / STRIBECK_SPEED) ** 2))
            coulomb = coulomb + rest + LOAD_COULOMB * np.abs(rigid)
        return (rigid + f.armature * ddq + f.viscous * dq
                + coulomb * np.tanh(dq / COULOMB_SPEED))

    def sensor(self, tau: np.ndarray, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """What a torque sensor reads: a constant offset and a linear drift per joint."""
        if not self.model_error:
            return tau
        n = tau.shape[1]
        offset = OFFSET * rng.uniform(-1.0, 1.0, n)
        drift = DRIFT * np.max(np.abs(tau), axis=0) * rng.uniform(-1.0, 1.0, n)
        return tau + offset + np.outer(t / t[-1], drift)


def mass_metrics(theta: np.ndarray, true_masses: np.ndarray) -> dict[str, float]:
    """Worst link-mass ratio to the truth (max(r, 1/r)) and the relative total error."""
    masses = theta[0 : 10 * true_masses.size : 10]
    ratio = masses / true_masses
    return {"worst_mass_ratio": float(np.max(np.maximum(ratio, 1.0 / ratio))),
            "total_mass_error": float(masses.sum() / true_masses.sum() - 1.0)}


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, standard deviation, min and max of every numeric metric over the runs."""
    out: dict[str, Any] = {}
    for method in runs[0]:
        out[method] = {}
        for key, value in runs[0][method].items():
            if isinstance(value, str):
                out[method][key] = sorted({run[method][key] for run in runs})
                continue
            values = np.array([float(run[method][key]) for run in runs])
            out[method][key] = {"mean": float(values.mean()), "std": float(values.std()),
                                "max": float(values.max()), "min": float(values.min())}
    return out


def simulated_case(name: str, tool_mass: float, model_error: bool, runs: int, seed: int,
                   say: Callable[[str], None]) -> dict[str, Any]:
    """Part 1 for one robot: both noise levels, ``runs`` draws each."""
    robot = load_robot(name)
    n = robot.nv
    arm = SimulatedArm(robot, tool_mass, model_error)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, COLUMNS)
    train = fourier_trajectory(robot, seed + 1)
    t = np.arange(SAMPLES) * train.period / SAMPLES
    q, dq, ddq = train.evaluate(t)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, COLUMNS)
    tau_true = arm.torque(q, dq, ddq)
    val = fourier_trajectory(robot, seed + 2)
    t_val = np.arange(HELDOUT_SAMPLES) * val.period / HELDOUT_SAMPLES
    q_val, dq_val, ddq_val = val.evaluate(t_val)
    w_val = observation_matrix(robot.model, robot.data, q_val, dq_val, ddq_val, COLUMNS)
    tau_val = arm.torque(q_val, dq_val, ddq_val).reshape(-1)
    prior = np.concatenate([robot.parameters(), np.zeros(len(base.column_names) - 10 * n)])
    out: dict[str, Any] = {
        "robot": name, "tool_mass": tool_mass, "model_error": model_error, "joints": n,
        "n_base": base.n_base, "true_masses": arm.masses.tolist(),
        "urdf_masses": prior[0 : 10 * n : 10].tolist(),
        "heldout_torque_rms": float(np.sqrt(np.mean(tau_val**2))), "results": {},
    }
    for noise in NOISE:
        per_run = []
        for i in range(runs):
            rng = np.random.default_rng([seed, i, int(noise * 1e6)])
            tau = (arm.sensor(tau_true, t, rng) + noise * rng.standard_normal(tau_true.shape)
                   ).reshape(-1)
            started = time.perf_counter()
            base_ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
            ols_seconds = time.perf_counter() - started
            ols_theta = base.standard_from_base(base_ols)
            ols_heldout = float(np.sqrt(np.mean((w_val @ ols_theta - tau_val) ** 2)))
            result = {"ols": {"heldout_rms": ols_heldout, "seconds": ols_seconds}}
            for key in ESTIMATORS:
                started = time.perf_counter()
                if key == "physical_min":  # the held-out minimum of the default's path
                    est = physical_estimate(w, tau, base, prior, n,
                                            prior_weight=result["physical"]["best_weight"])
                else:
                    blocks = dense_blocks(w, tau, base, n) if key == "physical" else None
                    est = physical_estimate(w, tau, base, prior, n, blocks=blocks)
                seconds = time.perf_counter() - started
                heldout = float(np.sqrt(np.mean((w_val @ est.theta - tau_val) ** 2)))
                plaus = plausibility_report(est.theta, prior, robot.model,
                                            robot.collision_model)
                result[key] = {
                    "heldout_rms": heldout, "heldout_vs_ols": heldout / ols_heldout,
                    **mass_metrics(est.theta, arm.masses),
                    "prior_weight": est.prior_weight, "solver_status": est.solver_status,
                    "weight_rule": est.weight_rule, "seconds": seconds,
                    "time_vs_ols": seconds / ols_seconds, "path_steps": len(est.path),
                    "plausibility_flags": len(plaus.flags),
                    "best_weight": est.heldout_best_weight if key == "physical" else 0.0,
                }
            per_run.append(result)
        out["results"][f"{noise:g}"] = summarise(per_run)
        say(f"bench_physical: {name} + {tool_mass:g} kg, noise {noise:g} N m: done")
    return out


# ------------------------------------------------------------------ part 2: KUKA LWR4+


def find_kuka(given: str | None) -> Path | None:
    """The KUKA data folder: the given one, else ``shared/data/kuka_lwr4`` beside a parent
    of the repository (None when absent)."""
    if given:
        return Path(given)
    for parent in ROOT.parents:
        candidate = parent / "shared" / "data" / "kuka_lwr4"
        if (candidate / "measurements_1.npz").is_file():
            return candidate
    return None


def kuka_joint_names(count: int) -> list[str]:
    return [f"lwr_{j}_joint" for j in range(count)]


def write_columns(source: Path, target: Path) -> None:
    """The 2-D arrays of a KUKA NPZ as the toolkit's 1-D columns (t, q_, dq_, ddq_, tau_)."""
    with np.load(source) as data:
        names = kuka_joint_names(data["positions"].shape[1])
        out = {"t": data["times"] - data["times"][0]}
        for j, name in enumerate(names):
            out[f"q_{name}"] = data["positions"][:, j]
            out[f"dq_{name}"] = data["velocities"][:, j]
            out[f"ddq_{name}"] = data["accelerations"][:, j]
            out[f"tau_{name}"] = data["torques"][:, j]
    np.savez(target, **out)


def kuka_link_record(theta: np.ndarray, prior: np.ndarray, robot: Robot) -> dict[str, Any]:
    """Masses against the URDF's and the plausibility flags."""
    report = plausibility_report(theta, prior, robot.model, robot.collision_model,
                                 robot.joint_names)
    return {"masses": [k.mass for k in report.links], "total_mass": report.total_mass,
            "worst_mass_ratio": report.worst_mass_ratio,
            "total_mass_error": report.total_mass_error, "flags": report.flags}


# label: (the runs identified on, the run held out)
KUKA_FOLDS = {"2 + 3": ((2, 3), 1), "2 alone": ((2,), 1), "3 alone": ((3,), 1),
              "1 + 3": ((1, 3), 2), "1 + 2": ((1, 2), 3)}


def kuka_stages(folder: Path, robot: Robot, tmp: Path) -> dict[str, Any]:
    """(a): ridge and physical through the identify and validate stages, on each fold of
    ``KUKA_FOLDS`` (several runs: the runs are the held-out blocks of the prior weight; one
    run: its time windows), scored on the run held out."""
    for i in (1, 2, 3):
        write_columns(folder / f"measurements_{i}.npz", tmp / f"m{i}.npz")
    out: dict[str, Any] = {}
    prior = robot.parameters()
    for label, (runs, held) in KUKA_FOLDS.items():
        train = [str(tmp / f"m{i}.npz") for i in runs]
        entries: dict[str, Any] = {"held_out": held}
        for method in ("ridge", "physical"):
            path = tmp / f"{method}_{'_'.join(map(str, runs))}.json"
            started = time.perf_counter()
            run_identify(robot, train, path, method=method, warn=lambda _m: None)
            seconds = time.perf_counter() - started
            report = run_validate(robot, path, str(tmp / f"m{held}.npz"), warn=lambda _m: None)
            params = json.loads(path.read_text())
            entry = {"heldout_rms": float(report.overall.rms_error), "seconds": seconds,
                     "joint_inertia": params.get("joint_inertia"),
                     "rows_outside": (report.model.state_range or {}).get("share_outside")}
            if method == "physical":
                entry.update(kuka_link_record(np.asarray(params["standard_estimate"]), prior,
                                              robot))
                estimator = params["estimator"]
                entry.update({k: estimator[k] for k in (
                    "prior_weight", "weight_rule", "solver_status", "heldout_blocks",
                    "heldout_from", "path_steps", "path_stop", "plausibility_step")})
            entries[method] = entry
        entries["physical"]["heldout_vs_ridge"] = (entries["physical"]["heldout_rms"]
                                                   / entries["ridge"]["heldout_rms"])
        out[label] = entries
    return out


ORACLE_WEIGHTS = (2000.0, 100.0, 10.0)


def kuka_oracle(folder: Path, robot: Robot, stages: dict[str, Any]) -> dict[str, Any]:
    """(d): can a consistent model predict a run within 2 % of the ridge estimate's held-out
    error at all? The physical problem (every constraint, the stage's columns with rotor
    inertia) solved on runs 1 + 2 + 3 together, the run scored among them, at the weights
    ``ORACLE_WEIGHTS``: a consistent fit that has seen the run itself, against ridge's error
    on it from the other runs (``stages``)."""
    n = robot.nv
    k = kuka_system(folder, robot, armature=True)
    runs = {i: kuka_dense_run(folder / f"measurements_{i}.npz", robot,
                              ColumnSet(friction_model="viscous-coulomb-offset",
                                        coulomb_speed=k.coulomb_speed, armature=True),
                              default_min_speed(np.zeros(n))) for i in (1, 2, 3)}
    unmasked = {i: kuka_dense_run(folder / f"measurements_{i}.npz", robot,
                                  ColumnSet(friction_model="viscous-coulomb-offset",
                                            coulomb_speed=k.coulomb_speed, armature=True), 0.0)
                for i in (1, 2, 3)}
    w = np.vstack([runs[i][0] for i in (1, 2, 3)])
    tau = np.concatenate([runs[i][1] for i in (1, 2, 3)])
    ridge = {entries["held_out"]: entries["ridge"]["heldout_rms"]
             for label, entries in stages.items() if label in ("2 + 3", "1 + 3", "1 + 2")}
    out: dict[str, Any] = {"ridge_heldout": {str(i): v for i, v in ridge.items()}, "rows": []}
    for weight in ORACLE_WEIGHTS:
        theta = released_fit(w, tau, k.base, k.prior, n, weight, (), ())
        rms = {i: float(np.sqrt(np.mean((unmasked[i][0] @ theta - unmasked[i][1]) ** 2)))
               for i in (1, 2, 3)}
        out["rows"].append({"weight": weight, "rms": {str(i): v for i, v in rms.items()},
                            "vs_ridge": {str(i): rms[i] / ridge[i] for i in ridge},
                            **kuka_link_record(theta, k.prior[: 10 * n], robot)})
    return out


def kuka_dense_run(path: Path, robot: Robot, columns: ColumnSet, min_speed: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The regression of one KUKA run in memory: measured derivatives, the slow-sample
    mask (zero rows) of ``min_speed``."""
    with np.load(path) as data:
        q, dq, ddq = data["positions"], data["velocities"], data["accelerations"]
        tau = data["torques"]
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    keep = speed_mask(dq, min_speed).reshape(-1) if min_speed > 0 else np.ones(w.shape[0], bool)
    return np.where(keep[:, None], w, 0.0), np.where(keep, tau.reshape(-1), 0.0)


@dataclass(frozen=True)
class KukaSystem:
    """The dense KUKA system of (b) and (c) (see ``kuka_system``)."""

    base: Any
    runs: list[tuple[np.ndarray, np.ndarray]]  # runs 2 and 3: masked regressor, torques
    w: np.ndarray
    tau: np.ndarray
    w_val: np.ndarray  # run 1, unmasked
    tau_val: np.ndarray
    prior: np.ndarray
    coulomb_speed: float


def kuka_system(folder: Path, robot: Robot, armature: bool) -> KukaSystem:
    """The dense KUKA system of (b) and (c): the base parameters of the viscous-Coulomb-
    offset columns (rotor inertia with ``armature``; Coulomb speed for measured velocities),
    runs 2 + 3 with the slow-sample mask (regressor, torques), run 1 unmasked, the prior
    (the URDF, zero friction and rotor inertia)."""
    n = robot.nv
    coulomb_speed = default_coulomb_speed(np.zeros(n))  # measured velocities: no noise seen
    columns = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=coulomb_speed,
                        armature=armature)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    runs = [kuka_dense_run(folder / f"measurements_{i}.npz", robot, columns,
                           default_min_speed(np.zeros(n))) for i in (2, 3)]
    w = np.vstack([r[0] for r in runs])
    tau = np.concatenate([r[1] for r in runs])
    w_val, tau_val = kuka_dense_run(folder / "measurements_1.npz", robot, columns, 0.0)
    prior = np.concatenate([robot.parameters(), np.zeros(len(base.column_names) - 10 * n)])
    return KukaSystem(base, runs, w, tau, w_val, tau_val, prior, coulomb_speed)


def kuka_rules(folder: Path, robot: Robot) -> dict[str, Any]:
    """(b): the weight rules on one system in memory."""
    n = robot.nv
    k = kuka_system(folder, robot, armature=False)
    base, runs, w, tau, prior = k.base, k.runs, k.w, k.tau, k.prior
    w_val, tau_val, coulomb_speed = k.w_val, k.tau_val, k.coulomb_speed
    started = time.perf_counter()
    base_ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
    ols_seconds = time.perf_counter() - started
    heldout = lambda theta: float(np.sqrt(np.mean((w_val @ theta - tau_val) ** 2)))  # noqa: E731
    ols_heldout = heldout(base.standard_from_base(base_ols))
    by_run = [reduce_dense(base.base_regressor(r[0]), r[1], n) for r in runs]
    by_window = [b for r in runs for b in dense_blocks(r[0], r[1], base, n)]
    rules = {"runs": by_run, f"{DEFAULT_BLOCKS} time blocks per run": by_window,
             "fit tolerance (no blocks)": None}
    out: dict[str, Any] = {"ols": {"heldout_rms": ols_heldout, "seconds": ols_seconds},
                           "coulomb_speed": coulomb_speed, "rules": {}}
    for label, blocks in rules.items():
        started = time.perf_counter()
        est = physical_estimate(w, tau, base, prior, n, blocks=blocks)
        seconds = time.perf_counter() - started
        out["rules"][label] = {
            "heldout_rms": heldout(est.theta), "heldout_vs_ols": heldout(est.theta) / ols_heldout,
            "prior_weight": est.prior_weight, "solver_status": est.solver_status,
            "time_vs_ols": seconds / ols_seconds,
            **kuka_link_record(est.theta, prior, robot),
        }
    return out


KUKA_JOINTS = 7
RELEASE_SCALE = 1e3  # a released link only has to keep J > -RELEASE_SCALE J0
DIAGNOSIS_WEIGHTS = (2000.0, 0.1)  # about the default's weight on runs 2 + 3; a vanishing prior
RELEASES: dict[str, tuple[tuple[str, ...], tuple[int, ...] | None]] = {
    # label: (extras whose sign is released, links (0-based) whose pseudo-inertia is;
    # None: every link)
    "every constraint (the estimate)": ((), ()),
    "Ia >= 0 released": (("Ia_",), ()),
    "fv >= 0 released": (("fv_",), ()),
    "fc >= 0 released": (("fc_",), ()),
    "Ia, fv >= 0 released": (("Ia_", "fv_"), ()),
    **{f"link {k + 1} pseudo-inertia released": ((), (k,)) for k in range(KUKA_JOINTS)},
    "every pseudo-inertia released (signs kept)": ((), None),
    "everything released (= OLS)": (("Ia_", "fv_", "fc_"), None),
}


def released_fit(w: np.ndarray, tau: np.ndarray, base: Any, prior: np.ndarray, n: int,
                 weight: float, signed: tuple[str, ...], free_links: tuple[int, ...] | None
                 ) -> np.ndarray:
    """The physical problem's minimiser at ``weight`` with some constraints released: the
    extras named by ``signed`` may be negative, and the links ``free_links`` (None: all) only
    have to keep ``J > -RELEASE_SCALE J0`` (the variables shifted by ``-RELEASE_SCALE`` times the
    nominal link: the prior's barrier then sits far outside the consistent set). Solved on
    the weight path down to ``weight`` (warm starts), as the estimate is."""
    shift = np.zeros(w.shape[1])
    prior = prior.copy()
    nominal = nominal_links(prior, n)
    for k in range(n) if free_links is None else free_links:
        shift[10 * k : 10 * k + 10] = -RELEASE_SCALE * nominal[k]
        prior[10 * k : 10 * k + 10] = (1.0 + RELEASE_SCALE) * nominal[k]
    problem = PhysicalProblem(w, tau - w @ shift, base, prior, n)
    names = list(base.column_names)[10 * n :]
    if signed:
        problem.nonnegative &= np.array([not name.startswith(signed) for name in names])
    theta = problem.theta0
    current = max(problem.excess(theta), 1.0)
    while True:
        current = max(current, weight)
        problem.prior_weight = current
        theta = problem.solve(theta, 1e-9, 400).theta
        if current <= weight:
            return theta + shift
        current /= PATH_STEP


def kuka_constraints(folder: Path, robot: Robot) -> dict[str, Any]:
    """(c): where the consistency cost comes from: the fit (training, noise variances
    above OLS) and the prediction of run 1 (RMS against OLS's) of runs 2 + 3 with the
    stage's columns (rotor inertia included), with one family of constraints released."""
    n = robot.nv
    k = kuka_system(folder, robot, armature=True)
    base, w, tau, w_val, tau_val, prior = k.base, k.w, k.tau, k.w_val, k.tau_val, k.prior
    reference = PhysicalProblem(w, tau, base, prior, n)
    ols_theta = base.standard_from_base(
        np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0])
    heldout = lambda theta: float(np.sqrt(np.mean((w_val @ theta - tau_val) ** 2)))  # noqa: E731
    out: dict[str, Any] = {"ols_heldout_rms": heldout(ols_theta), "weights": DIAGNOSIS_WEIGHTS,
                           "noise_variance": reference.noise_variance,
                           "ols_chi2": reference.chi2_ols, "rows": []}
    names = list(base.column_names)
    for label, (signed, free_links) in RELEASES.items():
        row: dict[str, Any] = {"label": label, "by_weight": []}
        for weight in DIAGNOSIS_WEIGHTS:
            theta = released_fit(w, tau, base, prior, n, weight, signed, free_links)
            extras = {name: float(v) for name, v in zip(names[10 * n :], theta[10 * n :],
                                                          strict=True)
                      if name.startswith(("Ia_", "fv_")) and v < 0}
            row["by_weight"].append({
                "weight": weight, "fit_excess": reference.excess(theta),
                "heldout_vs_ols": heldout(theta) / out["ols_heldout_rms"],
                "total_mass": float(theta[0 : 10 * n : 10].sum()), "negative": extras})
        out["rows"].append(row)
    return out


def kuka_part(folder: Path | None, say: Callable[[str], None]) -> dict[str, Any] | None:
    """Part 2, or None when the logs are absent."""
    if folder is None or not (folder / "measurements_1.npz").is_file():
        say("bench_physical: KUKA logs not found, part 2 skipped")
        return None
    robot = load_robot(str(folder / "kuka_lwr4.urdf"))
    out: dict[str, Any] = {"folder": str(folder), "urdf_masses": robot.parameters()[0::10].tolist(),
                           "urdf_total": float(robot.parameters()[0::10].sum())}
    with tempfile.TemporaryDirectory(prefix="bench_physical_") as tmp:
        out["stages"] = kuka_stages(folder, robot, Path(tmp))
    say("bench_physical: KUKA stages: done")
    out["dense"] = kuka_rules(folder, robot)
    say("bench_physical: KUKA weight rules: done")
    out["constraints"] = kuka_constraints(folder, robot)
    say("bench_physical: KUKA constraint families: done")
    out["oracle"] = kuka_oracle(folder, robot, out["stages"])
    say("bench_physical: KUKA consistent fits with the held-out run: done")
    return out


# ------------------------------------------------------------------ report


def _cell(stats: dict[str, Any], key: str, fmt: str, scale: float = 1.0) -> str:
    s = stats[key]
    return f"{scale * s['mean']:{fmt}} ({scale * s['std']:{fmt}})"


def simulated_markdown(report: dict[str, Any]) -> list[str]:
    lines = [
        "## Part 1: simulated arms (payloads, and model error no estimator has)",
        "",
        f"Data: {SAMPLES} samples of a 5-harmonic Fourier trajectory (10 s at 1 kHz), exact "
        "derivatives; the estimators fit rigid bodies + viscous-Coulomb-offset friction "
        f"(smooth sign, {COULOMB_SPEED:g} rad/s) + rotor inertia; the prior is the plain URDF. "
        f"Held-out: another trajectory ({HELDOUT_SAMPLES} samples) against the noise-free "
        f"true torque. {report['runs']} noise draws per line: mean (standard deviation), "
        "*worst* = the worst draw. The kinova case adds Stribeck friction "
        f"(x{STRIBECK_RATIO:g} at rest, {STRIBECK_SPEED:g} rad/s), a load-dependent Coulomb term "
        f"({100 * LOAD_COULOMB:g} % of the rigid-body torque) and a torque-sensor offset "
        f"(+-{OFFSET:g} N m) drifting linearly by up to {100 * DRIFT:g} % of each joint's "
        "largest torque over the run.",
        "",
        f"Targets: held-out / OLS <= {TARGET_HELDOUT}; worst link-mass ratio to the truth "
        f"<= {TARGET_RATIO:.3g} (every link within {MASS_RATIO_RANGE[0]:g}x-"
        f"{MASS_RATIO_RANGE[1]:g}x); total mass within {100 * TARGET_TOTAL_SIM:g} %.",
        "",
    ]
    for case in report["simulated"]:
        lines += [
            f"### {case['robot']} + {case['tool_mass']:g} kg"
            + (", model error" if case["model_error"] else "")
            + f" ({case['joints']} joints, {case['n_base']} base parameters; held-out torque "
            f"RMS {case['heldout_torque_rms']:.3f} N m)",
            "",
            "True link masses " + ", ".join(f"{v:.3f}" for v in case["true_masses"])
            + " kg; URDF " + ", ".join(f"{v:.3f}" for v in case["urdf_masses"]) + " kg.",
            "",
            "| noise (N m) | estimate | held-out / OLS | worst | worst mass ratio | worst | "
            "total mass error (%) | worst | solver | weight | time / OLS |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for noise, summary in case["results"].items():
            ols = summary["ols"]
            lines.append(f"| {noise} | OLS (held-out RMS {ols['heldout_rms']['mean']:.3e} N m) "
                         "| 1 | 1 | (not physical) | | | | | | 1 |")
            for key, label in ESTIMATORS.items():
                s = summary[key]
                worst_total = max(abs(s["total_mass_error"]["max"]),
                                  abs(s["total_mass_error"]["min"]))
                lines.append(
                    f"| {noise} | {label} | {_cell(s, 'heldout_vs_ols', '.4f')} | "
                    f"{s['heldout_vs_ols']['max']:.4f} | {_cell(s, 'worst_mass_ratio', '.2f')} | "
                    f"{s['worst_mass_ratio']['max']:.2f} | "
                    f"{_cell(s, 'total_mass_error', '+.1f', 100)} | {100 * worst_total:.1f} | "
                    f"{', '.join(s['solver_status'])} | {s['prior_weight']['min']:.3g}-"
                    f"{s['prior_weight']['max']:.3g} | {_cell(s, 'time_vs_ols', '.1f')} |")
        lines.append("")
    return lines


def kuka_markdown(part: dict[str, Any] | None) -> list[str]:
    if part is None:
        return ["## Part 2: real KUKA LWR4+ logs", "", "Skipped: the logs were not found.", ""]
    stages, dense = part["stages"], part["dense"]
    urdf = part["urdf_masses"]
    lines = [
        "## Part 2: real KUKA LWR4+ logs (identify on some of measurements_1-3; validate on "
        "another)",
        "",
        f"URDF link masses {', '.join(f'{m:.2f}' for m in urdf)} kg (total "
        f"{part['urdf_total']:.2f} kg). Targets: every link within {MASS_RATIO_RANGE[0]:g}x-"
        f"{MASS_RATIO_RANGE[1]:g}x of the URDF's, the total within "
        f"{100 * TOTAL_MASS_TOLERANCE:.0f} %, the held-out RMS within 2 % of the default ridge "
        f"estimate's (the data's README: {KUKA_RIDGE_README} N m).",
        "",
        "### (a) Through the stages, default settings",
        "",
        "Identified on two runs (the held-out blocks of the prior weight: the runs) or on "
        "one (its blocks: 5 time windows of the run); the held-out RMS is on the run held "
        "out, and 'outside' is the share of its rows that leave the states the estimate was "
        "identified on (validate's `state_range`, docs/design/validation.md).",
        "",
        "| runs | held out | outside | estimate | held-out RMS (N m) | / ridge | link masses "
        "(kg) | total (kg) | worst ratio to URDF | weight (rule, blocks) | solver | identify "
        "time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, entries in stages.items():
        ridge, phys = entries["ridge"], entries["physical"]
        outside = ridge.get("rows_outside")
        where = (f"{entries.get('held_out', 1)} | "
                 + ("-" if outside is None else f"{100 * outside:.1f} %"))
        lines += [
            f"| {label} | {where} | ridge (default) | {ridge['heldout_rms']:.4f} | 1 | - | - | "
            f"- | - | - | {ridge['seconds']:.2f} |",
            f"| {label} | {where} | physical | {phys['heldout_rms']:.4f} | "
            f"{phys['heldout_vs_ridge']:.4f} "
            "| " + ", ".join(f"{m:.2f}" for m in phys["masses"])
            + f" | {phys['total_mass']:.2f} | {phys['worst_mass_ratio']:.2f} | "
            f"{phys['prior_weight']:.4g} ({phys['weight_rule']}, {phys['heldout_from']}) | "
            f"{phys['solver_status']} | {phys['seconds']:.2f} |"]
    lines.append("")
    for label, entries in stages.items():
        flags = entries["physical"]["flags"]
        lines += [f"Plausibility flags of the physical estimate on {label}: "
                  + ("none." if not flags else "; ".join(flags) + "."), ""]
    for label, entries in stages.items():
        inertia = entries["ridge"].get("joint_inertia")
        if inertia:
            std = inertia["least_eigenvalue_std"]
            lines += [
                f"Joint-space inertia M(q) of the ridge estimate on {label} (identify's check, "
                f"{inertia['poses']} poses of the log): least eigenvalue "
                f"{inertia['least_eigenvalue']:.3g}"
                + ("" if std is None else f" +- {std:.2g}")
                + f" kg m^2, not positive definite at {inertia['not_positive_definite']} "
                f"of them (mostly {inertia['joint']}"
                + ("; more than 3 standard deviations below zero: the data's" if
                   inertia["determined"] else "") + ").", ""]
    lines += [
        "### (b) The weight rules on one system in memory",
        "",
        f"Measured derivatives, Coulomb speed {dense['coulomb_speed']:g} rad/s, the stage's "
        f"slow-sample mask; OLS held-out RMS {dense['ols']['heldout_rms']:.4f} N m.",
        "",
        "| held-out blocks | held-out RMS (N m) | / OLS | link masses (kg) | total (kg) | "
        "worst ratio to URDF | weight | solver | time / OLS |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in dense["rules"].items():
        lines.append(
            f"| {label} | {r['heldout_rms']:.4f} | {r['heldout_vs_ols']:.4f} | "
            + ", ".join(f"{m:.2f}" for m in r["masses"])
            + f" | {r['total_mass']:.2f} | {r['worst_mass_ratio']:.2f} | "
            f"{r['prior_weight']:.4g} | {r['solver_status']} | {r['time_vs_ols']:.1f} |")
    lines.append("")
    c = part.get("constraints")
    if c is not None:
        lines += [
            "### (c) Where the consistency cost comes from: one family of constraints released",
            "",
            "Runs 2 + 3 in memory with the stage's columns (rotor inertia included), the "
            "physical problem solved at a given prior weight with some constraints released "
            "(a released link only has to keep its pseudo-inertia above -"
            f"{RELEASE_SCALE:g} times the prior's). Fit: noise variances above OLS's "
            f"(OLS: {c['ols_chi2']:.0f}); held-out: RMS on run 1 against OLS's "
            f"{c['ols_heldout_rms']:.4f} N m.",
            "",
            "| constraints | " + " | ".join(
                f"fit, w = {w:g} | held-out / OLS, w = {w:g} | total (kg), w = {w:g}"
                for w in c["weights"]) + " | negative Ia, fv (w = "
            f"{c['weights'][-1]:g}) |",
            "|---|" + "---|---|---|" * len(c["weights"]) + "---|",
        ]
        for row in c["rows"]:
            cells = " | ".join(f"{b['fit_excess']:.0f} | {b['heldout_vs_ols']:.4f} | "
                               f"{b['total_mass']:.2f}" for b in row["by_weight"])
            negative = row["by_weight"][-1]["negative"]
            lines.append(f"| {row['label']} | {cells} | "
                         + (", ".join(f"{k} {v:.3g}" for k, v in negative.items()) or "-")
                         + " |")
        lines.append("")
    return lines + oracle_markdown(part.get("oracle"))


def oracle_markdown(oracle: dict[str, Any] | None) -> list[str]:
    """(d): consistent fits that have seen the run they are scored on."""
    if oracle is None:
        return []
    ridge = oracle["ridge_heldout"]
    runs = sorted(ridge)
    lines = [
        "### (d) A consistent model that has seen the held-out run",
        "",
        "The physical problem (every constraint, the stage's columns with rotor inertia, "
        "slow-sample mask) solved on runs 1 + 2 + 3 together at a given prior weight, each "
        "run then scored (all its rows): an upper bound on what a consistent model "
        "identified without that run could do. Against ridge's held-out RMS on the run from "
        "the other two (part (a): " + ", ".join(f"run {i} {ridge[i]:.4f} N m" for i in runs)
        + ").",
        "",
        "| weight | " + " | ".join(f"run {i}: RMS (N m), / ridge held out" for i in runs)
        + " | link masses (kg) | total (kg) | worst ratio to URDF |",
        "|---|" + "---|" * len(runs) + "---|---|---|",
    ]
    for row in oracle["rows"]:
        cells = " | ".join(f"{row['rms'][i]:.4f}, {row['vs_ridge'][i]:.4f}" for i in runs)
        lines.append(f"| {row['weight']:g} | {cells} | "
                     + ", ".join(f"{m:.2f}" for m in row["masses"])
                     + f" | {row['total_mass']:.2f} | {row['worst_mass_ratio']:.2f} |")
    lines.append("")
    return lines


def reading(report: dict[str, Any]) -> list[str]:
    """Plain statements computed from this run's numbers."""
    out = []
    for case in report["simulated"]:
        for noise, s in case["results"].items():
            d = s["physical"]
            worst_total = max(abs(d["total_mass_error"]["max"]), abs(d["total_mass_error"]["min"]))
            met = (d["heldout_vs_ols"]["max"] <= TARGET_HELDOUT
                   and d["worst_mass_ratio"]["max"] <= TARGET_RATIO
                   and worst_total <= TARGET_TOTAL_SIM)
            out.append(
                f"- {case['robot']} + {case['tool_mass']:g} kg"
                + (" (model error)" if case["model_error"] else "")
                + f", noise {noise} N m: held-out {d['heldout_vs_ols']['mean']:.3f} x OLS's "
                f"(worst {d['heldout_vs_ols']['max']:.3f}), worst link-mass ratio "
                f"{d['worst_mass_ratio']['max']:.2f}, total within {100 * worst_total:.1f} %, "
                f"time {d['time_vs_ols']['mean']:.1f} x OLS's; without blocks: held-out "
                f"{s['physical_tolerance']['heldout_vs_ols']['mean']:.3f} x, worst ratio "
                f"{s['physical_tolerance']['worst_mass_ratio']['max']:.2f}; targets "
                + ("met." if met else "NOT all met."))
    part = report.get("kuka")
    if part is not None:
        for label, entries in part["stages"].items():
            p = entries["physical"]
            out.append(
                f"- KUKA (stages, runs {label}, run {entries.get('held_out', 1)} held out): "
                f"physical {p['total_mass']:.2f} kg against the "
                f"URDF's {part['urdf_total']:.2f} kg, worst link ratio "
                f"{p['worst_mass_ratio']:.2f}, held-out {p['heldout_rms']:.4f} N m = "
                f"{p['heldout_vs_ridge']:.3f} x ridge's {entries['ridge']['heldout_rms']:.4f}; "
                f"{len(p['flags'])} plausibility flag(s).")
    return out


def write_markdown(path: Path, report: dict[str, Any]) -> None:
    m = report["machine"]
    lines = [
        "# Physically consistent identification: plausible on model error and real logs",
        "",
        f"Run on {m['date_utc']}, {m['cpu']} ({m['cores']} cores, load average at start "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}), Python {m['python']}, "
        f"Pinocchio {m['pinocchio']}, one BLAS thread; `scripts/bench_physical.py "
        f"--runs {report['runs']} --seed {report['seed']}` ({report['seconds']:.0f} s in all). "
        "The machine is shared: times are ratios measured in the same draw.",
        "",
        "The physical estimate (`identification.physical.estimate.physical_estimate`; its "
        "prior: the symmetrised log-det divergence of each link's pseudo-inertia from the "
        "URDF's, see docs/design/physical.md): the largest prior weight whose prediction "
        "of held-out blocks of the log is within one "
        "standard error of the best and whose fit is at most max(1, b) noise variances "
        "above the best consistent fit (b: that fit's own excess over OLS; see "
        "docs/design/physical.md), moved, when its masses are not plausible (a link outside "
        "0.3x-3x of the URDF's or the total off by more than 25 %), to the best-predicting "
        "weight within that fit bound whose masses are. For comparison: the held-out "
        "minimum (the same path, "
        "without the one-standard-error step and the fit bound) and the rule without blocks "
        "(the largest weight within the same fit bound, as for a run too short to cut; "
        "before 2026-12-24 the fit within 1 noise variance of the best consistent fit).",
        "",
        "Why the one-sided log-det prior emptied the kinova's light wrist links, and what the "
        "held-out ratio measures on a payload arm without model error (the UR5): "
        "docs/design/physical.md (\"The prior\", \"Limits\").",
        "",
        *simulated_markdown(report),
        *kuka_markdown(report.get("kuka")),
        "## Reading",
        "",
        *report["reading"],
    ]
    atomic_write_text(path, "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="noise draws per case (3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the trajectories and noise")
    parser.add_argument("--out", default=str(ROOT / "docs" / "benchmarks"),
                        help="output folder (docs/benchmarks)")
    parser.add_argument("--kuka", default=None,
                        help="folder of the KUKA LWR4+ logs (default: shared/data/kuka_lwr4 "
                        "beside a parent folder; skipped when absent)")
    parser.add_argument("--cases", default=None,
                        help="comma-separated robots of part 1 (default all)")
    add_output_options(parser)
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be >= 1, got {args.runs}")
    say = progress(args)
    started = time.perf_counter()
    report: dict[str, Any] = {"machine": machine_info(), "runs": args.runs, "seed": args.seed}
    chosen = None if args.cases is None else set(args.cases.split(","))
    report["simulated"] = [simulated_case(name, mass, error, args.runs, args.seed, say)
                           for name, mass, error, _ in SIM_CASES
                           if chosen is None or name in chosen]
    report["kuka"] = kuka_part(find_kuka(args.kuka), say)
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
