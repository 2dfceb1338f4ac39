"""Experiment data files: read, validate, write; and the derivative estimation.

Layout (CSV with a header row, or NPZ with the same keys, one 1-D array each):
``t`` (s), ``q_<joint>`` (rad), optional ``dq_<joint>`` (rad/s) and
``ddq_<joint>`` (rad/s^2), ``tau_<joint>`` (N m). Other columns are ignored.

When velocities and accelerations are absent they are estimated (``prepare``):
positions and torques go through the same zero-phase Butterworth low-pass
(``scipy.signal.butter`` as second-order sections + ``sosfiltfilt``, "parallel
filtering", so the torque and the regressor see the same filter), velocities and
accelerations are central differences of the filtered positions, the filter's edge
transients are trimmed, and the result is decimated. The regressor columns are
low-passed with the same filter as the torques (``regression_system``), so filtering
never biases the fit.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from identification.errors import DataError, InputError
from identification.io.atomic import atomic_write
from identification.io.table_reader import not_text_csv, unknown_format
from identification.regressor.observation import ColumnSet, observation_matrix, stack_torques
from identification.signal.filters import (
    DEFAULT_CUTOFF,
    DEFAULT_ORDER,
    lowpass,
    noise_bandwidth,
    sampling_rate,
)

PREFIXES = ("q", "dq", "ddq", "tau")
# Largest magnitude of a data value: sums of squares of larger ones overflow the fit.
MAX_MAGNITUDE = 1e150


@dataclass
class LogRows:
    """The rows of a segment as logged (``log_import.import_log(keep_rows=True)``): times
    (s; stamps replaced by the fitted clock when they were) and the raw values, arrays
    (n_rows, n_joints) except ``t`` (n_rows,). Not resampled: the rows validate scores."""

    t: np.ndarray  # s
    q: np.ndarray  # rad
    tau: np.ndarray  # N m
    dq: np.ndarray | None = None  # rad/s
    ddq: np.ndarray | None = None  # rad/s^2

    @property
    def n_rows(self) -> int:
        return int(self.t.shape[0])


@dataclass
class ExperimentData:
    """Samples of one experiment, all arrays (n_samples, n_joints) except ``t`` (n_samples,)."""

    t: np.ndarray  # s
    q: np.ndarray  # rad
    tau: np.ndarray  # N m
    joint_names: list[str]
    dq: np.ndarray | None = None  # rad/s
    ddq: np.ndarray | None = None  # rad/s^2
    source: str = "data"
    # Where sample k is in the file ("line 12", "sample 12"): for messages only.
    locate: Callable[[int], str] | None = field(default=None, repr=False, compare=False)
    # The rows as logged, when the import keeps them (``LogRows``; validate scores them).
    rows: LogRows | None = field(default=None, repr=False, compare=False)
    # The file it was read from (``log_import``: a file's segments share it); None: ``source``.
    file: str | None = field(default=None, compare=False)

    def where(self, row: int) -> str:
        """Where sample ``row`` (0-based) is in the source file, e.g. ``line 12``."""
        return self.locate(row) if self.locate is not None else f"sample {row + 1}"

    def __post_init__(self) -> None:
        """Check that the arrays agree in shape with ``t`` and the joints, and are finite."""
        where = self.source
        names = list(self.joint_names)
        if not all(isinstance(name, str) for name in names) or not names:
            raise ValueError(f"{where}: joint_names must be a non-empty list of names")
        self.joint_names = names
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"{where}: t must be a non-empty 1-D array of times (s), "
                             f"got shape {t.shape}")
        self.t = t
        expected = (t.size, len(names))
        for label in ("q", "tau", "dq", "ddq"):
            value = getattr(self, label)
            if value is None:
                if label in ("q", "tau"):
                    raise ValueError(f"{where}: {label} is required")
                continue
            array = np.asarray(value, dtype=float)
            if array.shape != expected:
                raise ValueError(
                    f"{where}: {label} has shape {array.shape}, expected {expected} "
                    f"({t.size} samples of t x {len(names)} joints)"
                )
            setattr(self, label, array)
        for label in ("t", "q", "tau", "dq", "ddq"):
            array = getattr(self, label)
            if array is None or np.isfinite(array).all():  # no flattened copy when all finite
                continue
            bad = np.flatnonzero(~np.isfinite(array.reshape(-1)))
            if bad.size:
                row = int(bad[0]) // (1 if array.ndim == 1 else array.shape[1])
                column = label if array.ndim == 1 else \
                    f"{label}_{names[int(bad[0]) % array.shape[1]]}"
                raise ValueError(f"{where}: non-finite value in {column} at sample {row + 1}")
        for label in ("q", "tau", "dq", "ddq"):
            array = getattr(self, label)
            if array is None or not array.size or float(np.max(np.abs(array))) <= MAX_MAGNITUDE:
                continue
            flat = int(np.argmax(np.abs(array).reshape(-1)))
            row, j = divmod(flat, array.shape[1])
            raise DataError(f"{where}: {label}_{names[j]} at sample {row + 1} is "
                            f"{array.reshape(-1)[flat]:.3g}, beyond {MAX_MAGNITUDE:.0e} (its "
                            "square overflows the fit): a unit or format error?", file=where,
                            column=f"{label}_{names[j]}", value=float(array.reshape(-1)[flat]),
                            limit=MAX_MAGNITUDE)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def has_derivatives(self) -> bool:
        """True if velocities and accelerations were measured (or are exact)."""
        return self.dq is not None and self.ddq is not None

    def columns(self) -> dict[str, np.ndarray]:
        """The file columns in order: ``t``, ``q_*``, ``dq_*``, ``ddq_*``, ``tau_*``."""
        out: dict[str, np.ndarray] = {"t": self.t}
        for prefix, values in (("q", self.q), ("dq", self.dq), ("ddq", self.ddq),
                               ("tau", self.tau)):
            if values is None:
                continue
            for j, name in enumerate(self.joint_names):
                out[f"{prefix}_{name}"] = values[:, j]
        return out


# ---------------------------------------------------------------- writing


def write_data(path: str | os.PathLike, data: ExperimentData) -> Path:
    """Write ``data`` atomically as CSV (``.csv``) or NPZ (``.npz``), by suffix."""
    return atomic_write(path, data_writer(path, data.columns()))


def data_writer(path: str | os.PathLike, columns: dict[str, np.ndarray],
                notes: Sequence[str] = ()) -> Callable[[Path], None]:
    """A writer of named 1-D ``columns`` as CSV or NPZ by the suffix of ``path`` (for
    ``atomic_write`` or ``OutputSet.write``); ValueError for another suffix. ``notes``: lines
    the file must carry (e.g. limit violations allowed by the user): ``# `` comment lines
    above the CSV header, a text array ``notes`` in an NPZ."""
    target = Path(path)
    suffix = target.suffix.lower()
    lines = [" ".join(str(note).split()) for note in notes]
    if suffix == ".npz":
        def writer(tmp: Path) -> None:
            arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
            if lines:
                arrays["notes"] = np.array(lines)
            with open(tmp, "wb") as handle:
                np.savez(handle, **arrays)
    elif suffix == ".csv":
        def writer(tmp: Path) -> None:
            table = np.column_stack(list(columns.values()))
            buffer = io.StringIO()
            for line in lines:
                buffer.write(f"# {line}\n")
            np.savetxt(buffer, table, delimiter=",", fmt="%.17g",
                       header=",".join(columns), comments="")
            tmp.write_text(buffer.getvalue(), encoding="utf-8")
    else:
        raise ValueError(unknown_format(target))
    return writer


# ---------------------------------------------------------------- reading


def _unquoted(name: str) -> str:
    """A header name without surrounding blanks and one pair of quotes (``"q_1"`` -> q_1)."""
    name = name.strip()
    if len(name) >= 2 and name[0] == name[-1] and name[0] in "\"'":
        name = name[1:-1].strip()
    return name


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], Callable[[int], str]]:
    """The columns of a comma-separated file and where each row is (``line 12``): the
    header checked here, the body read in blocks by ``table_reader.read_csv`` (memory the
    table plus one block, never the file's text)."""
    from identification.io.table_reader import read_csv

    try:
        with open(path, encoding="utf-8-sig") as handle:  # -sig: a UTF-8 BOM is skipped
            header = handle.readline()
    except UnicodeDecodeError as exc:
        raise ValueError(not_text_csv(path)) from exc
    if "," not in header:
        for separator, label in ((";", "';'"), ("\t", "tabs"), ("|", "'|'")):
            if separator in header:
                raise ValueError(f"{path}: the header's columns are separated by {label}; "
                                 "use commas (t,q_<joint>,...,tau_<joint>)")
    names = [_unquoted(name) for name in header.strip().split(",")]
    if not header.strip() or any(not name for name in names):
        raise ValueError(f"{path}: the first line must be a header of column names (t, q_..., ...)")
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"{path}: column '{duplicates[0]}' appears more than once")
    table = read_csv(path, note=lambda _message: None)  # commas: no note to give
    return table.columns, table.where


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    from identification.io.table_reader import read_npz

    return read_npz(path).columns


def _joints_in(columns: dict[str, np.ndarray]) -> list[str]:
    return [name[2:] for name in columns if name.startswith("q_")]


def _stack(path: Path, columns: dict[str, np.ndarray], prefix: str, joints: list[str],
           required: bool) -> np.ndarray | None:
    present = [f"{prefix}_{j}" in columns for j in joints]
    if not any(present) and not required:
        return None
    if not all(present):
        missing = joints[present.index(False)]
        raise ValueError(f"{path}: missing column {prefix}_{missing}")
    from identification.io.table_reader import side_by_side

    # a view of the table read when the joints' columns are side by side (no copy)
    return side_by_side([columns[f"{prefix}_{j}"] for j in joints])


def read_data(
    path: str | os.PathLike,
    joint_names: list[str] | None = None,
    n_parameters: int = 0,
) -> ExperimentData:
    """Read and validate a data file (CSV or NPZ, by suffix).

    ``joint_names``: the robot's joints, which the file must match exactly (default:
    the joints of its ``q_`` columns). ``n_parameters``: refuse files with fewer
    equations (samples x joints) than that. Every problem is a one-line ValueError
    naming the file and the column, row or joint.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: data file not found")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        columns, where = _read_csv(path)
    elif suffix == ".npz":
        columns = _read_npz(path)

        def where(row: int) -> str:
            return f"sample {row + 1}"
    else:
        raise ValueError(unknown_format(path))

    if "t" not in columns:
        raise ValueError(f"{path}: missing column t")
    lengths = {len(v) for v in columns.values()}
    if len(lengths) != 1:
        raise ValueError(f"{path}: columns have different lengths {sorted(lengths)}")
    file_joints = _joints_in(columns)
    if joint_names is None:
        if not file_joints:
            raise ValueError(f"{path}: no q_<joint> columns")
        joints = file_joints
    else:
        joints = list(joint_names)
        unknown = [j for j in file_joints if j not in joints]
        if unknown:
            raise ValueError(
                f"{path}: joint '{unknown[0]}' (column q_{unknown[0]}) is not a joint of the "
                f"robot (joints: {', '.join(joints)})"
            )
    for prefix in PREFIXES[1:]:
        for name in columns:
            joint = name[len(prefix) + 1:]
            if name.startswith(prefix + "_") and joint not in file_joints:
                raise ValueError(f"{path}: column {name} has no matching q_{joint}")
    q = _stack(path, columns, "q", joints, required=True)
    tau = _stack(path, columns, "tau", joints, required=True)
    dq = _stack(path, columns, "dq", joints, required=False)
    ddq = _stack(path, columns, "ddq", joints, required=False)
    if (dq is None) != (ddq is None):
        given, absent = ("dq", "ddq") if ddq is None else ("ddq", "dq")
        raise ValueError(f"{path}: has {given}_ columns but no {absent}_ columns "
                         "(give both or neither)")

    used = ["t"] + [f"{p}_{j}" for p in PREFIXES for j in joints if f"{p}_{j}" in columns]
    for name in used:
        bad = np.flatnonzero(~np.isfinite(columns[name]))
        if bad.size:
            value = columns[name][bad[0]]
            kind = "NaN" if np.isnan(value) else "inf"
            raise ValueError(f"{path}: {kind} in column {name} at {where(int(bad[0]))}")
    t = columns["t"]
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = bad[0] + 1
        raise ValueError(f"{path}: time not strictly increasing at {where(int(k))} "
                         f"(t = {t[k]:.9g} s after {t[k - 1]:.9g} s)")
    n_samples = len(t)
    if n_samples * len(joints) < n_parameters:
        raise ValueError(
            f"{path}: {n_samples} samples x {len(joints)} joints = {n_samples * len(joints)} "
            f"equations, fewer than the {n_parameters} parameters to identify"
        )
    return ExperimentData(t=t, q=q, tau=tau, joint_names=joints, dq=dq, ddq=ddq,
                          source=str(path), locate=where)


# ---------------------------------------------------------------- derivatives


@dataclass
class PreparedData:
    """Samples ready for the regressor: states, the torques to fit, the raw torques.

    The arrays are at the kept samples (``indices`` into the file's rows). When the
    derivatives were estimated, ``full_q``, ``full_dq``, ``full_ddq`` hold the
    filtered states at every file row, so ``regression_system`` can filter the
    regressor columns exactly like the torques.
    """

    t: np.ndarray  # s
    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    ddq: np.ndarray  # rad/s^2
    tau: np.ndarray  # N m, low-passed when the derivatives were estimated
    tau_measured: np.ndarray  # N m, the file's torques at the same samples
    indices: np.ndarray  # rows of the file kept
    derivatives: str  # "measured" or "estimated"
    cutoff: float | None  # Hz, None when not filtered
    decimate: int
    rate: float | None = None  # Hz, when filtered
    order: int = DEFAULT_ORDER
    full_q: np.ndarray | None = None
    full_dq: np.ndarray | None = None
    full_ddq: np.ndarray | None = None
    sources: dict[str, str] | None = None  # where q, dq, ddq, tau came from

    @property
    def n_samples(self) -> int:
        """Number of samples kept."""
        return int(self.t.shape[0])

    @property
    def filtered(self) -> bool:
        """True if the torques (and so the regressor columns) are low-passed."""
        return self.derivatives == "estimated"

    @property
    def variance_inflation(self) -> float:
        """Factor on least-squares variances for the filter-correlated residuals.

        White sensor noise low-passed to a noise-equivalent bandwidth B (Hz) and kept
        at ``rate / decimate`` Hz has about ``2 B`` independent values per second, not
        ``rate / decimate``; the usual covariance ``sigma^2 (W^T W)^-1`` assumes the
        latter, so it is multiplied by ``max(1, rate / decimate / (2 B))``.
        """
        if not self.filtered:
            return 1.0
        bandwidth = noise_bandwidth(self.rate, self.cutoff, self.order)
        return max(1.0, self.rate / self.decimate / (2.0 * bandwidth))


@dataclass(frozen=True)
class SegmentInfo:
    """What ``prepare`` decides for one uniformly sampled segment (no arrays)."""

    source: str
    n_rows: int  # samples in the segment
    start: int  # first kept row
    stop: int  # end of the kept rows (exclusive)
    decimate: int
    derivatives: str  # "measured" or "estimated"
    cutoff: float | None = None  # Hz
    rate: float | None = None  # Hz
    order: int = DEFAULT_ORDER

    @property
    def indices(self) -> np.ndarray:
        """Rows kept (as ``PreparedData.indices``)."""
        return np.arange(self.start, self.stop, self.decimate)

    @property
    def n_samples(self) -> int:
        """Number of samples kept."""
        return len(range(self.start, self.stop, self.decimate))

    @property
    def filtered(self) -> bool:
        """True if positions, torques and regressor columns are low-passed."""
        return self.derivatives == "estimated"

    @property
    def variance_inflation(self) -> float:
        """As ``PreparedData.variance_inflation``."""
        if not self.filtered:
            return 1.0
        bandwidth = noise_bandwidth(self.rate, self.cutoff, self.order)
        return max(1.0, self.rate / self.decimate / (2.0 * bandwidth))


def plan_segment(
    data: ExperimentData,
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
    estimate_derivatives: bool | None = None,
) -> SegmentInfo:
    """The choices and checks of ``prepare``, without the arrays (the streaming path
    plans its blocks from them)."""
    source = data.source
    if decimate is not None and (int(decimate) != decimate or decimate < 1):
        raise ValueError(f"decimation factor must be a whole number >= 1, got {decimate}")
    estimate = (not data.has_derivatives) if estimate_derivatives is None else estimate_derivatives
    n = data.n_samples
    if not estimate:
        return SegmentInfo(source, n, 0, n, int(decimate or 1), "measured")
    rate = sampling_rate(data.t, source)
    if cutoff is None or not (math.isfinite(cutoff) and 0 < cutoff < 0.5 * rate):
        raise InputError(
            f"{source}: filter cut-off must be between 0 and the Nyquist frequency "
            f"{0.5 * rate:.6g} Hz, got {cutoff}", file=source, value=cutoff, limit=0.5 * rate
        )
    edge = int(math.ceil(3 * rate / cutoff - 1e-6)) if trim is None else int(trim)
    edge = max(edge, 2)  # samples using one-sided differences are always dropped
    padlen = 3 * (order + 1)
    if n <= max(padlen, 2 * edge + 2):
        raise ValueError(
            f"{source}: {n} samples are too few to filter and differentiate "
            f"(need more than {max(padlen, 2 * edge + 2)} at {rate:.6g} Hz, cut-off {cutoff} Hz)"
        )
    step = int(decimate) if decimate is not None else max(1, int(rate // (10.0 * cutoff)))
    return SegmentInfo(source, n, edge, n - edge, step, "estimated", float(cutoff), rate, order)


def prepare(
    data: ExperimentData,
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
    estimate_derivatives: bool | None = None,
) -> PreparedData:
    """States and torques for identification.

    Measured derivatives are used as they are (decimated if asked). Otherwise, or if
    ``estimate_derivatives``: q and tau are low-passed at ``cutoff`` Hz (order
    ``order``, zero phase), dq and ddq are central differences of filtered q (when
    only velocities were measured, ``dq`` is the low-passed measured velocity and
    ddq its central differences; ``sources`` says which),
    ``trim`` samples (default ``ceil(3 rate / cutoff)``, three periods of the
    cut-off, where the filter's start-up transient lives) are dropped at each end,
    and every ``decimate``-th sample is kept
    (default: the largest factor keeping 10 samples per cut-off period).
    """
    plan = plan_segment(data, cutoff, decimate, order, trim, estimate_derivatives)
    idx, step = plan.indices, plan.decimate
    if not plan.filtered:
        return PreparedData(data.t[idx], data.q[idx], data.dq[idx], data.ddq[idx],
                            data.tau[idx], data.tau[idx], idx, "measured", None, step,
                            sources={"q": "measured", "dq": "measured", "ddq": "measured",
                                     "tau": "measured"})
    rate = plan.rate
    q_f = lowpass(data.q, rate, cutoff, order)
    tau_f = lowpass(data.tau, rate, cutoff, order)
    filtered = f"low-passed at {cutoff:g} Hz"
    if data.dq is not None and data.ddq is None:  # measured velocities, no accelerations
        dq = lowpass(data.dq, rate, cutoff, order)
        sources = {"dq": f"measured, {filtered}",
                   "ddq": "central differences of the low-passed measured velocities"}
    else:
        dq = np.gradient(q_f, data.t, axis=0)
        sources = {"dq": "central differences of the low-passed positions",
                   "ddq": "central differences of dq (positions differentiated twice)"}
    ddq = np.gradient(dq, data.t, axis=0)
    sources = {"q": f"measured, {filtered}", **sources, "tau": f"measured, {filtered}"}
    return PreparedData(data.t[idx], q_f[idx], dq[idx], ddq[idx], tau_f[idx], data.tau[idx],
                        idx, "estimated", float(cutoff), step, rate=rate, order=order,
                        full_q=q_f, full_dq=dq, full_ddq=ddq, sources=sources)


def regression_system(
    model: pin.Model, pin_data: pin.Data, prepared: PreparedData, columns: ColumnSet = ColumnSet()
) -> tuple[np.ndarray, np.ndarray]:
    """The observation matrix and stacked torques to fit, ``(W, tau)``, at the kept samples.

    With estimated derivatives this is parallel filtering: W is built at every row
    from the filtered states, and each of its columns is low-passed with the same
    zero-phase filter as the torques before the rows are decimated, so that
    ``W theta = tau`` holds for the filtered signals even for terms (Coulomb
    friction, the regressor's nonlinearity in q) that do not commute with the filter.
    """
    if not prepared.filtered:
        w = observation_matrix(model, pin_data, prepared.q, prepared.dq, prepared.ddq, columns)
        return w, stack_torques(prepared.tau)
    n_rows, nv = prepared.full_q.shape
    w = observation_matrix(model, pin_data, prepared.full_q, prepared.full_dq,
                           prepared.full_ddq, columns).reshape(n_rows, nv, -1)
    w = lowpass(w, prepared.rate, prepared.cutoff, prepared.order)[prepared.indices]
    return w.reshape(-1, w.shape[2]), stack_torques(prepared.tau)
