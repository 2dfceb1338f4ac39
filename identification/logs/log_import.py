"""Robot logs as they are recorded: jittery time stamps, gaps, currents, windows, runs.

A log is a CSV (header row; ``,``, ``;`` or tab separated; ``#`` lines skipped) or
NPZ file with a time column ``t`` (s), positions ``q_<joint>`` (rad), optional
measured velocities ``dq_<joint>`` (rad/s) and accelerations ``ddq_<joint>``
(rad/s^2), and joint torques ``tau_<joint>`` (N m) or motor currents
``current_<joint>`` (A), under those names or through a column map (an NPZ's 2-D arrays
by column: ``positions[{index}]``); one run may be several files ``a.csv+b.csv``, and a
log without time stamps takes them from ``rate`` (``log_files``). Other columns are
ignored. ``import_logs`` turns any
number of them into uniformly sampled segments (``ExperimentData``) that
``identification.logs.data.prepare`` can filter and differentiate, and a summary:

- **Missing values** (empty fields or NaN, as in a log merged from streams at different
  rates): the rows without a value in every used column are dropped and counted.
- **Stale rows** (``keep_rows``, validate's rows): a row that repeats the row before
  exactly in every used column but the time (a logger writing its last sample again) is
  dropped and counted (``stale_rows_dropped``); a robot at rest with coarse sensors, or a
  noise-free simulation at rest, repeats rows too. Identify keeps them.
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
  statistics. Positions wrapped to +-pi (every sample within +-pi, and every jump of
  more than pi between two samples a wrap of 2 pi, after which no step exceeds pi / 2)
  are unwrapped; any other jump is kept as it is (a glitch is never made plausible).
- **Jumps.** With the velocity limits (``velocity_limits``), a position step between two
  samples larger than ``JUMP_FACTOR`` x the limit x the time step (the median step at
  least) plus ``JUMP_FLOOR`` and ``JUMP_NOISE`` standard deviations of the step noise
  the log's own positions show (``step_noise``) is flagged in the summary
  (``position_jumps``: the column, the file line or sample, the step and what the limit
  allows): an encoder glitch, or positions in the wrong unit.
- **Same data twice.** A file given twice with overlapping windows, or two files with
  the same content, is refused: stacked, the same samples would count twice and the
  standard deviations shrink as if there were twice the data. So are two files holding the
  same samples under other bytes (another export of one run): at up to
  ``FINGERPRINT_ROWS`` stamps of one inside the span of the other, the other's stamps and
  positions and torques equal to ``SAME_RELATIVE`` of their column's magnitude (rounding;
  sensor noise is far larger).
- **Currents.** ``tau_j = gain_j current_j`` with the drive gains (N m per A on the
  joint side: torque constant times gear ratio). ``tau_`` columns are preferred when
  both kinds are present unless ``torque_source="current"``.
- **Windows.** ``run.csv@T0:T1`` keeps ``T0 <= t <= T1`` (the file's own seconds, or
  seconds after its first stamp when the stamps are dates, Unix epoch; either side may be
  omitted). ``window_text`` writes one to type back.
- **Several files.** Each file is read, trimmed, split and resampled on its own.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from identification.errors import DataError, InputError, LimitError
from identification.io.json_file import read_json_object
from identification.io.table_reader import is_number, side_by_side
from identification.logs.column_map import ColumnMap
from identification.logs.data import MAX_MAGNITUDE, ExperimentData, LogRows
from identification.logs.log_files import (  # noqa: F401 - read_table, TOOLKIT_COLUMN: here too
    ABSOLUTE_STAMPS,
    TOOLKIT_COLUMN,
    array_hint,
    read_run,
    read_table,
    resample,
    split_at_gaps,
)

DEFAULT_GAP_FACTOR = 5.0  # a step longer than 5 median steps splits the file
MAX_RESAMPLED_VALUES = 100_000_000  # values of the uniform grids of one log (800 MB)
JUMP_FACTOR = 2.0  # a position step above twice what the velocity limit allows is flagged
JUMP_NOISE = 6.0  # ... plus this many standard deviations of the step's own noise
JUMP_FLOOR = 1e-3  # rad (or m): steps below this are never flagged (encoder resolution)
TORQUE_SOURCES = ("auto", "tau", "current")
STAMP_MODES = ("auto", "measured", "clock")
# s: median time steps of a log in seconds, 100 kHz to 10 Hz (below 10 Hz no filter cut-off
# of the toolkit's, 5 Hz by default, fits under Nyquist: such a step is a unit, ms usually)
MIN_STEP, MAX_STEP = 1e-5, 0.1
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_WINDOW = re.compile(rf"^\s*({_NUMBER})?\s*:\s*({_NUMBER})?\s*$")


# ---------------------------------------------------------------- data specs


def seconds_text(value: float) -> str:
    """Seconds as a user types them: fixed point, no exponent, no trailing zeros
    (``2.5``, ``1700000000.123``)."""
    text = repr(float(value))
    if "e" in text or "E" in text:
        text = np.format_float_positional(float(value), trim="-")
    return text[:-2] if text.endswith(".0") else text


def window_text(name: str, start: float | None, end: float | None) -> str:
    """``name@T0:T1`` to type back (``--data``): the times rounded outwards to the
    millisecond, so the window still holds ``[start, end]``; either side may be None."""
    low = "" if start is None else seconds_text(math.floor(start * 1e3 + 1e-6) / 1e3)
    high = "" if end is None else seconds_text(math.ceil(end * 1e3 - 1e-6) / 1e3)
    return f"{name}@{low}:{high}"


@dataclass(frozen=True)
class DataSpec:
    """A data file (or the files of one run, ``parts``) and an optional time window
    ``[t_start, t_end]`` (s, None: open). ``path`` is the (first) file."""

    path: Path
    t_start: float | None = None
    t_end: float | None = None
    parts: tuple[Path, ...] = ()  # the files of a run given as several (``a.csv+b.csv``)

    @property
    def paths(self) -> tuple[Path, ...]:
        """Every file of the run (one, or its ``parts``)."""
        return self.parts or (self.path,)

    @property
    def name(self) -> str:
        """The file, or the run's files joined by ``+``, as the user wrote them."""
        return "+".join(str(p) for p in self.paths)

    @property
    def text(self) -> str:
        """``path`` or ``path@T0:T1`` as the user wrote it (normalised)."""
        if self.t_start is None and self.t_end is None:
            return self.name
        start = "" if self.t_start is None else seconds_text(self.t_start)
        end = "" if self.t_end is None else seconds_text(self.t_end)
        return f"{self.name}@{start}:{end}"


def _run_files(name: str) -> tuple[Path, tuple[Path, ...]]:
    """``(first file, parts)`` of ``a.csv`` or ``a.csv+b.csv`` (a name holding ``+`` that is
    an existing file is that file)."""
    if "+" not in name or Path(name).exists():
        return Path(name), ()
    parts = tuple(Path(part.strip()) for part in name.split("+"))
    if any(not str(part) or str(part) == "." for part in parts):
        raise InputError(f"{name}: a run given as several files is 'a.csv+b.csv' (a file "
                         "name on each side of every '+')", file=name)
    return parts[0], parts


def parse_data_spec(spec: str | os.PathLike | DataSpec) -> DataSpec:
    """``file``, ``file@T0:T1``, ``file@T0:`` or ``file@:T1`` (seconds) as a ``DataSpec``;
    ``a.csv+b.csv[@T0:T1]``: one run recorded in several files (``import_log`` joins them).

    A name that contains ``@`` but no valid window after the last one is taken as a
    plain file name if that file exists; otherwise it is an error. Window times are the
    log's own seconds, or seconds after its first stamp when its stamps are dates
    (Unix epoch; a window time above ``ABSOLUTE_STAMPS`` is then a date too).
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
            raise InputError(
                f"{text}: the time window after '@' must be T0:T1 in seconds (either side may "
                "be omitted), e.g. run.csv@2.5:30", file=text)
        start = float(match.group(1)) if match.group(1) is not None else None
        end = float(match.group(2)) if match.group(2) is not None else None
        if start is not None and end is not None and not end > start:
            raise InputError(f"{text}: the window's end {end:g} s is not after its start "
                             f"{start:g} s", file=text)
        path, parts = _run_files(name)
        return DataSpec(path, start, end, parts)
    path, parts = _run_files(text)
    return DataSpec(path, parts=parts)


# ---------------------------------------------------------------- drive gains


def parse_drive_gains(
    value: str | os.PathLike | Sequence[float] | dict[str, float] | None,
    joint_names: Sequence[str],
    list_order: Sequence[str] | None = None,
) -> np.ndarray | None:
    """Drive gains (N m per A, joint side), one per joint in ``joint_names`` order.

    ``value``: a list of numbers, a string ``"G1,...,Gn"``, a dict ``{joint: gain}``,
    or the path of a JSON file holding such a dict (or ``{"drive_gains": dict}``).
    A list pairs its gains with ``list_order`` (the same joints in the order the user named
    them, e.g. as typed in ``--joints``; default ``joint_names``), then follows
    ``joint_names``: the k-th gain typed belongs to the k-th joint typed.
    Every gain must be a finite, non-zero number (a JSON ``true`` is not one); a negative
    gain is a motor whose positive current turns the joint the negative way (a drive
    mounted mirrored). One-line InputError otherwise.
    """
    if value is None:
        return None
    names = list(joint_names)
    typed = list(list_order) if list_order is not None else names
    if sorted(typed) != sorted(names):
        raise ValueError(f"list_order {typed} is not an order of the joints {names}")
    where = "drive gains"
    if isinstance(value, os.PathLike) or (isinstance(value, str) and (
            value.strip().lower().endswith(".json") or Path(value).is_file())):
        where = f"{value}"
        data = read_json_object(value, "drive-gains file")
        value = data.get("drive_gains", data)
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected a JSON object {{joint: gain}}", file=where)
    if isinstance(value, dict):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise InputError(f"{where}: '{unknown[0]}' is not a joint of the robot "
                             f"(joints: {', '.join(names)})", joint=str(unknown[0]))
        missing = [j for j in names if j not in value]
        if missing:
            raise InputError(f"{where}: no gain for joint '{missing[0]}' "
                             f"(give one per joint: {', '.join(names)})", joint=missing[0])
        raw: list[Any] = [value[j] for j in names]
    elif isinstance(value, str):
        raw = [part.strip() for part in value.strip().removesuffix(",").split(",")]
        if "" in raw and raw != [""]:  # "1,,2": a gain left out, the rest would shift joints
            raise InputError(f"{where}: '{value}': gain {raw.index('') + 1} is empty; give one "
                             "number per joint, N m per A", value=value)
        raw = [part for part in raw if part]
    else:
        raw = list(value)
    gains = []
    for item in raw:
        number = None
        if isinstance(item, str):
            if is_number(item):
                number = float(item)
        elif isinstance(item, (int, float, np.number)) and not isinstance(item, (bool, np.bool_)):
            try:
                number = float(item)
            except OverflowError:
                number = math.inf
        if number is None:
            raise InputError(f"{where}: {item!r} is not a number (N m per A)", file=where,
                             value=str(item)[:40])
        gains.append(number)
    if len(gains) != len(names):
        raise InputError(f"{where}: {len(gains)} gains for {len(names)} joints "
                         f"({', '.join(typed)}); give one per joint, N m per A", file=where)
    if not isinstance(value, dict):  # a list: its k-th gain is the k-th joint typed
        by_name = dict(zip(typed, gains, strict=True))
        gains = [by_name[j] for j in names]
    array = np.asarray(gains, dtype=float)
    bad = np.flatnonzero(~np.isfinite(array) | (array == 0))
    if bad.size:
        j = int(bad[0])
        raise InputError(f"{where}: the gain of joint '{names[j]}' must be a finite, non-zero "
                         f"number (N m per A), got {array[j]:g}", joint=names[j],
                         value=float(array[j]))
    return array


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


# ---------------------------------------------------------------- checks of the samples


def _wrapped(q: np.ndarray) -> bool:
    """True when a joint's positions are angles wrapped to +-pi: they jump by more than pi
    somewhere, every sample lies within +-pi (a little rounding allowed), and once
    unwrapped no step exceeds pi / 2 (each jump was a wrap of 2 pi, not a glitch)."""
    steps = np.abs(np.diff(q))
    if not np.any(steps > math.pi):
        return False
    if np.max(np.abs(q)) > math.pi * (1 + 1e-6):
        return False
    return bool(np.max(np.abs(np.diff(np.unwrap(q)))) <= 0.5 * math.pi)


def step_noise(q: np.ndarray) -> float:
    """The standard deviation (rad or m) the positions' own noise gives a step between two
    samples, robustly from their second differences (white noise of std s gives a step
    s sqrt 2 and a second difference s sqrt 6; the motion adds little at a log's rate, and
    a few glitches do not move the median)."""
    second = np.diff(q, 2)
    second = second[np.isfinite(second)]
    if second.size < 8:
        return 0.0
    spread = 1.4826 * float(np.median(np.abs(second - np.median(second))))
    return spread * math.sqrt(2.0 / 6.0)


def position_jumps(t: np.ndarray, q: np.ndarray, rows: np.ndarray, joints: Sequence[str],
                   v_max: Sequence[float], where: str, line: str) -> list[dict[str, Any]]:
    """Per joint, the first position step faster than the velocity limit allows
    (``JUMP_FACTOR`` x limit x step, the median step at least, plus ``JUMP_FLOOR`` and
    ``JUMP_NOISE`` x ``step_noise``), with
    how many such steps the joint has: ``column``, ``line`` (file line or sample of the
    sample after the step), ``time`` (s), ``step`` and ``allowed`` (rad or m)."""
    limits = np.asarray(v_max, dtype=float).reshape(-1)
    if t.shape[0] < 2 or limits.shape[0] != len(joints):
        return []
    dt = np.diff(t)
    dt = np.maximum(dt, float(np.median(dt)))
    out = []
    for j, name in enumerate(joints):
        if not (math.isfinite(limits[j]) and limits[j] > 0):
            continue
        steps = np.abs(np.diff(q[:, j]))
        allowed = JUMP_FACTOR * limits[j] * dt + JUMP_FLOOR + JUMP_NOISE * step_noise(q[:, j])
        bad = np.flatnonzero(steps > allowed)
        if not bad.size:
            continue
        k = int(bad[0])
        out.append({"column": f"q_{name}", "file": where, "line_kind": line,
                    "line": int(rows[k + 1]), "time": float(t[k + 1]),
                    "step": float(steps[k]), "allowed": float(allowed[k]),
                    "velocity_limit": float(limits[j]), "count": int(bad.size)})
    return out


def check_distinct(specs: Sequence[DataSpec]) -> None:
    """InputError when the same data is given twice: one file twice with overlapping time
    windows (also through a link or another spelling), or two files with the same bytes."""
    entries = [(path, spec) for spec in specs for path in spec.paths]
    for a in range(len(entries)):
        for b in range(a + 1, len(entries)):
            (path_a, spec_a), (path_b, spec_b) = entries[a], entries[b]
            if not (path_a.is_file() and path_b.is_file()):
                continue
            same = os.path.samefile(path_a, path_b)
            if same and spec_a is spec_b:
                raise InputError(f"{spec_a.name}: the file {path_a} is given twice in one run",
                                 file=str(path_a))
            if same and not _overlap(spec_a, spec_b):
                continue  # two windows of one file
            if not same and (path_a.stat().st_size != path_b.stat().st_size
                             or _digest(path_a) != _digest(path_b)):
                continue
            how = "the same file" if same else "files with the same content"
            raise InputError(f"{spec_b.text}: {how} as {spec_a.text}: the same samples would "
                             "count twice (the standard deviations shrink as if there were "
                             "twice the data); give each log once (or disjoint windows of one "
                             "file)", file=str(path_b))


# Two files hold the same samples (another export of one run: %.8g instead of %.17g, float32,
# CSV and NPZ) when, at the sampled stamps of one inside the time span of the other, the
# other has a stamp (to SAME_RELATIVE of it or of the step) and values equal to
# SAME_RELATIVE of each column's largest magnitude there (rounding, not noise: two runs of
# one trajectory differ by their sensors' noise, orders of magnitude more: 1e-4 rad of
# encoder noise is 3e-5 of a 3 rad range).
SAME_RELATIVE = 1e-6
SAME_ABSOLUTE = 1e-12  # the values' floor (zeros written as 1e-17)
FINGERPRINT_ROWS = 512  # rows of each file kept to compare with the files after it


@dataclass(frozen=True)
class SampleFingerprint:
    """Rows spread over one file's window (distinct stamps): the stamps (s), the positions
    and torques, the median step (s), and the file as given (``text``)."""

    text: str
    t: np.ndarray
    values: np.ndarray  # rows x (q, tau)
    step: float

    @classmethod
    def of(cls, text: str, t: np.ndarray, columns: Sequence[np.ndarray], step: float
           ) -> SampleFingerprint:
        """``columns``: arrays (rows x k) of the file's values at the stamps ``t``."""
        rows = np.unique(np.linspace(0, t.shape[0] - 1, min(t.shape[0], FINGERPRINT_ROWS))
                         .astype(int))
        return cls(text, t[rows].copy(), _rows_of(columns, rows), float(step))

    def shared_span(self, t: np.ndarray, columns: Sequence[np.ndarray]
                    ) -> tuple[float, float] | None:
        """The span (s) the two files share when another file (its stamps ``t``, increasing,
        and ``columns`` as ``of`` took them) holds this file's rows in it, stamps and values
        equal to within rounding; None when they are not the same samples (or share fewer
        than 2 of the rows kept)."""
        edge = 0.25 * self.step
        inside = np.flatnonzero((self.t >= t[0] - edge) & (self.t <= t[-1] + edge))
        if inside.size < 2:
            return None
        mine = self.t[inside]
        at = np.clip(np.searchsorted(t, mine), 1, t.shape[0] - 1)
        near = np.where(np.abs(t[at - 1] - mine) <= np.abs(t[at] - mine), at - 1, at)
        stamp_tol = np.minimum(np.maximum(SAME_RELATIVE * np.abs(mine),
                                          SAME_RELATIVE * self.step), 0.25 * self.step)
        if not np.all(np.abs(t[near] - mine) <= stamp_tol):
            return None
        a, b = self.values[inside], _rows_of(columns, near)
        with np.errstate(invalid="ignore"):
            scale = np.nanmax(np.abs(np.vstack([a, b])), axis=0, initial=0.0)
            close = np.abs(a - b) <= SAME_RELATIVE * scale + SAME_ABSOLUTE
        if not np.all(close | (np.isnan(a) & np.isnan(b))):
            return None
        return max(float(self.t[0]), float(t[0])), min(float(self.t[-1]), float(t[-1]))


def _rows_of(columns: Sequence[np.ndarray], rows: np.ndarray) -> np.ndarray:
    """The ``rows`` of the 2-D ``columns`` side by side (rows x their columns)."""
    return np.column_stack([np.asarray(c)[rows].reshape(rows.shape[0], -1) for c in columns])


def _check_new_samples(spec: DataSpec, window: Any, step: float,
                       seen: list[SampleFingerprint]) -> None:
    """InputError when ``spec``'s window holds the samples of a file read before it (as
    ``check_distinct`` says for the same bytes); ``seen`` gets this file's fingerprint."""
    values = [window.signals["q"], window.signals["tau"]]  # never copied whole
    for other in seen:
        span = other.shared_span(window.t, values)
        if span is not None:
            raise InputError(
                f"{spec.text}: the same samples as {other.text} (t = {span[0]:.6g} to "
                f"{span[1]:.6g} s: stamps and values equal to within rounding, another export "
                "of one run?): they would count twice (the standard deviations shrink as if "
                "there were twice the data); give each log once (or disjoint windows of one "
                "run)", file=spec.name)
    seen.append(SampleFingerprint.of(spec.text, window.t, values, step))


def _overlap(a: DataSpec, b: DataSpec) -> bool:
    """True when two time windows share more than an instant (None: open): windows that
    touch (``@0:8`` and ``@8:``) split a run, sharing at most a row stamped exactly there."""
    low = max(a.t_start if a.t_start is not None else -math.inf,
              b.t_start if b.t_start is not None else -math.inf)
    high = min(a.t_end if a.t_end is not None else math.inf,
               b.t_end if b.t_end is not None else math.inf)
    return low < high


def _digest(path: Path) -> str:
    from identification.io.provenance import file_sha256

    return file_sha256(path)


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


def _joints(columns: dict[str, np.ndarray], joint_names: Sequence[str] | None, where: str,
            paths: Sequence[Path] = (), order: Sequence[str] | None = None) -> list[str]:
    """The joints of the log: ``joint_names`` (each needs its q_ column); q_ columns of
    the joints of ``order`` that are not kept (locked ones) are allowed, any other is an
    error naming it."""
    file_joints = [name[2:] for name in columns if name.startswith("q_")]
    if not file_joints:
        raise DataError(f"{where}: no q_<joint> columns" + array_hint(paths), file=where)
    if joint_names is None:
        return file_joints
    joints = list(joint_names)
    allowed = set(joints) | set(order or ())
    unknown = [j for j in file_joints if j not in allowed]
    if unknown:
        raise DataError(f"{where}: joint '{unknown[0]}' (column q_{unknown[0]}) is not a joint "
                        f"of the robot (joints: {', '.join(order or joints)})", file=where,
                        column=f"q_{unknown[0]}", joint=unknown[0])
    missing = [j for j in joints if j not in file_joints]
    if missing:
        has = [j for j in joints if j in file_joints]
        hint = (f"; the log has q_ columns only for {', '.join(has)}: from a --joints run? "
                f"identify the same joints (--joints {','.join(has)})" if has else "")
        raise DataError(f"{where}: missing column q_{missing[0]}{hint}", file=where,
                        column=f"q_{missing[0]}", joint=missing[0])
    return joints


def locked_positions(run: Any, joints: Sequence[str], order: Sequence[str] | None,
                     start: float | None, end: float | None) -> dict[str, dict[str, float]]:
    """The positions a log holds the joints of ``order`` that are not in ``joints`` (locked)
    at, for those it has a q_ column of: joint -> min, max and median (rad or m) over the
    rows of the window ``[start, end]`` (s, None: open) with a value."""
    out: dict[str, dict[str, float]] = {}
    t = run.columns["t"]
    for joint in (j for j in (order or ()) if j not in joints):
        values = run.columns.get(f"q_{joint}")
        if values is None:
            continue
        keep = np.isfinite(values) & np.isfinite(t)
        if start is not None:
            keep &= t >= start
        if end is not None:
            keep &= t <= end
        if not keep.any():
            continue
        kept = values[keep]
        out[joint] = {"min": float(kept.min()), "max": float(kept.max()),
                      "median": float(np.median(kept))}
    return out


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
                   where: str, line: str) -> np.ndarray:
    """Rows where every used column has a value (missing values are NaN, e.g. a log merged
    from streams at different rates); an infinite value or an empty column is an error."""
    complete = np.ones(len(rows), dtype=bool)
    for name in used:
        values = columns[name]
        bad = np.flatnonzero(np.isinf(values))
        if bad.size:
            raise DataError(f"{where}: inf in column {name} at {line} {rows[bad[0]]}",
                            file=where, column=name, line=int(rows[bad[0]]))
        with np.errstate(invalid="ignore"):
            huge = np.flatnonzero(np.abs(values) > MAX_MAGNITUDE)
        if huge.size:
            raise DataError(f"{where}: column {name} at {line} {rows[huge[0]]} is "
                            f"{values[huge[0]]:.3g}, beyond {MAX_MAGNITUDE:.0e} (its square "
                            "overflows the fit): a unit or format error?", file=where,
                            column=name, line=int(rows[huge[0]]), value=float(values[huge[0]]),
                            limit=MAX_MAGNITUDE)
        missing = np.isnan(values)
        if missing.all():
            raise ValueError(f"{where}: column {name} has no values")
        complete &= ~missing
    if np.count_nonzero(complete) < 2:
        raise ValueError(f"{where}: fewer than 2 rows have a value in every used column "
                         f"({', '.join(used[:4])}{', ...' if len(used) > 4 else ''})")
    return complete


def _relative(value: float | None, origin: float | None) -> float | None:
    """A window time in the log's (relative) seconds: a date (above ``ABSOLUTE_STAMPS``)
    becomes seconds after the first stamp ``origin``."""
    if value is None or origin is None or value < ABSOLUTE_STAMPS:
        return value
    return value - origin


def _stamp(value: float, origin: float | None) -> str:
    """A time for a message: ``12.5 s`` (or ``12.5 s after the first stamp``)."""
    return f"{value:.9g} s" + ("" if origin is None else " after the first stamp")


def stale_rows(signals: Sequence[np.ndarray | None]) -> np.ndarray:
    """Rows that repeat the row before exactly in every signal (``signals``: arrays of n rows,
    None skipped; the time stamp is not compared): a logger writing its last sample again.
    (n,) booleans, the first row never stale."""
    present = [np.asarray(s) for s in signals if s is not None]
    stale = np.zeros(present[0].shape[0], dtype=bool)
    if stale.shape[0] < 2:
        return stale
    same = np.ones(stale.shape[0] - 1, dtype=bool)
    for values in present:
        two_d = values.reshape(values.shape[0], -1)
        for j in range(two_d.shape[1]):  # per column: temporaries of one signal
            same &= two_d[1:, j] == two_d[:-1, j]
    stale[1:] = same
    return stale


def _piece_rows(scored: dict[str, np.ndarray], owner: np.ndarray, piece: slice,
                stamps: np.ndarray) -> LogRows:
    """The logged rows of one segment: those whose stamp is among the segment's samples
    ``piece`` (``owner``: each row's stamp position), at the segment's ``stamps`` (s; the
    fitted clock when the stamps were replaced), raw values (views when contiguous)."""
    lo = int(np.searchsorted(owner, piece.start, side="left"))
    hi = int(np.searchsorted(owner, piece.stop, side="left"))
    times = stamps[owner[lo:hi] - piece.start]
    return LogRows(t=times, q=scored["q"][lo:hi], tau=scored["tau"][lo:hi],
                   dq=scored["dq"][lo:hi] if "dq" in scored else None,
                   ddq=scored["ddq"][lo:hi] if "ddq" in scored else None)


@dataclass
class _Signals:
    """A log's used columns after reading (rows without a value in every used column
    dropped), in row order: time (s), positions, velocities, accelerations, torques."""

    t: np.ndarray
    rows: np.ndarray  # each sample's line or row in the file
    signals: dict[str, np.ndarray | None]  # q, dq, ddq, tau
    torque_from: str
    rows_read: int
    incomplete: int


def _read_signals(spec: DataSpec, run: Any, joints: list[str], drive_gains: np.ndarray | None,
                  torque_source: str) -> _Signals:
    """The used columns of ``run`` (``read_run``), checked: complete rows, time never going
    backwards, ddq_ only with dq_, torques from tau_ or currents."""
    where = spec.name
    columns, rows, line = run.columns, run.rows, run.line
    used = ["t"] + [f"{p}_{j}" for p in ("q", "dq", "ddq", "tau", "current") for j in joints
                    if f"{p}_{j}" in columns]
    complete = _complete_rows(columns, used, rows, where, line)
    incomplete = int(np.count_nonzero(~complete))
    if incomplete:
        columns = {k: v[complete] for k, v in columns.items()}
        rows = rows[complete]
    t = columns["t"]
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        k = int(back[0]) + 1
        raise DataError(f"{where}: time goes backwards at {line} {rows[k]} "
                        f"(t = {_stamp(t[k], run.origin)} after {_stamp(t[k - 1], run.origin)})",
                        file=where, line=int(rows[k]))
    dq = _stack(columns, "dq", joints, where)
    ddq = _stack(columns, "ddq", joints, where)
    if ddq is not None and dq is None:
        raise DataError(f"{where}: has ddq_ columns but no dq_ columns", file=where)
    tau, torque_from = _torques(columns, joints, drive_gains, torque_source, where)
    signals = {"q": _stack(columns, "q", joints, where), "dq": dq, "ddq": ddq, "tau": tau}
    return _Signals(t, rows, signals, torque_from, int(len(t)), incomplete)


@dataclass
class _Window:
    """The rows of the user's window (stale repeats out with ``keep_rows``), positions
    unwrapped, one sample per distinct stamp; ``scored``: every row validate scores,
    ``owner``: the position of each scored row's stamp among the samples."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    scored: dict[str, np.ndarray] | None
    owner: np.ndarray
    stale: int
    repeated: int
    unwrapped: list[str]
    jumps: list[dict[str, Any]]
    # rows that repeat the stamp of the row before with other values: count, first line
    conflicts: dict[str, Any] | None = None


def repeated_stamp_conflicts(t: np.ndarray, signals: Sequence[np.ndarray | None],
                             rows: np.ndarray) -> dict[str, Any] | None:
    """The rows that repeat the stamp of the row before with other values in a used column
    (a clock coarser than the samples, or a logging fault; an exact repeat is a stale row):
    ``count``, the ``first`` row's line (or sample) number and its stamp ``time`` (s), None
    when there is none."""
    repeat = np.flatnonzero(np.diff(t) == 0) + 1
    if not repeat.size:
        return None
    differs = np.zeros(repeat.size, dtype=bool)
    for values in signals:
        if values is not None:
            a, b = values[repeat], values[repeat - 1]
            differs |= np.any((a != b) & ~(np.isnan(a) & np.isnan(b)), axis=1)
    hits = repeat[differs]
    if not hits.size:
        return None
    return {"count": int(hits.size), "first": int(rows[hits[0]]), "time": float(t[hits[0]])}


def _window(spec: DataSpec, run: Any, read: _Signals, joints: list[str],
            velocity_limits: Sequence[float] | None, keep_rows: bool) -> _Window:
    """The samples in ``spec``'s window (see ``_Window``); DataError when it keeps fewer
    than two."""
    where, t = spec.name, read.t
    fresh = (~stale_rows(list(read.signals.values())) if keep_rows
             else np.ones(t.shape[0], dtype=bool))
    stale = int(fresh.shape[0] - np.count_nonzero(fresh))
    repeated = int(np.count_nonzero(np.diff(t[fresh]) == 0))  # same stamp, other values
    inside = fresh
    start, end = (_relative(spec.t_start, run.origin), _relative(spec.t_end, run.origin))
    if start is not None:
        inside = inside & (t >= start)
    if end is not None:
        inside = inside & (t <= end)
    every = bool(inside.all())  # then no copies: the signals as read

    def within(values: np.ndarray) -> np.ndarray:
        return values if every else values[inside]

    t_in = within(t)
    conflicts = repeated_stamp_conflicts(t_in, [within(v) for v in read.signals.values()
                                                if v is not None], within(read.rows))
    distinct = (np.concatenate([[True], np.diff(t_in) > 0]) if t_in.shape[0]
                else np.zeros(0, bool))
    if np.count_nonzero(distinct) < 2 and stale and np.unique(t).shape[0] > 1:
        raise DataError(f"{spec.text}: every row repeats the values of the row before it "
                        f"({stale} of {t.shape[0]} rows dropped as stale, whatever their "
                        "stamps): the log holds no motion to score", file=where)
    if np.count_nonzero(distinct) < 2 and start is None and end is None and t.shape[0] > 1:
        raise DataError(f"{spec.text}: column t holds one value ({seconds_text(t[0])} s) in "
                        f"all {t.shape[0]} rows: no time stamps (a header stamp a logger never "
                        "set?); map another time column (--columns 't=...') or give the "
                        "sampling rate (--rate HZ) without one", file=where, column="t")
    if np.count_nonzero(distinct) < 2:
        after = "" if run.origin is None else " after the first stamp"
        raise DataError(f"{spec.text}: the window keeps {np.count_nonzero(distinct)} samples: "
                        f"it is outside the data (t from {seconds_text(t[0])} to "
                        f"{seconds_text(t[-1])} s{after})", file=where)
    q = within(read.signals["q"])
    # angles wrapped to +-pi are unwrapped; a jump that is no wrap stays (and is flagged)
    unwrapped = [joints[j] for j in range(q.shape[1]) if _wrapped(q[:, j])]
    if unwrapped:
        q = q.copy()
        for j in (joints.index(name) for name in unwrapped):
            q[:, j] = np.unwrap(q[:, j])
    jumps = ([] if velocity_limits is None else
             position_jumps(t_in, q, within(read.rows), joints, velocity_limits, where,
                            run.line))
    signals = {"q": q, "tau": within(read.signals["tau"])}
    for name in ("dq", "ddq"):
        if read.signals[name] is not None:
            signals[name] = within(read.signals[name])
    # ``scored``: every row in the window but the stale ones, each scored by validate at its
    # stamp; the uniform segments are made of the rows with a stamp of their own (the first
    # of a repeated stamp)
    scored = {"t": t_in, **signals} if keep_rows else None
    if not bool(distinct.all()):
        t_in = t_in[distinct]
        signals = {k: v[distinct] for k, v in signals.items()}
    return _Window(t_in, signals, scored, np.cumsum(distinct) - 1, stale, repeated, unwrapped,
                   jumps, conflicts)


def _check_seconds(where: str, stats: StepStatistics, repeated: int = 0,
                   distinct: int = 0) -> None:
    """ValueError when the median step says the stamps are not in seconds (``repeated``
    rows repeat the stamp before them, of ``distinct`` stamps: a coarse clock)."""
    if not MIN_STEP <= stats.median <= MAX_STEP:
        # a 100 Hz - 1 kHz log stamped in ms, us or ns (steps of 1-10, 1e3-1e4, 1e6-1e7)
        hint = next((f"; in {unit}? --columns 't=<its column>*{factor}'" for unit, factor, low
                     in (("ns", "1e-9", 1e5), ("us", "1e-6", 100.0), ("ms", "1e-3", MAX_STEP))
                     if stats.median > low), "")
        if repeated > distinct:  # most rows share a stamp: the clock, not the unit
            hint = (f"; {repeated} rows repeat the stamp of the row before ({distinct} "
                    "distinct stamps): a clock coarser than the log (whole seconds, such as "
                    "a ROS 2 header.stamp.sec without its nanosec column: write the two as "
                    "one column of seconds), or map another time column")
        raise ValueError(f"{where}: the median time step is {stats.median:.6g} in column t: t "
                         f"must be in seconds (a log between 10 Hz and 100 kHz){hint}")


def _grid_rate(where: str, t: np.ndarray, stats: StepStatistics, pieces: list[slice],
               rate: float | None, gap: float, n_values_per_sample: int) -> float:
    """The segments' sampling rate (Hz): ``rate`` or the log's median rate; LimitError when
    the resampled grids would be too big (checked before anything is allocated)."""
    if rate is None:
        steps = np.diff(t)
        return 1.0 / float(np.median(steps[steps <= gap]))
    grid_samples = sum((t[p.stop - 1] - t[p.start]) * float(rate) + 1 for p in pieces)
    values = grid_samples * n_values_per_sample
    if not values <= MAX_RESAMPLED_VALUES:
        raise LimitError(
            f"{where}: resampled at {float(rate):g} Hz, its {t[-1] - t[0]:.6g} s would hold "
            f"{values:.3g} values, more than {MAX_RESAMPLED_VALUES:.0e} (about "
            f"{MAX_RESAMPLED_VALUES * 8 / 1e9:.1g} GB); the log's own rate is "
            f"{1.0 / stats.median:.4g} Hz: give a lower --rate", file=where,
            value=float(values), limit=MAX_RESAMPLED_VALUES)
    return float(rate)


@dataclass
class _Segmenter:
    """Makes the uniform segments of one log's pieces between gaps (see the module)."""

    where: str
    joints: list[str]
    window: _Window
    stats: StepStatistics
    grid_rate: float
    rate: float | None
    stamps: str
    uniform_already: bool
    keep_rows: bool
    clock_used: list[bool] = field(default_factory=list)
    clock_scatter: list[float] = field(default_factory=list)

    def segment(self, number: int, pieces: int, piece: slice
                ) -> tuple[ExperimentData | None, dict[str, Any]]:
        """The segment of ``piece`` (None for a single sample, unless ``keep_rows``) and
        its entry of the summary's ``segments``."""
        w = self.window
        origin = w.t[0]
        t_piece = w.t[piece] - origin
        source = self.where if pieces == 1 else f"{self.where} (segment {number + 1})"
        if t_piece.shape[0] < 2:
            info = {"t_start": float(t_piece[0] + origin), "t_end": float(t_piece[-1] + origin),
                    "rows": 1, "dropped": "a single sample between gaps"}
            if not self.keep_rows:
                return None, info
            values = {k: v[piece] for k, v in w.signals.items()}  # its rows are scored
            return self._made(t_piece + origin, values, source, piece, t_piece + origin), info
        if self.stamps != "measured" and not self.uniform_already and t_piece.shape[0] >= 8:
            clock, scatter = regular_clock(t_piece, self.stats.median)
            if clock is None and self.stamps == "clock":
                raise ValueError(f"{self.where}: the time stamps do not scatter around a "
                                 f"regular clock (RMS {scatter:.3g} s from the best one); use "
                                 "the measured stamps")
            self.clock_used.append(clock is not None)
            self.clock_scatter.append(scatter)
            if clock is not None:
                t_piece = clock
        grid = (t_piece if self.uniform_already
                else uniform_grid(t_piece[0], t_piece[-1], self.grid_rate))
        raw = {k: v[piece] for k, v in w.signals.items()}
        original_rate = 1.0 / self.stats.median
        if self.rate is not None and self.rate < 0.8 * original_rate and t_piece.shape[0] > 30:
            from identification.signal.filters import lowpass  # no noise folded into the rate

            raw = {k: lowpass(v, original_rate, 0.4 * float(self.rate)) for k, v in raw.items()}
        # already uniform: the samples as they are (views, not copies)
        values = raw if self.uniform_already else {k: resample(t_piece, v, grid)
                                                   for k, v in raw.items()}
        info = {"t_start": float(grid[0] + origin), "t_end": float(grid[-1] + origin),
                "rows": int(grid.shape[0])}
        return self._made(grid + origin, values, source, piece, t_piece + origin), info

    def _made(self, t: np.ndarray, values: dict[str, np.ndarray], source: str, piece: slice,
              stamps: np.ndarray) -> ExperimentData:
        segment = ExperimentData(t=t, q=values["q"], tau=values["tau"], joint_names=self.joints,
                                 dq=values.get("dq"), ddq=values.get("ddq"), source=source,
                                 file=self.where)
        if self.keep_rows:
            segment.rows = _piece_rows(self.window.scored, self.window.owner, piece, stamps)
        return segment

    def stamps_summary(self) -> dict[str, Any]:
        """How the stamps were read: ``stamps`` and ``stamp_scatter_s`` of the summary."""
        used, scatter = self.clock_used, self.clock_scatter
        finite = [c for c in scatter if np.isfinite(c)]
        return {"stamps": ("clock" if used and all(used) else
                           "clock in part" if any(used) else "measured"),
                "stamp_scatter_s": float(np.max(finite)) if finite else None}


def import_log(
    spec: str | os.PathLike | DataSpec,
    joint_names: Sequence[str] | None = None,
    rate: float | None = None,
    drive_gains: np.ndarray | None = None,
    torque_source: str = "auto",
    gap_factor: float = DEFAULT_GAP_FACTOR,
    stamps: str = "auto",
    column_map: ColumnMap | None = None,
    velocity_limits: Sequence[float] | None = None,
    keep_rows: bool = False,
    order: Sequence[str] | None = None,
    seen: list[SampleFingerprint] | None = None,
) -> tuple[list[ExperimentData], dict[str, Any]]:
    """One log as uniform segments plus its summary (see the module docstring).

    ``rate`` (Hz): the resampling rate (default: 1 / median step); for a log without a
    time column, its own sampling rate (the stamps are ``k / rate``). ``drive_gains``:
    from ``parse_drive_gains``. ``gap_factor``: steps longer than this many median
    steps split the file. ``stamps``: ``measured`` (the samples were taken at the
    stamped times), ``clock`` (taken on a regular clock, stamped with noise: the
    stamps are replaced by the fitted clock, ``regular_clock``) or ``auto`` (clock
    when the stamps fit one, else measured). ``column_map``: the file's own column
    names and units (``identification.logs.column_map``; templates need ``joint_names``).
    ``velocity_limits`` (rad/s per joint, as ``joint_names``): position steps beyond them
    are flagged in the summary (``position_jumps``).
    ``keep_rows``: stale rows are dropped and counted, each segment also carries its rows as
    logged (``ExperimentData.rows``, ``data.LogRows``: every row of the window but the
    stale ones, at their stamps, with the raw values; rows with a repeated stamp included,
    at that stamp), and a single sample between gaps is kept as a segment of its own: the
    rows validate scores.
    ``order``: every joint of the robot's URDF in its order, locked ones too (a column map's
    ``{index}`` counts it); the positions the log holds the locked joints at, when it has
    them, are in the summary (``locked_joint_positions``, ``locked_positions``).
    ``seen``: the fingerprints of the files read before (``import_logs``): a window holding
    the same samples as one of them is an InputError; this file's is appended.
    """
    if stamps not in STAMP_MODES:
        raise ValueError(f"unknown time-stamp mode '{stamps}' (choose from "
                         f"{', '.join(STAMP_MODES)})")
    spec = parse_data_spec(spec)
    where = spec.name
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise InputError(f"resampling rate must be positive (Hz), got {rate}", value=rate)
    if not (math.isfinite(gap_factor) and gap_factor > 1):
        raise InputError(f"gap factor must be > 1 median step, got {gap_factor}",
                         value=gap_factor)
    run = read_run(spec.paths, joint_names, column_map, rate, gap_factor, order)
    joints = _joints(run.columns, joint_names, where, spec.paths, order)
    held = locked_positions(run, joints, order if joint_names is not None else None,
                            _relative(spec.t_start, run.origin), _relative(spec.t_end, run.origin))
    read = _read_signals(spec, run, joints, drive_gains, torque_source)
    window = _window(spec, run, read, joints, velocity_limits, keep_rows)
    t = window.t
    stats = StepStatistics.of(np.diff(t))
    _check_seconds(where, stats, window.repeated, t.shape[0])
    if seen is not None:
        _check_new_samples(spec, window, stats.median, seen)
    gap = gap_factor * stats.median
    pieces = split_at_gaps(t, gap)
    grid_rate = _grid_rate(where, t, stats, pieces, rate, gap,
                           len(joints) * len(window.signals))
    from_rate = run.summary["time_source"] != "column t"  # stamps k / rate: uniform
    uniform_already = ((rate is None or from_rate)
                       and stats.max - stats.min <= 1e-6 * stats.median)
    segmenter = _Segmenter(where, joints, window, stats, grid_rate, rate, stamps,
                           uniform_already, keep_rows)
    segments, segment_info = [], []
    for number, piece in enumerate(pieces):
        segment, info = segmenter.segment(number, len(pieces), piece)
        segment_info.append(info)
        if segment is not None:
            segments.append(segment)
    if not segments:
        raise ValueError(f"{where}: no two consecutive samples closer than the gap threshold "
                         f"{gap:.6g} s")
    anti_alias = rate is not None and rate < 0.8 / stats.median
    summary = {
        "file": spec.name,
        "window": None if (spec.t_start is None and spec.t_end is None)
        else [spec.t_start, spec.t_end],
        "time_source": run.summary["time_source"],
        "time_origin_s": run.origin,  # the first stamp when it is a date: times are after it
        **({"files": [str(p) for p in spec.paths], **run.summary} if len(spec.paths) > 1
           else {}),
        "rows_read": read.rows_read,
        "rows_in_window": int(t.shape[0]),
        "repeated_stamps_dropped": window.repeated,
        # of those, the rows whose values differ from the row before (count, first, time)
        "repeated_stamps_other_values": (None if window.conflicts is None else
                                         {**window.conflicts, "line_kind": run.line}),
        **({"stale_rows_dropped": window.stale, "rows_scored": int(window.scored["t"].shape[0])}
           if keep_rows else {}),
        "incomplete_rows_dropped": read.incomplete + run.partial_lines,
        "original_steps_s": stats.to_dict(),
        "gap_threshold_s": float(gap),
        "gaps": [{"after_t": float(t[p.stop - 1]), "length_s": float(t[p.stop] - t[p.stop - 1])}
                 for p in pieces[:-1]],
        "resampled": not uniform_already,
        **segmenter.stamps_summary(),
        "anti_alias_cutoff_hz": 0.4 * float(rate) if anti_alias else None,
        "unwrapped_joints": window.unwrapped,
        "position_jumps": window.jumps,
        "rate_hz": float(grid_rate),
        "segments": segment_info,
        "torque_source": read.torque_from,
        "column_map": column_map.to_dict() if column_map is not None else None,
        "velocity_source": "measured (dq_ columns)" if "dq" in window.signals else "estimated",
        "acceleration_source": ("measured (ddq_ columns)" if "ddq" in window.signals
                                else "estimated"),
        **({"locked_joint_positions": held} if held and order is not None
           and joint_names is not None else {}),  # none locked: no record (as without --joints)
    }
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
    velocity_limits: Sequence[float] | None = None,
    keep_rows: bool = False,
    order: Sequence[str] | None = None,
) -> LogImport:
    """Every log of ``specs`` (``import_log`` each, on its own), segments in order; the same
    data given twice is refused (``check_distinct``: the same file or bytes; then the same
    samples under other bytes, stamps and values equal to within rounding, ``seen``).
    ``order``: see ``import_log``. The summary records the drive gains per joint name
    (``drive_gains``, N m per A) when given."""
    if not specs:
        raise ValueError("no data file given")
    check_distinct([parse_data_spec(spec) for spec in specs])
    segments: list[ExperimentData] = []
    segment_files: list[int] = []
    files = []
    joints = list(joint_names) if joint_names is not None else None
    seen: list[SampleFingerprint] = []  # the same samples under other bytes: refused
    for index, spec in enumerate(specs):
        pieces, summary = import_log(spec, joints, rate, drive_gains, torque_source, gap_factor,
                                     stamps, column_map, velocity_limits, keep_rows, order,
                                     seen)
        joints = pieces[0].joint_names if joints is None else joints
        segments += pieces
        segment_files += [index] * len(pieces)
        files.append(summary)
    summary = {"n_files": len(files), "n_segments": len(segments),
               "rows": int(sum(s.n_samples for s in segments))}
    if drive_gains is not None and joints is not None:  # N m per A, by joint name
        summary["drive_gains"] = {j: float(g) for j, g in zip(joints, drive_gains, strict=True)}
    return LogImport(segments, segment_files, files, summary)
