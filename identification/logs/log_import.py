"""Robot logs as they are recorded: jittery time stamps, gaps, currents, windows, runs.

A log is a CSV (header row; ``,``, ``;`` or tab separated; ``#`` lines skipped) or
NPZ file with a time column ``t`` (s), positions ``q_<joint>`` (rad), optional
measured velocities ``dq_<joint>`` (rad/s) and accelerations ``ddq_<joint>``
(rad/s^2), and joint torques ``tau_<joint>`` (N m) or motor currents
``current_<joint>`` (A). Other columns are ignored. ``import_logs`` turns any
number of them into uniformly sampled segments (``ExperimentData``) that
``identification.logs.data.prepare`` can filter and differentiate, and a summary:

- **Missing values** (empty fields or NaN, as in a log merged from streams at different
  rates): the rows without a value in every used column are dropped and counted.
- **Time stamps.** Two kinds of jitter: samples taken at irregular times and stamped
  right, or samples taken on a regular clock and stamped with noise (a logger stamping
  on arrival). Stamps that scatter around a regular clock (99 % within 0.45 step,
  uncorrelated) are taken as the second kind and replaced by the fitted clock; otherwise the
  stamps are trusted (``stamps`` chooses). Repeated stamps are dropped (the first
  sample kept) and counted;
  a decreasing stamp is an error naming the line. A step longer than
  ``gap_factor`` median steps is a gap: the file is split there into segments, which
  are never interpolated or filtered across. Each segment is resampled onto a
  uniform grid (cubic spline through the samples; the grid step is the median step,
  or ``1 / rate``; a rate below the log's is preceded by a low-pass at 0.4 x the new
  rate, so noise does not fold into the band). The summary gives the original step
  statistics. Positions that jump by more than pi between two samples (angles
  wrapped to +-pi) are unwrapped.
- **Currents.** ``tau_j = gain_j current_j`` with the drive gains (N m per A on the
  joint side: torque constant times gear ratio). ``tau_`` columns are preferred when
  both kinds are present unless ``torque_source="current"``.
- **Windows.** ``run.csv@T0:T1`` keeps ``T0 <= t <= T1`` (the file's own seconds;
  either side may be omitted).
- **Several files.** Each file is read, trimmed, split and resampled on its own.
"""

from __future__ import annotations

import io
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from identification.io.json_file import read_json_object
from identification.io.table_reader import side_by_side
from identification.logs.column_map import ColumnMap
from identification.logs.data import ExperimentData

DEFAULT_GAP_FACTOR = 5.0  # a step longer than 5 median steps splits the file
TORQUE_SOURCES = ("auto", "tau", "current")
STAMP_MODES = ("auto", "measured", "clock")
MIN_STEP, MAX_STEP = 1e-5, 1.0  # s: median time steps of a log in seconds (100 kHz to 1 Hz)
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_WINDOW = re.compile(rf"^\s*({_NUMBER})?\s*:\s*({_NUMBER})?\s*$")


# ---------------------------------------------------------------- data specs


@dataclass(frozen=True)
class DataSpec:
    """A data file and an optional time window ``[t_start, t_end]`` (s, None: open)."""

    path: Path
    t_start: float | None = None
    t_end: float | None = None

    @property
    def text(self) -> str:
        """``path`` or ``path@T0:T1`` as the user wrote it (normalised)."""
        if self.t_start is None and self.t_end is None:
            return str(self.path)
        start = "" if self.t_start is None else f"{self.t_start:g}"
        end = "" if self.t_end is None else f"{self.t_end:g}"
        return f"{self.path}@{start}:{end}"


def parse_data_spec(spec: str | os.PathLike | DataSpec) -> DataSpec:
    """``file``, ``file@T0:T1``, ``file@T0:`` or ``file@:T1`` (seconds) as a ``DataSpec``.

    A name that contains ``@`` but no valid window after the last one is taken as a
    plain file name if that file exists; otherwise it is an error.
    """
    if isinstance(spec, DataSpec):
        return spec
    text = os.fspath(spec)
    if "@" in text:
        name, _, window = text.rpartition("@")
        match = _WINDOW.match(window)
        if match is None:
            if Path(text).exists():
                return DataSpec(Path(text))
            raise ValueError(
                f"{text}: the time window after '@' must be T0:T1 in seconds (either side may "
                "be omitted), e.g. run.csv@2.5:30"
            )
        start = float(match.group(1)) if match.group(1) is not None else None
        end = float(match.group(2)) if match.group(2) is not None else None
        if start is not None and end is not None and not end > start:
            raise ValueError(f"{text}: the window's end {end:g} s is not after its start "
                             f"{start:g} s")
        return DataSpec(Path(name), start, end)
    return DataSpec(Path(text))


# ---------------------------------------------------------------- drive gains


def parse_drive_gains(
    value: str | os.PathLike | Sequence[float] | dict[str, float] | None,
    joint_names: Sequence[str],
) -> np.ndarray | None:
    """Drive gains (N m per A, joint side), one per joint in ``joint_names`` order.

    ``value``: a list of numbers, a string ``"G1,...,Gn"``, a dict ``{joint: gain}``,
    or the path of a JSON file holding such a dict (or ``{"drive_gains": dict}``).
    Every gain must be finite and positive; one-line ValueError otherwise.
    """
    if value is None:
        return None
    names = list(joint_names)
    where = "drive gains"
    if isinstance(value, os.PathLike) or (isinstance(value, str) and (
            value.strip().lower().endswith(".json") or Path(value).is_file())):
        where = f"{value}"
        data = read_json_object(value, "drive-gains file")
        value = data.get("drive_gains", data)
        if not isinstance(value, dict):
            raise ValueError(f"{where}: expected a JSON object {{joint: gain}}")
    if isinstance(value, dict):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise ValueError(f"{where}: '{unknown[0]}' is not a joint of the robot "
                             f"(joints: {', '.join(names)})")
        missing = [j for j in names if j not in value]
        if missing:
            raise ValueError(f"{where}: no gain for joint '{missing[0]}' "
                             f"(give one per joint: {', '.join(names)})")
        raw: list[Any] = [value[j] for j in names]
    elif isinstance(value, str):
        raw = [part.strip() for part in value.split(",") if part.strip()]
    else:
        raw = list(value)
    gains = []
    for item in raw:
        try:
            gains.append(float(item))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {item!r} is not a number (N m per A)") from exc
    if len(gains) != len(names):
        raise ValueError(f"{where}: {len(gains)} gains for {len(names)} joints "
                         f"({', '.join(names)}); give one per joint, N m per A")
    array = np.asarray(gains, dtype=float)
    bad = np.flatnonzero(~np.isfinite(array) | (array <= 0))
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"{where}: the gain of joint '{names[j]}' must be positive and finite "
                         f"(N m per A), got {array[j]:g}")
    return array


# ---------------------------------------------------------------- reading


TOOLKIT_COLUMN = re.compile(r"^(t|(q|dq|ddq|tau|current)_.+)$")  # names the import reads


def _delimiter(header: str) -> str | None:
    """The header's field separator: ``,``, ``;`` or tab, else None (runs of white space)
    when the header has several words."""
    for candidate in (",", ";", "\t"):
        if candidate in header:
            return candidate
    return None if len(header.split()) > 1 else ","


def _split(line: str, sep: str | None) -> list[str]:
    return line.split(sep) if sep is not None else line.split()


def _read_plain_csv(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray] | None:
    """A plain CSV (a header, then one full row of numbers per line: no comment, blank or
    incomplete lines) read in blocks by ``table_reader.read_csv``, memory the table plus
    one block; None for anything else, which the text path below reads (and explains)."""
    from identification.io.table_reader import read_csv

    try:
        table = read_csv(path, note=lambda _message: None)
    except (ValueError, OSError):
        return None
    columns = table.columns
    n = len(next(iter(columns.values())))
    # every line a row (the reader counted the lines): then row k is file line k + 2
    if table.lines != n or any(name.startswith("#") for name in columns):
        return None
    return columns, np.arange(2, n + 2)


def read_table(path: str | os.PathLike, needed: Callable[[str], bool] | None = None,
               ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns of a CSV or NPZ log and the file line (CSV) or sample number (NPZ) of
    each row; one-line ValueError naming the file and line on a bad row. A CSV column
    whose first value is not a number (a joint name, a status word) is left out unless
    ``needed(name)`` (default: the toolkit's own names, ``t``, ``q_<joint>``...), which
    makes it an error naming the line and column."""
    needed = needed or (lambda name: bool(TOOLKIT_COLUMN.match(name)))
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: data file not found")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from identification.io.table_reader import read_npz

        columns = read_npz(path, needed).columns
        lengths = {len(v) for k, v in columns.items() if needed(k)}
        if len(lengths) > 1:
            raise ValueError(f"{path}: arrays have different lengths {sorted(lengths)}")
        n = lengths.pop() if lengths else 0
        # arrays of another length the import does not read (settings, a calibration)
        columns = {k: v for k, v in columns.items() if len(v) == n}
        return columns, np.arange(1, n + 1)
    if suffix not in (".csv", ".txt", ".tsv"):
        raise ValueError(f"{path}: unknown data format '{path.suffix}' (use .csv or .npz)")
    fast = _read_plain_csv(path)
    if fast is not None:
        return fast
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a text CSV file") from exc
    lines = [(n + 1, line) for n, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: empty file (expected a header of column names)")
    sep = _delimiter(lines[0][1])
    names = [name.strip().strip('"') for name in _split(lines[0][1], sep)]
    if any(not name for name in names):
        raise ValueError(f"{path}: line {lines[0][0]}: the header has an empty column name")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"{path}: column '{duplicates[0]}' appears more than once")
    body = lines[1:]
    if not body:
        raise ValueError(f"{path}: no data rows")
    text_rows = [line for _, line in body]
    if sep is not None and any(sep + sep in line or line.rstrip().endswith(sep)
                               or line.lstrip().startswith(sep) for line in text_rows):
        # empty fields (a log merged from several streams): NaN
        text_rows = [sep.join(f if f.strip() else "nan" for f in line.split(sep))
                     for line in text_rows]
    first = _split(text_rows[0], sep)
    numeric = list(range(len(names)))
    if len(first) == len(names):  # text columns the import does not read are left out
        numeric = [i for i in numeric if needed(names[i]) or _is_number(first[i])]
    table = _numeric_table(path, names, body, text_rows, sep, numeric, needed)
    return ({names[i]: table[:, k] for k, i in enumerate(numeric)},
            np.array([n for n, _ in body]))


def _numeric_table(path: Path, names: list[str], body: list[tuple[int, str]],
                   text_rows: list[str], sep: str | None, numeric: list[int],
                   needed: Callable[[str], bool]) -> np.ndarray:
    """The ``numeric`` columns (updated in place) of the text rows as one table. A column
    the import does not need that holds a non-number further down is left out too; one
    it needs is an error naming the line and column, as is a row of the wrong length."""
    while True:
        try:
            table = np.loadtxt(io.StringIO("\n".join(text_rows)), delimiter=sep, ndmin=2,
                               dtype=float, comments=None, usecols=numeric)
            if table.shape[1] == len(numeric) and len(_split(text_rows[0], sep)) == len(names):
                return table
            raise ValueError("wrong number of columns")
        except ValueError as exc:
            bad = _first_bad_field(path, names, body, text_rows, sep, numeric)
            if bad is None:
                raise ValueError(f"{path}: unreadable data rows") from exc
            line_no, column, value = bad
            if needed(names[column]):
                raise ValueError(f"{path}: line {line_no}, column {names[column]}: "
                                 f"{value.strip()!r} is not a number") from exc
            numeric.remove(column)


def _first_bad_field(path: Path, names: list[str], body: list[tuple[int, str]],
                     text_rows: list[str], sep: str | None,
                     numeric: list[int]) -> tuple[int, int, str] | None:
    """(file line, column, text) of the first non-number among the ``numeric`` columns,
    None if there is none; a one-line ValueError for a row of the wrong length."""
    for (line_no, _), line in zip(body, text_rows, strict=True):
        fields = _split(line, sep)
        if len(fields) != len(names):
            raise ValueError(f"{path}: line {line_no} has {len(fields)} values, the header "
                             f"has {len(names)} columns")
        for i in numeric:
            if not _is_number(fields[i]):
                return line_no, i, fields[i]
    return None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------- time stamps


@dataclass
class StepStatistics:
    """Statistics of the original time steps (s) of a file (after the window)."""

    median: float
    mean: float
    std: float
    min: float
    max: float
    p01: float
    p99: float

    @classmethod
    def of(cls, steps: np.ndarray) -> StepStatistics:
        """From the positive steps (s)."""
        return cls(float(np.median(steps)), float(np.mean(steps)), float(np.std(steps)),
                   float(np.min(steps)), float(np.max(steps)),
                   float(np.percentile(steps, 1)), float(np.percentile(steps, 99)))

    def to_dict(self) -> dict[str, float]:
        """JSON-able values (s)."""
        return dict(self.__dict__)


def resample(t: np.ndarray, values: np.ndarray, t_uniform: np.ndarray) -> np.ndarray:
    """``values`` (n, k) at times ``t`` (increasing) interpolated at ``t_uniform``: a cubic
    spline (not-a-knot) through the samples, linear with fewer than 4 samples."""
    if t.shape == t_uniform.shape and np.allclose(t, t_uniform, rtol=0, atol=1e-12):
        return values.copy()
    if t.shape[0] < 4:
        return np.column_stack([np.interp(t_uniform, t, values[:, k])
                                for k in range(values.shape[1])])
    from scipy.interpolate import CubicSpline

    return CubicSpline(t, values, axis=0)(t_uniform)


def uniform_grid(t_start: float, t_end: float, rate: float) -> np.ndarray:
    """``t_start + k / rate`` for every k with the time <= ``t_end`` (s)."""
    n = int(math.floor((t_end - t_start) * rate + 1e-6)) + 1
    return t_start + np.arange(n) / rate


def regular_clock(t: np.ndarray, step: float) -> tuple[np.ndarray | None, float]:
    """The times of a regular clock ``a + k b`` fitted to stamps ``t`` (s), if the stamps
    scatter around one (99 % of them within 0.45 step, uncorrelated from one sample to the
    next: samples taken at a fixed rate, stamped with noise, e.g. on arrival), else None;
    and the RMS scatter (s).

    Missing samples are allowed (k skips); a random walk of the steps (samples really
    taken at irregular times) drifts away from any line and gives None.
    """
    # The phase of the clock from the circular mean of the stamps modulo the step, then a
    # line fitted over a span doubling from 64 samples (a rate error cannot drift by half
    # a step before the fit corrects it).
    n = t.shape[0]
    span = min(n, 64)
    head = t[:span] - t[0]
    # the clock's step: the sharpest comb over the first samples, within 5 % of the median
    candidates = float(step) * (1.0 + np.linspace(-0.05, 0.05, 401))
    comb = np.abs(np.exp(2j * np.pi * head[None, :] / candidates[:, None]).mean(axis=1))
    b = float(candidates[int(np.argmax(comb))])
    phase = np.angle(np.mean(np.exp(2j * np.pi * head / b)))
    a = float(t[0] + phase * b / (2 * np.pi))
    while True:
        k = np.rint((t[:span] - a) / b)
        if np.any(np.diff(k) <= 0):
            return None, float("nan")
        design = np.column_stack([np.ones_like(k), k])
        (a, b), *_ = np.linalg.lstsq(design, t[:span], rcond=None)
        if span == n:
            break
        span = min(n, 2 * span)
    k = np.rint((t - a) / b)
    residual = t - (a + b * k)
    scatter = float(np.sqrt(np.mean(residual**2)))
    centred = residual - residual.mean()
    energy = float(centred @ centred)
    # stamp noise is uncorrelated from sample to sample; a random walk of the steps is not
    correlation = float(centred[1:] @ centred[:-1]) / energy if energy > 0 else 0.0
    if np.percentile(np.abs(residual), 99) >= 0.45 * b or correlation > 0.5:
        return None, scatter
    return a + b * k, scatter


def split_at_gaps(t: np.ndarray, gap: float) -> list[slice]:
    """Slices of ``t`` between steps longer than ``gap`` (s)."""
    cuts = np.flatnonzero(np.diff(t) > gap) + 1
    bounds = [0, *cuts.tolist(), t.shape[0]]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


# ---------------------------------------------------------------- import


@dataclass
class LogImport:
    """Uniform segments of one or more logs, the file each came from, and a summary."""

    segments: list[ExperimentData]
    segment_files: list[int]  # index into ``files`` per segment
    files: list[dict[str, Any]]  # per-file summary, in input order
    summary: dict[str, Any] = field(default_factory=dict)


def _stack(columns: dict[str, np.ndarray], prefix: str, joints: list[str], where: str
           ) -> np.ndarray | None:
    present = [f"{prefix}_{j}" in columns for j in joints]
    if not any(present):
        return None
    if not all(present):
        raise ValueError(f"{where}: missing column {prefix}_{joints[present.index(False)]}")
    return side_by_side([columns[f"{prefix}_{j}"] for j in joints])


def _joints(columns: dict[str, np.ndarray], joint_names: Sequence[str] | None, where: str
            ) -> list[str]:
    file_joints = [name[2:] for name in columns if name.startswith("q_")]
    if not file_joints:
        raise ValueError(f"{where}: no q_<joint> columns")
    if joint_names is None:
        return file_joints
    joints = list(joint_names)
    unknown = [j for j in file_joints if j not in joints]
    if unknown:
        raise ValueError(f"{where}: joint '{unknown[0]}' (column q_{unknown[0]}) is not a joint "
                         f"of the robot (joints: {', '.join(joints)})")
    missing = [j for j in joints if j not in file_joints]
    if missing:
        raise ValueError(f"{where}: missing column q_{missing[0]}")
    return joints


def _torques(columns: dict[str, np.ndarray], joints: list[str], gains: np.ndarray | None,
             torque_source: str, where: str) -> tuple[np.ndarray, str]:
    tau = _stack(columns, "tau", joints, where)
    current = _stack(columns, "current", joints, where)
    if torque_source not in TORQUE_SOURCES:
        raise ValueError(f"unknown torque source '{torque_source}' "
                         f"(choose from {', '.join(TORQUE_SOURCES)})")
    use_current = torque_source == "current" or (torque_source == "auto" and tau is None)
    if not use_current:
        if tau is None:
            raise ValueError(f"{where}: missing column tau_{joints[0]}")
        return tau, "tau"
    if current is None:
        raise ValueError(f"{where}: missing column tau_{joints[0]} (or current_{joints[0]} "
                         "with drive gains)")
    if gains is None:
        raise ValueError(f"{where}: has current_ columns but no drive gains: add --drive-gains "
                         "G1,...,Gn (N m per A on the joint side, one per joint) or a JSON file "
                         "{\"joint\": gain}")
    if gains.shape != (len(joints),):
        raise ValueError(f"{where}: {gains.size} drive gains for {len(joints)} joints")
    return current * gains, "current x drive gain"


def _complete_rows(columns: dict[str, np.ndarray], used: list[str], rows: np.ndarray,
                   where: str, npz: bool) -> np.ndarray:
    """Rows where every used column has a value (missing values are NaN, e.g. a log merged
    from streams at different rates); an infinite value or an empty column is an error."""
    complete = np.ones(len(rows), dtype=bool)
    for name in used:
        values = columns[name]
        bad = np.flatnonzero(np.isinf(values))
        if bad.size:
            at = f"sample {rows[bad[0]]}" if npz else f"line {rows[bad[0]]}"
            raise ValueError(f"{where}: inf in column {name} at {at}")
        missing = np.isnan(values)
        if missing.all():
            raise ValueError(f"{where}: column {name} has no values")
        complete &= ~missing
    if np.count_nonzero(complete) < 2:
        raise ValueError(f"{where}: fewer than 2 rows have a value in every used column "
                         f"({', '.join(used[:4])}{', ...' if len(used) > 4 else ''})")
    return complete


def import_log(
    spec: str | os.PathLike | DataSpec,
    joint_names: Sequence[str] | None = None,
    rate: float | None = None,
    drive_gains: np.ndarray | None = None,
    torque_source: str = "auto",
    gap_factor: float = DEFAULT_GAP_FACTOR,
    stamps: str = "auto",
    column_map: ColumnMap | None = None,
) -> tuple[list[ExperimentData], dict[str, Any]]:
    """One log as uniform segments plus its summary (see the module docstring).

    ``rate`` (Hz): the resampling rate (default: 1 / median step). ``drive_gains``:
    from ``parse_drive_gains``. ``gap_factor``: steps longer than this many median
    steps split the file. ``stamps``: ``measured`` (the samples were taken at the
    stamped times), ``clock`` (taken on a regular clock, stamped with noise: the
    stamps are replaced by the fitted clock, ``regular_clock``) or ``auto`` (clock
    when the stamps fit one, else measured). ``column_map``: the file's own column
    names and units (``identification.logs.column_map``; templates need ``joint_names``).
    """
    if stamps not in STAMP_MODES:
        raise ValueError(f"unknown time-stamp mode '{stamps}' (choose from "
                         f"{', '.join(STAMP_MODES)})")
    spec = parse_data_spec(spec)
    where = str(spec.path)
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"resampling rate must be positive (Hz), got {rate}")
    if not (math.isfinite(gap_factor) and gap_factor > 1):
        raise ValueError(f"gap factor must be > 1 median step, got {gap_factor}")
    sources: set[str] = set()
    if column_map is not None:
        if joint_names is None and any("{" in e.target for e in column_map.entries):
            raise ValueError(f"{where}: column map: per-joint templates need the robot's "
                             "joint names")
        sources = {source for source, _ in column_map.resolve(list(joint_names or [])).values()}
    columns, rows = read_table(spec.path, lambda name: bool(TOOLKIT_COLUMN.match(name))
                               or name in sources)
    npz = spec.path.suffix.lower() == ".npz"
    if column_map is not None:
        columns = column_map.apply(columns, list(joint_names or []), where)
    if "t" not in columns:
        raise ValueError(f"{where}: missing column t (time stamps, s)")
    joints = _joints(columns, joint_names, where)
    used = ["t"] + [f"{p}_{j}" for p in ("q", "dq", "ddq", "tau", "current") for j in joints
                    if f"{p}_{j}" in columns]
    complete = _complete_rows(columns, used, rows, where, npz)
    incomplete = int(np.count_nonzero(~complete))
    if incomplete:
        columns = {k: v[complete] for k, v in columns.items()}
        rows = rows[complete]
    t = columns["t"]
    line = "sample" if npz else "line"
    steps = np.diff(t)
    back = np.flatnonzero(steps < 0)
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(f"{where}: time goes backwards at {line} {rows[k]} "
                         f"(t = {t[k]:.9g} s after {t[k - 1]:.9g} s)")
    keep = np.concatenate([[True], steps > 0])
    repeated = int(np.count_nonzero(~keep))
    q = _stack(columns, "q", joints, where)
    dq = _stack(columns, "dq", joints, where)
    ddq = _stack(columns, "ddq", joints, where)
    if ddq is not None and dq is None:
        raise ValueError(f"{where}: has ddq_ columns but no dq_ columns")
    tau, torque_from = _torques(columns, joints, drive_gains, torque_source, where)
    t_all = (t[0], t[-1])
    rows_read = int(len(columns["t"]))
    del columns  # the signals hold what is used (views of the table when they can)
    inside = keep
    if spec.t_start is not None:
        inside = inside & (t >= spec.t_start)
    if spec.t_end is not None:
        inside = inside & (t <= spec.t_end)
    if np.count_nonzero(inside) < 2:
        raise ValueError(f"{spec.text}: the window keeps {np.count_nonzero(inside)} samples: it "
                         f"is outside the data (t from {t_all[0]:.6g} to {t_all[1]:.6g} s)")
    every = bool(inside.all())  # then no copies: the signals as read

    def within(values: np.ndarray) -> np.ndarray:
        return values if every else values[inside]

    t = within(t)
    q = within(q)
    # a joint cannot move pi in one step (per joint: small temporaries)
    unwrapped = [joints[j] for j in range(q.shape[1])
                 if np.any(np.abs(np.diff(q[:, j])) > math.pi)]
    if unwrapped:
        q = np.unwrap(q, axis=0)
    signals = {"q": q, "tau": within(tau)}
    if dq is not None:
        signals["dq"] = within(dq)
    if ddq is not None:
        signals["ddq"] = within(ddq)
    del tau, dq, ddq
    steps = np.diff(t)
    stats = StepStatistics.of(steps)
    if not MIN_STEP <= stats.median <= MAX_STEP:
        # a 100 Hz - 1 kHz log stamped in ms, us or ns (steps of 1-10, 1e3-1e4, 1e6-1e7)
        hint = next((f"; in {unit}? --columns 't=<its column>*{factor}'" for unit, factor, low
                     in (("ns", "1e-9", 1e5), ("us", "1e-6", 100.0), ("ms", "1e-3", MAX_STEP))
                     if stats.median > low), "")
        raise ValueError(f"{where}: the median time step is {stats.median:.6g} in column t: t "
                         f"must be in seconds (a log between 1 Hz and 100 kHz){hint}")
    gap = gap_factor * stats.median
    pieces = split_at_gaps(t, gap)
    grid_rate = float(rate) if rate is not None else 1.0 / float(np.median(
        steps[steps <= gap]))
    origin = t[0]
    original_rate = 1.0 / stats.median
    anti_alias = rate is not None and rate < 0.8 * original_rate
    segments: list[ExperimentData] = []
    segment_info = []
    clock_used: list[bool] = []
    clock_scatter: list[float] = []
    uniform_already = rate is None and stats.max - stats.min <= 1e-6 * stats.median
    for number, piece in enumerate(pieces):
        t_piece = t[piece] - origin
        if t_piece.shape[0] < 2:
            segment_info.append({"t_start": float(t_piece[0] + origin),
                                 "t_end": float(t_piece[-1] + origin), "rows": 1,
                                 "dropped": "a single sample between gaps"})
            continue
        if stamps != "measured" and not uniform_already and t_piece.shape[0] >= 8:
            clock, scatter = regular_clock(t_piece, stats.median)
            if clock is None and stamps == "clock":
                raise ValueError(f"{where}: the time stamps do not scatter around a regular "
                                 f"clock (RMS {scatter:.3g} s from the best one); use the "
                                 "measured stamps")
            clock_used.append(clock is not None)
            clock_scatter.append(scatter)
            if clock is not None:
                t_piece = clock
        if uniform_already:
            grid = t_piece
        else:
            grid = uniform_grid(t_piece[0], t_piece[-1], grid_rate)
        raw = {k: v[piece] for k, v in signals.items()}
        if anti_alias and t_piece.shape[0] > 30:  # no noise folded into the lower rate
            from identification.signal.filters import lowpass

            raw = {k: lowpass(v, original_rate, 0.4 * float(rate)) for k, v in raw.items()}
        # already uniform: the samples as they are (views, not copies)
        values = raw if uniform_already else {k: resample(t_piece, v, grid)
                                              for k, v in raw.items()}
        source = where if len(pieces) == 1 else f"{where} (segment {number + 1})"
        segments.append(ExperimentData(
            t=grid + origin, q=values["q"], tau=values["tau"], joint_names=joints,
            dq=values.get("dq"), ddq=values.get("ddq"), source=source))
        segment_info.append({"t_start": float(grid[0] + origin),
                             "t_end": float(grid[-1] + origin), "rows": int(grid.shape[0])})
    gaps = [{"after_t": float(t[p.stop - 1]), "length_s": float(t[p.stop] - t[p.stop - 1])}
            for p in pieces[:-1]]
    summary = {
        "file": str(spec.path),
        "window": None if (spec.t_start is None and spec.t_end is None)
        else [spec.t_start, spec.t_end],
        "rows_read": rows_read,
        "rows_in_window": int(t.shape[0]),
        "repeated_stamps_dropped": repeated,
        "incomplete_rows_dropped": incomplete,
        "original_steps_s": stats.to_dict(),
        "gap_threshold_s": float(gap),
        "gaps": gaps,
        "resampled": not uniform_already,
        "stamps": ("clock" if clock_used and all(clock_used) else
                   "clock in part" if any(clock_used) else "measured"),
        "stamp_scatter_s": (float(np.max([c for c in clock_scatter if np.isfinite(c)]))
                            if any(np.isfinite(c) for c in clock_scatter) else None),
        "anti_alias_cutoff_hz": 0.4 * float(rate) if anti_alias else None,
        "unwrapped_joints": unwrapped,
        "rate_hz": float(grid_rate),
        "segments": segment_info,
        "torque_source": torque_from,
        "column_map": column_map.to_dict() if column_map is not None else None,
        "velocity_source": "measured (dq_ columns)" if "dq" in signals else "estimated",
        "acceleration_source": "measured (ddq_ columns)" if "ddq" in signals else "estimated",
    }
    if not segments:
        raise ValueError(f"{where}: no two consecutive samples closer than the gap threshold "
                         f"{gap:.6g} s")
    return segments, summary


def import_logs(
    specs: Sequence[str | os.PathLike | DataSpec],
    joint_names: Sequence[str] | None = None,
    rate: float | None = None,
    drive_gains: np.ndarray | None = None,
    torque_source: str = "auto",
    gap_factor: float = DEFAULT_GAP_FACTOR,
    stamps: str = "auto",
    column_map: ColumnMap | None = None,
) -> LogImport:
    """Every log of ``specs`` (``import_log`` each, on its own), segments in order."""
    if not specs:
        raise ValueError("no data file given")
    segments: list[ExperimentData] = []
    segment_files: list[int] = []
    files = []
    joints = list(joint_names) if joint_names is not None else None
    for index, spec in enumerate(specs):
        pieces, summary = import_log(spec, joints, rate, drive_gains, torque_source, gap_factor,
                                     stamps, column_map)
        joints = pieces[0].joint_names if joints is None else joints
        segments += pieces
        segment_files += [index] * len(pieces)
        files.append(summary)
    summary = {"n_files": len(files), "n_segments": len(segments),
               "rows": int(sum(s.n_samples for s in segments))}
    return LogImport(segments, segment_files, files, summary)
