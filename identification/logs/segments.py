"""Several uniform segments (runs, or the pieces of a log between gaps) as one system.

Each segment is filtered, differentiated and trimmed on its own
(``identification.logs.data.prepare``), its observation matrix built and filtered on
its own (``regression_system``), and the rows are stacked: nothing is ever
filtered across the end of one segment and the start of the next. Segments too
short to filter are left out and listed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from identification.logs.data import (
    ExperimentData,
    PreparedData,
    SegmentInfo,
    plan_segment,
    prepare,
    regression_system,
)
from identification.regressor.friction import masked_system, speed_mask, torque_bursts
from identification.regressor.observation import ColumnSet
from identification.signal.filters import (
    DEFAULT_CUTOFF,
    DEFAULT_ORDER,
    lowpass,
    noise_bandwidth,
    sampling_rate,
    velocity_noise_std,
)


@dataclass
class PreparedSegments:
    """The prepared segments, the index of each in the input list, and those left out."""

    prepared: list[PreparedData]
    indices: list[int]
    dropped: list[dict] = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        """Samples kept over all segments."""
        return int(sum(p.n_samples for p in self.prepared))

    def stacked(self, name: str) -> np.ndarray:
        """One PreparedData array (``q``, ``dq``, ``ddq``, ``tau``, ``tau_measured``, ``t``)
        stacked over the segments."""
        return np.concatenate([getattr(p, name) for p in self.prepared], axis=0)


def min_samples(rate: float, cutoff: float, order: int = DEFAULT_ORDER,
                trim: int | None = None) -> int:
    """Fewest samples ``prepare`` accepts at ``rate`` Hz and ``cutoff`` Hz."""
    edge = max(int(math.ceil(3 * rate / cutoff - 1e-6)) if trim is None else int(trim), 2)
    return max(3 * (order + 1), 2 * edge + 2) + 1


def prepare_segments(
    segments: list[ExperimentData],
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
) -> PreparedSegments:
    """``prepare`` every segment on its own; segments too short to filter are dropped
    (listed with the reason); ValueError if none is left."""
    return PreparedSegments(*_each_kept(segments, prepare, cutoff, decimate, order, trim))


def _each_kept(segments: list[ExperimentData], step, cutoff: float | None,
               decimate: int | None, order: int, trim: int | None
               ) -> tuple[list, list[int], list[dict]]:
    """``step(segment, ...)`` for every segment long enough to filter at ``cutoff``, their
    indices, and the segments dropped (with the reason); ValueError if none is kept."""
    results, indices, dropped = [], [], []
    for index, segment in enumerate(segments):
        if not segment.has_derivatives and cutoff is not None:
            rate = sampling_rate(segment.t, segment.source)
            if 0 < cutoff < 0.5 * rate and segment.n_samples < min_samples(rate, cutoff, order,
                                                                           trim):
                dropped.append({"source": segment.source, "rows": segment.n_samples,
                                "reason": f"too short to filter at {cutoff:g} Hz"})
                continue
        results.append(step(segment, cutoff=cutoff, decimate=decimate, order=order, trim=trim))
        indices.append(index)
    if not results:
        sources = ", ".join(d["source"] for d in dropped)
        raise ValueError(f"{sources}: every segment is too short to filter and differentiate "
                         f"at a {cutoff} Hz cut-off (need {3 / cutoff * 2:.3g} s or more each)")
    return results, indices, dropped


@dataclass
class PlannedSegments:
    """What ``prepare_segments`` decides, without preparing: each kept segment's
    ``data.SegmentInfo`` (``prepared``, named as in ``PreparedSegments``), its index in
    the input list, and the segments left out."""

    prepared: list[SegmentInfo]
    indices: list[int]
    dropped: list[dict] = field(default_factory=list)

    @property
    def n_samples(self) -> int:
        """Samples kept over all segments."""
        return int(sum(p.n_samples for p in self.prepared))


def plan_segments(
    segments: list[ExperimentData],
    cutoff: float | None = DEFAULT_CUTOFF,
    decimate: int | None = None,
    order: int = DEFAULT_ORDER,
    trim: int | None = None,
) -> PlannedSegments:
    """``prepare_segments``' choices, drops and errors (same messages) as plans only."""
    return PlannedSegments(*_each_kept(segments, plan_segment, cutoff, decimate, order, trim))


def torque_above_cutoff(tau: np.ndarray, info: SegmentInfo) -> np.ndarray:
    """``tau - lowpass(tau)`` at the rows ``info`` keeps (n_kept, nv), N m: the torque above
    the cut-off, whose bursts ``segment_mask`` drops; one joint at a time, so the filter's
    padded copies are of one column."""
    out = np.empty((len(info.indices), tau.shape[1]))
    for j in range(tau.shape[1]):
        column = tau[:, j]
        out[:, j] = (column - lowpass(column, info.rate, info.cutoff, info.order))[info.indices]
    return out


def segment_mask(t: np.ndarray, dq: np.ndarray, filtered: bool, cutoff: float | None,
                 min_speed: float, widen: float | None = None,
                 torque_residual: np.ndarray | None = None) -> np.ndarray | None:
    """The equations ``stacked_system`` keeps for one segment with kept times ``t`` (s)
    and velocities ``dq`` (rad/s): ``speed_mask`` widened by ``widen`` s (default one
    cut-off period on filtered segments); None when ``min_speed`` is 0 (all kept). With
    ``torque_residual`` (N m, the raw minus the low-passed torques at the kept samples of a
    filtered segment) the ``friction.torque_bursts`` are dropped too (same widening)."""
    if min_speed <= 0:
        return None
    seconds = (1.0 / cutoff if filtered else 0.0) if widen is None else float(widen)
    step = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0
    samples = int(math.ceil(seconds / step - 1e-9)) if seconds > 0 else 0
    bursts = (torque_bursts(torque_residual) if filtered and torque_residual is not None
              else None)
    return speed_mask(dq, min_speed, samples, bursts)


def stacked_system(
    model: pin.Model,
    pin_data: pin.Data,
    segments: PreparedSegments,
    columns: ColumnSet = ColumnSet(),
    min_speed: float = 0.0,
    widen: float | None = None,
) -> tuple[np.ndarray, np.ndarray, list[slice]]:
    """``(W, tau, rows)``: the segments' regression systems stacked, and the slice of
    the stacked rows of each segment. With ``min_speed`` > 0 (rad/s), the equations of
    joint j at samples where ``|dq_j| < min_speed``, next to a reversal of joint j, or in
    a burst of its torque above the cut-off (``friction.torque_bursts``) are zeroed
    (``masked_system``), and so are those within ``widen`` s of such a sample (default:
    one cut-off period, ``1 / cutoff``, on filtered segments, none on measured
    derivatives)."""
    ws, taus, rows = [], [], []
    start = 0
    for prepared in segments.prepared:
        w, tau = regression_system(model, pin_data, prepared, columns)
        keep = segment_mask(prepared.t, prepared.dq, prepared.filtered, prepared.cutoff,
                            min_speed, widen, prepared.tau_measured - prepared.tau)
        if keep is not None:
            w, tau = masked_system(w, tau, keep)
        ws.append(w)
        taus.append(tau)
        rows.append(slice(start, start + w.shape[0]))
        start += w.shape[0]
    return np.vstack(ws), np.concatenate(taus), rows


def segments_velocity_noise(segments: list[ExperimentData],
                            prepared: PreparedSegments | PlannedSegments) -> np.ndarray:
    """Per-joint standard deviation (rad/s) of the noise in the velocity estimates, the
    sample-weighted RMS over the filtered segments (zeros if nothing was filtered)."""
    total, weight = None, 0
    for index, p in zip(prepared.indices, prepared.prepared, strict=True):
        if not p.filtered:
            continue
        segment = segments[index]
        measured = segment.dq is not None and segment.ddq is None
        raw = segment.dq if measured else segment.q
        sigma = velocity_noise_std(raw, p.rate, p.cutoff, p.order, differentiate=not measured)
        n = segment.n_samples
        total = sigma**2 * n if total is None else total + sigma**2 * n
        weight += n
    if total is None:
        return np.zeros(segments[0].n_joints)
    return np.sqrt(total / weight)


def motion_span(prepared: PreparedData, speed: float) -> tuple[float, float] | None:
    """Times (s) of the first and last kept sample where some joint moves faster than
    ``speed`` (rad/s); None if the robot never does (it rests the whole segment)."""
    return motion_span_of(prepared.t, prepared.dq, speed)


def motion_span_of(t: np.ndarray, dq: np.ndarray, speed: float) -> tuple[float, float] | None:
    """``motion_span`` of kept times ``t`` (s) and velocities ``dq`` (rad/s)."""
    moving = np.flatnonzero(np.any(np.abs(dq) > speed, axis=1))
    if not moving.size:
        return None
    return float(t[moving[0]]), float(t[moving[-1]])


UPSAMPLING_TOLERANCE = 0.01  # a grid within 1 % of the log's own rate is not upsampled


def upsampling_ratio(rate: float, native_rate: float | None) -> float:
    """``rate / native_rate`` (the resampled grid's rate over the log's own, Hz / Hz) when
    it is above 1 by more than ``UPSAMPLING_TOLERANCE``, else 1."""
    if native_rate is None or not native_rate > 0:
        return 1.0
    ratio = float(rate) / float(native_rate)
    return ratio if ratio > 1.0 + UPSAMPLING_TOLERANCE else 1.0


def segment_variance_inflation(info: SegmentInfo, segment: ExperimentData,
                               native_rate: float | None) -> float:
    """Factor on least-squares variances for one planned segment: kept rows per second
    over the independent values per second its noise has. White sensor noise sampled at
    the log's own rate ``native_rate`` (Hz) has at most ``native_rate`` independent values
    per second, however finely it is interpolated; low-passed to a noise-equivalent
    bandwidth B, at most ``2 B``. So ``max(1, kept / min(native_rate, 2 B))`` with
    ``kept = rate / decimate`` (``SegmentInfo.variance_inflation`` when not upsampled)."""
    rate = info.rate if info.rate is not None else 1.0 / float(np.median(np.diff(segment.t)))
    kept = rate / info.decimate
    independent = kept
    if info.filtered:
        independent = 2.0 * noise_bandwidth(info.rate, info.cutoff, info.order)
    ratio = upsampling_ratio(rate, native_rate)
    if ratio > 1.0:
        independent = min(independent, rate / ratio)
    return max(1.0, kept / independent)


def variance_inflation(segments: list[ExperimentData], plans: PlannedSegments,
                       native_rates: list[float | None]) -> float:
    """``segment_variance_inflation`` averaged over the kept segments, weighted by their
    kept samples (``native_rates``: the log's own rate, Hz, per segment of ``segments``)."""
    total = weight = 0.0
    for info, index in zip(plans.prepared, plans.indices, strict=True):
        n = info.n_samples
        total += n * segment_variance_inflation(info, segments[index], native_rates[index])
        weight += n
    return total / weight if weight else 1.0


def native_rates(files: list[dict], segment_files: list[int]) -> list[float | None]:
    """The log's own rate (Hz, one over its median original time step) per segment, from
    the per-file import summaries (``original_steps_s``); None where a summary lacks it."""
    rates = []
    for summary in files:
        median = (summary.get("original_steps_s") or {}).get("median")
        rates.append(1.0 / median if isinstance(median, (int, float)) and median > 0 else None)
    return [rates[f] for f in segment_files]
