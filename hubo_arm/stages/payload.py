"""Stage ``payload``: the payload a robot carries, from loaded logs and its unloaded model.

The steps of ``run_payload``: read the unloaded parameters (``params.json``, checked
against the robot: ``hubo_arm.params_file.read_params``), check the payload's frame and
the outputs, read the loaded logs as identify reads its own (``log_reading.read_logs``:
column maps, several files, rates, drive gains, windows; a file resampled above its own
rate warned about), fold them into one small system over every column of the unloaded
model (``identification.payload.system.reduce_loaded``: the same filter, decimation and
slow-sample masks as identify, the variances counting each log's own samples), estimate
the payload (``identification.payload.fit.estimate_payload``: mass, centre of mass and
inertia at the frame, physically consistent, with standard deviations counting the
unloaded model's own uncertainty; a point mass when the logs do not see the inertia;
optionally the friction re-fitted), with a known mass the drive gains' common scale
(``identification.payload.gains.drive_gain_scale``), and write ``payload.json`` from the
``PayloadResult`` (docs/reference/file-formats.md).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import state_units
from hubo_arm.params_file import ParamsFile, read_params
from hubo_arm.results.payload import PayloadResult
from hubo_arm.robot import Robot, continuous_joints
from hubo_arm.settings import is_number, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.log_reading import LogSettings, ReadLogs, data_specs, data_text, read_logs
from hubo_arm.stages.params_robot import params_robot
from hubo_arm.stages.settings_choice import warn_reading
from identification.errors import InputError
from identification.estimation.state_range import OUTSIDE_WARNING, RangeExcess, StateRange
from identification.io.atomic import OutputSet
from identification.io.provenance import check_outputs, inputs_record
from identification.logs.log_import import DataSpec
from identification.logs.segments import native_rates
from identification.payload.fit import ComLimit, PayloadEstimate, estimate_payload
from identification.payload.gains import GainScale, drive_gain_scale
from identification.payload.inertia import payload_frame
from identification.payload.system import LoadedSystem, reduce_loaded
from identification.physical.plausibility import link_extents
from identification.regressor.friction import check_min_speed
from identification.signal.filters import DEFAULT_CUTOFF
from identification.streaming.stream import row_velocities, stderr_progress


@dataclass(frozen=True)
class PayloadSettings:
    """The payload stage's options (SI units), checked when made.

    ``log``: how the loaded logs are read (``LogSettings``, as identify reads its own);
    ``cutoff`` (Hz): the low-pass of the estimated derivatives (None: the one the unloaded
    parameters were identified with, recorded in params.json); ``decimate`` (None: 10
    samples per cut-off period); ``min_speed`` (rad/s): a joint's equations slower than
    this are dropped (None: identify's rule, 5 x the velocity noise measured in the
    loaded logs, at least 0.01, with a Coulomb term); ``refit_friction``: fit the
    friction columns again on the loaded logs (a load changes friction); ``known_mass``
    (kg): the payload's known mass, which gives the drive gains' common scale.
    """

    log: LogSettings = field(default_factory=LogSettings)
    cutoff: float | None = None  # Hz
    decimate: int | None = None
    min_speed: float | None = None  # rad/s
    refit_friction: bool = False
    known_mass: float | None = None  # kg

    def __post_init__(self) -> None:
        if self.cutoff is not None and not (is_number(self.cutoff) and self.cutoff > 0):
            raise InputError(f"cut-off must be a positive number of Hz, got {self.cutoff}",
                             value=self.cutoff)
        if self.decimate is not None and not (isinstance(self.decimate, int)
                                              and not isinstance(self.decimate, bool)
                                              and self.decimate >= 1):
            raise InputError(f"decimate must be a whole number >= 1, got {self.decimate!r}",
                             value=self.decimate)
        if self.min_speed is not None:
            check_min_speed(self.min_speed)
        if self.known_mass is not None and not (is_number(self.known_mass)
                                                and self.known_mass > 0):
            raise InputError(f"known payload mass must be a positive number of kg, got "
                             f"{self.known_mass}", value=self.known_mass)


# ----------------------------------------------------------------------------- the steps


def params_cutoff(params: ParamsFile, s: PayloadSettings) -> float:
    """The cut-off (Hz): the given one, else the unloaded identification's, else the
    default."""
    if s.cutoff is not None:
        return float(s.cutoff)
    cutoff = params.raw.get("cutoff")
    if cutoff is None:
        return DEFAULT_CUTOFF
    if isinstance(cutoff, bool) or not is_number(cutoff) or cutoff <= 0:
        raise HuboArmError(f"{params.path}: 'cutoff' must be a positive number of Hz, got "
                           f"{cutoff!r}", file=params.path, value=cutoff)
    return float(cutoff)


def check_frame(robot: Robot, frame: str | None) -> str:
    """The payload's frame (default: the robot's tool frame), checked before any log is
    read: one line for a frame the model lacks or one fixed to the world."""
    frame = robot.tool_frame if frame is None else str(frame)
    payload_frame(robot.model, frame)
    return frame


def unloaded_uncertainty(params: ParamsFile
                         ) -> tuple[tuple[np.ndarray, np.ndarray] | None, np.ndarray | None]:
    """The unloaded estimate's ``(base_indices, base std)`` and its residual RMS per joint
    (N m) from params.json (None where the file lacks them)."""
    std = None if params.base_std is None else (params.base_indices, params.base_std)
    rms = params.raw.get("residual_rms")
    usable = (isinstance(rms, list) and len(rms) == len(params.joint_names)
              and all(is_number(v) and math.isfinite(v) for v in rms))
    return std, np.asarray(rms, dtype=float) if usable else None


def reduce_logs(robot: Robot, params: ParamsFile, logs: ReadLogs, s: PayloadSettings,
                cutoff: float, say: Callable[[str], None], verbose: bool) -> LoadedSystem:
    """The loaded logs' segments folded into one system over every column of the unloaded
    model (its friction model, Coulomb speed and rotor inertia)."""
    say(f"payload: {logs.plans.n_samples} samples from {len(logs.imported.files)} file(s), "
        f"{len(logs.plans.prepared)} segment(s), over the {len(params.column_names)} columns "
        f"of {params.path}")
    progress = stderr_progress("payload", write=say) if verbose else None
    rates = native_rates(logs.imported.files, logs.imported.segment_files)
    return reduce_loaded(robot.model, logs.segments, params.columns, cutoff=cutoff,
                         decimate=s.decimate, min_speed=s.min_speed, progress=progress,
                         native_rates=rates)


def com_limit(robot: Robot, frame: str) -> ComLimit:
    """How far from ``frame`` a payload's centre of mass is plausible (``ComLimit``): the
    farthest point of the frame's link (its collision shapes, else its joint placements;
    ``plausibility.link_extents`` of the URDF's inertials) from the frame, plus the arm's
    longest link (consecutive joints' distance, and the frame's from its joint)."""
    joint, placement = payload_frame(robot.model, frame)
    origin = np.asarray(placement.translation, dtype=float)
    extent = link_extents(robot.model, robot.parameters(), robot.collision_model)[joint - 1]
    corners = np.array([[x, y, z] for x in (extent.lower[0], extent.upper[0])
                        for y in (extent.lower[1], extent.upper[1])
                        for z in (extent.lower[2], extent.upper[2])])
    links = [float(np.linalg.norm(robot.model.jointPlacements[j].translation))
             for j in range(2, robot.model.njoints)] + [float(np.linalg.norm(origin))]
    return ComLimit(float(np.linalg.norm(corners - origin, axis=1).max()), max(links))


def estimate(robot: Robot, params: ParamsFile, system: LoadedSystem, frame: str,
             s: PayloadSettings) -> tuple[PayloadEstimate, GainScale | None]:
    """The payload at ``frame`` against the unloaded model, and with a known mass the drive
    gains' scale."""
    std, rms = unloaded_uncertainty(params)
    found = estimate_payload(robot.model, system, frame, params.standard_estimate,
                             refit_friction=s.refit_friction, unloaded_std=std,
                             unloaded_rms=rms, com_limit=com_limit(robot, frame))
    scale = None if s.known_mass is None else drive_gain_scale(found, float(s.known_mass))
    return found, scale


def outside_states(robot: Robot, params: ParamsFile, logs: ReadLogs,
                   warn: Callable[[str], None]) -> RangeExcess | None:
    """The loaded logs' rows outside the positions and velocities the unloaded model was
    identified on (its ``state_range``; None: none recorded), ``warn``-ed from
    OUTSIDE_WARNING of them: there the unloaded model extrapolates, and what it misses
    is taken for the payload's."""
    record = params.raw.get("state_range")
    identified = None if record is None else StateRange.from_json(
        record, robot.joint_names, str(params.path), continuous_joints(robot))
    if identified is None:
        return None
    excess = RangeExcess(identified)
    for info, index in zip(logs.plans.prepared, logs.plans.indices, strict=True):
        segment = logs.imported.segments[index]
        excess.add(segment.q, row_velocities(segment, info))
    if excess.rows and excess.share >= OUTSIDE_WARNING:
        units = state_units(robot)
        warn(f"payload: {100 * excess.share:.1f} % of the loaded logs' rows leave the states "
             f"{params.path} was identified on ({excess.worst(robot.joint_names, units)}): "
             "there the unloaded model extrapolates, and what it misses is taken for the "
             "payload's; identify the unloaded robot on motions that cover them")
    return excess


def payload_result(robot: Robot, params: ParamsFile, specs: list[DataSpec], s: PayloadSettings,
                   logs: ReadLogs, cutoff: float, found: PayloadEstimate,
                   scale: GainScale | None, out_path: str | os.PathLike,
                   seconds: float, outside: RangeExcess | None = None) -> PayloadResult:
    """The result of the steps, as payload.json holds it."""
    from_currents = any(f.get("torque_source", "tau") != "tau" for f in logs.imported.files)
    lines = found.lines() + ([] if scale is None else [scale.line(from_currents)])
    return PayloadResult(
        software=software_versions(),
        robot=robot.name, joint_names=robot.joint_names, params=params.path,
        params_method=params.method or None, data=data_text(specs), **found.to_dict(),
        drive_gain_scale=None if scale is None else scale.to_dict(), messages=lines,
        cutoff=cutoff, decimate=s.decimate, refit_friction=s.refit_friction,
        known_mass=s.known_mass, import_summary=logs.import_record(),
        inputs=inputs_record([params.path, *[p for spec in specs for p in spec.paths],
                              robot.urdf_path, *s.log.input_files()]),
        state_range=None if outside is None or not outside.rows
        else outside.to_json(list(robot.joint_names)),
        path=out_path, seconds=seconds)


def _stderr_warning(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


WARNINGS = ("no payload detectable", "more changed than the payload")


def is_warning(message: str) -> bool:
    """Whether a message of the estimate is one the user must not miss: no payload
    detectable, or a loaded fit that leaves clearly more than the unloaded one did."""
    return any(text in message for text in WARNINGS)


def say_result(result: PayloadResult, say: Callable[[str], None],
               warn: Callable[[str], None]) -> None:
    """The payload found as progress, the messages the user must not miss as warnings."""
    say(f"payload: {result.messages[0]}")
    for line in result.messages:
        if is_warning(line):
            warn(line)


def run_payload(
    robot: Robot | str | None,
    params_path: str | os.PathLike,
    data_path: str | os.PathLike | list,
    out_path: str | os.PathLike,
    frame: str | None = None,
    settings: PayloadSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] | None = None,
    **changes: Any,
) -> PayloadResult:
    """Estimate the payload at ``frame`` (default: the robot's tool frame) from the loaded
    logs ``data_path`` (one log or a list; each ``file``, ``file@T0:T1`` or ``a.csv+b.csv``)
    and the unloaded parameters ``params_path``; write ``out_path`` (payload.json) and
    return its result. ``robot`` None loads the params file's robot. ``settings`` (default
    ``PayloadSettings()``) with ``changes`` to its fields (and to those of its ``log``).
    ``warn`` gets what the user must not miss (default: printed on stderr)."""
    s = with_changes(PayloadSettings, settings, changes)
    say, warn = progress or (lambda _msg: None), warn or _stderr_warning
    specs = data_specs(data_path)
    params = read_params(params_path)
    robot = params_robot(params, robot, warn, "payload")
    frame = check_frame(robot, frame)
    check_outputs({out_path: (".json",)},
                  [params_path, *[p for spec in specs for p in spec.paths]])
    started = time.perf_counter()
    cutoff = params_cutoff(params, s)
    say(f"payload: {robot.name}, unloaded parameters of {params_path} (method "
        f"{params.method or '?'}), payload at {frame}")
    logs = read_logs(robot, specs, s.log, cutoff, s.decimate, say)
    warn_reading(logs, logs.imported, s.cutoff, warn)  # unused --cutoff, upsampled files
    outside = outside_states(robot, params, logs, warn)
    system = reduce_logs(robot, params, logs, s, cutoff, say, verbose=progress is not None)
    found, scale = estimate(robot, params, system, frame, s)
    result = payload_result(robot, params, specs, s, logs, cutoff, found, scale, out_path,
                            time.perf_counter() - started, outside)
    with OutputSet() as out:
        out.json(out_path, result.to_json())
    say_result(result, say, warn)
    say(f"payload: wrote {out_path}")
    return result
