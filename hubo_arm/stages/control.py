"""Stage ``control``: Slotine-Li adaptive control of the simulated robot, started from
identified, zero or CAD parameters.

Plant: Pinocchio forward dynamics of the simulated robot that ``measure`` recorded (its
truth sidecar: hand, friction, rotor inertia, encoder noise) when the params file leads
to it, else the bare URDF (``plant="nominal"``); optionally a payload grasped mid-run,
extra friction and measurement noise. Gains come from the model's inertia at the sample
rate (``gains="rule"``) or from the robot profile (``"preset"``: the paper's on HUBO).
The controller compensates and adapts the friction and rotor-inertia columns of
params.json. Joint limits are checked at every step. Writes ``control.npz`` (t, q, q_d,
qd, qd_d, tau, theta_hat, s, joint_names), ``summary.json`` and PNG plots, all or none.
Units: s, rad, rad/s, N m, kg.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from control.gain_rule import (
    check_sampled_loop,
    gains_from_masses,
    largest_loop_gain,
    mass_matrices,
    mass_matrices_from_parameters,
    mass_sensitivities,
    resolve_masses,
)
from control.gains import cap_kd
from control.joint_terms import terms_from_names
from control.metrics import convergence_time, rms, torque_prediction_error
from control.simulation import (
    Friction,
    JointLimits,
    Payload,
    SimulationResult,
    simulate,
    with_point_mass,
)
from control.slotine_li import ADAPTATIONS, SlotineLiController
from control.trajectories import Trajectory, fit_sinusoid_to_limits, sample
from hubo_arm.errors import HuboArmError
from hubo_arm.layout import LAYOUT
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from identification.io.atomic import OutputSet
from identification.io.json_file import to_jsonable
from identification.io.provenance import check_outputs, inputs_record
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.parameters import N_LINK_PARAMETERS, standard_parameters

INITS = ("identified", "zero", "cad")
COORDINATES = ("standard", "base")
PLANTS = ("measured", "nominal")
GAIN_SOURCES = ("rule", "preset")
DEFAULT_DURATION = 20.0  # s
DEFAULT_RATE = 1000.0  # Hz, controller and integrator
CONVERGENCE_TOL = 0.1  # rad, on the norm of the tracking error
SLIDING_TOL = 1.0  # rad/s, on the norm of s
SPEED_MARGIN = 0.9  # the desired trajectory keeps within this fraction of the speed limits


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
    """What the controller starts from, in standard and (optionally) base coordinates,
    plus the joint terms (friction, rotor inertia) of the params file."""

    standard: np.ndarray  # 10 n values with Y @ standard = the model's torque
    base_indices: np.ndarray | None  # base columns among the 10 n standard columns
    base_values: np.ndarray | None  # the base parameters at base_indices
    source: str
    joint_terms: tuple[str, ...] = ()  # e.g. ("fv", "fc", "Ia"), params.json's order
    joint_values: np.ndarray | None = None  # n values per term, in that order


def load_params(path: str | os.PathLike, robot: Robot) -> ParamsFile:
    """Read ``params.json`` with the shared checked reader and check it fits ``robot``."""
    params = read_params(path)
    params.check_robot(robot)
    return params


def initial_parameters(
    robot: Robot, init: str, params_path: str | os.PathLike | None, joint_terms: bool = True
) -> InitialParameters:
    """The controller's starting estimate for ``init`` in identified / zero / cad. With
    ``joint_terms`` the params file's friction and armature columns come along (their
    identified values for ``identified``, zeros otherwise)."""
    n10 = N_LINK_PARAMETERS * robot.nv
    if init not in INITS:
        raise HuboArmError(f"unknown init '{init}' (choose from {', '.join(INITS)})")
    if init == "identified" and params_path is None:
        raise HuboArmError("init identified needs a params file (params.json "
                           "from 'hubo-arm identify'); or use init zero or cad")
    params = None if params_path is None else load_params(params_path, robot)
    terms: tuple[str, ...] = ()
    extras = None
    if params is not None and joint_terms:
        terms = tuple(terms_from_names(params.column_names, robot.nv))
        extras = np.array(params.standard_estimate[n10:], dtype=float)
        if init != "identified":
            extras = np.zeros_like(extras)
    base = None if params is None else params.base_indices[params.base_indices < n10]
    if init == "identified":
        return InitialParameters(params.standard_estimate[:n10], base,
                                 params.base_values[params.base_indices < n10],
                                 str(params_path), terms, extras)
    if init == "zero":
        zeros = None if base is None else np.zeros(len(base))
        return InitialParameters(np.zeros(n10), base, zeros, "zero", terms, extras)
    return InitialParameters(robot.parameters(), None, None, "cad (the URDF)", terms, extras)


# ----------------------------------------------------------------------------- plant


@dataclass(frozen=True)
class Plant:
    """The simulated robot the controller runs on."""

    model: pin.Model  # rigid bodies and rotor inertia (model.armature)
    parameters: np.ndarray  # its 10 n standard parameters
    friction: Friction | None
    noise_std: tuple[float, float]  # rad, rad/s on what the controller measures
    info: dict[str, Any]  # what summary.json says about it


def find_truth(
    params_path: str | os.PathLike | None, truth_path: str | os.PathLike | None
) -> tuple[Path, dict[str, Any]] | None:
    """The truth sidecar of the data the params file was identified from: ``truth_path``
    (a data file or its ``.truth.json``) if given, else the params file's recorded inputs,
    else the pipeline layout (``identify/params.json`` beside ``measure/excitation.csv``).
    HuboArmError when an explicit one is missing or stale."""
    from hubo_arm.stages.measure import load_truth
    from hubo_arm.stages.measure import truth_path as sidecar_of

    if truth_path is not None:
        given = Path(truth_path)
        data = given.with_name(given.name[:-len(".truth.json")]) if given.name.endswith(
            ".truth.json") else given
        truth = load_truth(data)
        if truth is None:
            raise HuboArmError(f"{given}: no truth sidecar of 'hubo-arm measure' for {data}, "
                               "or it belongs to another version of the data file")
        return sidecar_of(data), truth
    if params_path is None:
        return None
    params_file = Path(params_path)
    candidates: list[Path] = []
    try:
        doc = json.loads(params_file.read_text(encoding="utf-8"))
        for entry in doc.get("inputs") or []:
            if isinstance(entry, dict) and "path" in entry:
                path = Path(str(entry["path"]))
                candidates += [path] if path.is_absolute() else [path, params_file.parent / path]
    except (OSError, ValueError, AttributeError):
        pass
    parts = Path(LAYOUT["params"]).parts
    if params_file.parts[-len(parts):] == parts:  # a pipeline run folder
        root = params_file.parents[len(parts) - 1]
        candidates.append(root / LAYOUT["excitation_data"])
    for data in candidates:
        truth = load_truth(data) if data.is_file() else None
        if truth is not None:
            return sidecar_of(data), truth
    return None


# RK4 is stable on a decaying mode lambda for lambda dt < 2.78; the plant's viscous friction
# gives lambda = eig(M^-1 F_v), large on light joints behind a high gear ratio (HUBO's wrist:
# 4250 1/s with F_v = 1 N m s/rad). The integration step keeps lambda dt at most this.
STIFF_STEP = 1.0


def stiff_rate(model: pin.Model, viscous: np.ndarray, poses: np.ndarray, rate: float) -> float:
    """The smallest integer multiple of ``rate`` (Hz) at or above 1 kHz whose RK4 step keeps
    the plant's viscous friction modes stable with margin (``STIFF_STEP``) at ``poses``."""
    viscous = np.asarray(viscous, dtype=float)
    base = rate * max(1, math.ceil(DEFAULT_RATE / rate - 1e-9))
    if not np.any(viscous > 0):
        return base
    data = model.createData()
    fastest = 0.0
    for q in poses:
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba includes model.armature
        fastest = max(fastest, float(np.max(np.linalg.eigvals(
            np.linalg.solve(mass, np.diag(viscous))).real)))
    needed = fastest / STIFF_STEP
    return max(base, rate * math.ceil(needed / rate - 1e-9))


def make_plant(robot: Robot, plant: str, truth: tuple[Path, dict[str, Any]] | None) -> Plant:
    """The URDF (``nominal``, or ``measured`` without a truth) or the robot measure simulated."""
    if plant not in PLANTS:
        raise HuboArmError(f"unknown plant '{plant}' (measured or nominal)")
    if plant == "nominal" or truth is None:
        why = "asked for" if plant == "nominal" else "no truth sidecar of 'hubo-arm measure' found"
        return Plant(robot.model, robot.parameters(), None, (0.0, 0.0),
                     {"kind": "nominal", "description": f"the bare URDF ({why})"})
    path, doc = truth
    if list(doc.get("joint_names") or []) != robot.joint_names:
        raise HuboArmError(f"{path}: the measured robot's joints {doc.get('joint_names')} are "
                           f"not {robot.joint_names}")
    theta = np.asarray(doc.get("standard_parameters"), dtype=float)
    if theta.shape != (N_LINK_PARAMETERS * robot.nv,) or not np.all(np.isfinite(theta)):
        raise HuboArmError(f"{path}: 'standard_parameters' must hold "
                           f"{N_LINK_PARAMETERS * robot.nv} finite values")
    model = robot.model.copy()
    for j in range(1, model.njoints):
        k = N_LINK_PARAMETERS * (j - 1)
        model.inertias[j] = pin.Inertia.FromDynamicParameters(theta[k:k + N_LINK_PARAMETERS])
    fr = doc.get("friction") or {}
    zero = np.zeros(robot.nv)
    values = {key: np.asarray(fr.get(key, zero), dtype=float) for key in ("fv", "fc", "Ia")}
    if any(v.shape != (robot.nv,) or not np.all(np.isfinite(v)) or np.any(v < 0)
           for v in values.values()):
        raise HuboArmError(f"{path}: 'friction' must hold {robot.nv} values >= 0 per fv, fc, Ia")
    offset = np.asarray(fr.get("f0", zero), dtype=float)
    if offset.shape != (robot.nv,) or not np.all(np.isfinite(offset)):
        raise HuboArmError(f"{path}: 'friction.f0' must hold {robot.nv} finite values (N m)")
    armature = bool(doc.get("armature_enabled"))
    if armature:
        model.armature = values["Ia"]
    friction = (Friction(values["fv"], values["fc"], offset if np.any(offset) else None)
                if doc.get("friction_enabled") else None)
    noise = (float(doc.get("position_noise") or 0.0), 0.0)
    hand = float(doc.get("hand_mass") or 0.0)
    parts = [f"hand {hand:g} kg" if hand else "no hand",
             "friction" if friction is not None else "no friction",
             "rotor inertia" if armature else "no rotor inertia",
             f"encoder noise {noise[0]:g} rad"]
    return Plant(model, theta, friction, noise, {
        "kind": "measured", "truth": str(path), "hand_mass": hand,
        "friction": friction is not None, "armature": armature, "position_noise": noise[0],
        "description": f"the robot 'hubo-arm measure' simulated ({path}): " + ", ".join(parts),
    })


# ----------------------------------------------------------------------------- trajectory


def default_trajectory(robot: Robot) -> tuple[Trajectory, dict[str, Any]]:
    """The profile's desired trajectory (HUBO: the paper's eq. 62) fitted into the position,
    velocity (90 %) and torque limits (torque of the URDF model within 80 %); others:
    a sinusoid inside their limits, fitted the same way."""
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
    try:
        fit = fit_sinusoid_to_limits(offset, amplitude, omega, robot.q_lower, robot.q_upper,
                                     SPEED_MARGIN * robot.v_max, model=robot.model,
                                     tau_max=robot.tau_max)
    except ValueError as exc:
        raise HuboArmError(f"desired trajectory of {robot.name}: {exc}") from exc
    info = {
        "kind": label,
        "offset": fit.trajectory.offset,
        "amplitude": fit.trajectory.amplitude,
        "omega": omega,
        "clipped_to_limits": fit.report(robot.joint_names),
        "torque_peak_of_limit": fit.torque_peak,
    }
    return fit.trajectory, info


def file_trajectory(path: str | os.PathLike, robot: Robot) -> tuple[Trajectory, dict[str, Any]]:
    """A ``traj.json`` Fourier trajectory, checked against the robot's joints."""
    from identification.trajectories.fourier import load_trajectory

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
    """At rest on the desired trajectory, on every robot. The paper starts HUBO at q = 0
    ("zero"), where the initial error of its eq. 62 (up to 90 degrees) drives the wrists
    past their speed limits and the elbow past its range within 0.1 s: a choice, not the
    default."""
    return "desired"


@dataclass(frozen=True)
class Gains:
    """Controller gains and where they come from."""

    kd_requested: np.ndarray  # N m s/rad, before any cap
    kd: np.ndarray  # used
    lam: np.ndarray  # 1/s
    gamma: float | np.ndarray
    source: str
    stability_before_cap: float  # max eig(M^-1 K_D) * control period of kd_requested
    loop_gain: float  # max eig(M^-1 K_D) * control period of kd (the model's M)

    @property
    def capped(self) -> bool:
        """True when the cap lowered K_D."""
        return bool(not np.allclose(self.kd, self.kd_requested))


def gain_masses(robot: Robot, params: ParamsFile | None,
                poses: np.ndarray) -> tuple[np.ndarray, str]:
    """The inertia matrices M(q) at ``poses`` that the gain rule uses, and their source:
    the identified model's (predicted by the params file's parameters and rotor inertia,
    through the regressor: right for a base estimate too, whose standard projection has
    no physical inertias) when there is one, else the URDF's."""
    if params is None:
        return mass_matrices(robot.model, poses), "the URDF"
    n = robot.nv
    theta = params.standard_estimate[:N_LINK_PARAMETERS * n]
    armature = np.array(robot.model.armature, dtype=float)
    if "Ia_1" in params.column_names:
        k = params.column_names.index("Ia_1")
        armature = np.array(params.standard_estimate[k:k + n], dtype=float)
    masses = mass_matrices_from_parameters(robot.model, theta, armature, poses)
    if params.base_std is None:
        return masses, "the identified model"
    # the directions the data do not determine (3 sigma): the URDF's (control/gain_rule.py)
    units, std = [], []
    for k, index in enumerate(params.base_indices):
        name, unit_theta, unit_armature = params.column_names[index], np.zeros(theta.size), \
            np.zeros(n)
        if index < theta.size:
            unit_theta[index] = 1.0
        elif name.startswith("Ia_"):
            unit_armature[int(name[3:]) - 1] = 1.0
        else:
            continue
        units.append((unit_theta, unit_armature))
        std.append(params.base_std[k])
    resolved = resolve_masses(masses, mass_sensitivities(robot.model, units, poses),
                              np.array(std), mass_matrices(robot.model, poses))
    return resolved.masses, ("the identified model" if not resolved.replaced else
                             f"the identified model, the URDF's in {resolved.replaced} of "
                             f"{resolved.directions} directions its data do not determine")


def choose_gains(
    robot: Robot, params: ParamsFile | None, poses: np.ndarray, control_dt: float,
    settings: ControlSettings, say: Callable[[str], None],
    initial_error: np.ndarray | None = None,
) -> Gains:
    """``rule``: K_D (unless given) and Lambda (unless given) from the model's inertia at the
    sample rate (control/gain_rule.py), Lambda also at most half the speed limit over the
    ``initial_error`` (rad) so the first transient stays within the speed limits;
    ``preset``: the profile's (the paper's on HUBO), K_D capped for the sampled loop unless
    ``cap_gains`` is False. P: given or the profile's."""
    n = robot.nv
    preset = robot.profile.control_gains(robot.joint_names)
    gamma = preset.gamma if settings.gamma is None else settings.gamma
    lam_given = None if settings.lam is None else np.asarray(settings.lam, float) * np.ones(n)
    if settings.gains == "preset":
        kd_req = np.asarray(preset.kd if settings.kd is None else settings.kd,
                            dtype=float) * np.ones(n)
        lam = np.asarray(preset.lam, dtype=float) * np.ones(n) if lam_given is None \
            else lam_given
        kd_capped, before = cap_kd(robot.model, kd_req, poses, control_dt)
        kd = kd_capped if settings.cap_gains else kd_req
        loop = _checked_loop(mass_matrices(robot.model, poses), kd, control_dt, robot)
        return Gains(kd_req, kd, lam, gamma, f"preset: {preset.source}", before, loop)
    masses, label = gain_masses(robot, params, poses)
    try:
        choice = gains_from_masses(masses, control_dt, lam=lam_given)
    except ValueError as exc:
        if label == "the URDF":
            raise HuboArmError(f"gain rule: {exc}") from exc
        say(f"gain rule: {exc} for the identified model; using the URDF's inertia")
        masses, label = mass_matrices(robot.model, poses), "the URDF"
        choice = gains_from_masses(masses, control_dt, lam=lam_given)
    kd = choice.kd if settings.kd is None else np.asarray(settings.kd, float) * np.ones(n)
    lam = choice.lam
    if lam_given is None and initial_error is not None:
        with np.errstate(divide="ignore"):
            lam = np.minimum(lam, 0.5 * robot.v_max / np.abs(initial_error))
    loop = (_checked_loop(masses, kd, control_dt, robot) if settings.kd is not None
            else largest_loop_gain(masses, kd, control_dt))
    source = (f"rule: K_D = 0.5 min M_jj / T, coupled eig(M^-1 K_D) T <= 0.5, "
              f"Lambda = slowest velocity mode / 2 (inertia of {label})")
    return Gains(kd, kd, lam, gamma, source, loop, loop)


def _checked_loop(masses: np.ndarray, kd: np.ndarray, control_dt: float, robot: Robot) -> float:
    """The loop gain of gains the user chose; a one-line error when they are unstable."""
    try:
        return check_sampled_loop(masses, kd, control_dt, robot.joint_names)
    except ValueError as exc:
        raise HuboArmError(f"gains: {exc}") from exc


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

    ``init``: identified (needs a params file), zero, or cad (the URDF's parameters).
    ``duration`` s; ``payload``: (kg, s) point mass at the tool frame from that time
    (before the end of the run). ``rate``: controller rate (Hz); ``sim_rate``: RK4 rate
    (default: the smallest multiple of ``rate`` that is >= 1 kHz). ``coordinates``: adapt
    the 10 n standard or the base parameters. ``gains``: "rule" (K_D and Lambda from the
    model's inertia at the sample rate, docs/design/control.md) or "preset" (the robot
    profile's: the paper's on HUBO, otherwise K_D = 10, Lambda = 5; K_D capped for the
    sampled loop unless ``cap_gains`` is False); ``kd`` (N m s/rad), ``lam`` (1/s) and
    ``gamma`` (P) override them. ``adaptation``: "composite" (tracking and torque
    prediction error, least-squares gain; the default, chosen from the benchmark) or
    "gradient" (the paper's law). ``plant``: "measured" (the robot 'hubo-arm measure'
    simulated, when its truth sidecar is found) or "nominal" (the bare URDF).
    ``joint_terms``: compensate and adapt the params file's friction and rotor-inertia
    columns. ``start``: "zero" (the paper's, default with the profile's own trajectory)
    or "desired". ``noise_std``: (rad, rad/s) measurement noise (default: the measured
    robot's encoder noise, else none); ``friction``: (viscous N m s/rad, Coulomb N m) of
    the plant, replacing the measured robot's; ``dead_zone``: no tracking-error
    adaptation while |s| is below it (rad/s); ``stop_at_limit``: end the run at the first
    joint position or speed limit violation; ``convergence_tol`` rad.
    """

    init: str = "identified"
    duration: float = DEFAULT_DURATION
    payload: tuple[float, float] | None = None
    seed: int = 0
    adapt: bool = True
    rate: float = DEFAULT_RATE
    sim_rate: float | None = None
    coordinates: str = "standard"
    gains: str = "rule"
    kd: np.ndarray | None = None
    lam: np.ndarray | None = None
    gamma: float | np.ndarray | None = None
    cap_gains: bool = True
    adaptation: str = "composite"
    plant: str = "measured"
    joint_terms: bool = True
    start: str | None = None
    noise_std: tuple[float, float] | None = None
    friction: tuple[float, float] | None = None
    dead_zone: float = 0.0
    stop_at_limit: bool = False
    convergence_tol: float = CONVERGENCE_TOL
    plots: bool = True


def check_choices(s: ControlSettings) -> None:
    """One-line HuboArmError for an unknown gains, adaptation or plant choice."""
    if s.gains not in GAIN_SOURCES:
        raise HuboArmError(f"unknown gains '{s.gains}' (rule or preset)")
    if s.adaptation not in ADAPTATIONS:
        raise HuboArmError(f"unknown adaptation '{s.adaptation}' (gradient or composite)")
    if s.plant not in PLANTS:
        raise HuboArmError(f"unknown plant '{s.plant}' (measured or nominal)")
    if not (math.isfinite(s.dead_zone) and s.dead_zone >= 0):
        raise HuboArmError(f"dead zone must be >= 0 rad/s, got {s.dead_zone}")


def run_control(
    robot: Robot | str,
    params_path: str | os.PathLike | None = None,
    settings: ControlSettings | None = None,
    *,
    trajectory_path: str | os.PathLike | None = None,
    truth_path: str | os.PathLike | None = None,
    out_dir: str | os.PathLike = "control_out",
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Simulate the adaptive controller on the robot and write npz, summary.json and plots.

    ``params_path``: the identified ``params.json``; ``trajectory_path``: a desired
    trajectory file (default: the profile's, or a sinusoid inside the limits);
    ``truth_path``: the data file of 'hubo-arm measure' (or its ``.truth.json``) whose
    simulated robot is the plant (default: found from the params file);
    ``settings`` (default ``ControlSettings()``) with ``changes`` to its fields applied.
    summary.json holds no timings (the same seed writes the same bytes); the returned
    summary does.
    """
    s = with_changes(ControlSettings, settings, changes)
    init, duration, payload, seed, adapt = s.init, s.duration, s.payload, s.seed, s.adapt
    rate, sim_rate, coordinates, start = s.rate, s.sim_rate, s.coordinates, s.start
    friction, dead_zone = s.friction, s.dead_zone
    convergence_tol, plots = s.convergence_tol, s.plots
    report = progress or (lambda _msg: None)

    def say(message: str) -> None:
        report(f"control: {message}")

    started = time.perf_counter()
    robot = resolve_robot(robot)
    out = Path(out_dir)
    npz_path, summary_path = out / "control.npz", out / "summary.json"
    inputs = [params_path, trajectory_path, truth_path]
    try:
        check_outputs({npz_path: (".npz",), summary_path: (".json",)}, inputs)
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    check_choices(s)
    sim_rate = check_run_settings(robot, duration, rate, sim_rate, s.noise_std or (0.0, 0.0),
                                  friction, convergence_tol, coordinates, payload)
    dt, control_dt = 1.0 / sim_rate, 1.0 / rate
    start = start or default_start(robot, trajectory_path)
    if start not in ("zero", "desired"):
        raise HuboArmError(f"unknown start '{start}' (zero or desired)")

    params = initial_parameters(robot, init, params_path, s.joint_terms)
    params_file = None if params_path is None else load_params(params_path, robot)
    truth = find_truth(params_path, truth_path) if s.plant == "measured" else None
    plant = make_plant(robot, s.plant, truth)
    noise_std = plant.noise_std if s.noise_std is None else tuple(s.noise_std)
    if s.plant == "measured" and truth is None:
        say("no truth sidecar of 'hubo-arm measure' found for the params file: the plant is "
            "the bare URDF (give the data file's truth to simulate the measured robot)")
    theta0, base_indices = params.standard, None
    if coordinates == "base":
        if init == "cad" or params.base_indices is None:
            base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper,
                                           seed=seed)
            base_indices, theta0 = base.base_indices, base.project(params.standard)
        else:
            base_indices, theta0 = params.base_indices, params.base_values
    if params.joint_terms:
        theta0 = np.concatenate([theta0, params.joint_values])

    if trajectory_path is not None:
        trajectory, traj_info = file_trajectory(trajectory_path, robot)
    else:
        trajectory, traj_info = default_trajectory(robot)
    q0 = np.clip(np.zeros(robot.nv), robot.q_lower, robot.q_upper) if start == "zero" else None
    poses = sample(trajectory, np.linspace(0.0, duration, 40), robot.nv)[0]
    if q0 is not None:
        poses = np.vstack([q0, poses])
    e0 = None if q0 is None else q0 - sample(trajectory, np.array([0.0]), robot.nv)[0][0]
    gains = choose_gains(robot, params_file, poses, control_dt, s, say, e0)
    if gains.capped:
        say(f"K_D capped for a stable {rate:g} Hz loop (eig(M^-1 K_D) dt was "
            f"{gains.stability_before_cap:.2g}): {np.round(gains.kd, 4).tolist()}")
    try:
        controller = SlotineLiController(
            robot.model, gains.kd, gains.lam, gains.gamma, theta0, base_indices=base_indices,
            tau_max=robot.tau_max, adapt=adapt, dead_zone=dead_zone,
            joint_terms=params.joint_terms, adaptation=s.adaptation,
        )
    except ValueError as exc:
        raise HuboArmError(f"controller: {exc}") from exc
    payload_obj = make_payload(robot, payload)
    friction_obj = plant.friction
    if friction is not None:
        friction_obj = Friction(np.full(robot.nv, float(friction[0])),
                                np.full(robot.nv, float(friction[1])))
    if s.sim_rate is None and friction_obj is not None:
        stiff = stiff_rate(plant.model, friction_obj.viscous, poses, rate)
        if stiff > sim_rate:
            say(f"RK4 at {stiff:g} Hz instead of {sim_rate:g} Hz: the plant's viscous friction "
                "is stiff on its lightest joints")
            sim_rate = check_run_settings(robot, duration, rate, stiff, s.noise_std or (0.0, 0.0),
                                          friction, convergence_tol, coordinates, payload)
            dt = 1.0 / sim_rate
    limits = JointLimits(robot.q_lower, robot.q_upper, robot.v_max)
    say(f"simulating {duration:g} s of {robot.name} at {rate:g} Hz on {plant.info['kind']} "
        f"plant, init={init}, adaptation={s.adaptation if adapt else 'off'}, "
        f"gains={s.gains}, start={start}")
    sim_started = time.perf_counter()
    result = simulate(
        plant.model, controller, trajectory, duration, dt=dt, control_dt=control_dt, q0=q0,
        friction=friction_obj, payload=payload_obj, noise_std=noise_std,
        rng=np.random.default_rng(seed), qd_limit=10.0 * robot.v_max,
        joint_names=robot.joint_names, progress=say, limits=limits,
        stop_at_limit=s.stop_at_limit,
    )
    sim_seconds = time.perf_counter() - sim_started
    if result.limits.stopped:
        say(f"stopped at the first limit violation: {result.limits.message(robot.joint_names)}")
    elif result.limits.total:
        say(f"joint limits violated in {result.limits.total} joint-steps; first: "
            f"{result.limits.message(robot.joint_names)}")

    summary = summarize(robot, result, controller, convergence_tol, seed, payload_obj,
                        plant.model)
    summary["settings"] = {
        "robot": robot.name, "joint_names": robot.joint_names, "init": init,
        "initial_parameters": params.source, "adapt": adapt, "adaptation": s.adaptation,
        "coordinates": coordinates, "n_adapted": controller.n_theta,
        "joint_terms": list(params.joint_terms), "duration": duration, "control_rate": rate,
        "integration_rate": sim_rate, "integrator": "RK4, zero-order hold on the torque",
        "gains": s.gains, "gains_source": gains.source, "kd_requested": gains.kd_requested,
        "kd": gains.kd, "lambda": gains.lam, "gamma": gains.gamma, "kd_capped": gains.capped,
        "kd_stability_before_cap": gains.stability_before_cap,
        "loop_gain": gains.loop_gain, "start": start,
        "q0": result.q[0], "trajectory": traj_info, "payload": None if payload_obj is None else {
            "mass": payload_obj.mass, "time": payload_obj.time, "frame": robot.tool_frame,
            "position_in_joint_frame": payload_obj.position},
        "plant": plant.info, "friction": friction, "noise_std": list(noise_std),
        "dead_zone": dead_zone, "stop_at_limit": s.stop_at_limit, "seed": seed,
        "params_path": None if params_path is None else str(params_path),
    }
    summary["inputs"] = inputs_record(
        [params_path, trajectory_path, None if truth is None else truth[0]])
    summary["files"] = {"npz": str(npz_path), "summary": str(summary_path)}
    write_outputs(out, result, robot, summary, plots)
    say(f"wrote {npz_path}, {summary_path}"
        + (f" and {len(summary.get('plots', []))} plots" if plots else ""))
    summary["timing"] = {"simulation_s": sim_seconds,
                         "real_time_factor": duration / max(sim_seconds, 1e-12),
                         "total_s": time.perf_counter() - started}
    return to_jsonable(summary)


def summarize(
    robot: Robot, result: SimulationResult, controller: SlotineLiController, tol: float,
    seed: int, payload: Payload | None = None, plant_model: pin.Model | None = None,
) -> dict[str, Any]:
    """The numbers of summary.json from one run (model errors against ``plant_model``,
    default the URDF, with the payload once grasped)."""
    names = robot.joint_names
    t = result.t
    e = result.q - result.q_d
    first = t <= t[0] + 1.0
    last = t >= t[-1] - 1.0
    per_joint = lambda values: {name: float(v) for name, v in zip(names, values, strict=True)}  # noqa: E731
    theta_first = controller.standard_estimate(result.theta_hat[0])
    theta_last = controller.standard_estimate(result.theta_hat[-1])
    base_model = robot.model if plant_model is None else plant_model
    plant_truth = standard_parameters(base_model)
    truth_end = plant_truth if payload is None else standard_parameters(
        with_point_mass(base_model, payload))
    # The plant at the start holds the payload too when it is grasped at t = 0.
    truth = truth_end if payload is not None and payload.time <= t[0] else plant_truth
    initial_err, final_err = torque_prediction_error(
        robot.model, robot.q_lower, robot.q_upper,
        [(theta_first, truth), (theta_last, truth_end)], seed)
    lim = result.limits
    out = {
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
    if lim is not None:
        out["limit_violations"] = {
            "position": {n: int(v) for n, v in zip(names, lim.position_count, strict=True)},
            "velocity": {n: int(v) for n, v in zip(names, lim.velocity_count, strict=True)},
            "total": lim.total,
            "first_time": lim.first_time,
            "first_joint": None if lim.first_joint is None else names[lim.first_joint],
            "first_kind": lim.first_kind,
            "first_value": lim.first_value,
            "first_limit": lim.first_limit,
            "message": lim.message(names),
            "stopped": lim.stopped,
            "unit": "integration steps (states) outside the position range or speed limit",
        }
    if controller.joint_terms:
        out["joint_terms"] = {
            "initial": {k: v.tolist() for k, v in
                        controller.joint_estimate(result.theta_hat[0]).items()},
            "final": {k: v.tolist() for k, v in
                      controller.joint_estimate(result.theta_hat[-1]).items()},
        }
    return out


def write_outputs(
    out: Path, result: SimulationResult, robot: Robot, summary: dict[str, Any], plots: bool
) -> None:
    """control.npz, summary.json and the PNG plots, all or none."""
    arrays = result.arrays()
    arrays["joint_names"] = np.array(robot.joint_names)
    arrays["joint_terms"] = np.array(summary["settings"]["joint_terms"], dtype=str)

    def write_npz(tmp: Path) -> None:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        tmp.write_bytes(buffer.getvalue())

    with OutputSet() as files:
        files.write(out / "control.npz", write_npz)
        if plots:
            from hubo_arm.plots.control import run_plots

            written = []
            for name, draw in run_plots(arrays, robot.joint_names, tau_max=robot.tau_max,
                                        q_limits=(robot.q_lower, robot.q_upper)).items():
                written.append(files.write(out / name, draw))
            summary["plots"] = [str(p) for p in written]
        files.json(out / "summary.json", to_jsonable(summary))
