"""Identification and validation of long experiments in bounded memory.

``reduce_segment`` does what ``data.prepare`` + ``data.regression_system`` +
``BaseParameters.base_regressor`` do, block by block, and folds the rows into a
``reduction.QRAccumulator`` instead of returning W: positions low-passed
(``block_filter.BlockFiltFilt``), velocities and accelerations by central differences
(the formulas of ``numpy.gradient``), one Pinocchio regressor per sample, the non-zero
base columns of W and the torques low-passed with the same filter ("parallel
filtering"), the edges trimmed and every k-th sample kept. The numbers equal the
whole-signal ones to round-off; memory is a few blocks of W (tens of MB), whatever the
number of samples. With measured derivatives the kept samples go straight in.

``predict_segment``: the torques predicted by a full parameter vector at the samples
``prepare(decimate=1)`` keeps (identify's own samples and states), with the sums of
``estimation.validation`` accumulated as it goes. The validate stage scores every logged
row on its own states instead (``streaming.scoring``).

Both report progress (``Progress``: samples done, rate, time left) to a callback.
"""

from __future__ import annotations

import math
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from identification.estimation.validation import ErrorSums
from identification.logs.data import ExperimentData, SegmentInfo, plan_segment
from identification.regressor.base_parameters import BaseParameters, random_states
from identification.regressor.batch import BatchEntries, BatchTorques
from identification.regressor.batch import supports as batch_regressor_supports
from identification.regressor.friction import smooth_sign
from identification.regressor.observation import ColumnSet, extra_columns
from identification.signal.block_filter import BlockFiltFilt, SampledFiltFilt
from identification.signal.filters import DEFAULT_CUTOFF, DEFAULT_ORDER
from identification.streaming.reduction import QRAccumulator, ReducedSystem

CHUNK = 4096  # samples per regressor batch
GATHER_ROWS = 256  # rows per copy of the regressor's base entries into a block
CHECKED_SAMPLES = 64  # first samples of a stream checked against Pinocchio's regressor


# ---------------------------------------------------------------- plan and progress


@dataclass(frozen=True)
class Progress:
    """Where a stream is: samples done of the total, samples per second, seconds left."""

    done: int
    total: int
    rate: float
    seconds_left: float


def stderr_progress(label: str, delay: float = 3.0, every: float = 2.0,
                    write: Callable[[str], None] | None = None) -> Callable[[Progress], None]:
    """A progress callback printing one line on stderr (or passing it to ``write``) at most
    every ``every`` s, once the work has run ``delay`` s (short work prints nothing)."""
    started = time.perf_counter()
    last = [-math.inf]
    finished = [False]

    def report(p: Progress) -> None:
        now = time.perf_counter()
        final = p.done >= p.total
        if finished[0] or now - started < delay or (now - last[0] < every and not final):
            return
        last[0] = now
        finished[0] = final
        line = (f"{label}: {p.done}/{p.total} samples ({100.0 * p.done / max(p.total, 1):.0f}%),"
                f" {p.rate:.3g} samples/s, {p.seconds_left:.0f} s left")
        if write is not None:
            write(line)
        else:
            print(line, file=sys.stderr, flush=True)

    return report


class ProgressClock:
    """Turns samples done into ``Progress`` for a callback (offset over several segments:
    ``offset`` samples done before, ``grand_total`` in all)."""

    def __init__(self, callback: Callable[[Progress], None] | None, total: int, offset: int = 0,
                 grand_total: int | None = None):
        self.callback = callback
        self.total = total
        self.offset = offset
        self.grand_total = grand_total or total
        self.started = time.perf_counter()

    def __call__(self, done: int) -> None:
        if self.callback is None:
            return
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        rate = done / elapsed
        left = (self.grand_total - self.offset - done) / rate if rate > 0 else math.inf
        self.callback(Progress(self.offset + done, self.grand_total, rate, left))



# ---------------------------------------------------------------- regressor blocks


def nonzero_pattern(model: pin.Model, base: BaseParameters, columns: ColumnSet,
                    n_states: int = 50, seed: int = 0) -> np.ndarray:
    """Which base columns can be non-zero in each joint's row, (nv, n_base) booleans:
    the regressor on random states (exact zeros are structural: a joint's torque does not
    depend on the links before it, friction column j only on joint j)."""
    rng = np.random.default_rng(seed)
    nv = model.nv
    q, dq, ddq = random_states(rng, np.full(nv, -np.pi), np.full(nv, np.pi), n_states)
    w = _regressor_block(model, model.createData(), q, dq, ddq, columns)
    return np.any(w[:, :, base.base_indices] != 0.0, axis=0)


def _regressor_block(model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray,
                     ddq: np.ndarray, columns: ColumnSet) -> np.ndarray:
    """The observation matrix of a block of samples, shaped (n, nv, n_columns)."""
    n, nv = q.shape
    n_extra = len(columns.names(nv)) - 10 * nv
    out = np.empty((n, nv, 10 * nv + n_extra))
    for k in range(n):
        out[k, :, : 10 * nv] = pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
    if n_extra:
        out[:, :, 10 * nv:] = extra_columns(dq, ddq, columns).reshape(n, nv, n_extra)
    return out


def predict_block(model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray,
                   ddq: np.ndarray, columns: ColumnSet, theta: np.ndarray,
                   rigid_torques: BatchTorques | None = None) -> np.ndarray:
    """``W @ theta`` for a block of samples, (n, nv) N m; ``rigid_torques``: the batch
    program of ``theta``'s rigid part (else Pinocchio's regressor, one sample at a time)."""
    n, nv = q.shape
    if rigid_torques is not None:
        tau = np.array(rigid_torques.compute(q, dq, ddq))
    else:
        rigid = np.empty((n, nv, 10 * nv))
        for k in range(n):
            rigid[k] = pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
        tau = rigid @ theta[: 10 * nv]
    if len(theta) > 10 * nv:
        tau += _extra_torques(dq, ddq, columns, theta[10 * nv:])
    return tau


def _extra_torques(dq: np.ndarray, ddq: np.ndarray, columns: ColumnSet,
                   theta_extra: np.ndarray) -> np.ndarray:
    """``extra_columns(dq, ddq, columns) @ theta_extra`` per sample and joint, (n, nv) N m,
    without the (mostly zero) columns: joint j's friction and rotor inertia act on joint
    j only."""
    nv = dq.shape[1]
    out = np.zeros_like(dq)
    parts = [(columns.viscous, lambda: dq), (columns.coulomb,
                                              lambda: smooth_sign(dq, columns.coulomb_speed)),
             (columns.offset, lambda: 1.0), (columns.armature, lambda: ddq)]
    block = 0
    for present, value in parts:
        if present:
            out += value() * theta_extra[block * nv: (block + 1) * nv]
            block += 1
    return out


class _Channels:
    """The non-zero base entries of W as flat channels (joint-major), built per block."""

    def __init__(self, base: BaseParameters, pattern: np.ndarray, nv: int, columns: ColumnSet):
        self.columns_set = columns
        self.nv = nv
        self.n_rigid = 10 * nv
        self.n_columns = len(columns.names(nv))
        self.columns = [np.flatnonzero(row) for row in pattern]
        self.slices = []
        start = 0
        for cols in self.columns:
            self.slices.append(slice(start, start + len(cols)))
            start += len(cols)
        self.n = start
        joint = np.concatenate([np.full(len(c), j) for j, c in enumerate(self.columns)])
        column = np.concatenate([base.base_indices[c] for c in self.columns])
        rigid = column < self.n_rigid
        self.rigid_positions = np.flatnonzero(rigid)
        self.rigid_flat = joint[rigid] * self.n_rigid + column[rigid]
        self.extra_positions = np.flatnonzero(~rigid)
        n_extra = self.n_columns - self.n_rigid
        self.extra_flat = joint[~rigid] * n_extra + (column[~rigid] - self.n_rigid)
        # extra column c of joint j: fv_i, fc_i, f0_i, Ia_i act on joint i only (value dq_i,
        # s(dq_i), 1 or ddq_i); the pattern keeps (j, c) only where i == j
        names = columns.names(nv)
        self.extra_sources = [(names[c][:2], j) for j, c in zip(joint[~rigid], column[~rigid],
                                                                strict=True)]
        outside = np.ones((nv, self.n_columns), bool)
        outside[joint, column] = False
        outside[:, np.setdiff1d(np.arange(self.n_columns), base.base_indices)] = False
        self.outside_rigid = np.flatnonzero(outside[:, : self.n_rigid].reshape(-1))
        self.outside_extra = np.flatnonzero(outside[:, self.n_rigid:].reshape(-1))
        self._rigid = np.empty((0, nv, self.n_rigid))  # regressor buffer, reused per block
        # (row, standard column) of each rigid channel, for the batch regressor (None: not
        # built yet; False: the model's joints need Pinocchio's, one sample at a time)
        self.rigid_entries = list(zip(joint[rigid].tolist(), column[rigid].tolist(),
                                      strict=True))
        self._batch: BatchEntries | None | bool = None

    def build(self, model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray,
              ddq: np.ndarray, out: np.ndarray, where: str, check: bool = False) -> None:
        """Write the channels of samples (q, dq, ddq) into ``out[:, :self.n]`` (best
        column-major); ``check``: refuse entries that are non-zero where the structural
        pattern says zero (on the block's first samples)."""
        n = q.shape[0]
        if self._batch is None:
            self._batch = (BatchEntries(model, self.rigid_entries)
                           if batch_regressor_supports(model) else False)
        if self._batch:
            self._batch.compute_into(q, dq, ddq, [out[:, p] for p in self.rigid_positions])
            if check:
                self._check_rigid(model, data, q, dq, ddq, out, where)
        else:
            self._rigid_by_pinocchio(model, data, q, dq, ddq, out, where, check)
        for position, (kind, j) in zip(self.extra_positions, self.extra_sources, strict=True):
            if kind == "fv":
                out[:, position] = dq[:, j]
            elif kind == "fc":
                out[:, position] = smooth_sign(dq[:, j], self.columns_set.coulomb_speed)
            elif kind == "f0":
                out[:, position] = 1.0
            else:
                out[:, position] = ddq[:, j]
        if check and self.n_columns > self.n_rigid:
            extra = extra_columns(dq, ddq, self.columns_set).reshape(n, -1)
            if np.any(extra[:, self.outside_extra]) or np.any(
                    extra[:, self.extra_flat] != out[:, self.extra_positions]):
                raise ValueError(f"{where}: regressor entries outside the structural pattern")

    def _pinocchio_rigid(self, model, data, q, dq, ddq) -> np.ndarray:
        """Pinocchio's rigid-body regressor of the samples, flat (n, nv 10 nv)."""
        n = q.shape[0]
        if self._rigid.shape[0] < n:
            self._rigid = np.empty((n, self.nv, self.n_rigid))
        rigid = self._rigid[:n]
        for k in range(n):
            rigid[k] = pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
        return rigid.reshape(n, -1)

    def _rigid_by_pinocchio(self, model, data, q, dq, ddq, out, where, check) -> None:
        rigid = self._pinocchio_rigid(model, data, q, dq, ddq)
        # gathered in runs of rows that stay in cache (``out`` is usually column-major):
        # 3x faster than one fancy-indexed copy of the whole block
        for r in range(0, q.shape[0], GATHER_ROWS):
            out[r: r + GATHER_ROWS, self.rigid_positions] = rigid[r: r + GATHER_ROWS,
                                                                   self.rigid_flat]
        if check and np.any(rigid[:, self.outside_rigid]):
            raise ValueError(f"{where}: regressor entries outside the structural pattern")

    def _check_rigid(self, model, data, q, dq, ddq, out, where) -> None:
        """Pinocchio's regressor on the block's first samples: zero outside the pattern,
        and equal to the batch regressor's channels (else the block is redone by
        Pinocchio, and so are the later ones)."""
        k = slice(0, min(q.shape[0], CHECKED_SAMPLES))
        rigid = self._pinocchio_rigid(model, data, q[k], dq[k], ddq[k])
        if np.any(rigid[:, self.outside_rigid]):
            raise ValueError(f"{where}: regressor entries outside the structural pattern")
        expected = rigid[:, self.rigid_flat]
        got = out[k][:, self.rigid_positions]
        if np.max(np.abs(got - expected), initial=0.0) > 1e-9 * max(
                1.0, np.max(np.abs(expected), initial=0.0)):
            self._batch = False
            self._rigid_by_pinocchio(model, data, q, dq, ddq, out, where, False)


def central_differences(f: np.ndarray, dx: float | np.ndarray) -> np.ndarray:
    """``numpy.gradient(f, axis=0)`` (edge order 1) with ``dx`` the scalar step or the
    steps of the window, so that windows of a signal give the whole signal's numbers."""
    out = np.empty_like(f)
    if np.ndim(dx) == 0:
        out[1:-1] = (f[2:] - f[:-2]) / (2.0 * dx)
        out[0] = (f[1] - f[0]) / dx
        out[-1] = (f[-1] - f[-2]) / dx
        return out
    dx1, dx2 = dx[:-1, None], dx[1:, None]
    a = -(dx2) / (dx1 * (dx1 + dx2))
    b = (dx2 - dx1) / (dx1 * dx2)
    c = dx1 / (dx2 * (dx1 + dx2))
    out[1:-1] = a * f[:-2] + b * f[1:-1] + c * f[2:]
    out[0] = (f[1] - f[0]) / dx[0]
    out[-1] = (f[-1] - f[-2]) / dx[-1]
    return out


class _FilteredStates:
    """Low-passed positions and their central-difference derivatives, in blocks:
    ``push(q_block)`` returns ``(first, q_f, dq, ddq)`` for the samples now final.
    ``velocities``: the pushed blocks are ``[q | dq_measured]`` (2 n channels); dq is then
    the low-passed measured velocity and ddq its central differences (as ``prepare``)."""

    def __init__(self, t: np.ndarray, info: SegmentInfo, n_channels: int,
                 block: int | None = None, velocities: bool = False):
        self.t = t
        self.n = len(t)
        self.velocities = velocities
        self.nv = n_channels
        width = 2 * n_channels if velocities else n_channels
        self.filter = BlockFiltFilt(self.n, width, info.rate, info.cutoff, info.order,
                                    block)
        steps = np.diff(t)
        self.uniform = bool(np.all(steps == steps[0]))
        self.step = float(steps[0])
        self.buffer = np.zeros((0, width))  # filtered samples [buffer_start, available)
        self.buffer_start = 0
        self.next = 0  # first sample whose derivatives are not yet returned

    def push(self, x: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        first, y = self.filter.push(x)
        if y.shape[0]:
            self.buffer = np.concatenate([self.buffer, y])
        available = self.buffer_start + self.buffer.shape[0]
        end = self.n if available == self.n else available - 2
        a = self.next
        if end <= a:
            empty = np.zeros((0, self.nv))
            return a, empty, empty, empty
        lo, hi = max(a - 2, 0), min(end + 2, self.n)
        window = self.buffer[lo - self.buffer_start: hi - self.buffer_start]
        dx = self.step if self.uniform else np.diff(self.t[lo:hi])
        if self.velocities:
            q_f, dq = window[:, : self.nv], window[:, self.nv:]
        else:
            q_f, dq = window, central_differences(window, dx)
        ddq = central_differences(dq, dx)
        sl = slice(a - lo, end - lo)
        out = (a, q_f[sl], dq[sl], ddq[sl])
        self.next = end
        keep_from = max(end - 2, 0)
        self.buffer = self.buffer[keep_from - self.buffer_start:]
        self.buffer_start = keep_from
        return out


def _measured_velocities(data: ExperimentData) -> bool:
    """True when only velocities were measured (``prepare`` low-passes them)."""
    return data.dq is not None and data.ddq is None


def _raw_states(data: ExperimentData, rows: slice) -> np.ndarray:
    """The signals ``_FilteredStates`` filters for ``rows``: q, or ``[q | dq]``."""
    if _measured_velocities(data):
        return np.hstack([data.q[rows], data.dq[rows]])
    return data.q[rows]


def derivative_sources(data: ExperimentData, info: SegmentInfo) -> dict[str, str]:
    """Where q, dq, ddq and tau come from (as ``PreparedData.sources``)."""
    if not info.filtered:
        return {"q": "measured", "dq": "measured", "ddq": "measured", "tau": "measured"}
    filtered = f"low-passed at {info.cutoff:g} Hz"
    if _measured_velocities(data):
        sources = {"dq": f"measured, {filtered}",
                   "ddq": "central differences of the low-passed measured velocities"}
    else:
        sources = {"dq": "central differences of the low-passed positions",
                   "ddq": "central differences of dq (positions differentiated twice)"}
    return {"q": f"measured, {filtered}", **sources, "tau": f"measured, {filtered}"}


def kept_velocities(data: ExperimentData, info: SegmentInfo, block: int | None = None
                    ) -> np.ndarray:
    """The velocities (rad/s) at the samples ``info`` keeps, (n_kept, nv): those of
    ``prepare`` (low-passed and differentiated in blocks when estimated)."""
    return row_velocities(data, info, block)[info.indices]


def row_velocities(data: ExperimentData, info: SegmentInfo, block: int | None = None
                   ) -> np.ndarray:
    """The velocities (rad/s) at every row of the segment, (n_rows, nv): ``kept_velocities``'
    estimate, the filter's edges (which ``info`` does not keep) included; ``[info.indices]``
    of it are the kept samples'."""
    if not info.filtered:
        return np.array(data.dq, dtype=float)
    nv = data.q.shape[1]
    out = np.empty((info.n_rows, nv))
    states = _FilteredStates(data.t, info, nv, block, velocities=_measured_velocities(data))
    chunk = min(CHUNK, block or CHUNK)
    for start in range(0, info.n_rows, chunk):
        first, _, dq, _ = states.push(_raw_states(data, slice(start, start + chunk)))
        out[first : first + dq.shape[0]] = dq
    return out


# ---------------------------------------------------------------- identification stream


def new_accumulator(model: pin.Model, base: BaseParameters, columns: ColumnSet
                    ) -> QRAccumulator:
    """An empty reduction for ``base`` with each joint's structural non-zero columns."""
    pattern = nonzero_pattern(model, base, columns)
    return QRAccumulator(base.n_base, model.nv, [np.flatnonzero(row) for row in pattern])


def reduce_segment(
    model: pin.Model,
    data: ExperimentData,
    base: BaseParameters,
    columns: ColumnSet,
    accumulator: QRAccumulator,
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
    estimate_derivatives: bool | None = None,
    progress: Callable[[Progress], None] | None = None,
    pin_data: pin.Data | None = None,
    block: int | None = None,
    keep: np.ndarray | None = None,
    clock: ProgressClock | None = None,
) -> SegmentInfo:
    """Fold one uniformly sampled segment into ``accumulator`` (``new_accumulator``):
    the rows ``regression_system(model, ..., prepare(data, cutoff, decimate, order, trim,
    estimate_derivatives), columns)`` restricted to the base columns would give, without
    building them all. ``keep`` (n_kept, nv) booleans: joint j's equation of kept sample k
    is folded only where ``keep[k, j]`` (``friction.speed_mask``; the samples still count
    in ``n_samples``, as the zero rows of ``friction.masked_system`` do). Returns the
    segment's ``SegmentInfo``. ``clock``: progress over several segments (instead of
    ``progress``)."""
    info = plan_segment(data, cutoff, decimate, order, trim, estimate_derivatives)
    pin_data = pin_data or model.createData()
    channels = _Channels(base, _pattern_of(accumulator, base.n_base), model.nv, columns)
    clock = clock or ProgressClock(progress, info.n_rows)
    if keep is not None:
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (info.n_samples, model.nv):
            raise ValueError(f"{data.source}: equation mask has shape {keep.shape}, expected "
                             f"({info.n_samples}, {model.nv})")
    if info.filtered:
        _reduce_filtered(model, pin_data, data, info, columns, channels, accumulator, clock,
                         block, keep)
    else:
        _reduce_measured(model, pin_data, data, info, columns, channels, accumulator, clock,
                         block, keep)
    clock(info.n_rows)
    return info


def _pattern_of(accumulator: QRAccumulator, n_base: int) -> np.ndarray:
    pattern = np.zeros((accumulator.n_joints, n_base), bool)
    for j, cols in enumerate(accumulator.columns):
        pattern[j, cols] = True
    return pattern


def _fold_rows(accumulator: QRAccumulator, channels: _Channels, w: np.ndarray,
               tau: np.ndarray, keep: np.ndarray | None = None) -> None:
    """Add kept samples: ``w`` (n, channels), ``tau`` (n, nv); ``keep`` (n, nv): which
    joints' equations (default all)."""
    if not w.shape[0]:
        return
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(tau))):
        raise ValueError("regressor or torques contain NaN or inf")
    for j, sl in enumerate(channels.slices):
        rows = np.empty((w.shape[0], sl.stop - sl.start + 1))
        rows[:, :-1] = w[:, sl]
        rows[:, -1] = tau[:, j]
        if keep is not None and not keep[:, j].all():
            rows = rows[keep[:, j]]
        if rows.shape[0]:
            accumulator.add_joint_rows(j, rows)
    accumulator.count(w.shape[0])


def _reduce_measured(model, pin_data, data, info, columns, channels, accumulator, clock, block,
                     keep=None):
    idx = info.indices
    chunk = min(CHUNK, block or CHUNK)
    for start in range(0, len(idx), chunk):
        k = idx[start:start + chunk]
        block = np.empty((len(k), channels.n), order="F")
        channels.build(model, pin_data, data.q[k], data.dq[k], data.ddq[k], block, data.source,
                       check=start == 0)
        _fold_rows(accumulator, channels, block, data.tau[k],
                   None if keep is None else keep[start:start + len(k)])
        clock(int(k[-1]) + 1)


def _reduce_filtered(model, pin_data, data, info, columns, channels, accumulator, clock, block,
                     keep=None):
    nv = model.nv
    n = info.n_rows
    chunk = min(CHUNK, block or CHUNK)
    states = _FilteredStates(data.t, info, nv, block, velocities=_measured_velocities(data))
    # W and the torques are needed at the kept rows only: filtered there (the same
    # numbers as the whole-signal low-pass at those rows, to round-off)
    w_filter = SampledFiltFilt(n, channels.n + nv, info.rate, info.cutoff, info.order,
                               range(info.start, info.stop, info.decimate), block)

    def filter_and_fold(w_block: np.ndarray) -> None:
        pieces = w_filter.push(w_block)
        if pieces:  # the pieces' kept rows folded at once (fewer, taller QR updates)
            rows = np.concatenate([values for _, values in pieces]) if len(pieces) > 1 \
                else pieces[0][1]
            mask = None if keep is None else np.concatenate(
                [keep[k: k + values.shape[0]] for k, values in pieces])
            _fold_rows(accumulator, channels, rows[:, : channels.n], rows[:, channels.n:],
                       mask)

    with _Pipeline(filter_and_fold, threaded=THREADED) as send:
        for start in range(0, n, chunk):
            first, q_f, dq, ddq = states.push(_raw_states(data, slice(start, start + chunk)))
            for sub in range(0, q_f.shape[0], chunk):
                sl = slice(sub, sub + chunk)
                rows = slice(first + sub, first + sub + q_f[sl].shape[0])
                w_block = np.empty((rows.stop - rows.start, channels.n + nv), order="F")
                channels.build(model, pin_data, q_f[sl], dq[sl], ddq[sl], w_block, data.source,
                               check=rows.start == 0)
                w_block[:, channels.n:] = data.tau[rows]
                send(w_block)
            clock(min(start + chunk, n))


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


# Filter and fold W's blocks in a second thread while the next ones are built: the
# filter's matrix products and LAPACK's QR release the GIL (its small per-block steps
# do not), Pinocchio's regressor does not, so on two or more cores most of the
# filtering hides behind the regressor calls. The blocks are consumed in
# order by one thread: the numbers are the same either way.
THREADED = _available_cores() > 1
PIPELINE_DEPTH = 2  # blocks waiting for the filter thread (memory: a few blocks of W)


class _Pipeline:
    """``with _Pipeline(consume) as send: send(item)...``: ``consume(item)`` for every item
    in order, in a worker thread when ``threaded`` (at most ``PIPELINE_DEPTH`` waiting),
    else at once. An exception of ``consume`` is raised in the sender (at the next
    ``send`` or at the end of the block), the same exception object."""

    def __init__(self, consume: Callable[[Any], None], threaded: bool = True):
        self.consume = consume
        self.threaded = threaded
        self.error: BaseException | None = None

    def __enter__(self) -> Callable[[Any], None]:
        if not self.threaded:
            return self.consume
        self.queue: queue.Queue = queue.Queue(maxsize=PIPELINE_DEPTH)
        self.worker = threading.Thread(target=self._run, daemon=True)
        self.worker.start()
        return self._send

    def _run(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                return
            if self.error is None:
                try:
                    self.consume(item)
                except BaseException as exc:  # handed to the sender
                    self.error = exc

    def _send(self, item: Any) -> None:
        if self.error is not None:
            raise self.error
        self.queue.put(item)

    def __exit__(self, kind, value, traceback) -> None:
        if not self.threaded:
            return
        self.queue.put(None)
        self.worker.join()
        if kind is None and self.error is not None:
            raise self.error


def reduce_segments(
    model: pin.Model,
    segments: Sequence[ExperimentData],
    base: BaseParameters,
    columns: ColumnSet,
    progress: Callable[[Progress], None] | None = None,
    keeps: Sequence[np.ndarray | None] | None = None,
    **options: Any,
) -> tuple[ReducedSystem, list[SegmentInfo]]:
    """All segments (of one or several files) folded into one reduced system;
    ``options``: those of ``reduce_segment`` (cutoff, decimate, order, trim,
    estimate_derivatives); ``keeps``: each segment's equation mask (``reduce_segment``'s
    ``keep``) or None. Progress counts the samples of all segments."""
    accumulator = new_accumulator(model, base, columns)
    pin_data = model.createData()
    total = sum(s.n_samples for s in segments)
    infos = []
    offset = 0
    for index, segment in enumerate(segments):
        clock = ProgressClock(progress, segment.n_samples, offset, total)
        keep = None if keeps is None else keeps[index]
        infos.append(reduce_segment(model, segment, base, columns, accumulator,
                                    pin_data=pin_data, keep=keep, clock=clock, **options))
        offset += segment.n_samples
    return accumulator.system(), infos


# ---------------------------------------------------------------- validation stream


@dataclass
class Prediction:
    """The validation stream's result for one segment: metrics against the measured (raw)
    torques and, when estimated, against the low-passed ones; the series if kept."""

    info: SegmentInfo
    measured: ErrorSums
    filtered: ErrorSums | None
    t: np.ndarray | None = None  # s, at the kept samples
    predicted: np.ndarray | None = None  # N m, (n_kept, nv)
    tau_filtered: np.ndarray | None = None  # N m, when estimated
    extras: dict[str, Any] = field(default_factory=dict)
    moving: ErrorSums | None = None  # where |dq_j| > moving_speed, if asked


def predict_segment(
    model: pin.Model,
    data: ExperimentData,
    theta: np.ndarray,
    columns: ColumnSet,
    cutoff: float | None = DEFAULT_CUTOFF,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
    estimate_derivatives: bool | None = None,
    keep_series: bool = True,
    progress: Callable[[Progress], None] | None = None,
    pin_data: pin.Data | None = None,
    clock: ProgressClock | None = None,
    moving_speed: float | None = None,
) -> Prediction:
    """``W(q, dq, ddq) @ theta`` at the samples ``prepare(data, decimate=1)`` keeps, compared
    with the file's torques as it goes. ``keep_series``: also return the predicted (and
    low-passed) torques, 48 bytes per sample each for 6 joints; otherwise only metrics.
    ``moving_speed`` (rad/s): also the metrics of each joint over the samples where it
    moves faster (``|dq_j| > moving_speed``, dq as ``kept_velocities``), in ``moving``.
    ``clock``: progress over several segments (instead of ``progress``)."""
    info = plan_segment(data, cutoff, 1, order, trim, estimate_derivatives)
    pin_data = pin_data or model.createData()
    theta = np.asarray(theta, dtype=float)
    nv = model.nv
    rigid_torques = (BatchTorques(model, theta[: 10 * nv])
                     if batch_regressor_supports(model) else None)
    measured = ErrorSums(nv)
    filtered = ErrorSums(nv) if info.filtered else None
    moving = ErrorSums(nv) if moving_speed is not None else None
    n_kept = info.n_samples
    predicted = np.empty((n_kept, nv)) if keep_series else None
    tau_f_all = np.empty((n_kept, nv)) if keep_series and info.filtered else None
    clock = clock or ProgressClock(progress, info.n_rows)

    def consume(first: int, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
                tau_f: np.ndarray | None) -> None:
        lo, hi = max(first, info.start), min(first + q.shape[0], info.stop)
        if hi <= lo:
            return
        sl = slice(lo - first, hi - first)
        tau_hat = predict_block(model, pin_data, q[sl], dq[sl], ddq[sl], columns, theta,
                                 rigid_torques)
        measured.add(data.tau[lo:hi], tau_hat)
        if moving is not None:
            moving.add(data.tau[lo:hi], tau_hat, np.abs(dq[sl]) > moving_speed)
        if keep_series:
            predicted[lo - info.start: hi - info.start] = tau_hat
        if tau_f is not None:
            filtered.add(tau_f[sl], tau_hat)
            if keep_series:
                tau_f_all[lo - info.start: hi - info.start] = tau_f[sl]

    if not info.filtered:
        for start in range(0, info.n_rows, CHUNK):
            sl = slice(start, start + CHUNK)
            consume(start, data.q[sl], data.dq[sl], data.ddq[sl], None)
            clock(min(start + CHUNK, info.n_rows))
    else:
        states = _FilteredStates(data.t, info, nv, velocities=_measured_velocities(data))
        tau_filter = BlockFiltFilt(info.n_rows, nv, info.rate, info.cutoff, info.order)
        pending = np.zeros((0, nv))  # filtered torques not yet matched with states
        pending_start = 0
        for start in range(0, info.n_rows, CHUNK):
            sl = slice(start, start + CHUNK)
            first, q_f, dq, ddq = states.push(_raw_states(data, sl))
            _, tau_f = tau_filter.push(data.tau[sl])
            pending = np.concatenate([pending, tau_f])
            # the torque filter is never behind the state filter (same delays), so
            # every sample returned by ``states`` has its filtered torque in ``pending``
            matched = pending[first - pending_start: first - pending_start + q_f.shape[0]]
            consume(first, q_f, dq, ddq, matched)
            cut = first + q_f.shape[0] - pending_start
            pending, pending_start = pending[cut:], pending_start + cut
            clock(min(start + CHUNK, info.n_rows))
    clock(info.n_rows)
    t = data.t[info.start: info.stop] if keep_series else None
    return Prediction(info, measured, filtered, t, predicted, tau_f_all, moving=moving)


def predict_segments(
    model: pin.Model,
    segments: Iterable[ExperimentData],
    theta: np.ndarray,
    columns: ColumnSet,
    **options: Any,
) -> list[Prediction]:
    """``predict_segment`` for each segment (one Pinocchio data shared)."""
    pin_data = model.createData()
    return [predict_segment(model, s, theta, columns, pin_data=pin_data, **options)
            for s in segments]
