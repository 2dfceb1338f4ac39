"""Numeric tables from CSV and NPZ files, read in blocks, with one-line errors.

CSV: a header line of column names, then one row of numbers per line. The header may
start with a UTF-8 byte-order mark and its names may be quoted (``"q_LSP"``); columns
are separated by commas, or by semicolons or tabs (detected from the header, and said
in one line through ``note``). The body is parsed in blocks of about 16 MB by
``numpy.loadtxt`` (its C parser, so at its speed) into one preallocated array: memory
is the table plus one block, never the file's text. Line numbers in messages are file
lines (the header is line 1; blank lines, which are skipped, still count).

NPZ: one 1-D numeric array per column, or one N x k array per quantity (rows are samples:
columns ``name[0]`` .. ``name[k-1]``), each copied into the columns of one column-major
table as it is loaded (memory: the table plus one array).
"""

from __future__ import annotations

import io
import os
import sys
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BLOCK_BYTES = 1 << 24
SEPARATORS = {",": "comma", ";": "semicolon", "\t": "tab"}


@dataclass
class Table:
    """Columns by name (1-D float arrays of equal length) and how to name a row."""

    columns: dict[str, np.ndarray]
    delimiter: str | None  # None for NPZ
    where: Callable[[int], str]  # data row index (0-based) -> "line 12" or "sample 11"
    lines: int | None = None  # CSV: lines after the header (blank ones too); None for NPZ
    partial: str | None = None  # CSV: why its cut last line was left out (None: none was)


def _stderr_note(message: str) -> None:
    print(f"note: {message}", file=sys.stderr, flush=True)


def not_text_csv(path: str | os.PathLike) -> str:
    """The one-line error for a CSV file that is not UTF-8 text: says so of UTF-16 (what
    spreadsheets on Windows write as "Unicode text"), which can be saved as UTF-8."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            head = handle.read(2)
    except OSError:
        head = b""
    if head in (b"\xff\xfe", b"\xfe\xff"):
        return f"{path}: a UTF-16 text file: save it as a UTF-8 CSV file"
    return f"{path}: not a text CSV file (not UTF-8)"


def parse_header(path: Path, line: bytes) -> tuple[list[str], str]:
    """Column names and separator of a CSV header line (bytes, BOM and quotes allowed)."""
    try:
        text = line.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(not_text_csv(path)) from exc
    text = text.strip("\r\n")
    if "," in text:
        delimiter = ","
    elif ";" in text:
        delimiter = ";"
    elif "\t" in text:
        delimiter = "\t"
    else:
        delimiter = ","
    names = []
    for raw in text.split(delimiter):
        name = raw.strip()
        if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
            name = name[1:-1].strip()
        names.append(name)
    if not text.strip():
        raise ValueError(f"{path}: the first line must be a header of column names (t, q_..., ...)")
    if any(not name for name in names):
        raise ValueError(f"{path}: line 1: {unnamed_columns(names)}")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"{path}: column '{duplicates[0]}' appears more than once")
    return names, delimiter


def unnamed_columns(names: list[str]) -> str:
    """Why a header with an empty name cannot be read, in words, with the likely cause: a
    first column without a name (the index pandas writes unless ``index=False``), or
    separators at the end of the line."""
    empty = [i for i, name in enumerate(names) if not name]
    trailing = len(names) - len(empty) if empty == list(range(len(names) - len(empty),
                                                               len(names))) else None
    if empty == [0] and len(names) > 1:
        return ("the first column has no name: a pandas index? write the file with "
                "index=False (or drop that column), or name it")
    if trailing:
        return (f"the header ends in {len(empty)} separator{'s' if len(empty) > 1 else ''} "
                "(an empty last column name): remove the trailing separators from the lines, "
                "or name the column")
    return (f"the header has an empty column name (column {empty[0] + 1}, after "
            f"'{names[empty[0] - 1]}')" if empty[0] else
            "the header has an empty column name (column 1)")


def is_number(text: str) -> bool:
    """True when ``text`` is a number as a data file writes it (``1.5``, ``-2e-3``, ``nan``,
    ``inf``; blanks around it allowed): what ``float`` reads, without Python's digit
    separators (``1_000``), which no CSV writer uses and numpy does not read."""
    if "_" in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def _line_problem(path: Path, text: str, first_line: int, names: list[str],
                  delimiter: str) -> str | None:
    """A one-line description of the first unreadable row of ``text`` (file line
    ``first_line`` onwards), or None if every row reads."""
    for offset, line in enumerate(text.splitlines()):
        if not line.strip():
            continue
        line_no = first_line + offset
        fields = line.split(delimiter)
        if len(fields) != len(names):
            return (f"{path}: line {line_no} has {len(fields)} values, the header has "
                    f"{len(names)} columns")
        for name, field in zip(names, fields, strict=True):
            if not is_number(field):
                hint = ""
                if delimiter != "," and "," in field:
                    hint = " (decimal commas are not read: use a point)"
                elif "_" in field:
                    hint = " (digit separators '_' are not read: write 1000, not 1_000)"
                return (f"{path}: line {line_no}, column {name}: {field.strip()!r} is not a "
                        f"number{hint}")
    return None


def _data_line_numbers(path: Path) -> Callable[[int], str]:
    """Row index -> file line, by rescanning the file (only when a message needs it)."""

    def where(row: int) -> str:
        seen = -1
        with open(path, "rb") as handle:
            handle.readline()
            for line_no, line in enumerate(handle, start=2):
                if line.strip():
                    seen += 1
                    if seen == row:
                        return f"line {line_no}"
        return f"data row {row + 1}"

    return where


def read_csv(path: str | os.PathLike, note: Callable[[str], None] | None = None,
             block_bytes: int = BLOCK_BYTES) -> Table:
    """Read a CSV table in blocks (see the module docstring); ValueError naming the file
    and the line on any problem. ``note`` gets one line when the separator is not a comma
    (default: printed on stderr)."""
    path = Path(path)
    note = note or _stderr_note
    size = path.stat().st_size
    with open(path, "rb") as handle:
        header = handle.readline()
        names, delimiter = parse_header(path, header)
        if delimiter != ",":
            note(f"{path}: columns are separated by {SEPARATORS[delimiter]}s "
                 f"({delimiter!r}), not commas; read as such")
        body_start = handle.tell()
        if size == body_start:
            raise ValueError(f"{path}: no data rows")
        # one pass: the table is sized from the first block's bytes per row (unused rows
        # are never touched, so never resident) and grown in the rare case it is short
        table = np.empty((0, len(names)), order="F")
        partial = None
        rows = 0
        line_no = 2
        last = b"\n"
        position = body_start
        while True:
            data = handle.read(block_bytes)
            if not data:
                break
            last = data[-1:]
            cut = data.rfind(b"\n") + 1
            if 0 < cut < len(data) and position + len(data) < size:
                data = data[:cut]  # the cut line is read again with the next block
                handle.seek(position + cut)
            elif cut == 0 and position + len(data) < size:  # a line longer than a block
                data += handle.readline()
                last = data[-1:]
            position += len(data)
            if position >= size and last != b"\n":
                data, last, partial = _without_partial_last_line(path, data, line_no, names,
                                                                 delimiter, note, last)
            newlines = data.count(b"\n")
            if data and not data.isspace():
                block = _parse_block(path, data, line_no, names, delimiter)
                if rows + block.shape[0] > table.shape[0]:
                    per_row = len(data) / max(block.shape[0], 1)
                    table = _grown(table, rows, rows + block.shape[0],
                                   int(1.1 * (size - body_start) / per_row) + 16)
                _copy_rows(table, rows, block)
                rows += block.shape[0]
            line_no += newlines
    if rows == 0:
        raise ValueError(f"{path}: no data rows")
    lines = line_no - 2 + (last != b"\n")  # lines after the header, blank ones too
    table = table[:rows]  # a view: each column stays contiguous
    return Table({name: table[:, i] for i, name in enumerate(names)}, delimiter,
                 _data_line_numbers(path), lines, partial)


CUT_ENDINGS = (".", "e", "E", "+", "-")  # a number cut mid-write ends so ("-0.", "1.5e-")


def cut_last_line(path: str | os.PathLike, tail: str, line_no: int, n_names: int,
                  delimiter: str | None) -> str | None:
    """Why ``tail``, the file's last line (``line_no``) written without a line end, is a
    line a logger stopped writing mid-way (fewer values than the header's ``n_names``, or
    a last value that ends in ``CUT_ENDINGS``, such as ``-0.``), in one line; None when it
    reads as a whole line."""
    if not tail.strip():
        return None
    fields = tail.split(delimiter) if delimiter is not None else tail.split()
    last = fields[-1].strip()
    if len(fields) < n_names:
        why = f"has {len(fields)} of {n_names} values"
    elif len(fields) == n_names and last.endswith(CUT_ENDINGS):
        why = f"ends in the cut number {last!r}"
    else:
        return None
    return (f"{path}: the last line ({line_no}) {why} and no line end, as a logger stopped "
            "mid-write leaves it: left out (counted in incomplete_rows_dropped)")


def _without_partial_last_line(path: Path, data: bytes, first_line: int, names: list[str],
                               delimiter: str, note: Callable[[str], None], last: bytes
                               ) -> tuple[bytes, bytes, str | None]:
    """The file's last block without its last line when that line has no line end and was
    cut mid-write (``cut_last_line``), said in one ``note``; else the block as it is.
    Returns the block, its last byte and the note (None: nothing left out)."""
    cut = data.rfind(b"\n") + 1
    tail = data[cut:].decode("latin-1")
    line_no = first_line + data[:cut].count(b"\n")
    message = cut_last_line(path, tail, line_no, len(names), delimiter)
    if message is None:
        return data, last, None
    note(message)
    return data[:cut], b"\n", message


def _grown(table: np.ndarray, rows: int, needed: int, estimate: int) -> np.ndarray:
    """A column-major table of at least ``needed`` rows holding the first ``rows`` of
    ``table``: ``estimate`` rows the first time, then 1.5 times larger."""
    capacity = max(needed, estimate if table.shape[0] == 0 else int(1.5 * table.shape[0]))
    out = np.empty((capacity, table.shape[1]), order="F")
    out[:rows] = table[:rows]
    return out


def _copy_rows(table: np.ndarray, start: int, block: np.ndarray, run: int = 4096) -> None:
    """``table[start: start + len(block)] = block`` in runs of rows that stay in cache
    (a row-major block into a column-major table)."""
    n = block.shape[0]
    for r in range(0, n, run):
        table[start + r: start + min(r + run, n)] = block[r: r + run]


def _parse_block(path: Path, data: bytes, first_line: int, names: list[str],
                 delimiter: str) -> np.ndarray:
    try:
        block = np.loadtxt(io.BytesIO(data), delimiter=delimiter, ndmin=2, dtype=float,
                           comments=None, encoding="latin-1")  # numbers are ASCII: fastest
    except (ValueError, UnicodeDecodeError) as exc:
        text = data.decode("utf-8", errors="replace")
        problem = _line_problem(path, text, first_line, names, delimiter)
        raise ValueError(problem or f"{path}: unreadable data rows from line {first_line} "
                         f"(expected {len(names)} numbers per line)") from exc
    if block.shape[1] != len(names):
        raise ValueError(f"{path}: header has {len(names)} columns but rows have "
                         f"{block.shape[1]} (line {first_line} onwards)")
    return block


def npz_shapes(path: str | os.PathLike) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of every array of an NPZ archive, read from the array headers (no
    array is loaded); an array whose header cannot be read (pickled objects) is left out.
    One-line ValueError when the file is not a zip archive."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a readable NPZ file (not a zip archive)")
    out = {}
    try:
        with zipfile.ZipFile(path) as archive:
            for member in archive.namelist():
                if not member.endswith(".npy"):
                    continue
                with archive.open(member) as handle:
                    try:
                        version = np.lib.format.read_magic(handle)
                        if version == (1, 0):
                            shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
                        else:
                            shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
                    except ValueError:
                        continue
                out[member[:-4]] = (tuple(shape), dtype)
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, NotImplementedError,
            zlib.error, ValueError) as exc:  # ValueError: e.g. a member name not UTF-8
        raise ValueError(f"{path}: not a readable NPZ file") from exc
    return out


def column_names(key: str, shape: tuple[int, ...]) -> list[str]:
    """The table columns of an NPZ array: ``key`` for a 1-D array, ``key[0]`` ..
    ``key[k-1]`` for an N x k one (rows are samples), none for other shapes."""
    if len(shape) == 1:
        return [key]
    if len(shape) == 2:
        return [f"{key}[{i}]" for i in range(shape[1])]
    return []


def read_npz(path: str | os.PathLike, needed: Callable[[str], bool] | None = None) -> Table:
    """Read an NPZ table as float64 columns of one column-major table (memory: the table
    plus the array being loaded); one-line ValueError for anything else, damaged archives
    included. A 1-D real numeric array is one column; an N x k array (rows are samples,
    e.g. ``positions`` of N samples x k joints) is k columns ``name[0]`` .. ``name[k-1]``,
    copied bit for bit. Without ``needed`` every array must be a 1-D or 2-D real numeric
    one; with it, an array none of whose columns it needs is left out unless it is a 1-D
    real numeric one (names, settings, calibrations are left out)."""
    path = Path(path)
    shapes = npz_shapes(path)
    try:
        with np.load(path, allow_pickle=False) as archive:
            keys = archive.files
            planned = {}  # key -> its column names, for the arrays to load
            for key in keys:
                shape, dtype = shapes.get(key, ((), np.dtype(object)))
                names = column_names(key, shape)
                numeric = np.issubdtype(dtype, np.number) and not np.issubdtype(
                    dtype, np.complexfloating)
                if needed is not None and not any(needed(n) for n in names) and not (
                        len(shape) == 1 and numeric):
                    continue
                if len(shape) not in (1, 2):
                    raise ValueError(f"{path}: array {key!r} must be 1-D (a column) or 2-D "
                                     f"(samples x columns), got shape {shape}")
                if not numeric:
                    raise ValueError(f"{path}: array {key!r} is not real-valued numeric")
                planned[key] = names
            lengths = [shapes[k][0][0] for k in planned]
            n = max(set(lengths), key=lengths.count) if lengths else 0  # the usual length
            width = sum(len(names) for k, names in planned.items() if shapes[k][0][0] == n)
            table = np.empty((n, width), order="F")  # column-major, the usual length
            out = {}
            column = 0
            for key, names in planned.items():
                value = np.asarray(archive[key])
                if value.shape != shapes[key][0]:
                    raise ValueError(f"{path}: array {key!r} is not readable")
                if value.shape[0] == n:  # copied in, the loaded array freed
                    block = table[:, column: column + len(names)]
                    block[...] = value.reshape(n, len(names))
                    out.update({name: table[:, column + i] for i, name in enumerate(names)})
                    column += len(names)
                else:  # a length the others do not have: kept apart (read_table refuses)
                    value = value.astype(float, copy=False).reshape(value.shape[0], -1)
                    out.update({name: value[:, i] for i, name in enumerate(names)})
                del value
    except (zipfile.BadZipFile, OSError, EOFError, RuntimeError, NotImplementedError,
            zlib.error) as exc:  # damaged archives: CRC, "encrypted" and compression flags
        raise ValueError(f"{path}: not a readable NPZ file") from exc
    except ValueError as exc:  # e.g. object arrays, which need pickle
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a readable NPZ file (only numeric arrays)") from exc
    return Table(out, None, lambda row: f"sample {row + 1}")


def side_by_side(arrays: list[np.ndarray]) -> np.ndarray:
    """``numpy.column_stack(arrays)``, as a view when they are consecutive columns of one
    column-major table (the block reader's: no copy of the signals)."""
    first = arrays[0]
    table = first.base
    n = first.shape[0]
    if (isinstance(table, np.ndarray) and table.ndim == 2 and table.flags.f_contiguous
            and table.dtype == np.float64
            and all(a.base is table and a.shape == (n,) and a.strides == (8,)
                    for a in arrays)):
        column = table.strides[1]
        origin = table.__array_interface__["data"][0]
        starts = [a.__array_interface__["data"][0] - origin for a in arrays]
        i, row = divmod(starts[0], column)
        if (all(b - a == column for a, b in zip(starts[:-1], starts[1:], strict=True))
                and row % 8 == 0 and row // 8 + n <= table.shape[0]):
            return table[row // 8: row // 8 + n, i: i + len(arrays)]
    return np.column_stack(arrays)


ROS_BAG_SUFFIXES = (".bag", ".db3", ".mcap")


def unknown_format(path: str | os.PathLike) -> str:
    """The one-line error for a data file of a suffix no reader takes (a ROS bag: what
    to export from it)."""
    path = Path(path)
    text = f"{path}: unknown data format '{path.suffix}' (use .csv or .npz)"
    if path.suffix.lower() in ROS_BAG_SUFFIXES:
        text += ("; a ROS bag is not read: export its joint states (time, positions, "
                 "velocities, efforts) to a CSV file and map its columns with --columns")
    return text


def read_table(path: str | os.PathLike, note: Callable[[str], None] | None = None) -> Table:
    """A CSV (``.csv``) or NPZ (``.npz``) table, by suffix."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_csv(path, note)
    if suffix == ".npz":
        return read_npz(path)
    raise ValueError(unknown_format(path))
