"""How a robot's log is read, shared by the stages that read logs (identify, validate).

``LogSettings`` says how: the log's own column names and units (a column map), the
resampling rate, the gap that splits a log, the time stamps, the drive gains of
``current_`` columns, the torque source and the velocity source; it is checked once when
made. A time window belongs to its file: ``file@T0:T1`` in the data paths (``data_specs``).
``read_logs`` reads every log (``identification.logs.log_import``: jittery stamps
resampled, gaps split, currents turned into torques), chooses each joint's velocity source,
plans the segments (``identification.logs.segments.plan_segments``) and warns about data
beyond the robot's limits (wrong units), positions that jump faster than the velocity limit
allows, and torques that explain no gravity (zero, or of the wrong sign);
``read_rows`` reads them for validate (the rows as logged beside the uniform segments;
validate estimates its own states).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hubo_arm.input_checks import warn_always, warn_data_limits, warn_gravity, warn_position_jumps
from hubo_arm.robot import Robot, load_robot
from hubo_arm.settings import check_choice, is_number
from identification.errors import DataError, InputError
from identification.io.table_reader import is_number as number_text
from identification.logs.column_map import parse_column_map
from identification.logs.log_import import (
    DEFAULT_GAP_FACTOR,
    JUMP_FLOOR,
    DataSpec,
    LogImport,
    import_logs,
    parse_data_spec,
    parse_drive_gains,
)
from identification.logs.segments import PlannedSegments, plan_segments, segments_velocity_noise
from identification.logs.sensor_checks import warn_sensors
from identification.logs.velocity_source import (
    choose_velocity_source,
    file_sources,
    velocity_sources_text,
)
from identification.streaming.stream import derivative_sources

Stamps = Literal["auto", "measured", "clock"]  # identification.logs.log_import.STAMP_MODES
TorqueSource = Literal["auto", "tau", "current"]  # log_import.TORQUE_SOURCES
VelocitySource = Literal["auto", "measured", "positions"]  # velocity_source.VELOCITY_SOURCES


@dataclass(frozen=True)
class LogSettings:
    """How a log is read (SI units).

    ``columns``: the log's own column names and units (inline
    ``q_{joint}=their_q_{index}*factor,...``, a dict or a JSON file;
    ``identification.logs.column_map``); ``rate`` (Hz): resample at this rate (None: the
    median step); ``gap_factor``: a step longer than that many median steps splits a file;
    ``stamps``: auto, measured or clock (``identification.logs.log_import``);
    ``drive_gains`` (N m per A; list, "G1,...,Gn", a dict or a JSON file) turn ``current_``
    columns into torques; ``torque_source``: auto (tau_ when present), tau or current;
    ``velocity_source``: auto (per joint, the measured dq_ or the positions, whichever
    leaves less noise), measured or positions (``identification.logs.velocity_source``).
    """

    columns: Any = None
    rate: float | None = None  # Hz
    gap_factor: float = DEFAULT_GAP_FACTOR
    stamps: Stamps = "auto"
    drive_gains: Any = None  # N m per A
    torque_source: TorqueSource = "auto"
    velocity_source: VelocitySource = "auto"

    def __post_init__(self) -> None:
        if self.rate is not None and not (is_number(self.rate) and self.rate > 0):
            raise InputError(f"resampling rate must be a positive number of Hz, got {self.rate}",
                             value=self.rate)
        if not (is_number(self.gap_factor) and self.gap_factor > 1):
            raise InputError(f"gap factor must be a number of median steps > 1, got "
                             f"{self.gap_factor}", value=self.gap_factor)
        check_choice("time-stamp mode", self.stamps, Stamps)
        check_choice("torque source", self.torque_source, TorqueSource)
        check_choice("velocity source", self.velocity_source, VelocitySource)
        parse_column_map(self.columns)  # a one-line error for a malformed map

    def input_files(self) -> list[Path]:
        """The files the settings name (a drive-gains or column-map JSON file), for the
        stage files' ``inputs``."""
        return [Path(value) for value in (self.drive_gains, self.columns)
                if isinstance(value, (str, os.PathLike)) and names_file(value)]


def names_file(value: str | os.PathLike) -> bool:
    """True when an option's text names a file (a JSON file, or any existing file), as
    ``parse_drive_gains`` and ``parse_column_map`` read it, not an inline value."""
    if isinstance(value, os.PathLike):
        return True
    try:
        return value.strip().lower().endswith(".json") or Path(value).is_file()
    except OSError:  # a long inline value no file system takes as a name
        return False


def typed_joints(robot: Robot) -> list[str]:
    """The robot's joints in the order they were named (``load_robot(joints=...)``, as
    typed in ``--joints``), else in the robot's order: a positional per-joint list
    (``--drive-gains G1,...,Gn``, ``--friction-offset F1,...,Fn``) pairs its k-th value with
    the k-th of them."""
    given = robot.joints if robot.urdf_joints is not None else None
    if given is None or sorted(given) != sorted(robot.joint_names):
        return robot.joint_names
    return list(given)


def in_robot_order(value: Any, robot: Robot) -> Any:
    """A positional per-joint list (``"F1,...,Fn"`` or a sequence of n numbers, one per
    joint as named, ``typed_joints``) in the robot's joint order; any other value (one
    number, a dict, a file, a list of another length: the stage explains it) as given."""
    typed = typed_joints(robot)
    if value is None or typed == robot.joint_names or isinstance(value, (dict, os.PathLike)):
        return value
    if isinstance(value, str):
        parts = [p.strip() for p in value.strip().removesuffix(",").split(",")]
    elif isinstance(value, (list, tuple, np.ndarray)):
        parts = list(value)
    else:
        return value
    if len(parts) != len(typed) or not all(
            number_text(p) if isinstance(p, str) else is_number(p) for p in parts):
        return value
    by_name = dict(zip(typed, parts, strict=True))
    ordered = [by_name[j] for j in robot.joint_names]
    return ",".join(str(p) for p in ordered) if isinstance(value, str) else ordered


def data_specs(data_path: Any) -> list[DataSpec]:
    """One or more ``file`` / ``file@T0:T1`` as DataSpecs (InputError: none given)."""
    paths = [data_path] if isinstance(data_path, (str, os.PathLike, DataSpec)) else list(data_path)
    if not paths:
        raise InputError("no data file given")
    return [parse_data_spec(p) for p in paths]


def data_text(specs: list[DataSpec]) -> str | list[str]:
    """The data files as the stage files record them: one name, or a list."""
    return specs[0].text if len(specs) == 1 else [spec.text for spec in specs]


@dataclass
class ReadLogs:
    """The logs read: the import, the planned segments (``plans.prepared`` and
    ``plans.indices``; nothing filtered yet) and the per-joint velocity noise (rad/s)."""

    imported: LogImport
    plans: PlannedSegments
    velocity_noise: np.ndarray

    @property
    def segments(self) -> list:
        return self.imported.segments

    def file_segments(self, file_index: int) -> list[int]:
        """The planned segments (indices into ``plans.prepared``) of file ``file_index``."""
        return [k for k, seg in enumerate(self.plans.indices)
                if self.imported.segment_files[seg] == file_index]

    def derivative_sources(self) -> dict[str, str]:
        """Where q, dq, ddq and tau come from (the first kept segment's, with the per-joint
        velocity choice)."""
        first = self.imported.segments[self.plans.indices[0]]
        return velocity_sources_text(
            derivative_sources(first, self.plans.prepared[0]),
            self.imported.summary.get("velocity_source", {}).get("joints"))

    def import_record(self) -> dict[str, Any]:
        """The ``import`` record of the stage files: the import summary, per-file summaries
        and the segments dropped."""
        return {**self.imported.summary, "files": self.imported.files,
                "segments_dropped": self.plans.dropped}


# rad (or m): a locked joint whose logged position spans more than this moves in the log;
# one at rest further than this from its lock pose is locked where the log holds it. The
# import's encoder-resolution floor (log_import.JUMP_FLOOR), the scale of a real encoder's
# noise and far below a pose change that matters to gravity.
LOCK_TOLERANCE = JUMP_FLOOR


def check_locked_joints(robot: Robot, logs: LogImport) -> None:
    """The joints locked by ``--joints`` whose positions the logs hold: DataError when one
    moves (spans more than ``LOCK_TOLERANCE`` over the logs); those at rest away from their
    lock pose lock the robot where the log holds them (the median, ``load_robot(lock_pose=)``;
    ``robot`` is reloaded in place). The lock pose of every locked joint (rad or m) and where
    it comes from are recorded in the import summary (``locked_joints``)."""
    if robot.urdf_joints is None or not robot.locked_at:  # no joint locked: nothing recorded
        return
    held: dict[str, list[dict[str, float]]] = {}
    files: dict[str, list[str]] = {}  # joint -> the files holding it
    for summary in logs.files:
        for joint, values in summary.get("locked_joint_positions", {}).items():
            held.setdefault(joint, []).append(values)
            files.setdefault(joint, []).append(summary["file"])
    spans = {j: (min(v["min"] for v in vs), max(v["max"] for v in vs)) for j, vs in held.items()}
    moving = [(j, hi - lo) for j, (lo, hi) in spans.items() if hi - lo > LOCK_TOLERANCE]
    if moving:
        names = ", ".join(f"{j} by {span:.3g}" for j, span in moving)
        kept = [robot.column_order[i] for i in sorted(
            robot.column_order.index(j) for j in [*robot.joint_names, *(m for m, _ in moving)])]
        keep = ("leave out --joints" if kept == robot.column_order
                else f"--joints {','.join(kept)}")
        where = " and ".join(dict.fromkeys(f for j, _ in moving for f in files[j]))
        raise DataError(
            f"{where}: the log moves joint{'s' if len(moving) > 1 else ''} "
            f"locked by --joints ({names} rad peak to peak, more than {LOCK_TOLERANCE:g}): "
            f"a locked joint would be fitted as if at rest; keep "
            f"{'them' if len(moving) > 1 else 'it'} ({keep}) or log a run where "
            f"{'they rest' if len(moving) > 1 else 'it rests'}", file=where,
            joint=moving[0][0], value=float(moving[0][1]), limit=LOCK_TOLERANCE)
    rest = {j: float(np.median([v["median"] for v in vs])) for j, vs in held.items()}
    moved = {j: q for j, q in rest.items() if abs(q - robot.locked_at.get(j, q)) > LOCK_TOLERANCE}
    if moved:
        pose = {j: q for j, q in rest.items() if j in robot.locked_at}
        reloaded = load_robot(robot.name, joints=robot.joints, lock_pose=pose)
        robot.__dict__.update(reloaded.__dict__)
    logs.summary["locked_joints"] = {
        j: {"position": q, "from": "the log (median)" if j in rest else "neutral"}
        for j, q in robot.locked_at.items()}


def warn_repeated_stamps(files: list[dict[str, Any]],
                         warn: Callable[[str], None] = warn_always) -> list[str]:
    """One warning per file whose rows repeat the stamp of the row before with other values
    (``repeated_stamps_other_values`` of its summary): those rows are dropped (the first
    of each stamp kept), which loses data or keeps a stale sample. Returns the lines."""
    lines = []
    for summary in files:
        found = summary.get("repeated_stamps_other_values")
        if not found:
            continue
        share = 100.0 * found["count"] / max(summary.get("rows_read") or 1, 1)
        lines.append(
            f"{summary['file']}: {found['count']} rows repeat the time stamp of the row before "
            f"with other values (first at {found.get('line_kind', 'line')} {found['first']}, "
            f"t = {found['time']:.6g} s; {share:.3g} % of the rows): each is dropped and the "
            "first row of the stamp kept; a clock coarser than the samples or a logging "
            "fault? fix the stamps, or map another time column (--columns 't=...')")
    for line in lines:
        warn(line)
    return lines


def read_rows(robot: Robot, specs: list[DataSpec], log: LogSettings) -> LogImport:
    """Every log as validate scores it: its uniform segments for the state estimate, each
    with its rows as logged (``import_logs(keep_rows=True)``); data beyond the robot's limits
    (wrong units) warned about; joints locked by ``--joints`` checked against the log
    (``check_locked_joints``)."""
    gains = parse_drive_gains(log.drive_gains, robot.joint_names, typed_joints(robot))
    logs = import_logs(specs, robot.joint_names, rate=log.rate, drive_gains=gains,
                       torque_source=log.torque_source, gap_factor=log.gap_factor,
                       stamps=log.stamps, column_map=parse_column_map(log.columns),
                       keep_rows=True, order=robot.urdf_joints)
    check_locked_joints(robot, logs)
    warn_sensors(logs, warn_always, use="score")  # validate fits nothing: its states
    for segment in logs.segments:
        if segment.locate is None:
            segment.locate = lambda row, t=segment.t: f"t = {t[row]:.6g} s"
        warn_data_limits(robot, segment)
    return logs


def import_for_identify(robot: Robot, specs: list[DataSpec], log: LogSettings) -> LogImport:
    """Every log read and resampled (nothing chosen or planned yet), joints locked by
    ``--joints`` checked against the log (``check_locked_joints``: ``robot`` may be locked
    again where the log holds them), with the warnings about position jumps, torques that
    explain no gravity and data beyond the robot's limits."""
    gains = parse_drive_gains(log.drive_gains, robot.joint_names, typed_joints(robot))
    logs = import_logs(specs, robot.joint_names, rate=log.rate, drive_gains=gains,
                       torque_source=log.torque_source, gap_factor=log.gap_factor,
                       stamps=log.stamps, column_map=parse_column_map(log.columns),
                       velocity_limits=robot.v_max, order=robot.urdf_joints)
    check_locked_joints(robot, logs)
    warn_repeated_stamps(logs.files)
    warn_sensors(logs, warn_always)
    warn_position_jumps(logs.files)
    for index in range(len(logs.files)):  # torques that explain no gravity, per file
        warn_gravity(robot, [seg for seg, f in zip(logs.segments, logs.segment_files,
                                                   strict=True) if f == index])
    for segment in logs.segments:  # wrong units (degrees, N mm) show as data beyond limits
        if segment.locate is None:  # resampled: the file's lines are gone, its times are not
            segment.locate = lambda row, t=segment.t: f"t = {t[row]:.6g} s"
        warn_data_limits(robot, segment)
    return logs


def plan_logs(imported: LogImport, log: LogSettings, cutoff: float | None,
              decimate: int | None, say: Callable[[str], None] | None = None) -> ReadLogs:
    """The logs as identify at ``cutoff`` (Hz) uses them: with measured velocities each
    joint's velocity source chosen (``choose_velocity_source``, stated in the import
    summary's ``velocity_source``), the segments planned. ``imported`` is left as it is."""
    logs = replace(imported, summary=dict(imported.summary))
    logs.segments, choice = choose_velocity_source(imported.segments, cutoff,
                                                   log.velocity_source)
    logs.files = file_sources(imported.files, imported.segment_files, imported.segments,
                              logs.segments, choice)
    if choice is not None:
        logs.summary["velocity_source"] = {**choice.to_dict(), "text": choice.describe()}
        if say is not None:
            say(f"{choice.describe()} (velocity noise {choice.noise_measured[0].max():.3g} "
                f"rad/s from dq_, {choice.noise_positions[0].max():.3g} rad/s from the "
                "positions, largest joint)")
    plans = plan_segments(logs.segments, cutoff=cutoff, decimate=decimate)
    return ReadLogs(logs, plans, segments_velocity_noise(logs.segments, plans))


def read_logs(robot: Robot, specs: list[DataSpec], log: LogSettings, cutoff: float | None,
              decimate: int | None, say: Callable[[str], None] | None = None) -> ReadLogs:
    """Read, resample and plan every log (``import_for_identify`` then ``plan_logs``)."""
    return plan_logs(import_for_identify(robot, specs, log), log, cutoff, decimate, say)
