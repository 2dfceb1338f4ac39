"""Stage ``sample``: a trajectory as the robot's controller plays it.

Evaluates a trajectory file (Fourier or point-to-point) at the controller's rate for
K periods from t = 0 (the rest pose the robot must hold before it starts) and writes
either a CSV (``t, q_<joint>, dq_<joint>, ddq_<joint>, tau_<joint>``, tau from the
nominal model) or, with ``format="joint-trajectory"``, a JSON file shaped like ROS
``trajectory_msgs/JointTrajectory`` (``identification.trajectories.sampling``).

The file goes to the robot, so the trajectory is first checked against the robot's
position, velocity, acceleration and effort limits and its clearances
(``input_checks.check_trajectory_for``, the check ``measure`` makes); a violation is an
error, or with ``allow_limit_violation`` a warning that is also written into the file (CSV:
``#`` lines above the header; JSON: ``limit_violations``).

Beside the file, ``<out>.json`` (``results.sample.SampleResult``) records where it came from:
the trajectory file and the URDF (SHA-256), the settings, the robot, the software and the
SHA-256 of the file itself; both are written or neither.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hubo_arm.input_checks import check_trajectory_for, clearance_checker, violations_record
from hubo_arm.results.sample import SampleResult, sidecar_path
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import is_number, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.measure import robot_source
from identification.errors import DataError, InputError, LimitError
from identification.io.atomic import OutputSet
from identification.io.json_file import to_jsonable
from identification.io.provenance import check_outputs, file_sha256, inputs_record
from identification.logs.column_map import parse_column_map
from identification.trajectories.sampling import FORMATS, joint_trajectory, sample_trajectory
from identification.trajectories.trajectory_file import load_any_trajectory

MAX_ROWS = 2_000_000


@dataclass(frozen=True)
class SampleSettings:
    """``rate`` (Hz) of the controller, ``periods`` K, ``format`` csv or joint-trajectory,
    ``columns``: a column map (``identification.logs.column_map``) whose names and units the CSV
    is written in (the map that reads the robot's logs back)."""

    rate: float = 500.0
    periods: int = 1
    format: str = "csv"
    columns: Any = None  # column map: the robot's own names and units (csv only)
    allow_limit_violation: bool = False  # beyond the limits: warn and record, not refuse
    accel_limit: float | None = None  # rad/s^2; None: the robot's (DEFAULT_ACCELERATION_LIMIT)

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise InputError(f"unknown format '{self.format}' (choose from "
                             f"{', '.join(FORMATS)})", value=self.format)
        if not (isinstance(self.rate, (int, float)) and math.isfinite(self.rate)
                and self.rate > 0):
            raise InputError(f"controller rate must be a positive number of Hz, got "
                             f"{self.rate}", value=self.rate)
        if isinstance(self.periods, bool) or int(self.periods) != self.periods or \
                self.periods < 1:
            raise InputError(f"number of periods must be a whole number >= 1, got "
                             f"{self.periods}", value=self.periods)
        if self.columns is not None and self.format != "csv":
            raise InputError("a column map applies to the CSV format, not to "
                             f"'{self.format}' (its field names are fixed)")
        parse_column_map(self.columns)
        if self.accel_limit is not None and not (
                is_number(self.accel_limit) and self.accel_limit > 0):
            raise InputError(f"acceleration limit must be a positive number of rad/s^2, got "
                             f"{self.accel_limit}", value=self.accel_limit)


def check_out(out_path: str | os.PathLike, trajectory_path: str | os.PathLike,
              s: SampleSettings) -> Path:
    """The output and its sidecar checked (suffix of the format, not onto the input);
    returns the sidecar's path."""
    suffixes = (".csv", ".npz") if s.format == "csv" else (".json", ".yaml", ".yml")
    other = (".json", ".yaml", ".yml") if s.format == "csv" else (".csv", ".npz")
    if Path(out_path).suffix.lower() in other:
        wanted = "joint-trajectory" if s.format == "csv" else "csv"
        raise InputError(f"{out_path}: a {Path(out_path).suffix} file is written with format "
                         f"'{wanted}' (--format {wanted}); format '{s.format}' writes "
                         f"{' or '.join(suffixes)}", file=str(out_path))
    sidecar = sidecar_path(out_path)
    check_outputs({out_path: suffixes, sidecar: (".json",)}, [trajectory_path])
    return sidecar


def read_trajectory(robot: Robot, trajectory_path: str | os.PathLike, s: SampleSettings
                    ) -> tuple[Any, dict[str, Any]]:
    """The trajectory file, checked against the robot's joints and the rows it gives."""
    trajectory, data = load_any_trajectory(trajectory_path)
    if trajectory.n_joints != robot.nv:
        raise DataError(f"{trajectory_path}: trajectory has {trajectory.n_joints} joints, "
                        f"robot {robot.name} has {robot.nv}", file=str(trajectory_path))
    names = data.get("joint_names")
    if names is not None and list(names) != robot.joint_names:
        raise DataError(f"{trajectory_path}: trajectory joints {', '.join(names)} do not "
                        f"match the robot ({', '.join(robot.joint_names)})",
                        file=str(trajectory_path))
    rows = s.periods * trajectory.period * s.rate
    if rows > MAX_ROWS:
        raise LimitError(f"{s.periods} period(s) of {trajectory.period:.4g} s at {s.rate:g} Hz "
                         f"are {rows:.3g} rows, more than {MAX_ROWS:.0e}", value=rows,
                         limit=MAX_ROWS)
    if rows < 1:
        raise InputError(f"{trajectory_path}: {s.periods} period(s) of {trajectory.period:.4g} s "
                         f"at {s.rate:g} Hz give no sample after the start (at least one step "
                         f"of {1 / s.rate:.4g} s is needed); raise the rate",
                         file=str(trajectory_path), value=rows)
    return trajectory, data


def write_sample(result: SampleResult, out_path: str | os.PathLike, samples: Any,
                 columns: dict[str, Any] | None, allowed: list[Any]) -> SampleResult:
    """The sampled file and its sidecar (with the file's SHA-256), both or neither."""
    notes = ([f"hubo-arm sample: WARNING: this trajectory leaves the robot's limits (allowed "
              f"by --allow-limit-violation): {v.text}" for v in allowed])
    with OutputSet() as out:
        if columns is not None:
            from identification.logs.measurement import write_columns

            target = out.write(out_path, lambda tmp: write_columns(tmp, columns, notes))
        else:
            message = joint_trajectory(samples)
            if allowed:
                message["limit_violations"] = {"allowed_by": "--allow-limit-violation",
                                               "violations": violations_record(allowed)}
            target = out.json(out_path, to_jsonable(message))
        result = replace(result, data_sha256=file_sha256(out.temporary(target)))
        out.json(result.sidecar, result.to_json())
    return result


def run_sample(
    robot: Robot | str,
    trajectory_path: str | os.PathLike,
    out_path: str | os.PathLike,
    settings: SampleSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> SampleResult:
    """Sample the trajectory, write ``out_path`` and its sidecar and say what it holds."""
    say = progress or (lambda _msg: None)
    s = with_changes(SampleSettings, settings, changes)
    sidecar = check_out(out_path, trajectory_path, s)
    robot = resolve_robot(robot)
    trajectory, data = read_trajectory(robot, trajectory_path, s)
    allowed = check_trajectory_for(robot, trajectory, str(trajectory_path),
                                   s.allow_limit_violation, accel_limit=s.accel_limit,
                                   collision=clearance_checker(robot, data.get("collision")))
    samples = sample_trajectory(trajectory, float(s.rate), robot.joint_names, int(s.periods),
                                model=robot.model)
    columns = samples.columns() if s.format == "csv" else None
    column_map = parse_column_map(s.columns)
    if column_map is not None:
        columns = column_map.export(columns, robot.joint_names, order=robot.column_order)
    result = SampleResult(
        out=str(out_path), rows=int(samples.t.shape[0]), rate=float(s.rate),
        duration=float(samples.t[-1]), format=s.format, rest_pose=samples.q[0],
        robot=robot_source(robot), joint_names=robot.joint_names,
        trajectory=str(trajectory_path), trajectory_kind=str(data.get("kind", "fourier")),
        inputs=inputs_record([trajectory_path, robot.urdf_path, column_file(s.columns)]),
        settings=sample_settings(s, column_map),
        limit_violations=tuple(violations_record(allowed)) or None,
        software=software_versions(), sidecar=sidecar)
    result = write_sample(result, out_path, samples, columns, allowed)
    say(f"sample: {result.rows} rows at {s.rate:g} Hz, wrote {out_path} and {sidecar}")
    return result


def column_file(spec: Any) -> str | None:
    """The JSON file a ``columns`` map was read from (an input), None for an inline map."""
    if not isinstance(spec, str):
        return None
    path = Path(spec.strip())
    try:
        return str(path) if path.is_file() else None
    except OSError:  # an inline map too long for a file name
        return None


def sample_settings(s: SampleSettings, column_map: Any) -> dict[str, Any]:
    """The settings the file was sampled with, as its sidecar records them."""
    return {"rate": float(s.rate), "periods": int(s.periods), "format": s.format,
            "columns": None if column_map is None else column_map.to_dict(),
            "allow_limit_violation": bool(s.allow_limit_violation),
            "accel_limit": s.accel_limit, "units": {"rate": "Hz", "accel_limit": "rad/s^2"}}
