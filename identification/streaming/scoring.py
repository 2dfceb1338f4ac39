"""Validation of models on logged rows: one sample set and one state estimate per log,
whatever the models, the predictions of every model scored in blocks.

**The samples.** Every row of the log is scored, as logged (``import_log(keep_rows=True)``:
``ExperimentData.rows``): all rows in the window but a logger's stale repeats, each at its
stamp (the fitted clock's when the stamps were replaced), against its raw measured torque.
Nothing is trimmed, decimated or resampled away; a gap splits the state estimation only.

**The states** (``segment_states``, fixed, the same for every model):

- with measured velocities and accelerations (``dq_`` and ``ddq_``), the rows' own values,
  as logged (a controller's estimates are its best; ``velocity_source="positions"`` asks
  for the estimate below instead);
- otherwise per segment between gaps: the segment's uniform samples (the rows themselves,
  or their cubic-spline resampling when the stamps jitter) go through the zero-phase
  Butterworth low-pass at ``cutoff`` Hz (order 4, odd padding over three cut-off periods at
  each end, as ``signal.filters.lowpass``), the velocity is the central difference of the
  low-passed positions (or the low-passed measured velocity, per joint the less noisy:
  ``logs.velocity_source``), the acceleration the central difference of the velocity,
  one-sided at the segment's first and last sample; the states at each row's time are the
  4-point (cubic Lagrange) interpolation of the uniform samples' states (the rows
  themselves when they are the uniform samples). A segment of one row takes its position,
  and its measured velocity and acceleration or zero.

The measured torque through the same estimator (low-passed, interpolated to the rows) is
kept for the extra comparison ``filtered``; the score itself is against the raw torque.

``score_segments`` streams the rows in blocks: per model its predicted torques, and per log
file the sums of ``estimation.validation`` over all rows, over the rows where each joint
moves (``|dq_j| > moving_speed``) and against the low-passed torque; a callback sees every
block (to write predictions or keep series for plots). Memory: a few blocks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from identification.errors import InputError
from identification.estimation.validation import ErrorSums
from identification.logs.data import ExperimentData
from identification.logs.velocity_source import VelocityChoice, choose_velocity_source
from identification.regressor.batch import BatchTorques
from identification.regressor.batch import supports as batch_regressor_supports
from identification.regressor.observation import ColumnSet
from identification.signal.block_filter import BlockFiltFilt
from identification.signal.filters import DEFAULT_CUTOFF, DEFAULT_ORDER, sampling_rate
from identification.streaming.stream import (
    CHUNK,
    Progress,
    ProgressClock,
    central_differences,
    predict_block,
)

INTERPOLATION_POINTS = 4  # cubic Lagrange interpolation of the uniform samples' states


@dataclass(frozen=True)
class StateBlock:
    """States and torques at consecutive logged rows of one segment: times (s), q (rad),
    dq (rad/s), ddq (rad/s^2), the raw measured torque and, when the states were
    estimated, the measured torque low-passed by the same estimator (N m)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    tau_filtered: np.ndarray | None

    @property
    def n(self) -> int:
        return int(self.t.shape[0])


def estimated(segment: ExperimentData) -> bool:
    """True if the states of ``segment`` are estimated (not measured dq_ and ddq_)."""
    return not (segment.has_derivatives and segment.rows is not None
                and segment.rows.dq is not None and segment.rows.ddq is not None)


def state_segments(segments: Sequence[ExperimentData], cutoff: float,
                   velocity_source: str = "auto", order: int = DEFAULT_ORDER
                   ) -> tuple[list[ExperimentData], VelocityChoice | None]:
    """The segments as ``segment_states`` estimates them, and the velocity choice: measured
    dq_ and ddq_ kept (dropped with ``velocity_source="positions"``), and with measured
    velocities only, each joint's source chosen (``choose_velocity_source``). Every
    estimated segment is checked against ``cutoff`` (InputError naming the file, the cut-off
    and the Nyquist frequency)."""
    if not (isinstance(cutoff, (int, float)) and math.isfinite(cutoff) and cutoff > 0):
        raise InputError(f"validation cut-off must be a positive number of Hz, got {cutoff}",
                         value=cutoff)
    out = [replace(s, dq=None, ddq=None) if velocity_source == "positions"
           and s.has_derivatives else s for s in segments]
    out, choice = choose_velocity_source(out, cutoff, velocity_source, order)
    for segment in out:
        if segment.n_samples < 2 or not estimated(segment):
            continue
        rate = sampling_rate(segment.t, segment.source)
        if not cutoff < 0.5 * rate:
            raise InputError(f"{segment.source}: the validation cut-off {cutoff:g} Hz is not "
                             f"below the log's Nyquist frequency {0.5 * rate:.6g} Hz (give a "
                             "lower --cutoff)", file=segment.source, value=cutoff,
                             limit=0.5 * rate)
    return out, choice


def state_sources(segment: ExperimentData, cutoff: float) -> dict[str, str]:
    """Where q, dq, ddq and tau come from for ``segment`` (as ``segment_states`` does it)."""
    if not estimated(segment):
        return {"q": "measured", "dq": "measured (dq_ columns, as logged)",
                "ddq": "measured (ddq_ columns, as logged)", "tau": "measured, raw"}
    filtered = f"low-passed at {cutoff:g} Hz (zero phase)"
    if segment.dq is not None:
        sources = {"dq": f"measured, {filtered}",
                   "ddq": "central differences of the low-passed measured velocities"}
    else:
        sources = {"dq": "central differences of the low-passed positions",
                   "ddq": "central differences of dq (positions differentiated twice)"}
    return {"q": f"measured, {filtered}", **sources, "tau": "measured, raw"}


def segment_states(segment: ExperimentData, cutoff: float = DEFAULT_CUTOFF,
                   order: int = DEFAULT_ORDER, chunk: int = CHUNK) -> Iterator[StateBlock]:
    """The states at every logged row of ``segment`` (``segment.rows``; a segment of
    ``state_segments``), in blocks of at most ``chunk`` rows, in order (see the module
    docstring)."""
    rows = segment.rows
    if rows is None:
        raise ValueError(f"{segment.source}: no logged rows (import with keep_rows=True)")
    if not estimated(segment):
        for start in range(0, rows.n_rows, chunk):
            sl = slice(start, start + chunk)
            yield StateBlock(rows.t[sl], rows.q[sl], rows.dq[sl], rows.ddq[sl], rows.tau[sl],
                             None)
        return
    if segment.n_samples == 1:  # nothing to filter or differentiate
        zeros = np.zeros_like(rows.q)
        yield StateBlock(rows.t, rows.q, zeros if rows.dq is None else rows.dq,
                         zeros if rows.ddq is None else rows.ddq, rows.tau, rows.tau)
        return
    yield from _EstimatedStates(segment, cutoff, order, chunk).blocks()


class _EstimatedStates:
    """Low-pass, differences and interpolation to the rows, fed in blocks of the uniform
    samples (``BlockFiltFilt``: the whole-signal numbers to round-off)."""

    def __init__(self, segment: ExperimentData, cutoff: float, order: int, chunk: int):
        self.data = segment
        self.rows = segment.rows
        self.nv = segment.q.shape[1]
        self.n = segment.n_samples
        self.chunk = chunk
        rate = sampling_rate(segment.t, segment.source)
        self.velocities = segment.dq is not None
        self.width = self.nv * (3 if self.velocities else 2)  # [q | dq? | tau]
        self.filter = BlockFiltFilt(self.n, self.width, rate, cutoff, order)
        self.t0 = float(segment.t[0])
        self.step = (float(segment.t[-1]) - self.t0) / (self.n - 1)
        # rows that are the uniform samples themselves take their states as they are
        self.direct = (self.rows.n_rows == self.n and np.array_equal(self.rows.t, segment.t))

    def _inputs(self, sl: slice) -> np.ndarray:
        parts = [self.data.q[sl]] + ([self.data.dq[sl]] if self.velocities else []) \
            + [self.data.tau[sl]]
        return np.hstack(parts)

    def _states(self, filtered: np.ndarray, lo: int, a: int, end: int) -> np.ndarray:
        """[q | dq | ddq | tau_f] at samples a..end from filtered samples from ``lo``."""
        nv = self.nv
        q_f = filtered[:, :nv]
        dq = filtered[:, nv:2 * nv] if self.velocities else \
            central_differences(q_f, self.step)
        ddq = central_differences(dq, self.step)
        sl = slice(a - lo, end - lo)
        return np.hstack([q_f[sl], dq[sl], ddq[sl], filtered[sl, -nv:]])

    def blocks(self) -> Iterator[StateBlock]:
        n, nv = self.n, self.nv
        filtered = np.zeros((0, self.width))  # filtered samples from f_start
        f_start = 0
        states = np.zeros((0, 4 * nv))  # states of the uniform samples from s_start
        s_start = 0
        next_row = 0
        for start in range(0, n, self.chunk):
            _, y = self.filter.push(self._inputs(slice(start, start + self.chunk)))
            if y.shape[0]:
                filtered = np.concatenate([filtered, y])
            available = f_start + filtered.shape[0]
            a = s_start + states.shape[0]
            end = n if available == n else available - 2  # dq, ddq need 2 samples after
            if end > a:
                lo, hi = max(a - 2, 0), min(end + 2, n)
                part = self._states(filtered[lo - f_start: hi - f_start], lo, a, end)
                states = np.concatenate([states, part])
                keep = max(end - 2, 0)
                filtered, f_start = filtered[keep - f_start:], keep
            ready = s_start + states.shape[0]
            final = ready == n
            if self.direct:
                stop = ready
            elif final:
                stop = self.rows.n_rows
            else:  # rows whose 4 neighbours are all ready
                limit = self.t0 + (ready - INTERPOLATION_POINTS + 1) * self.step
                stop = int(np.searchsorted(self.rows.t, limit, side="left"))
            for first in range(next_row, stop, self.chunk):
                last = min(first + self.chunk, stop)
                yield self._block(first, last, states, s_start)
            next_row = max(next_row, stop)
            if self.direct:
                drop = next_row
            else:
                drop = max(min(ready - INTERPOLATION_POINTS, n - INTERPOLATION_POINTS), 0)
            if drop > s_start:
                states, s_start = states[drop - s_start:], drop

    def _block(self, first: int, last: int, states: np.ndarray, s_start: int) -> StateBlock:
        nv, rows = self.nv, self.rows
        if self.direct:
            values = states[first - s_start: last - s_start]
        else:
            position = (rows.t[first:last] - self.t0) / self.step
            values = _interpolate(states, s_start, position, self.n)
        return StateBlock(rows.t[first:last], values[:, :nv], values[:, nv:2 * nv],
                          values[:, 2 * nv:3 * nv], rows.tau[first:last], values[:, 3 * nv:])


def _interpolate(values: np.ndarray, start: int, position: np.ndarray, n: int) -> np.ndarray:
    """``values`` (rows from sample ``start`` of ``n`` uniform samples) at fractional sample
    ``position``s: Lagrange through the 4 nearest samples (fewer when there are fewer)."""
    m = min(INTERPOLATION_POINTS, n)
    first = np.clip(np.floor(position).astype(np.int64) - (m // 2 - 1), 0, n - m)
    x = position - first  # position among the nodes 0 .. m-1
    out = np.zeros((position.shape[0], values.shape[1]))
    for i in range(m):
        weight = np.ones_like(x)
        for j in range(m):
            if j != i:
                weight *= (x - j) / (i - j)
        out += weight[:, None] * values[first + i - start]
    return out


# ----------------------------------------------------------------------------- scoring


@dataclass(frozen=True)
class ScoredModel:
    """A model to score: its name, full parameter vector (SI, over ``columns.names``)
    and columns (friction model, Coulomb speed, rotor inertia)."""

    name: str
    theta: np.ndarray
    columns: ColumnSet = field(default_factory=ColumnSet)


@dataclass
class ModelSums:
    """One model's sums per log file: all rows, moving rows, against the low-passed
    torque (None for a file whose states were all measured)."""

    all: list[ErrorSums]
    moving: list[ErrorSums]
    filtered: list[ErrorSums | None]

    def total(self, kind: str) -> ErrorSums | None:
        """The sums of ``kind`` (all, moving, filtered) over every file."""
        parts = [p for p in getattr(self, kind) if p is not None]
        if not parts:
            return None
        out = parts[0]
        for other in parts[1:]:
            out = out.merge(other)
        return out


@dataclass(frozen=True)
class ScoredBlock:
    """A block of scored rows as ``score_segments`` hands it to its callback: the file
    index, the states, the moving mask and each model's predicted torques (N m)."""

    file: int
    states: StateBlock
    moving: np.ndarray
    predicted: list[np.ndarray]


class _Predictor:
    def __init__(self, model: pin.Model, scored: ScoredModel):
        nv = model.nv
        theta = np.asarray(scored.theta, dtype=float)
        if theta.shape != (len(scored.columns.names(nv)),):
            raise InputError(f"model {scored.name}: {theta.size} parameters for "
                             f"{len(scored.columns.names(nv))} columns", value=theta.size)
        self.theta = theta
        self.columns = scored.columns
        self.rigid = BatchTorques(model, theta[:10 * nv]) if batch_regressor_supports(model) \
            else None

    def __call__(self, model: pin.Model, data: pin.Data, block: StateBlock) -> np.ndarray:
        return predict_block(model, data, block.q, block.dq, block.ddq, self.columns,
                             self.theta, self.rigid)


def score_segments(
    model: pin.Model,
    segments: Sequence[ExperimentData],
    segment_files: Sequence[int],
    n_files: int,
    models: Sequence[ScoredModel],
    cutoff: float = DEFAULT_CUTOFF,
    moving_speed: float = 0.05,
    order: int = DEFAULT_ORDER,
    on_block: Callable[[ScoredBlock], None] | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> list[ModelSums]:
    """Every model's predictions on every logged row of ``segments`` (from
    ``state_segments``; ``segment_files``: each one's log file index), scored as they go:
    one ``ModelSums`` per model. ``moving_speed`` (rad/s): a joint moves where
    ``|dq_j|`` exceeds it. ``on_block(ScoredBlock)`` sees each block in order."""
    nv = model.nv
    pin_data = model.createData()
    predictors = [_Predictor(model, m) for m in models]
    sums = [ModelSums([ErrorSums(nv) for _ in range(n_files)],
                      [ErrorSums(nv) for _ in range(n_files)],
                      [None] * n_files) for _ in models]
    total = sum(s.rows.n_rows for s in segments)
    clock = ProgressClock(progress, total)
    done = 0
    for segment, file in zip(segments, segment_files, strict=True):
        for block in segment_states(segment, cutoff, order):
            moving = np.abs(block.dq) > moving_speed
            predicted = [p(model, pin_data, block) for p in predictors]
            for own, tau_hat in zip(sums, predicted, strict=True):
                own.all[file].add(block.tau, tau_hat)
                own.moving[file].add(block.tau, tau_hat, moving)
                if block.tau_filtered is not None:
                    if own.filtered[file] is None:
                        own.filtered[file] = ErrorSums(nv)
                    own.filtered[file].add(block.tau_filtered, tau_hat)
            if on_block is not None:
                on_block(ScoredBlock(file, block, moving, predicted))
            done += block.n
            clock(done)
    return sums


def scored_rows(segments: Sequence[ExperimentData]) -> int:
    """The rows ``score_segments`` scores."""
    return int(sum(s.rows.n_rows for s in segments))


__all__: list[Any] = ["ModelSums", "ScoredBlock", "ScoredModel", "StateBlock", "estimated",
                      "score_segments", "scored_rows", "segment_states", "state_segments",
                      "state_sources"]
