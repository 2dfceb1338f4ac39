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
import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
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
from hubo_arm.input_checks import warn_always
from hubo_arm.layout import LAYOUT
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.results.control import (
    ControlResult,
    ControlRunSettings,
    LimitViolations,
    ParameterError,
)
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import check_choice, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.params_robot import params_robot
from identification.errors import InputError
from identification.io.atomic import OutputSet
from identification.io.json_file import read_json
from identification.io.provenance import check_outputs, inputs_record
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.parameters import (
    N_LINK_PARAMETERS,
    set_standard_parameters,
    standard_parameters,
)
from identification.urdf.export import split_parameters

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


def load_params(path: str | os.PathLike, robot: Robot,
                warn: Callable[[str], None] = lambda _m: None) -> ParamsFile:
    """Read ``params.json`` with the shared checked reader and check it fits ``robot`` as
    validate and export do (``stages.params_robot``: another URDF than the identified one
    is ``warn``-ed, and refused naming both when the base parameters no longer fit)."""
    params = read_params(path)
    params_robot(params, robot, warn, "control")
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
        doc = read_json(params_file, "parameters file")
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


def check_simulable(model: pin.Model, mass: np.ndarray, q: np.ndarray) -> None:
    """Raise ``HuboArmError`` unless the joint-space inertia ``mass`` (at ``q``, rad) is
    finite and positive definite: forward dynamics needs its inverse. Names the joint
    with the least inertia of its own (none: no link mass after it, no rotor inertia)."""
    finite = bool(np.all(np.isfinite(mass)))
    if finite:
        scale = max(float(np.max(np.abs(np.diag(mass)))), 1e-300)
        if float(np.linalg.eigvalsh(mass)[0]) > 1e-12 * scale:
            return
    diagonal = np.where(np.isfinite(np.diag(mass)), np.diag(mass), -np.inf)
    joint = model.names[int(np.argmin(diagonal)) + 1]
    raise HuboArmError(
        f"cannot simulate the robot: its joint-space inertia is "
        f"{'singular' if finite else 'not finite'} at q = "
        f"{np.array2string(np.asarray(q), precision=3, separator=', ')} rad; joint "
        f"'{joint}' has no inertia of its own (the URDF gives the links it moves no mass "
        "and it no rotor inertia): give the URDF's inertials", joint=joint)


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
        check_simulable(model, mass, q)
        fastest = max(fastest, float(np.max(np.linalg.eigvals(
            np.linalg.solve(mass, np.diag(viscous))).real)))
    needed = fastest / STIFF_STEP
    return max(base, rate * math.ceil(needed / rate - 1e-9))


def identified_joint_plant(robot: Robot, params: ParamsFile, poses: np.ndarray) -> Plant | None:
    """The URDF's rigid bodies with the params file's identified friction (viscous,
    Coulomb, offset; negative values set to zero, a plant cannot have them) and, per
    joint, the URDF's rotor inertia (``<dynamics armature>``, if any) plus what the
    identified model's joint-space inertia has beyond the URDF's at ``poses`` (mean of
    the diagonal difference, at least zero: what a rotor inertia can represent, for a
    base estimate too, whose own ``Ia`` columns may hold only part of a combination).
    None when the file has no such columns."""
    names, n = params.column_names, robot.nv
    if len(names) == N_LINK_PARAMETERS * n:
        return None
    terms = split_parameters(params.standard_estimate, names, n)
    clipped = [f"{key}_{j + 1}" for key, v in (("fv", terms.viscous), ("fc", terms.coulomb))
               for j in np.flatnonzero(v < 0)]
    fv, fc, f0 = np.maximum(terms.viscous, 0.0), np.maximum(terms.coulomb, 0.0), terms.offsets
    ia = np.zeros(n)
    if "Ia_1" in names:
        model_mass = gain_masses(robot, params, poses)[0]
        urdf_mass = mass_matrices(robot.model, poses)
        ia = np.maximum(np.mean(np.diagonal(model_mass - urdf_mass, axis1=1, axis2=2),
                                axis=0), 0.0)
    model = robot.model.copy()
    ia = np.asarray(robot.model.armature, dtype=float) + ia  # the URDF's own, if any, too
    model.armature = ia
    offset = f0 if np.any(f0) else None
    friction = Friction(fv, fc, offset) if np.any(fv) or np.any(fc) or offset is not None \
        else None
    parts = [part for part, v in (("friction", friction is not None),
                                  ("rotor inertia", np.any(ia))) if v]
    description = (f"the URDF with the identified {' and '.join(parts) or 'joint terms'} of "
                   f"{params.path} (no truth sidecar of 'hubo-arm measure' found)"
                   + (f"; negative {', '.join(clipped)} set to 0" if clipped else ""))
    return Plant(model, robot.parameters(), friction, (0.0, 0.0), {
        "kind": "urdf with identified joint terms", "params": str(params.path),
        "friction": friction is not None, "armature": bool(np.any(ia)),
        "rotor_inertia": [float(v) for v in ia], "clipped": clipped,
        "description": description})


def make_plant(robot: Robot, plant: str, truth: tuple[Path, dict[str, Any]] | None,
               params: ParamsFile | None = None, poses: np.ndarray | None = None) -> Plant:
    """The URDF (``nominal``), the robot measure simulated (``measured``), or without its
    truth the URDF with the params file's identified joint terms (else the bare URDF)."""
    if plant not in PLANTS:
        raise HuboArmError(f"unknown plant '{plant}' (measured or nominal)")
    if plant == "measured" and truth is None and params is not None and poses is not None:
        identified = identified_joint_plant(robot, params, poses)
        if identified is not None:
            return identified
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
    model = set_standard_parameters(robot.model, theta)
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
    """A trajectory file of either kind (``excite``'s Fourier trajectory, repeated past its
    period; ``point-to-point``'s moves, at rest at their last pose after the period),
    checked against the robot's joints."""
    from identification.trajectories.trajectory_file import load_any_trajectory

    traj, data = load_any_trajectory(path)
    names = data.get("joint_names")
    if traj.n_joints != robot.nv or (names is not None and list(names) != robot.joint_names):
        raise HuboArmError(f"{path}: trajectory joints {names} do not match the robot's "
                           f"{robot.joint_names}")
    kind = str(data.get("kind", "fourier"))
    info: dict[str, Any] = {"kind": "file", "path": str(path), "trajectory_kind": kind,
                            "period": float(traj.period), "clipped_to_limits": []}
    if kind == "fourier":
        info.update(omega_f=traj.omega_f, harmonics=traj.harmonics)
    return traj.evaluate, info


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
        masses = mass_matrices(robot.model, poses)
        loop = (_checked_loop(masses, kd, control_dt, robot) if settings.cap_gains
                else _uncapped_loop(masses, kd, control_dt, robot))
        return Gains(kd_req, kd, lam, gamma, f"preset: {preset.source}", before, loop)
    masses, label = gain_masses(robot, params, poses)
    try:
        choice = gains_from_masses(masses, control_dt, lam=lam_given)
    except ValueError as exc:  # not positive definite: the URDF's inertia instead
        if label == "the URDF":
            raise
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


def run_gains(robot: Robot, s: ControlSettings, start: StartingPoint, motion: DesiredMotion,
              plant: Plant, say: Callable[[str], None]) -> Gains:
    """``choose_gains`` for the run (a line when K_D was capped), checked on the plant."""
    gains = choose_gains(robot, start.params_file, motion.poses, 1.0 / s.rate, s, say,
                         motion.initial_error)
    if gains.capped:
        say(f"K_D capped for a stable {s.rate:g} Hz loop (eig(M^-1 K_D) dt was "
            f"{gains.stability_before_cap:.2g}): {np.round(gains.kd, 4).tolist()}")
    check_plant_loop(robot, plant, gains, motion.poses, 1.0 / s.rate,
                     as_given=s.gains == "preset" and not s.cap_gains)
    return gains


def check_plant_loop(robot: Robot, plant: Plant, gains: Gains, poses: np.ndarray,
                     control_dt: float, as_given: bool = False) -> None:
    """Before simulating: when K_D, chosen for the controller's model, makes the sampled
    velocity loop unstable on the plant's own inertia, a one-line error for a plant the
    settings chose (the bare URDF under a model with rotor inertia: a setting that cannot
    work), a warning for the robot ``measure`` simulated (the experiment: a model that
    overestimates that inertia chatters at the torque limits, and the run shows it) and
    for gains the user asked to use ``as_given`` (``--no-gain-cap``)."""
    try:
        check_sampled_loop(mass_matrices(plant.model, poses), gains.kd, control_dt,
                           robot.joint_names)
    except ValueError as exc:
        if as_given:
            if gains.loop_gain >= 2.0:
                return  # unstable on the controller's model too: warned when chosen
            warn_always(f"--no-gain-cap on the plant, {plant.info['description']}: "
                        f"{str(exc).split('; lower K_D')[0]}; the run may diverge")
            return
        if plant.info.get("kind") == "measured":
            warn_always(f"the gains ({gains.source.split(':')[0]}, from the controller's "
                        f"model) on the measured robot: {str(exc).split('; lower K_D')[0]}; "
                        "expect chattering at the torque limits (the model overestimates that "
                        "inertia)")
            return
        raise HuboArmError(
            f"the gains ({gains.source.split(':')[0]}, from the controller's model) on the "
            f"plant, {plant.info['description']}: {str(exc).split('; lower K_D')[0]}; "
            "simulate a plant with the model's rotor inertia (--plant measured), leave the "
            "identified joint terms out (--no-joint-terms), or give a lower --kd") from exc


def _checked_loop(masses: np.ndarray, kd: np.ndarray, control_dt: float, robot: Robot) -> float:
    """The loop gain of gains the user chose; a one-line error when they are unstable."""
    try:
        return check_sampled_loop(masses, kd, control_dt, robot.joint_names)
    except ValueError as exc:
        raise HuboArmError(f"gains: {exc}") from exc


def _uncapped_loop(masses: np.ndarray, kd: np.ndarray, control_dt: float,
                   robot: Robot) -> float:
    """The loop gain of the preset K_D used as given (``--no-gain-cap``): a warning, not an
    error, when the sampled loop is unstable with it (the user asked for it; a run that
    then diverges ends in the simulation's one-line divergence error)."""
    try:
        return check_sampled_loop(masses, kd, control_dt, robot.joint_names)
    except ValueError as exc:
        warn_always(f"--no-gain-cap: the preset K_D is used as given, although "
                    f"{str(exc).split('; lower K_D')[0]} on the controller's model; the run "
                    "may diverge")
        return largest_loop_gain(masses, kd, control_dt)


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
    columns. ``start``: "desired" (at rest on the desired trajectory, the default) or
    "zero" (the paper's q = 0). ``noise_std``: (rad, rad/s) measurement noise (default: the measured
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
    start: str | None = "desired"  # None: default_start
    noise_std: tuple[float, float] | None = None
    friction: tuple[float, float] | None = None
    dead_zone: float = 0.0
    stop_at_limit: bool = False
    convergence_tol: float = CONVERGENCE_TOL
    plots: bool = True

    def __post_init__(self) -> None:
        check_choices(self)


def check_choices(s: ControlSettings) -> None:
    """One-line InputError for an unknown init, gains, adaptation, plant, start or
    coordinates choice, or a negative dead zone."""
    for name, value, choices in (("init", s.init, INITS), ("gains", s.gains, GAIN_SOURCES),
                                 ("adaptation", s.adaptation, ADAPTATIONS),
                                 ("plant", s.plant, PLANTS),
                                 ("coordinates", s.coordinates, COORDINATES)):
        check_choice(name, value, choices)
    if s.start is not None:
        check_choice("start", s.start, ("zero", "desired"))
    if not (math.isfinite(s.dead_zone) and s.dead_zone >= 0):
        raise InputError(f"dead zone must be >= 0 rad/s, got {s.dead_zone}", value=s.dead_zone)


# ----------------------------------------------------------------------------- the steps


def _messages(progress: Callable[[str], None] | None) -> Callable[[str], None]:
    report = progress or (lambda _msg: None)
    return lambda message: report(f"control: {message}")


@dataclass
class StartingPoint:
    """The controller's initial estimate: the parameters it starts from, the params file
    (None: none), the adapted vector ``theta0`` and its base columns (None: standard)."""

    params: InitialParameters
    params_file: ParamsFile | None
    theta0: np.ndarray
    base_indices: np.ndarray | None


def starting_point(robot: Robot, s: ControlSettings,
                   params_path: str | os.PathLike | None) -> StartingPoint:
    """The initial parameters of ``s.init`` in the adapted coordinates, with the params
    file's joint terms appended."""
    params = initial_parameters(robot, s.init, params_path, s.joint_terms)
    params_file = (None if params_path is None
                   else load_params(params_path, robot, warn_always))  # warned once, here
    theta0, base_indices = params.standard, None
    if s.coordinates == "base":
        if s.init == "cad" or params.base_indices is None:
            base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper,
                                           seed=s.seed)
            base_indices, theta0 = base.base_indices, base.project(params.standard)
        else:
            base_indices, theta0 = params.base_indices, params.base_values
    if params.joint_terms:
        theta0 = np.concatenate([theta0, params.joint_values])
    return StartingPoint(params, params_file, theta0, base_indices)


def carry_payload(plant: Plant, robot: Robot, payload_path: str | os.PathLike) -> Plant:
    """The plant carrying the payload of ``payload_path`` (payload.json of 'hubo-arm
    payload') fixed to its frame from the start: the loaded robot, which the controller,
    started from the unloaded parameters, has to adapt to."""
    from hubo_arm.results.payload import PayloadResult
    from identification.payload.inertia import PayloadInertia, attach_payload

    payload = PayloadResult.read(payload_path)
    payload.check_usable(payload_path, robot.joint_names, robot.name,
                         "nothing for the plant to carry (control without --payload)")
    mass, com, inertia = payload.inertia_values()
    body = PayloadInertia(float(mass), np.asarray(com, dtype=float),
                          np.asarray(inertia, dtype=float))
    try:
        model = attach_payload(plant.model, payload.frame, body)
    except ValueError as exc:
        raise HuboArmError(f"{payload_path}: {exc}", file=str(payload_path),
                           value=payload.frame) from exc
    record = {"file": str(payload_path), "frame": payload.frame, "joint": payload.joint,
              "mass": payload.mass, "com": list(payload.com), "point_mass": payload.point_mass}
    info = {**plant.info, "payload": record,
            "description": f"{plant.info['description']}, carrying the payload of "
                           f"{payload_path} ({payload.mass:.4g} kg at {payload.frame}) from "
                           "the start"}
    return replace(plant, model=model, parameters=standard_parameters(model), info=info)


def choose_plant(robot: Robot, s: ControlSettings, params_path: str | os.PathLike | None,
                 truth_path: str | os.PathLike | None, say: Callable[[str], None],
                 payload_path: str | os.PathLike | None = None,
                 poses: np.ndarray | None = None, params: ParamsFile | None = None,
                 ) -> tuple[Plant, tuple[Path, dict[str, Any]] | None]:
    """The plant of ``s.plant`` (the measured robot when its truth sidecar is found; else
    from ``params``, the file at ``params_path`` read, and ``poses``), carrying the payload
    of ``payload_path`` when given, and the sidecar used (None: none)."""
    truth = find_truth(params_path, truth_path) if s.plant == "measured" else None
    plant = make_plant(robot, s.plant, truth, params, poses)
    if s.plant == "measured" and truth is None:
        say(f"the plant is {plant.info['description']} (give the data file's truth to "
            "simulate the measured robot)")
    return (plant if payload_path is None else carry_payload(plant, robot, payload_path)), truth


@dataclass
class DesiredMotion:
    """The desired trajectory and what summary.json says of it, the initial state (None:
    at rest on the trajectory), the poses the gains and the stiffness are judged at, and
    the initial tracking error (rad; None when starting on the trajectory)."""

    trajectory: Trajectory
    info: dict[str, Any]
    q0: np.ndarray | None
    poses: np.ndarray
    initial_error: np.ndarray | None


def desired_motion(robot: Robot, s: ControlSettings, trajectory_path: str | os.PathLike | None,
                   start: str) -> DesiredMotion:
    """The file's trajectory (default: the profile's), the start and 40 poses along it."""
    if trajectory_path is not None:
        trajectory, info = file_trajectory(trajectory_path, robot)
    else:
        trajectory, info = default_trajectory(robot)
    q0 = np.clip(np.zeros(robot.nv), robot.q_lower, robot.q_upper) if start == "zero" else None
    poses = sample(trajectory, np.linspace(0.0, s.duration, 40), robot.nv)[0]
    if q0 is not None:
        poses = np.vstack([q0, poses])
    e0 = None if q0 is None else q0 - sample(trajectory, np.array([0.0]), robot.nv)[0][0]
    return DesiredMotion(trajectory, info, q0, poses, e0)


def plant_friction(robot: Robot, s: ControlSettings, plant: Plant) -> Friction | None:
    """The plant's friction: the settings' (viscous, Coulomb) for every joint, else the
    measured robot's."""
    if s.friction is None:
        return plant.friction
    return Friction(np.full(robot.nv, float(s.friction[0])),
                    np.full(robot.nv, float(s.friction[1])))


def integration_rate(robot: Robot, s: ControlSettings, plant: Plant, friction: Friction | None,
                     poses: np.ndarray, sim_rate: float, say: Callable[[str], None]) -> float:
    """The RK4 rate (Hz): the given one, else raised when the plant's viscous friction is
    stiff on its lightest joints."""
    if s.sim_rate is not None or friction is None:
        return sim_rate
    stiff = stiff_rate(plant.model, friction.viscous, poses, s.rate)
    if stiff <= sim_rate:
        return sim_rate
    say(f"RK4 at {stiff:g} Hz instead of {sim_rate:g} Hz: the plant's viscous friction "
        "is stiff on its lightest joints")
    return check_run_settings(robot, s.duration, s.rate, stiff, s.noise_std or (0.0, 0.0),
                              s.friction, s.convergence_tol, s.coordinates, s.payload)


def make_controller(robot: Robot, s: ControlSettings, start: StartingPoint, gains: Gains
                    ) -> SlotineLiController:
    """The Slotine-Li controller with the gains, from the starting point."""
    return SlotineLiController(
        robot.model, gains.kd, gains.lam, gains.gamma, start.theta0,
        base_indices=start.base_indices, tau_max=robot.tau_max, adapt=s.adapt,
        dead_zone=s.dead_zone, joint_terms=start.params.joint_terms, adaptation=s.adaptation,
    )


def run_settings(robot: Robot, s: ControlSettings, start: StartingPoint,
                 controller: SlotineLiController, gains: Gains, sim_rate: float, begin: str,
                 motion: DesiredMotion, payload: Payload | None, plant: Plant,
                 noise_std: tuple[float, float], q0: np.ndarray,
                 params_path: str | os.PathLike | None) -> ControlRunSettings:
    """How the run was made, as summary.json's ``settings`` holds it."""
    return ControlRunSettings(
        robot=robot.name, joint_names=robot.joint_names, init=s.init,
        initial_parameters=start.params.source, adapt=s.adapt, adaptation=s.adaptation,
        coordinates=s.coordinates, n_adapted=controller.n_theta,
        joint_terms=start.params.joint_terms, duration=s.duration, control_rate=s.rate,
        integration_rate=sim_rate, integrator="RK4, zero-order hold on the torque",
        gains=s.gains, gains_source=gains.source, kd_requested=gains.kd_requested,
        kd=gains.kd, lam=gains.lam, gamma=gains.gamma, kd_capped=gains.capped,
        kd_stability_before_cap=gains.stability_before_cap, loop_gain=gains.loop_gain,
        start=begin, q0=q0, trajectory=motion.info,
        payload=None if payload is None else {
            "mass": payload.mass, "time": payload.time, "frame": robot.tool_frame,
            "position_in_joint_frame": payload.position},
        plant=plant.info, friction=s.friction, noise_std=list(noise_std),
        dead_zone=s.dead_zone, stop_at_limit=s.stop_at_limit, seed=s.seed,
        params_path=None if params_path is None else str(params_path),
    )


def say_limits(result: SimulationResult, robot: Robot, say: Callable[[str], None]) -> None:
    """One line when the run stopped at a limit or crossed one."""
    if result.limits.stopped:
        say(f"stopped at the first limit violation: {result.limits.message(robot.joint_names)}")
    elif result.limits.total:
        say(f"joint limits violated in {result.limits.total} joint-steps; first: "
            f"{result.limits.message(robot.joint_names)}")


def run_control(
    robot: Robot | str,
    params_path: str | os.PathLike | None = None,
    settings: ControlSettings | None = None,
    *,
    trajectory_path: str | os.PathLike | None = None,
    truth_path: str | os.PathLike | None = None,
    out_dir: str | os.PathLike = "control_out",
    progress: Callable[[str], None] | None = None,
    payload_path: str | os.PathLike | None = None,
    **changes: Any,
) -> ControlResult:
    """Simulate the adaptive controller on the robot, write control.npz, summary.json and
    plots, and return the result. ``params_path``: the identified ``params.json``;
    ``trajectory_path``: a desired trajectory file (default: the profile's, or a sinusoid
    inside the limits); ``truth_path``: the data file of 'hubo-arm measure' (or its
    ``.truth.json``) whose simulated robot is the plant (default: found from the params
    file), ``payload_path`` a payload.json it carries from the start; ``settings`` (default
    ``ControlSettings()``) with ``changes`` to its fields applied. summary.json holds no
    timings (the same seed writes the same bytes); the result does."""
    s = with_changes(ControlSettings, settings, changes)
    say, started = _messages(progress), time.perf_counter()
    robot = resolve_robot(robot)
    out = Path(out_dir)
    check_outputs({out / "control.npz": (".npz",), out / "summary.json": (".json",)},
                  [params_path, trajectory_path, truth_path, payload_path])
    sim_rate = check_run_settings(robot, s.duration, s.rate, s.sim_rate,
                                  s.noise_std or (0.0, 0.0), s.friction, s.convergence_tol,
                                  s.coordinates, s.payload)
    begin = s.start or default_start(robot, trajectory_path)
    start = starting_point(robot, s, params_path)
    motion = desired_motion(robot, s, trajectory_path, begin)
    plant, truth = choose_plant(robot, s, params_path, truth_path, say, payload_path,
                                motion.poses, start.params_file)
    noise_std = plant.noise_std if s.noise_std is None else tuple(s.noise_std)
    gains = run_gains(robot, s, start, motion, plant, say)
    controller = make_controller(robot, s, start, gains)
    payload, friction = make_payload(robot, s.payload), plant_friction(robot, s, plant)
    sim_rate = integration_rate(robot, s, plant, friction, motion.poses, sim_rate, say)
    result, sim_seconds = simulate_run(robot, s, plant, controller, motion, friction, payload,
                                       noise_std, sim_rate, begin, say)
    record = run_settings(robot, s, start, controller, gains, sim_rate, begin, motion, payload,
                          plant, noise_std, result.q[0], params_path)
    summary = ControlResult(
        software=software_versions(),
        **summarize(robot, result, controller, s.convergence_tol, s.seed, payload, plant.model),
        settings=record,
        inputs=inputs_record([params_path, trajectory_path, truth and truth[0], payload_path,
                               robot.urdf_path]),
        files={"npz": str(out / "control.npz"), "summary": str(out / "summary.json")},
        path=out / "summary.json")
    summary = write_outputs(out, result, robot, summary, s.plots)
    say(f"wrote {out / 'control.npz'}, {out / 'summary.json'}"
        + (f" and {len(summary.plots or ())} plots" if s.plots else ""))
    return replace(summary, timing={
        "simulation_s": sim_seconds, "real_time_factor": s.duration / max(sim_seconds, 1e-12),
        "total_s": time.perf_counter() - started})


def simulate_run(robot: Robot, s: ControlSettings, plant: Plant, controller: SlotineLiController,
                 motion: DesiredMotion, friction: Friction | None, payload: Payload | None,
                 noise_std: tuple[float, float], sim_rate: float, begin: str,
                 say: Callable[[str], None]) -> tuple[SimulationResult, float]:
    """The closed loop on the plant (RK4 at ``sim_rate`` Hz, joint limits checked at every
    step) and its wall time (s)."""
    say(f"simulating {s.duration:g} s of {robot.name} at {s.rate:g} Hz on {plant.info['kind']} "
        f"plant, init={s.init}, adaptation={s.adaptation if s.adapt else 'off'}, "
        f"gains={s.gains}, start={begin}")
    started = time.perf_counter()
    result = simulate(
        plant.model, controller, motion.trajectory, s.duration, dt=1.0 / sim_rate,
        control_dt=1.0 / s.rate, q0=motion.q0, friction=friction, payload=payload,
        noise_std=noise_std, rng=np.random.default_rng(s.seed), qd_limit=10.0 * robot.v_max,
        joint_names=robot.joint_names, progress=say,
        limits=JointLimits(robot.q_lower, robot.q_upper, robot.v_max),
        stop_at_limit=s.stop_at_limit,
    )
    seconds = time.perf_counter() - started
    say_limits(result, robot, say)
    return result, seconds


def _model_errors(robot: Robot, result: SimulationResult, controller: SlotineLiController,
                  seed: int, payload: Payload | None, plant_model: pin.Model | None
                  ) -> ParameterError:
    """The controller's model error at the start and the end, each against the plant at
    that time (with the payload once grasped)."""
    t = result.t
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
    return ParameterError(
        metric="RMS of Y (theta_hat - theta_true) over 50 random states, N m, each against "
               "the plant at that time (with the payload once grasped)",
        initial=initial_err, final=final_err)


def _limit_violations(result: SimulationResult, names: list[str]) -> LimitViolations | None:
    """The joint-limit counts and the first violation (None: not checked)."""
    lim = result.limits
    if lim is None:
        return None
    return LimitViolations(
        position=dict(zip(names, lim.position_count.tolist(), strict=True)),
        velocity=dict(zip(names, lim.velocity_count.tolist(), strict=True)),
        total=lim.total, first_time=lim.first_time,
        first_joint=None if lim.first_joint is None else names[lim.first_joint],
        first_kind=lim.first_kind, first_value=lim.first_value, first_limit=lim.first_limit,
        message=lim.message(names), stopped=lim.stopped,
        unit="integration steps (states) outside the position range or speed limit")


def summarize(
    robot: Robot, result: SimulationResult, controller: SlotineLiController, tol: float,
    seed: int, payload: Payload | None = None, plant_model: pin.Model | None = None,
) -> dict[str, Any]:
    """The numbers of summary.json from one run, as ``ControlResult`` fields (model errors
    against ``plant_model``, default the URDF, with the payload once grasped)."""
    names = robot.joint_names
    t, e = result.t, result.q - result.q_d
    first, last = t <= t[0] + 1.0, t >= t[-1] - 1.0

    def per_joint(values: np.ndarray) -> dict[str, float]:
        return {name: float(v) for name, v in zip(names, values, strict=True)}

    joint_terms = None
    if controller.joint_terms:
        joint_terms = {when: {k: v.tolist() for k, v in
                              controller.joint_estimate(result.theta_hat[row]).items()}
                       for when, row in (("initial", 0), ("final", -1))}
    return {
        "tracking_rms_first_s": per_joint(rms(e[first])),
        "tracking_rms_last_s": per_joint(rms(e[last])),
        "tracking_max_last_s": per_joint(np.max(np.abs(e[last]), axis=0)),
        "convergence_time": convergence_time(t, e, tol), "convergence_tolerance": tol,
        "sliding_convergence_time": convergence_time(t, result.s, SLIDING_TOL),
        "sliding_tolerance": SLIDING_TOL, "sliding_rms_last_s": per_joint(rms(result.s[last])),
        "peak_torque": per_joint(np.max(np.abs(result.tau), axis=0)),
        "rms_torque": per_joint(rms(result.tau)),
        "saturation_count": dict(zip(names, result.saturation_count.tolist(), strict=True)),
        "saturation_total": int(result.saturation_count.sum()),
        "controller_steps": result.controller_steps,
        "parameter_error": _model_errors(robot, result, controller, seed, payload, plant_model),
        "limit_violations": _limit_violations(result, names), "joint_terms": joint_terms,
    }


def write_outputs(out: Path, result: SimulationResult, robot: Robot, summary: ControlResult,
                  plots: bool) -> ControlResult:
    """control.npz, summary.json and the PNG plots, all or none; returns the summary with
    the plots written."""
    arrays = result.arrays()
    arrays["joint_names"] = np.array(robot.joint_names)
    arrays["joint_terms"] = np.array(summary.settings.joint_terms, dtype=str)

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
            summary = replace(summary, plots=[str(p) for p in written])
        files.json(out / "summary.json", summary.to_json())
    return summary
