"""Stage ``control``: Slotine-Li adaptive control of the simulated robot, started from
identified, zero or CAD parameters.

Plant: Pinocchio forward dynamics of the robot's own model (the "truth"), with
an optional payload grasped mid-run and optional friction and measurement noise.
Writes ``control.npz`` (t, q, q_d, qd, qd_d, tau, theta_hat, s, joint_names),
``summary.json`` and PNG plots (tracking, tracking error, torques, parameters).
Units: s, rad, rad/s, N m, kg.
"""

from __future__ import annotations

import io
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from control.gains import cap_kd
from control.metrics import convergence_time, rms, torque_prediction_error
from control.simulation import Friction, Payload, SimulationResult, simulate, with_point_mass
from control.slotine_li import SlotineLiController
from control.trajectories import Trajectory, fit_sinusoid_to_limits, sample
from hubo_arm.errors import HuboArmError
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from identification.atomic import atomic_write, atomic_write_json
from identification.base_parameters import compute_base_parameters
from identification.json_file import to_jsonable
from identification.parameters import N_LINK_PARAMETERS, standard_parameters

INITS = ("identified", "zero", "cad")
COORDINATES = ("standard", "base")
DEFAULT_DURATION = 20.0  # s
DEFAULT_RATE = 1000.0  # Hz, controller and integrator
CONVERGENCE_TOL = 0.1  # rad, on the norm of the tracking error
SLIDING_TOL = 1.0  # rad/s, on the norm of s


def parse_payload(text: str) -> tuple[float, float]:
    """``"KG@SECONDS"`` (e.g. ``0.5@5``) -> (mass kg, time s); ValueError naming the value."""
    match = re.fullmatch(r"\s*([^@\s]+)\s*@\s*([^@\s]+)\s*", text or "")
    if not match:
        raise HuboArmError(f"payload '{text}': expected KG@SECONDS, e.g. 0.5@5")
    try:
        mass, at = float(match.group(1)), float(match.group(2))
    except ValueError as exc:
        raise HuboArmError(f"payload '{text}': mass and time must be numbers") from exc
    if not (math.isfinite(mass) and mass > 0):
        raise HuboArmError(f"payload '{text}': mass must be > 0 kg")
    if not (math.isfinite(at) and at >= 0):
        raise HuboArmError(f"payload '{text}': time must be >= 0 s")
    return mass, at


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class InitialParameters:
    """What the controller starts from, in standard and (optionally) base coordinates."""

    standard: np.ndarray  # 10 n values with Y @ standard = the model's torque
    base_indices: np.ndarray | None  # base columns among the 10 n standard columns
    base_values: np.ndarray | None  # the base parameters at base_indices
    source: str


def load_params(path: str | os.PathLike, robot: Robot) -> ParamsFile:
    """Read ``params.json`` with the shared checked reader and check it fits ``robot``."""
    params = read_params(path)
    params.check_robot(robot)
    return params


def initial_parameters(
    robot: Robot, init: str, params_path: str | os.PathLike | None
) -> InitialParameters:
    """The controller's starting estimate for ``init`` in identified / zero / cad."""
    n10 = N_LINK_PARAMETERS * robot.nv
    if init not in INITS:
        raise HuboArmError(f"unknown init '{init}' (choose from {', '.join(INITS)})")
    if init == "identified":
        if params_path is None:
            raise HuboArmError("init identified needs a params file (params.json "
                               "from 'hubo-arm identify'); or use init zero or cad")
        params = load_params(params_path, robot)
        keep = params.base_indices < n10  # the controller has no friction/armature terms
        return InitialParameters(params.standard_estimate[:n10], params.base_indices[keep],
                                 params.base_values[keep], str(params_path))
    base = None
    if params_path is not None:
        indices = load_params(params_path, robot).base_indices
        base = indices[indices < n10]
    if init == "zero":
        zeros = None if base is None else np.zeros(len(base))
        return InitialParameters(np.zeros(n10), base, zeros, "zero")
    return InitialParameters(robot.parameters(), None, None, "cad (true model)")


# ----------------------------------------------------------------------------- trajectory


def default_trajectory(robot: Robot) -> tuple[Trajectory, dict[str, Any]]:
    """The profile's desired trajectory (HUBO: the paper's eq. 62) fitted into the limits;
    others: a sinusoid inside their limits."""
    desired = robot.profile.desired_trajectory(robot.joint_names)
    if desired is not None:
        offset, amplitude, omega, label = (desired.offset, desired.amplitude, desired.omega,
                                           desired.label)
    else:
        lo, hi = robot.q_exc_lower, robot.q_exc_upper
        offset = 0.5 * (lo + hi)
        amplitude = np.minimum(0.3 * (hi - lo) / 2, 0.8)
        omega = 1.0
        label = "sinusoid inside the limits"
    fit = fit_sinusoid_to_limits(offset, amplitude, omega, robot.q_lower, robot.q_upper,
                                 robot.v_max)
    info = {
        "kind": label,
        "offset": fit.trajectory.offset,
        "amplitude": fit.trajectory.amplitude,
        "omega": omega,
        "clipped_to_limits": fit.report(robot.joint_names),
    }
    return fit.trajectory, info


def file_trajectory(path: str | os.PathLike, robot: Robot) -> tuple[Trajectory, dict[str, Any]]:
    """A ``traj.json`` Fourier trajectory, checked against the robot's joints."""
    from identification.fourier import load_trajectory

    traj, data = load_trajectory(path)
    names = data.get("joint_names")
    if traj.n_joints != robot.nv or (names is not None and list(names) != robot.joint_names):
        raise HuboArmError(f"{path}: trajectory joints {names} do not match the robot's "
                           f"{robot.joint_names}")
    return traj.evaluate, {"kind": "file", "path": str(path), "omega_f": traj.omega_f,
                           "harmonics": traj.harmonics, "clipped_to_limits": []}


# ----------------------------------------------------------------------------- gains


# ----------------------------------------------------------------------------- the stage


MAX_SIM_VALUES = 30_000_000  # largest number of stored time-series values of one run


def check_run_settings(
    robot: Robot, duration: float, rate: float, sim_rate: float | None,
    noise_std: tuple[float, float], friction: tuple[float, float] | None,
    convergence_tol: float, coordinates: str, payload: tuple[float, float] | None,
) -> float:
    """Raise a one-line HuboArmError naming the first bad setting; return the RK4 rate (Hz)."""
    if not (math.isfinite(duration) and duration > 0):
        raise HuboArmError(f"duration must be > 0 s, got {duration}")
    if not (math.isfinite(rate) and rate > 0):
        raise HuboArmError(f"rate must be > 0 Hz, got {rate}")
    if sim_rate is None:  # RK4 at >= 1 kHz, an integer multiple of the controller rate
        sim_rate = rate * max(1, math.ceil(DEFAULT_RATE / rate - 1e-9))
    elif not (math.isfinite(sim_rate) and sim_rate >= rate):
        raise HuboArmError(f"integration rate {sim_rate} Hz must be >= the control rate {rate} Hz")
    controller_steps = duration * rate
    if controller_steps < 2:
        raise HuboArmError(
            f"duration {duration:g} s is shorter than two control periods at {rate:g} Hz "
            f"({2 / rate:g} s)"
        )
    n = robot.nv
    per_step = 6 * n + N_LINK_PARAMETERS * n + 3 * n  # stored series + desired samples
    values = duration * sim_rate * per_step
    if values > MAX_SIM_VALUES:
        longest = MAX_SIM_VALUES / (sim_rate * per_step)
        raise HuboArmError(
            f"duration {duration:g} s at {sim_rate:g} Hz would store {values:.3g} values "
            f"(at most {MAX_SIM_VALUES:.0e}): at most {longest:.4g} s at this rate"
        )
    if any(not (math.isfinite(x) and x >= 0) for x in noise_std):
        raise HuboArmError(f"noise_std {noise_std}: standard deviations must be >= 0")
    if friction is not None and any(not (math.isfinite(x) and x >= 0) for x in friction):
        raise HuboArmError(f"friction {friction}: coefficients must be >= 0")
    if not (math.isfinite(convergence_tol) and convergence_tol > 0):
        raise HuboArmError(f"convergence tolerance must be > 0 rad, got {convergence_tol}")
    if coordinates not in COORDINATES:
        raise HuboArmError(f"unknown coordinates '{coordinates}' (standard or base)")
    if payload is not None and payload[1] >= duration:
        raise HuboArmError(
            f"payload {payload[0]:g}@{payload[1]:g}: the grasp time {payload[1]:g} s is not "
            f"before the end of the run ({duration:g} s)"
        )
    return float(sim_rate)


def default_start(robot: Robot, trajectory_path: str | os.PathLike | None) -> str:
    """Zero with the profile's own desired trajectory (the paper's setting on HUBO), else on
    the desired trajectory."""
    paper_setting = robot.profile.desired_trajectory(robot.joint_names) is not None
    return "zero" if paper_setting and trajectory_path is None else "desired"


@dataclass(frozen=True)
class Gains:
    """Controller gains and where they come from."""

    kd_requested: np.ndarray  # N m s/rad
    kd: np.ndarray  # after the sampled-loop cap
    lam: np.ndarray  # 1/s
    gamma: float | np.ndarray
    source: str
    stability_before_cap: float  # max eig(M^-1 K_D) * control period of kd_requested

    @property
    def capped(self) -> bool:
        """True when the cap lowered K_D."""
        return bool(not np.allclose(self.kd, self.kd_requested))


def choose_gains(
    robot: Robot, trajectory: Trajectory, duration: float, control_dt: float,
    kd: np.ndarray | None, lam: np.ndarray | None, gamma: float | np.ndarray | None,
    cap_gains: bool,
) -> Gains:
    """The paper's gains on HUBO (generic ones elsewhere), K_D capped for the sampled loop."""
    n = robot.nv
    preset = robot.profile.control_gains(robot.joint_names)
    kd_default, lam_default = preset.kd, preset.lam
    gamma_default, source = preset.gamma, preset.source
    kd_req = np.asarray(kd_default if kd is None else kd, dtype=float) * np.ones(n)
    lam_used = np.asarray(lam_default if lam is None else lam, dtype=float) * np.ones(n)
    poses = sample(trajectory, np.linspace(0.0, duration, 40), n)[0]
    kd_capped, stiffness = cap_kd(robot.model, kd_req, poses, control_dt)
    return Gains(kd_req, kd_capped if cap_gains else kd_req, lam_used,
                 gamma_default if gamma is None else gamma, source, stiffness)


def make_payload(robot: Robot, payload: tuple[float, float] | None) -> Payload | None:
    """The (kg, s) payload as a point mass at the robot's tool frame."""
    if payload is None:
        return None
    frame = robot.model.frames[robot.tool_frame_id()]
    return Payload(mass=float(payload[0]), time=float(payload[1]),
                   position=np.array(frame.placement.translation),
                   joint_id=int(frame.parentJoint))


@dataclass(frozen=True)
class ControlSettings:
    """The control stage's options (SI units).

    ``init``: identified (needs a params file), zero, or cad (the true parameters).
    ``duration`` s; ``payload``: (kg, s) point mass at the tool frame from that time
    (before the end of the run). ``rate``: controller rate (Hz); ``sim_rate``: RK4 rate
    (default: the smallest multiple of ``rate`` that is >= 1 kHz). ``coordinates``: adapt
    the 10 n standard or the base parameters. Gains (``kd`` N m s/rad, ``lam`` 1/s,
    ``gamma``) default to the robot profile's (the paper's on HUBO, otherwise K_D = 10,
    Lambda = 5; P = 1e-6); K_D is capped for the sampled-loop stability unless
    ``cap_gains`` is False. ``start``: "zero" (the paper's, default with the profile's own
    trajectory) or "desired". ``noise_std``: (rad, rad/s) measurement noise; ``friction``:
    (viscous N m s/rad, Coulomb N m) of the plant; ``dead_zone``: no adaptation while
    |s| is below it (rad/s); ``convergence_tol`` rad.
    """

    init: str = "identified"
    duration: float = DEFAULT_DURATION
    payload: tuple[float, float] | None = None
    seed: int = 0
    adapt: bool = True
    rate: float = DEFAULT_RATE
    sim_rate: float | None = None
    coordinates: str = "standard"
    kd: np.ndarray | None = None
    lam: np.ndarray | None = None
    gamma: float | np.ndarray | None = None
    cap_gains: bool = True
    start: str | None = None
    noise_std: tuple[float, float] = (0.0, 0.0)
    friction: tuple[float, float] | None = None
    dead_zone: float = 0.0
    convergence_tol: float = CONVERGENCE_TOL
    plots: bool = True


def run_control(
    robot: Robot | str,
    params_path: str | os.PathLike | None = None,
    settings: ControlSettings | None = None,
    *,
    trajectory_path: str | os.PathLike | None = None,
    out_dir: str | os.PathLike = "control_out",
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Simulate the adaptive controller on the robot and write npz, summary.json and plots.

    ``params_path``: the identified ``params.json``; ``trajectory_path``: a desired
    trajectory file (default: the profile's, or a sinusoid inside the limits);
    ``settings`` (default ``ControlSettings()``) with ``changes`` to its fields applied.
    summary.json holds no timings (the same seed writes the same bytes); the returned
    summary does.
    """
    s = with_changes(ControlSettings, settings, changes)
    init, duration, payload, seed, adapt = s.init, s.duration, s.payload, s.seed, s.adapt
    rate, sim_rate, coordinates, start = s.rate, s.sim_rate, s.coordinates, s.start
    kd, lam, gamma, cap_gains = s.kd, s.lam, s.gamma, s.cap_gains
    noise_std, friction, dead_zone = s.noise_std, s.friction, s.dead_zone
    convergence_tol, plots = s.convergence_tol, s.plots
    report = progress or (lambda _msg: None)

    def say(message: str) -> None:
        report(f"control: {message}")

    started = time.perf_counter()
    robot = resolve_robot(robot)
    sim_rate = check_run_settings(robot, duration, rate, sim_rate, noise_std, friction,
                                  convergence_tol, coordinates, payload)
    dt, control_dt = 1.0 / sim_rate, 1.0 / rate
    start = start or default_start(robot, trajectory_path)
    if start not in ("zero", "desired"):
        raise HuboArmError(f"unknown start '{start}' (zero or desired)")

    params = initial_parameters(robot, init, params_path)
    theta0, base_indices = params.standard, None
    if coordinates == "base":
        if init == "cad" or params.base_indices is None:
            base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper,
                                           seed=seed)
            base_indices, theta0 = base.base_indices, base.project(params.standard)
        else:
            base_indices, theta0 = params.base_indices, params.base_values

    if trajectory_path is not None:
        trajectory, traj_info = file_trajectory(trajectory_path, robot)
    else:
        trajectory, traj_info = default_trajectory(robot)

    gains = choose_gains(robot, trajectory, duration, control_dt, kd, lam, gamma, cap_gains)
    if gains.capped:
        say(f"K_D capped for a stable {rate:g} Hz loop (eig(M^-1 K_D) dt was "
            f"{gains.stability_before_cap:.2g}): {np.round(gains.kd, 4).tolist()}")
    controller = SlotineLiController(
        robot.model, gains.kd, gains.lam, gains.gamma, theta0, base_indices=base_indices,
        tau_max=robot.tau_max, adapt=adapt, dead_zone=dead_zone,
    )
    q0 = np.clip(np.zeros(robot.nv), robot.q_lower, robot.q_upper) if start == "zero" else None
    payload_obj = make_payload(robot, payload)
    friction_obj = None
    if friction is not None:
        friction_obj = Friction(np.full(robot.nv, float(friction[0])),
                                np.full(robot.nv, float(friction[1])))
    say(f"simulating {duration:g} s of {robot.name} at {rate:g} Hz, init={init}, "
        f"adapt={'on' if adapt else 'off'}, start={start}")
    sim_started = time.perf_counter()
    result = simulate(
        robot.model, controller, trajectory, duration, dt=dt, control_dt=control_dt, q0=q0,
        friction=friction_obj, payload=payload_obj, noise_std=noise_std,
        rng=np.random.default_rng(seed), qd_limit=10.0 * robot.v_max,
        joint_names=robot.joint_names, progress=say,
    )
    sim_seconds = time.perf_counter() - sim_started

    summary = summarize(robot, result, controller, convergence_tol, seed, payload_obj)
    summary["settings"] = {
        "robot": robot.name, "joint_names": robot.joint_names, "init": init,
        "initial_parameters": params.source, "adapt": adapt, "coordinates": coordinates,
        "n_adapted": controller.n_theta, "duration": duration, "control_rate": rate,
        "integration_rate": sim_rate, "integrator": "RK4, zero-order hold on the torque",
        "gains_source": gains.source, "kd_requested": gains.kd_requested, "kd": gains.kd,
        "lambda": gains.lam, "gamma": gains.gamma, "kd_capped": gains.capped,
        "kd_stability_before_cap": gains.stability_before_cap, "start": start,
        "q0": result.q[0], "trajectory": traj_info, "payload": None if payload_obj is None else {
            "mass": payload_obj.mass, "time": payload_obj.time, "frame": robot.tool_frame,
            "position_in_joint_frame": payload_obj.position},
        "friction": friction, "noise_std": list(noise_std), "dead_zone": dead_zone,
        "seed": seed, "params_path": None if params_path is None else str(params_path),
    }
    out = Path(out_dir)
    summary["files"] = {"npz": str(out / "control.npz"), "summary": str(out / "summary.json")}
    write_outputs(out, result, robot, summary, plots)
    say(f"wrote {out / 'control.npz'}, {out / 'summary.json'}"
        + (f" and {len(summary.get('plots', []))} plots" if plots else ""))
    summary["timing"] = {"simulation_s": sim_seconds,
                         "real_time_factor": duration / max(sim_seconds, 1e-12),
                         "total_s": time.perf_counter() - started}
    return to_jsonable(summary)


def summarize(
    robot: Robot, result: SimulationResult, controller: SlotineLiController, tol: float,
    seed: int, payload: Payload | None = None,
) -> dict[str, Any]:
    """The numbers of summary.json from one run."""
    names = robot.joint_names
    t = result.t
    e = result.q - result.q_d
    first = t <= t[0] + 1.0
    last = t >= t[-1] - 1.0
    per_joint = lambda values: {name: float(v) for name, v in zip(names, values, strict=True)}  # noqa: E731
    theta_first = controller.standard_estimate(result.theta_hat[0])
    theta_last = controller.standard_estimate(result.theta_hat[-1])
    truth_end = robot.parameters() if payload is None else standard_parameters(
        with_point_mass(robot.model, payload))
    # The plant at the start holds the payload too when it is grasped at t = 0.
    truth = truth_end if payload is not None and payload.time <= t[0] else robot.parameters()
    initial_err, final_err = torque_prediction_error(
        robot.model, robot.q_lower, robot.q_upper,
        [(theta_first, truth), (theta_last, truth_end)], seed)
    return {
        "tracking_rms_first_s": per_joint(rms(e[first])),
        "tracking_rms_last_s": per_joint(rms(e[last])),
        "tracking_max_last_s": per_joint(np.max(np.abs(e[last]), axis=0)),
        "convergence_time": convergence_time(t, e, tol),
        "convergence_tolerance": tol,
        "sliding_convergence_time": convergence_time(t, result.s, SLIDING_TOL),
        "sliding_tolerance": SLIDING_TOL,
        "sliding_rms_last_s": per_joint(rms(result.s[last])),
        "peak_torque": per_joint(np.max(np.abs(result.tau), axis=0)),
        "rms_torque": per_joint(rms(result.tau)),
        "saturation_count": {name: int(v) for name, v in
                             zip(names, result.saturation_count, strict=True)},
        "saturation_total": int(result.saturation_count.sum()),
        "controller_steps": result.controller_steps,
        "parameter_error": {
            "metric": "RMS of Y (theta_hat - theta_true) over 50 random states, N m, "
                      "each against the plant at that time (with the payload once grasped)",
            "initial": initial_err,
            "final": final_err,
        },
    }


def write_outputs(
    out: Path, result: SimulationResult, robot: Robot, summary: dict[str, Any], plots: bool
) -> None:
    """control.npz, summary.json and the PNG plots, each written atomically."""
    arrays = result.arrays()
    arrays["joint_names"] = np.array(robot.joint_names)

    def write_npz(tmp: Path) -> None:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        tmp.write_bytes(buffer.getvalue())

    atomic_write(out / "control.npz", write_npz)
    if plots:
        from hubo_arm.plots.control import plot_run

        summary["plots"] = [str(p) for p in plot_run(arrays, robot.joint_names, out,
                                                     tau_max=robot.tau_max)]
    atomic_write_json(out / "summary.json", to_jsonable(summary))
