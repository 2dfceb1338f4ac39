"""Stage ``measure``: simulate the true robot running an excitation trajectory.

The steps of ``run_measure``: check the settings and outputs, read the trajectory (checked
against the robot's joints and limits), simulate the true robot on it, then write the data
file and its truth sidecar (the ``MeasureResult``), both or neither. The data file is CSV
or NPZ (``t``, ``q_*``, ``tau_*``, and with ``with_derivatives`` the exact ``dq_*``,
``ddq_*``); beside it the truth sidecar ``<data file name>.truth.json`` (true standard
parameters, friction, noise levels, and the SHA-256 of the data file it belongs to) lets
``identify`` report true base parameter values. What a real log has can be simulated too
(``identification.logs.measurement.simulate_log``): jittery time stamps, motor currents
through drive gains instead of torques, a friction offset, measured velocities with noise
(``dq_`` without ``ddq_``) and idle time before and after the motion. Fourier and
point-to-point trajectory files are both accepted.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import (
    check_trajectory_for,
    clearance_checker,
    units_of,
    violations_record,
    warn_always,
)
from hubo_arm.results.measure import MeasureResult
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import baseline, with_changes
from hubo_arm.software import software_versions
from identification.errors import DataError, InputError, LimitError
from identification.io.atomic import OutputSet
from identification.io.json_file import read_json
from identification.io.provenance import check_outputs, file_sha256, inputs_record
from identification.logs.data import ExperimentData, data_writer
from identification.logs.log_import import parse_drive_gains
from identification.logs.measurement import (
    JointFriction,
    harmonic_drive_friction,
    inverse_dynamics,
    simulate_log,
    simulate_measurement,
)
from identification.regressor.parameters import standard_parameters
from identification.trajectories.fourier import LimitViolation, find_limit_violations
from identification.trajectories.trajectory_file import load_any_trajectory

# Largest simulated data set: samples x joints. 3e6 values is 5e5 HUBO samples (83 min at
# 100 Hz), a CSV of ~200 MB (identify streams it in bounded memory).
MAX_VALUES = 3_000_000


def robot_source(robot: Robot) -> str:
    """What ``load_robot`` needs to load ``robot`` again: its name (a known robot's name,
    or the resolved path of a user's URDF); the joints are stored separately."""
    return robot.name


def check_size(robot: Robot, period: float, rate: float, periods: int,
               idle: float = 0.0) -> int:
    """The number of samples ``periods`` periods at ``rate`` Hz give, with ``idle`` s of rest
    in all; LimitError above ``MAX_VALUES`` samples x joints (the run would not fit in
    memory), checked before anything is allocated, or below 2 samples."""
    if not (np.isfinite(rate) and rate > 0):
        raise HuboArmError(f"sampling rate must be a positive number of Hz, got {rate}")
    if int(periods) != periods or periods < 1:
        raise HuboArmError(f"number of periods must be a whole number >= 1, got {periods}")
    n = (periods * period + idle) * rate
    if not n * robot.nv <= MAX_VALUES:
        idle_text = f" and {idle:.6g} s of rest" if idle else ""
        raise LimitError(
            f"{periods} period(s) of {period:.6g} s{idle_text} at {rate:g} Hz give {n:.3g} "
            f"samples x {robot.nv} joints, more than {MAX_VALUES:.0e} values; lower the rate, "
            "the periods or the idle time", value=float(n * robot.nv), limit=MAX_VALUES)
    if periods * period * rate < 1:
        raise InputError(f"{periods} period(s) of {period:.6g} s at {rate:g} Hz give "
                         f"{periods * period * rate:.3g} time steps: fewer than 2 samples; "
                         "raise the rate", value=float(periods * period * rate))
    return int(round(n))


def gear_ratios(robot: Robot) -> np.ndarray:
    """Gear ratio per joint: HUBO's table (145:1 shoulder pitch, else 100:1), or 100:1."""
    return robot.profile.gear_ratios(robot.joint_names)


def true_friction(robot: Robot, friction: bool, armature: bool) -> JointFriction | None:
    """The simulated robot's joint friction and rotor inertia (None if neither)."""
    if not (friction or armature):
        return None
    return harmonic_drive_friction(gear_ratios(robot), friction=friction, armature=armature)


def truth_path(data_path: str | os.PathLike) -> Path:
    """The truth sidecar of a data file: ``data.csv`` -> ``data.csv.truth.json``."""
    path = Path(data_path)
    return path.with_name(path.name + ".truth.json")


def load_truth(data_path: str | os.PathLike) -> dict[str, Any] | None:
    """The truth sidecar of ``data_path`` if it exists and was written for this very file."""
    sidecar = truth_path(data_path)
    if not sidecar.is_file():
        return None
    try:
        truth = read_json(sidecar, "truth sidecar")
    except (OSError, ValueError):
        return None
    if not isinstance(truth, dict) or truth.get("data_sha256") != file_sha256(data_path):
        return None  # stale: the data file was rewritten by something else
    return truth


def _joint_names_check(robot: Robot, names: Any, where: str) -> None:
    if names is not None and list(names) != robot.joint_names:
        raise HuboArmError(
            f"{where}: trajectory joints {', '.join(map(str, names))} do not match the robot "
            f"{robot.name} ({', '.join(robot.joint_names)})"
        )


# The simulated robot's defaults: a real arm differs from its URDF and its sensors are not
# perfect, so by default the true robot is the URDF plus what a real one has (docs/design/
# pipeline.md, "Measurements"): joint torque noise (about 0.2 % of HUBO's 25-35 N m
# shoulder range) and encoder noise, 1 sigma; harmonic-drive friction and the motors'
# reflected rotor inertia (``measurement.harmonic_drive_friction``, from the gear ratios) and
# a constant friction offset on every joint; the profile's simulated hand (HUBO: 0.25 kg at
# the palm centre, which the URDF lacks). ``MeasureSettings.ideal()`` is the paper's setting.
TORQUE_NOISE = 0.05  # N m
POSITION_NOISE = 1e-4  # rad
FRICTION_OFFSET = 0.25  # N m, per joint


@dataclass(frozen=True)
class MeasureSettings:
    """The simulated experiment, checked when made; the defaults are the realistic robot
    the pipeline measures (``ideal()``: the paper's setting). ``rate`` Hz, ``periods`` whole
    trajectory periods, ``torque_noise`` (N m) and ``position_noise`` (rad) Gaussian
    standard deviations; ``friction`` adds the true viscous + Coulomb friction, ``armature``
    the true rotor inertia; ``hand_mass`` (kg) a point mass at the tool frame that the
    nominal model lacks (the true robot then differs from its URDF, as a real one does;
    None: the robot profile's simulated hand, 0.25 kg on HUBO, none on other arms);
    ``with_derivatives`` writes the exact velocities and accelerations too.

    Real-log options: ``jitter`` (s): each time step is ``1/rate`` plus uniform noise in
    +-jitter; ``drive_gains`` (N m per A; list, "G1,...,Gn" or a JSON file) writes motor
    currents ``current_*`` instead of ``tau_*``; ``friction_offset`` (N m, one value or
    one per joint) a constant friction torque f0; ``stamp_noise`` (s): the stamps are the
    sample times plus uniform noise (samples on a regular clock, stamped on arrival;
    ``jitter`` instead moves the samples); ``velocity_noise`` (rad/s) writes
    measured velocities ``dq_*`` with that noise (no accelerations); ``idle`` (s) of rest
    before and after the motion."""

    rate: float = 100.0
    periods: int = 1
    torque_noise: float = TORQUE_NOISE
    position_noise: float = POSITION_NOISE
    friction: bool = True
    with_derivatives: bool = False
    seed: int = 0
    armature: bool = True
    hand_mass: float | None = None  # kg; None: the profile's simulated hand
    jitter: float = 0.0  # s
    drive_gains: Any = None  # N m per A
    friction_offset: Any = FRICTION_OFFSET  # N m, scalar or per joint
    velocity_noise: float | None = None  # rad/s
    idle: float = 0.0  # s before and after
    stamp_noise: float = 0.0  # s, stamps = sample times +- this
    allow_limit_violation: bool = False  # a trajectory beyond the robot's limits: warn, not refuse
    accel_limit: float | None = None  # rad/s^2 the trajectory is checked against (None: robot's)

    def __post_init__(self) -> None:
        check_settings(self)

    @classmethod
    def ideal(cls, **changes: Any) -> MeasureSettings:
        """The paper's simulation: the URDF's own dynamics (no hand, friction, offset or
        rotor inertia), exact torques and exact derivatives."""
        return cls(**{**IDEAL, **changes})

    def hand(self, robot: Robot) -> float:
        """The hand's mass (kg): the setting, else the robot profile's simulated hand."""
        return robot.profile.simulated_hand_mass if self.hand_mass is None else self.hand_mass

    @property
    def realistic(self) -> bool:
        """True if any real-log option is set."""
        return bool(self.jitter or self.drive_gains is not None or self.velocity_noise is not None
                    or self.idle or self.stamp_noise)


IDEAL = dict(torque_noise=0.0, position_noise=0.0, with_derivatives=True, hand_mass=0.0,
             friction=False, friction_offset=0.0, armature=False)


def _offsets(value: Any, robot: Robot) -> np.ndarray | None:
    """The friction offset per joint (N m), None when all zero."""
    try:
        if isinstance(value, str):
            value = [float(v) for v in value.split(",") if v.strip()]
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"friction offset must be numbers (N m), got {value!r}",
                         value=value) from exc
    if array.size == 1:
        array = np.full(robot.nv, float(array[0]))
    if array.shape != (robot.nv,) or not np.all(np.isfinite(array)):
        raise InputError(f"friction offset needs one value or {robot.nv} finite values (N m), "
                         f"got {array.size}", value=value)
    return array if np.any(array) else None


def check_settings(s: MeasureSettings) -> None:
    """InputError naming the first bad setting (those the robot does not decide)."""
    if not (isinstance(s.rate, (int, float)) and np.isfinite(s.rate) and s.rate > 0):
        raise InputError(f"sampling rate must be a positive number of Hz, got {s.rate}",
                         value=s.rate)
    for name, value in (("jitter", s.jitter), ("idle time", s.idle)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
            raise InputError(f"{name} must be >= 0 s, got {value}", value=value)
    if not (isinstance(s.stamp_noise, (int, float)) and 0 <= s.stamp_noise < 0.5 / s.rate):
        raise InputError(f"time-stamp noise must be >= 0 and below half the time step "
                         f"{0.5 / s.rate:.6g} s, got {s.stamp_noise}", value=s.stamp_noise)
    if s.jitter >= 1.0 / s.rate:
        raise InputError(f"jitter {s.jitter:g} s must be below the time step "
                         f"{1.0 / s.rate:.6g} s", value=s.jitter, limit=1.0 / s.rate)
    if s.velocity_noise is not None and not (np.isfinite(s.velocity_noise)
                                             and s.velocity_noise >= 0):
        raise InputError(f"velocity noise must be >= 0 rad/s, got {s.velocity_noise}",
                         value=s.velocity_noise)
    if s.hand_mass is not None and not (isinstance(s.hand_mass, (int, float))
                                        and np.isfinite(s.hand_mass) and s.hand_mass >= 0):
        raise InputError(f"hand mass (a tool mass at the tool frame) must be a finite value "
                         f">= 0 kg, got {s.hand_mass}", value=s.hand_mass)
    if s.accel_limit is not None and not (isinstance(s.accel_limit, (int, float))
                                          and np.isfinite(s.accel_limit) and s.accel_limit > 0):
        raise InputError(f"acceleration limit must be a positive number of rad/s^2, got "
                         f"{s.accel_limit}", value=s.accel_limit)
    if s.realistic and s.with_derivatives:
        raise InputError("with_derivatives writes exact derivatives at uniform steps; it does "
                         "not combine with jitter, drive gains, velocity noise or idle time")


def read_trajectory(robot: Robot, path: str | os.PathLike, s: MeasureSettings
                    ) -> tuple[Any, list[dict[str, Any]]]:
    """The trajectory file (Fourier or point-to-point), checked against the robot's joints,
    the size of the data it gives and its limits and clearances (the robot's position,
    velocity and effort limits, the acceleration limit when one is given: a simulation; the
    file's clearances, else contact); with
    ``allow_limit_violation`` the violations are warned about and returned (recorded in
    the truth sidecar)."""
    trajectory, file_dict = load_any_trajectory(path)
    if trajectory.n_joints != robot.nv:
        raise DataError(f"{path}: trajectory has {trajectory.n_joints} joints, "
                        f"robot {robot.name} has {robot.nv}", file=str(path))
    _joint_names_check(robot, file_dict.get("joint_names"), str(path))
    check_size(robot, trajectory.period, s.rate, s.periods, 2 * s.idle)
    allowed = check_trajectory_for(robot, trajectory, str(path), s.allow_limit_violation,
                                   accel_limit=s.accel_limit, acceleration=False,
                                   collision=clearance_checker(robot, file_dict.get("collision")))
    return trajectory, violations_record(allowed)


def simulated_friction(robot: Robot, s: MeasureSettings) -> JointFriction | None:
    """The true robot's joint friction, rotor inertia and friction offset (None: none)."""
    offsets = _offsets(s.friction_offset, robot)
    joint_friction = true_friction(robot, s.friction, s.armature)
    if offsets is not None:
        base = joint_friction or JointFriction.zero(robot.nv)
        joint_friction = JointFriction(base.viscous, base.coulomb, base.armature, offset=offsets)
    return joint_friction


def true_robot_parts(robot: Robot, s: MeasureSettings,
                     friction: JointFriction | None) -> list[str]:
    """What the simulated robot adds to the URDF's model, in words (empty: nothing)."""
    parts = []
    if s.hand(robot):
        parts.append(f"a {s.hand(robot):g} kg hand")
    if friction is not None and (np.any(friction.viscous) or np.any(friction.coulomb)):
        parts.append("joint friction")
    if friction is not None and friction.offset is not None and np.any(friction.offset):
        parts.append("a friction offset")
    if friction is not None and np.any(friction.armature):
        parts.append("rotor inertia")
    return parts


def check_true_efforts(robot: Robot, true_model: Any, trajectory: Any,
                       friction: JointFriction | None, s: MeasureSettings,
                       where: str) -> list[LimitViolation]:
    """The torques the simulated robot needs on the trajectory (its model, hand, friction and
    rotor inertia; sensor noise not counted) against the URDF's effort limits, on the grid
    every trajectory is checked on: a warning per joint naming the peak, the limit and the
    time, returned to be recorded in the truth sidecar. Warned, not refused: the trajectory
    keeps the limits on the URDF's model (checked as every limit is), and what the
    simulation adds to it (the hand and joint terms, from the settings, not the URDF) is no
    wrong input; the data then hold what a robot beyond its limits would need (a real one
    would saturate), which the user must know."""
    parts = true_robot_parts(robot, s, friction)
    if not parts:
        return []  # the nominal model itself: read_trajectory checked its efforts
    n = robot.nv
    found = find_limit_violations(
        trajectory, np.full(n, -np.inf), np.full(n, np.inf), np.full(n, np.inf),
        robot.joint_names, robot.tau_max,
        lambda q, qd, qdd: inverse_dynamics(true_model, q, qd, qdd, friction),
        units=units_of(robot))
    found = [replace(v, quantity="effort (simulated robot)",
                     text=f"{v.text} (the torque of the simulated robot, with "
                     f"{', '.join(parts)})") for v in found if v.quantity == "effort"]
    for violation in found:
        warn_always(f"{where}: {violation.text}: the data hold torques beyond the robot's "
                    "effort limit (the trajectory keeps the limits on the URDF's model alone; "
                    "plan it with more torque headroom, or simulate less: --hand-mass 0, "
                    "--no-friction, --friction-offset 0, --no-armature, --ideal)")
    return found


@dataclass
class Recording:
    """What the sensors gave: the file's columns, the samples, the torques (N m) and the
    recorded duration (s)."""

    columns: dict[str, np.ndarray]
    n_samples: int
    torques: np.ndarray
    duration: float


def simulate(robot: Robot, true_model: Any, trajectory: Any, s: MeasureSettings,
             friction: JointFriction | None, gains: np.ndarray | None) -> Recording:
    """The true robot on the trajectory: a real robot's log (``simulate_log``) with the
    real-log options, else the sampled experiment (``simulate_measurement``)."""
    rng = np.random.default_rng(s.seed)
    if s.realistic:
        columns = simulate_log(true_model, trajectory, robot.joint_names, rate=s.rate,
                               periods=s.periods, torque_noise=s.torque_noise,
                               position_noise=s.position_noise, velocity_noise=s.velocity_noise,
                               friction=friction, jitter=s.jitter, idle_before=s.idle,
                               idle_after=s.idle, drive_gains=gains, rng=rng,
                               stamp_noise=s.stamp_noise)
        torques = (np.column_stack([columns[f"current_{j}"] for j in robot.joint_names])
                   * gains if gains is not None else
                   np.column_stack([columns[f"tau_{j}"] for j in robot.joint_names]))
        return Recording(columns, len(columns["t"]), torques,
                         float(columns["t"][-1] - columns["t"][0]))
    data: ExperimentData = simulate_measurement(
        true_model, trajectory, robot.joint_names, rate=s.rate, periods=s.periods,
        torque_noise=s.torque_noise, position_noise=s.position_noise, friction=friction,
        with_derivatives=s.with_derivatives, rng=rng)
    return Recording(data.columns(), data.n_samples, data.tau, float(data.n_samples / s.rate))


def measure_result(robot: Robot, true_model: Any, s: MeasureSettings,
                   friction: JointFriction | None, gains: np.ndarray | None,
                   recording: Recording, trajectory_path: str | os.PathLike) -> MeasureResult:
    """The truth sidecar of the recording (its ``data_sha256`` is set when written)."""
    return MeasureResult(
        software=software_versions(),
        robot=robot_source(robot), joint_names=robot.joint_names,
        standard_names=robot.parameter_names,
        standard_parameters=standard_parameters(true_model),
        hand_mass=float(s.hand(robot)),
        friction=(friction or JointFriction.zero(robot.nv)).to_dict(),
        friction_enabled=bool(s.friction) or _offsets(s.friction_offset, robot) is not None,
        jitter=float(s.jitter), idle=float(s.idle), stamp_noise=float(s.stamp_noise),
        velocity_noise=s.velocity_noise, drive_gains=gains, armature_enabled=bool(s.armature),
        torque_noise=float(s.torque_noise), position_noise=float(s.position_noise),
        rate=float(s.rate), periods=int(s.periods), seed=int(s.seed),
        trajectory=str(trajectory_path), inputs=inputs_record([trajectory_path, robot.urdf_path]),
        n_samples=int(recording.n_samples), duration=recording.duration,
        with_derivatives=bool(s.with_derivatives),
        torque_peak=np.max(np.abs(recording.torques), axis=0), data_sha256="",
    )


def write_measure(result: MeasureResult, columns: dict[str, np.ndarray],
                  out_path: str | os.PathLike) -> MeasureResult:
    """The data file and its sidecar, both or neither; the sidecar names the data's
    SHA-256. Returns the result with its hash and paths."""
    with OutputSet() as outputs:
        out = outputs.write(out_path, data_writer(out_path, columns))
        result = replace(result, data_sha256=file_sha256(outputs.temporary(out)),
                         data=Path(out), truth=truth_path(out))
        outputs.json(result.truth, result.to_json())
    return result


def run_measure(
    robot: Robot | str,
    trajectory_path: str | os.PathLike,
    out_path: str | os.PathLike,
    settings: MeasureSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    ideal: bool = False,
    **changes: Any,
) -> MeasureResult:
    """Simulate the experiment, write the data file and its truth sidecar and return the
    result. ``settings`` (default ``MeasureSettings()``: the realistic robot the pipeline
    measures; ``ideal``: ``MeasureSettings.ideal()``, the paper's setting) with ``changes``
    to its fields applied."""
    s = with_changes(MeasureSettings, baseline(MeasureSettings, settings, ideal), changes)
    check_outputs({out_path: (".csv", ".npz"), truth_path(out_path): (".json",)},
                  inputs=[trajectory_path])
    say = progress or (lambda _msg: None)
    robot = resolve_robot(robot)
    gains = parse_drive_gains(s.drive_gains, robot.joint_names)
    friction = simulated_friction(robot, s)
    trajectory, allowed = read_trajectory(robot, trajectory_path, s)
    say(f"measure: {robot.name}, {s.periods} period(s) of {trajectory.period:.6g} s at "
        f"{s.rate:g} Hz")
    hand = s.hand(robot)
    true_model = robot.model_with_tool_mass(hand) if hand else robot.model
    allowed += violations_record(check_true_efforts(robot, true_model, trajectory, friction, s,
                                                    str(trajectory_path)))
    recording = simulate(robot, true_model, trajectory, s, friction, gains)
    result = measure_result(robot, true_model, s, friction, gains, recording, trajectory_path)
    if allowed:
        result = replace(result, limit_violations=tuple(allowed))
    result = write_measure(result, recording.columns, out_path)
    say(f"measure: wrote {result.data} ({recording.n_samples} samples) and {result.truth}")
    return result
