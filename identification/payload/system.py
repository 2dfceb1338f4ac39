"""The loaded logs as one small system over every column of the unloaded model.

Each segment is streamed exactly as ``identify`` streams it
(``identification.streaming.stream.reduce_segment``: filtered, differentiated, trimmed,
decimated, the equations of slow samples, velocity reversals and torque bursts left out per
joint by ``segments.segment_mask``), but over *all* columns of the observation matrix (the
10 n standard parameters plus friction and rotor inertia) instead of the base ones: then
``||W x - tau||^2`` is known for every full vector ``x``, in particular for the unloaded
model plus a payload at a frame plus new friction values, from per-joint triangular
factors whose size does not grow with the logs.

The rows are folded, in time order, into ``JACKKNIFE_BLOCKS`` consecutive blocks of
samples (``physical.blocks.BlockedAccumulator``; the whole system is the blocks
combined), each its own small system: the fit's
delete-a-block jackknife (``fit.residual_correlation``) measures how much the payload
moves between stretches of the logs, which counts a residual that is correlated in time
(model error, not white noise) where the noise-only covariance does not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.errors import DataError
from identification.logs.data import ExperimentData
from identification.logs.segments import (
    plan_segments,
    segment_mask,
    segments_velocity_noise,
    torque_above_cutoff,
    variance_inflation,
)
from identification.physical.blocks import BlockedAccumulator
from identification.regressor.base_parameters import BaseParameters
from identification.regressor.friction import default_min_speed
from identification.regressor.observation import ColumnSet
from identification.signal.filters import DEFAULT_CUTOFF
from identification.streaming.reduction import ReducedSystem
from identification.streaming.stream import (
    Progress,
    ProgressClock,
    kept_velocities,
    new_accumulator,
    reduce_segment,
)


@dataclass
class LoadedSystem:
    """Per-joint factors of ``[W | tau]`` over every column (``reduced``: its ``n_base``
    is the number of columns), the column set, the equations' variance inflation (filter
    correlation and upsampling, ``segments.variance_inflation``), the minimum speed used
    (rad/s) and what was kept."""

    reduced: ReducedSystem
    columns: ColumnSet
    column_names: list[str]
    inflation: float
    min_speed: float
    n_samples: int
    segments_dropped: list[dict]
    blocks: list[ReducedSystem] | None = None  # consecutive stretches (the jackknife's)

    def joint_system(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint j's ``(R, z, columns)``: ``||W_j x - tau_j||^2 = ||R x[columns] - z||^2``
        up to a constant (the residual no ``x`` can remove)."""
        r = self.reduced.factors[j]
        return r[:, :-1], r[:, -1], self.reduced.columns[j]


JACKKNIFE_BLOCKS = 20  # consecutive blocks of the delete-a-block jackknife
MIN_BLOCK_SAMPLES = 10  # fewer per block: no jackknife (one cut-off period at the default
# decimation, 10 samples per period: a block is longer than the filter's own correlation)


def all_columns(names: list[str]) -> BaseParameters:
    """Every column as its own 'base parameter' (no regrouping)."""
    n = len(names)
    return BaseParameters(list(names), np.arange(n), np.zeros(0, dtype=int), np.zeros((n, 0)))


def reduce_loaded(
    model: pin.Model,
    segments: list[ExperimentData],
    columns: ColumnSet,
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    min_speed: float | None = None,
    progress: Callable[[Progress], None] | None = None,
    native_rates: list[float | None] | None = None,
) -> LoadedSystem:
    """The loaded logs' segments folded into one ``LoadedSystem`` (module docstring).
    ``min_speed`` (rad/s): None is identify's default (5 x the velocity noise measured in
    the logs, at least 0.01, with a Coulomb term; else 0). ``native_rates``: each
    segment's log's own rate (Hz; ``segments.native_rates``; None: unknown, not
    upsampled): the variances count the samples a log has, not its interpolated rows, as
    identify's do (``segments.variance_inflation``)."""
    plans = plan_segments(segments, cutoff=cutoff, decimate=decimate)
    if min_speed is None:
        min_speed = (default_min_speed(segments_velocity_noise(segments, plans))
                     if columns.coulomb else 0.0)
    names = columns.names(model.nv)
    base = all_columns(names)
    plain = new_accumulator(model, base, columns)
    n_blocks = JACKKNIFE_BLOCKS if plans.n_samples >= JACKKNIFE_BLOCKS * MIN_BLOCK_SAMPLES \
        else 1
    block_samples = -(-plans.n_samples // n_blocks)
    accumulator = BlockedAccumulator(plain, block_samples)  # each row folded once
    pin_data = model.createData()
    total = sum(segments[i].n_samples for i in plans.indices)
    offset = 0
    for info, index in zip(plans.prepared, plans.indices, strict=True):
        segment = segments[index]
        t = segment.t[info.indices]
        dq = kept_velocities(segment, info)
        residual = (torque_above_cutoff(segment.tau, info) if info.filtered and min_speed > 0
                    else None)
        keep = segment_mask(t, dq, info.filtered, info.cutoff, min_speed,
                            torque_residual=residual)
        del t, dq, residual
        clock = ProgressClock(progress, segment.n_samples, offset, total)
        reduce_segment(model, segment, base, columns, accumulator, cutoff=cutoff,
                       decimate=decimate, keep=keep, pin_data=pin_data, clock=clock,
                       block=max(64, block_samples * info.decimate // 4))  # in a block
        offset += segment.n_samples
    system = accumulator.system()
    if not np.any(system.joint_equations()):
        raise DataError(f"{segments[0].source}: no equation left after the minimum speed "
                        f"{min_speed:.3g} rad/s: the loaded logs barely move")
    rates = [None] * len(segments) if native_rates is None else native_rates
    return LoadedSystem(system, columns, names, variance_inflation(segments, plans, rates),
                        float(min_speed), plans.n_samples, plans.dropped,
                        accumulator.block_systems() if n_blocks > 1 else None)
