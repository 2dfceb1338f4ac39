"""A log's columns as read, from one file or from the several files of one run.

``read_table`` reads a CSV (``,``, ``;``, tab or white-space separated, ``#`` lines
skipped, text columns left out) or NPZ file (1-D arrays, or N x k arrays whose columns are
``name[0]`` ..) as named columns. ``read_run`` turns the file, or the files of a run
(``a.csv+b.csv``), into the toolkit's columns (``t``, ``q_<joint>``, ...):

- **Column map.** Each file's own names and units through ``column_map`` (a file of a run
  provides the entries whose source columns it has).
- **Several files.** Joined **by their time stamps** when every file has them: the
  reference stamps are those of the file sampled fastest (the smallest median step; the
  first of equals); every other file is interpolated at them by a cubic spline through its
  own samples (``resample``, as the import resamples jittery stamps), piece by piece between
  its gaps, never across one; reference rows outside another file's samples, or in one of
  its gaps, have no value there and are dropped as incomplete rows. Files with identical
  stamps, and files without stamps of equal length, are joined **row by row** (the values
  as read, bit for bit); files without stamps and of different lengths are an error naming
  both.
- **No time column.** ``rate`` (Hz) is the log's own sampling rate: the stamps are
  ``k / rate``; without it the error says so (and names a column that looks like time).
- **Dates.** When the first stamp is a date (later than ``ABSOLUTE_STAMPS`` s: Unix
  epoch), the times are made relative to it (``origin``), so windows, hints and messages
  are in seconds from the start of the log.
"""

from __future__ import annotations

import io
import os
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from identification.errors import DataError
from identification.io.table_reader import (
    cut_last_line,
    not_text_csv,
    unknown_format,
    unnamed_columns,
)
from identification.logs.column_map import ColumnMap, missing_source, split_array_column
from identification.logs.joint_order import check_joint_order

ABSOLUTE_STAMPS = 1e8  # s: a first stamp later than this (3.2 years) is a date (Unix epoch)
TIME_LIKE = ("t", "time", "times", "timestamp", "timestamps", "stamp", "stamps", "%time",
             "time_s", "t_s", "field.header.stamp", "header.stamp", "sec")


# ---------------------------------------------------------------- interpolation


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


def split_at_gaps(t: np.ndarray, gap: float) -> list[slice]:
    """Slices of ``t`` between steps longer than ``gap`` (s)."""
    cuts = np.flatnonzero(np.diff(t) > gap) + 1
    bounds = [0, *cuts.tolist(), t.shape[0]]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]



# ---------------------------------------------------------------- reading


TOOLKIT_COLUMN = re.compile(r"^(t|(q|dq|ddq|tau|current)_.+)$")  # names the import reads
# a toolkit name with its unit in brackets or parentheses: ``t [s]``, ``q_j1 (rad)``
_WITH_UNIT = re.compile(r"^(?P<name>t|(?P<signal>q|dq|ddq|tau|current)_\S+?)\s*"
                        r"(?:\[(?P<b>[^\[\]]*)\]|\((?P<p>[^()]*)\))$")
# the units the toolkit reads each signal in (SI; a prismatic joint's in m, N)
SI_UNITS = {"t": ("s",), "q": ("rad", "m"), "dq": ("rad/s", "m/s"),
            "ddq": ("rad/s^2", "rad/s2", "rad/s**2", "rad/s²", "m/s^2", "m/s2", "m/s²"),
            "tau": ("nm", "n m", "n*m", "n.m", "n·m", "n"), "current": ("a",)}
_FACTORS = {"deg": "0.017453292519943295", "ms": "1e-3", "us": "1e-6", "ns": "1e-9",
            "deg/s": "0.017453292519943295", "mm": "1e-3", "nmm": "1e-3", "n mm": "1e-3",
            "ma": "1e-3"}


def with_units_read(columns: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """``columns`` with each header name that is a toolkit name plus its SI unit in brackets
    or parentheses (``t [s]``, ``q_j1 (rad)``) read as that name; a toolkit name in another
    unit (``q_j1 [deg]``) is a DataError naming the column and the factor to map it with.
    Names already present, and every other column, are left as they are."""
    out = dict(columns)
    for name in columns:
        match = _WITH_UNIT.match(name)
        if match is None or match.group("name") in out:
            continue
        base, signal = match.group("name"), match.group("signal") or "t"
        unit = (match.group("b") if match.group("b") is not None else match.group("p")).strip()
        if " ".join(unit.lower().split()) in SI_UNITS[signal]:
            out[base] = out.pop(name)
            continue
        factor = _FACTORS.get(unit.lower(), "F")
        template = base if signal == "t" else f"{signal}_{{joint}}"
        source = name if signal == "t" else name.replace(base, template, 1)
        raise DataError(f"{where}: column '{name}' is in {unit!r}; the toolkit reads "
                        f"{signal} in {SI_UNITS[signal][0]}: map it with a factor, e.g. "
                        f"--columns '{template}={source}*{factor}'", file=where, column=name)
    return out


def _delimiter(header: str) -> str | None:
    """The header's field separator: ``,``, ``;`` or tab, else None (runs of white space)
    when the header has several words."""
    for candidate in (",", ";", "\t"):
        if candidate in header:
            return candidate
    return None if len(header.split()) > 1 else ","


def _split(line: str, sep: str | None) -> list[str]:
    return line.split(sep) if sep is not None else line.split()


def _read_plain_csv(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray, str | None] | None:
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
    return columns, np.arange(2, n + 2), table.partial


def read_table(path: str | os.PathLike, needed: Callable[[str], bool] | None = None,
               dropped: list[str] | None = None,
               ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns of a CSV or NPZ log and the file line (CSV) or sample number (NPZ) of
    each row; one-line ValueError naming the file and line on a bad row. A CSV column
    whose first value is not a number (a joint name, a status word) is left out unless
    ``needed(name)`` (default: the toolkit's own names, ``t``, ``q_<joint>``...), which
    makes it an error naming the line and column. A last line without a line end that a
    logger cut mid-write (``table_reader.cut_last_line``) is left out, and why appended to
    ``dropped``; a short line elsewhere is an error."""
    dropped = [] if dropped is None else dropped
    needed = needed or (lambda name: bool(TOOLKIT_COLUMN.match(name)))
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: data file not found")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _read_npz_table(path, needed)
    gzipped = suffix == ".gz" and path.with_suffix("").suffix.lower() in TEXT_SUFFIXES
    if suffix not in TEXT_SUFFIXES and not gzipped:
        raise ValueError(unknown_format(path))
    fast = None if gzipped else _read_plain_csv(path)
    if fast is not None:
        if fast[2] is not None:
            dropped.append(fast[2])
        return fast[0], fast[1]
    try:
        text = _gunzipped_text(path) if gzipped else path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(not_text_csv(path)) from exc
    lines = [(n + 1, line) for n, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: empty file (expected a header of column names)")
    sep = _delimiter(lines[0][1])
    if sep == "," and "," not in lines[0][1] and "|" in lines[0][1]:
        raise DataError(f"{path}: line {lines[0][0]}: the header's columns are separated by "
                        "'|'; use commas, semicolons, tabs or spaces", file=str(path),
                        line=lines[0][0])
    names = [name.strip().strip('"') for name in _split(lines[0][1], sep)]
    if any(not name for name in names):
        raise DataError(f"{path}: line {lines[0][0]}: {unnamed_columns(names)}",
                        file=str(path), line=lines[0][0])
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"{path}: column '{duplicates[0]}' appears more than once")
    body = lines[1:]
    if body and not text.endswith(("\n", "\r")):  # a last line cut mid-write: left out
        cut = cut_last_line(path, body[-1][1], body[-1][0], len(names), sep)
        if cut is not None:
            dropped.append(cut)
            body = body[:-1]
    if not body:
        raise ValueError(f"{path}: no data rows")
    text_rows = [line for _, line in body]
    if sep is not None and any(sep + sep in line or line.rstrip().endswith(sep)
                               or line.lstrip().startswith(sep) for line in text_rows):
        # empty fields (a log merged from several streams): NaN
        text_rows = [sep.join(f if f.strip() else "nan" for f in line.split(sep))
                     for line in text_rows]
    for (line_no, _), row in zip(body, text_rows, strict=True):  # ragged rows: never shifted
        count = len(_split(row, sep))
        if count != len(names):
            raise DataError(f"{path}: line {line_no} has {count} values, the header has "
                            f"{len(names)} columns", file=str(path), line=line_no)
    first = _split(text_rows[0], sep)
    numeric = list(range(len(names)))
    if len(first) == len(names):  # text columns the import does not read are left out
        numeric = [i for i in numeric if needed(names[i]) or _is_number(first[i])]
    table = _numeric_table(path, names, body, text_rows, sep, numeric, needed)
    return ({names[i]: table[:, k] for k, i in enumerate(numeric)},
            np.array([n for n, _ in body]))


TEXT_SUFFIXES = (".csv", ".txt", ".tsv")  # also gzip-compressed: run.csv.gz


def _gunzipped_text(path: Path) -> str:
    """The text of a gzip-compressed CSV (read whole: the text path reads it); one-line
    ValueError when it is no gzip file."""
    import gzip
    import zlib

    try:
        with gzip.open(path, "rt", encoding="utf-8", newline="") as handle:
            return handle.read()
    except (OSError, EOFError, zlib.error) as exc:  # gzip.BadGzipFile is an OSError
        raise ValueError(f"{path}: not a readable gzip file ({exc})") from exc


def _read_npz_table(path: Path, needed: Callable[[str], bool]
                    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The columns of an NPZ log (``read_table``): an array a column map names that is not
    1-D or 2-D is an error saying its shape; arrays of the columns read that are shorter
    or longer than the others are an error naming them."""
    from identification.io.table_reader import npz_shapes, read_npz

    for key, (shape, _) in npz_shapes(path).items():
        if len(shape) > 2 and any(needed(f"{key}[{k}]") for k in range(max(shape[1], 1))):
            raise DataError(
                f"{path}: array '{key}' has shape {' x '.join(map(str, shape))} ({len(shape)}-D): "
                f"a column map reads 1-D arrays and the columns of 2-D ones (samples x "
                f"columns); save it as {shape[0]} x {int(np.prod(shape[1:]))} (e.g. "
                f"{key}.reshape(len({key}), -1))", file=str(path), column=key)
    columns = read_npz(path, needed).columns
    lengths = {k: len(v) for k, v in columns.items() if needed(k)}
    if len(set(lengths.values())) > 1:
        counts = list(lengths.values())
        usual = max(set(counts), key=counts.count)
        arrays: dict[int, list[str]] = {}
        for name, n in lengths.items():
            parts = split_array_column(name)
            array = parts[0] if parts is not None else name
            if array not in arrays.setdefault(n, []):
                arrays[n].append(array)
        odd = ", ".join(f"'{a}' has {n} rows" for n in sorted(arrays) if n != usual
                        for a in arrays[n])
        raise DataError(f"{path}: arrays have different lengths: {odd}, the others "
                        f"({', '.join(repr(a) for a in arrays[usual][:4])}"
                        f"{', ...' if len(arrays[usual]) > 4 else ''}) {usual}",
                        file=str(path))
    n = next(iter(lengths.values())) if lengths else 0
    # arrays of another length the import does not read (settings, a calibration)
    columns = {k: v for k, v in columns.items() if len(v) == n}
    return columns, np.arange(1, n + 1)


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
                hint = (" (digit separators '_' are not read: write 1000, not 1_000)"
                        if "_" in value else " (decimal commas are not read: use a point)"
                        if sep != "," and "," in value else "")
                raise DataError(f"{path}: line {line_no}, column {names[column]}: "
                                f"{value.strip()!r} is not a number{hint}", file=str(path),
                                line=line_no, column=names[column]) from exc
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
    from identification.io.table_reader import is_number

    return is_number(text)




# ---------------------------------------------------------------- a run


@dataclass
class RunColumns:
    """A run's columns under the toolkit's names (``t`` always, relative to ``origin``),
    where each row is in the (reference) file (``rows``: CSV line or NPZ sample number,
    ``line`` says which), and how the run was read (``summary``, for the import summary)."""

    columns: dict[str, np.ndarray]
    rows: np.ndarray
    line: str  # "line" or "sample"
    where: str  # the file, or the run's files joined by "+"
    origin: float | None = None  # s: the first stamp when the stamps are dates, else None
    summary: dict[str, Any] = field(default_factory=dict)
    partial_lines: int = 0  # last lines cut mid-write, left out (``read_table``)


def _length(columns: dict[str, np.ndarray]) -> int:
    return len(next(iter(columns.values()))) if columns else 0


def time_hint(names: Sequence[str]) -> str:
    """``; column 'times' looks like time stamps: ...`` for a column named like time, else
    an empty string."""
    for name in names:
        if name.strip().lower() in TIME_LIKE[1:]:
            return (f"; column '{name}' looks like time stamps: --columns 't={name}' "
                    f"(times 1e-9 for nanoseconds: 't={name}*1e-9')")
    return ""


def array_hint(paths: Sequence[Path], names: Sequence[str] = ()) -> str:
    """``; its arrays 'positions', 'torques' are N x 7: ...`` for NPZ files holding 2-D
    arrays (one per quantity), else an empty string; the example maps t to a column of
    ``names`` that looks like time."""
    from identification.io.table_reader import npz_shapes

    wide = []
    for path in paths:
        if path.suffix.lower() != ".npz" or not path.is_file():
            continue
        try:
            wide += [(key, shape) for key, (shape, _) in npz_shapes(path).items()
                     if len(shape) == 2]
        except ValueError:
            continue
    if not wide:
        return ""
    listed = ", ".join(f"'{key}'" for key, _ in wide[:5])
    first = wide[0][1]
    time = next((n for n in names if n.strip().lower() in TIME_LIKE[1:]), "times")
    return (f"; its arrays {listed} are {first[0]} x {first[1]} (samples x columns): map their "
            f"columns, e.g. --columns 't={time},q_{{joint}}=positions[{{index}}],"
            "tau_{joint}=torques[{index}]'")


def read_run(paths: Sequence[Path], joint_names: Sequence[str] | None,
             column_map: ColumnMap | None, rate: float | None = None,
             gap_factor: float = 5.0, order: Sequence[str] | None = None) -> RunColumns:
    """The toolkit's columns of one file or of the files of one run (module docstring):
    ``t`` from the file(s) or ``k / rate``, relative to the first stamp when it is a date.
    ``order``: the joint order a column map's ``{index}`` counts (all the URDF's joints,
    locked ones too, whose columns are then read when the file has them; default:
    ``joint_names``). One-line errors name the file and the column."""
    paths = [Path(p) for p in paths]
    where = "+".join(str(p) for p in paths)
    joints = list(joint_names or [])
    order = list(order) if order is not None and joint_names is not None else None
    sources: set[str] = set()
    if column_map is not None:
        if joint_names is None and any("{" in e.target for e in column_map.entries):
            raise DataError(f"{where}: column map: per-joint templates need the robot's "
                            "joint names", file=where)
        mapping = column_map.resolve(joints, order)
        sources = {source for source, _ in mapping.values()} | {
            source for source, _ in column_map.resolve_any(order or [], order).values()}
        for path in paths:
            check_joint_order(path, mapping, joints)

    def needed(name: str) -> bool:
        return bool(TOOLKIT_COLUMN.match(name)) or name in sources

    dropped: list[str] = []
    if len(paths) == 1:
        columns, rows = read_table(paths[0], needed, dropped)
        raw_names = list(columns)
        if column_map is not None:
            columns = column_map.apply(columns, joints, where, order=order)
        columns = with_units_read(columns, where)
        line = "sample" if paths[0].suffix.lower() == ".npz" else "line"
        summary: dict[str, Any] = {}
    else:
        columns, rows, line, summary, raw_names = _joined(paths, where, joints, column_map,
                                                          needed, gap_factor, order, dropped)
    for message in dropped:  # said once, when read
        print(f"note: {message}", file=sys.stderr, flush=True)
    if "t" not in columns:
        if rate is None:
            raise DataError(
                f"{where}: no time column t: give the log's sampling rate (--rate HZ: stamps "
                f"k / rate) or map its time column (--columns 't=<column>')"
                + (array_hint(paths, raw_names) or time_hint(raw_names)), file=where,
                column="t")
        columns["t"] = np.arange(_length(columns)) / float(rate)
        summary["time_source"] = f"rate {float(rate):g} Hz (no time column: stamps k / rate)"
    else:
        summary.setdefault("time_source", "column t")
    t = columns["t"]
    finite = np.flatnonzero(np.isfinite(t))
    origin = None
    if finite.size and t[finite[0]] >= ABSOLUTE_STAMPS:  # a date: seconds from the start
        origin = float(t[finite[0]])
        columns["t"] = t - origin
    return RunColumns(columns, rows, line, where, origin, summary, len(dropped))


def _joined(paths: list[Path], where: str, joints: list[str], column_map: ColumnMap | None,
            needed: Callable[[str], bool], gap_factor: float, order: list[str] | None = None,
            dropped: list[str] | None = None
            ) -> tuple[dict[str, np.ndarray], np.ndarray, str, dict[str, Any], list[str]]:
    """The files of one run joined (module docstring): columns, rows and row label of the
    reference file, the join's summary and every column name the files have."""
    parts = []  # (name, toolkit columns, rows, line)
    raw_names: list[str] = []
    owner: dict[str, str] = {}
    for path in paths:
        columns, rows = read_table(path, needed, dropped)
        raw_names += [n for n in columns if n not in raw_names]
        if column_map is not None:
            columns = column_map.apply(columns, joints, str(path), partial=True, order=order)
        columns = with_units_read(columns, str(path))
        own = {k: v for k, v in columns.items() if TOOLKIT_COLUMN.match(k)}
        if not any(k != "t" for k in own):
            raise DataError(f"{path}: none of its columns is read (q_<joint>, dq_, ddq_, tau_, "
                            "current_, or the sources of --columns)" + array_hint([path]),
                            file=str(path))
        for name in own:
            if name != "t" and name in owner:
                raise DataError(f"{where}: column {name} is in both {owner[name]} and {path}",
                                file=where, column=name)
            owner.setdefault(name, str(path))
        parts.append((str(path), own, rows, "sample" if path.suffix.lower() == ".npz"
                      else "line"))
    if column_map is not None:
        every = {name: None for name in raw_names}
        for target, (source, _) in column_map.resolve(joints, order).items():
            if target not in owner:
                raise DataError(f"{where}: column map: {missing_source(source, every)} for "
                                f"{target} in any of its files", file=where, column=source)
    lengths = [_length(c) for _, c, _, _ in parts]
    stamped = ["t" in c for _, c, _, _ in parts]
    files = [{"file": name, "rows": n, "time_stamps": s}
             for (name, _, _, _), n, s in zip(parts, lengths, stamped, strict=True)]
    same_stamps = all(stamped) and len(set(lengths)) == 1 and all(
        np.array_equal(parts[0][1]["t"], c["t"], equal_nan=True) for _, c, _, _ in parts[1:])
    if all(stamped) and not same_stamps:
        return (*_by_stamps(parts, where, gap_factor, files), raw_names)
    if len(set(lengths)) > 1:
        a, n_a, b, n_b = parts[0][0], lengths[0], *next(
            (p[0], n) for p, n in zip(parts, lengths, strict=True) if n != lengths[0])
        no = [p[0] for p, s in zip(parts, stamped, strict=True) if not s]
        raise DataError(f"{where}: {a} has {n_a} rows and {b} {n_b}: files without time stamps "
                        f"({', '.join(no)}) are joined row by row and must have as many rows; "
                        "give each its time column (--columns 't=<column>')",
                        file=where, value=n_b)
    columns: dict[str, np.ndarray] = {}
    first_stamped = next((c for _, c, _, s in parts if "t" in c), None)
    for _, own, _, _ in parts:
        columns.update({k: v for k, v in own.items() if k != "t"})
    if first_stamped is not None:
        columns["t"] = first_stamped["t"]
    by = "row (identical time stamps)" if same_stamps else "row"
    summary = {"joined": {"by": by, "files": files}}
    return columns, parts[0][2], parts[0][3], summary, raw_names


def _clean_stamps(name: str, own: dict[str, np.ndarray], rows: np.ndarray, line: str
                  ) -> tuple[np.ndarray, np.ndarray]:
    """One file's stamps and its other columns stacked (n, k), at the rows where every
    column has a value and the stamp differs from the one before (the first of repeated
    stamps kept); a stamp going backwards is an error naming the line."""
    names = [k for k in own if k != "t"]
    values = np.column_stack([own[k] for k in names])
    t = own["t"]
    complete = np.isfinite(t) & np.all(~np.isnan(values), axis=1)
    t, values, rows = t[complete], values[complete], rows[complete]
    steps = np.diff(t)
    back = np.flatnonzero(steps < 0)
    if back.size:
        k = int(back[0]) + 1
        raise DataError(f"{name}: time goes backwards at {line} {rows[k]} (t = {t[k]:.9g} s "
                        f"after {t[k - 1]:.9g} s)", file=name, line=int(rows[k]))
    keep = np.concatenate([[True], steps > 0])
    if np.count_nonzero(keep) < 2:
        raise DataError(f"{name}: fewer than 2 rows with a time stamp and every value",
                        file=name)
    return t[keep], values[keep]


def _by_stamps(parts: list, where: str, gap_factor: float, files: list[dict[str, Any]]
               ) -> tuple[dict[str, np.ndarray], np.ndarray, str, dict[str, Any]]:
    """The files joined at the stamps of the fastest one (module docstring)."""
    steps = []
    for name, own, _, _ in parts:
        t = own["t"][np.isfinite(own["t"])]
        positive = np.diff(t)[np.diff(t) > 0]
        if not positive.size:
            raise DataError(f"{name}: its time stamps do not increase", file=name, column="t")
        steps.append(float(np.median(positive)))
    reference = int(np.argmin(steps))
    ref_name, ref_own, ref_rows, ref_line = parts[reference]
    t_ref = ref_own["t"]
    columns = dict(ref_own)
    outside = np.zeros(t_ref.shape[0], dtype=bool)
    for index, (name, own, rows, line) in enumerate(parts):
        if index == reference:
            continue
        t, values = _clean_stamps(name, own, rows, line)
        joined = np.full((t_ref.shape[0], values.shape[1]), np.nan)
        for piece in split_at_gaps(t, gap_factor * steps[index]):
            if piece.stop - piece.start < 2:
                continue
            t_piece = t[piece]
            inside = np.flatnonzero((t_ref >= t_piece[0]) & (t_ref <= t_piece[-1]))
            if inside.size:
                joined[inside] = resample(t_piece, values[piece], t_ref[inside])
        if np.isnan(joined).all():
            finite = t_ref[np.isfinite(t_ref)]
            raise DataError(f"{where}: the stamps of {name} ({t[0]:.9g} to {t[-1]:.9g} s) do "
                            f"not overlap those of {ref_name} ({finite[0]:.9g} to "
                            f"{finite[-1]:.9g} s)", file=name, column="t")
        outside |= np.isnan(joined).any(axis=1) & np.isfinite(t_ref)
        for k, column in enumerate(c for c in own if c != "t"):
            columns[column] = joined[:, k]
    for entry, step in zip(files, steps, strict=True):
        entry["median_step_s"] = step
    summary = {"joined": {
        "by": "time stamps", "reference": ref_name,
        "interpolation": "cubic spline through each other file's samples at the reference "
                         "stamps, between its gaps",
        "rows_outside_other_files": int(np.count_nonzero(outside)), "files": files}}
    return columns, ref_rows, ref_line, summary
