"""The control stage's result (``summary.json``): tracking, torques, model error, limits."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file

PerJoint = dict[str, float | None]


@dataclass(frozen=True, kw_only=True)
class PlantInfo(Record):
    """The simulated robot the controller ran on: ``nominal`` (the bare URDF),
    ``measured`` (the robot of a measure truth sidecar: hand kg, friction, rotor inertia,
    encoder noise rad) or ``urdf with identified joint terms`` (no truth: the URDF with
    the ``params`` file's friction and ``rotor_inertia`` kg m^2 per joint, ``clipped``
    the negative friction values set to zero), and the payload it carries from the start
    (``payload``: the payload.json, frame, joint, mass kg, CoM m; None: none)."""

    kind: str
    truth: str | None = json_field(omit_none=True, default=None)
    hand_mass: float | None = json_field(omit_none=True, default=None)
    friction: bool | None = json_field(omit_none=True, default=None)
    armature: bool | None = json_field(omit_none=True, default=None)
    params: str | None = json_field(omit_none=True, default=None)
    rotor_inertia: tuple[float, ...] | None = json_field(omit_none=True, default=None)
    clipped: tuple[str, ...] | None = json_field(omit_none=True, default=None)
    position_noise: float | None = json_field(omit_none=True, default=None)
    payload: Json = json_field(omit_none=True, default=None)
    description: str


@dataclass(frozen=True, kw_only=True)
class ControlRunSettings(Record):
    """How the run was made: the start, the adaptation, the rates (Hz), the gains (``kd`` N m
    s/rad, ``lam`` 1/s, ``gamma``), the trajectory, payload and plant."""

    robot: str
    joint_names: tuple[str, ...]
    init: str
    initial_parameters: str
    adapt: bool
    adaptation: str
    coordinates: str
    n_adapted: int
    joint_terms: tuple[str, ...]
    duration: float
    control_rate: float
    integration_rate: float
    integrator: str
    gains: str
    gains_source: str
    kd_requested: tuple[float, ...]
    kd: tuple[float, ...]
    lam: tuple[float, ...] = json_field(key="lambda")
    gamma: float | tuple[float, ...]
    kd_capped: bool
    kd_stability_before_cap: float | None
    loop_gain: float | None
    start: str
    q0: tuple[float, ...]
    trajectory: Json
    payload: Json
    plant: PlantInfo
    friction: tuple[float, ...] | None
    noise_std: tuple[float, ...]
    dead_zone: float
    stop_at_limit: bool
    seed: int
    params_path: str | None


@dataclass(frozen=True, kw_only=True)
class ParameterError(Record):
    """RMS torque error of the controller's model against the plant (N m), at the start and
    the end (``metric`` says over which states)."""

    metric: str
    initial: float | None
    final: float | None


@dataclass(frozen=True, kw_only=True)
class LimitViolations(Record):
    """Integration steps outside each joint's position range or over its speed limit, and
    the first violation (time s, joint, kind, value and limit in rad or rad/s)."""

    position: dict[str, int]
    velocity: dict[str, int]
    total: int
    first_time: float | None
    first_joint: str | None
    first_kind: str | None
    first_value: float | None
    first_limit: float | None
    message: str
    stopped: bool
    unit: str


@dataclass(frozen=True, kw_only=True)
class ControlResult(Record):
    """``summary.json`` (docs/reference/file-formats.md): per joint tracking error (rad) and
    torque (N m), convergence times (s), the model error, limit violations and the settings;
    ``path`` the summary, ``timing`` the run's (not in the file: the same seed writes the
    same bytes)."""

    tracking_rms_first_s: PerJoint
    tracking_rms_last_s: PerJoint
    tracking_max_last_s: PerJoint
    convergence_time: float | None
    convergence_tolerance: float
    sliding_convergence_time: float | None
    sliding_tolerance: float
    sliding_rms_last_s: PerJoint
    peak_torque: PerJoint
    rms_torque: PerJoint
    saturation_count: dict[str, int]
    saturation_total: int
    controller_steps: int
    parameter_error: ParameterError
    limit_violations: LimitViolations | None = json_field(omit_none=True, default=None)
    joint_terms: Json = json_field(omit_none=True, default=None)
    settings: ControlRunSettings
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    files: dict[str, str]
    plots: tuple[str, ...] | None = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()
    timing: Json = not_in_file(compare=False)  # simulation_s, real_time_factor, total_s

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm control --json`` show: the file and the
        timing."""
        return {**self.to_json(), "timing": self.timing}
