"""Measured velocities that lag the positions: a drive's filtered velocity (or a logger
that samples ``dq_`` a few cycles after ``q_``) is the true velocity delayed. A delay
``tau`` puts an error ``tau * ddq`` into every velocity, which noise checks cannot see:
it is smooth, and the signal's gain stays 1.

Measured here without a model: per joint, the measured velocity and the derivative of the
positions, both low-passed at ``CHECK_CUTOFF`` (where the motion lives), are
cross-correlated over delays up to ``MAX_LAG`` s; the delay is the correlation's peak
(parabolic between samples, resolved to a small fraction of a sample). It matters
(``significant``) when it is at least half a sample (a one-sample-late ``dq_``, the
commonest logger fault, is found whatever the rounding of its peak) and aligning the two
removes most of their difference: the RMS difference at zero delay
is more than ``ALIGN_GAIN`` times the one at the delay. How much it matters is ``bias``
(rad/s): the RMS of the difference that aligning removes, the error the delay puts into
the velocities, to be weighed against the other source's noise (``velocity_source``).

A delay is a property of one logger at one rate: ``lag_groups`` measures it per file and
per sampling rate (rates within ``SAME_RATE`` of each other are one rate), never one
file's or rate's delays for another's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from identification.signal.filters import lowpass, sampling_rate

CHECK_CUTOFF = 5.0  # Hz (the default identification cut-off), at most 0.2 x the rate
MAX_LAG = 0.05  # s
ALIGN_GAIN = 2.0  # the difference at zero delay over the one at the delay
SAME_RATE = 0.01  # relative: segments whose rates differ less are of one rate


@dataclass(frozen=True)
class VelocityLag:
    """Per joint: the delay (s) of the measured velocity behind the positions' derivative,
    the RMS difference of the two at zero delay and at that delay as shares of the
    motion's RMS, and whether the delay matters (``significant``)."""

    delay: np.ndarray
    share_at_zero: np.ndarray
    share_aligned: np.ndarray
    motion: np.ndarray  # rad/s, RMS of the velocity below CHECK_CUTOFF
    step: float  # s, the sampling step

    @property
    def significant(self) -> np.ndarray:
        return ((np.abs(self.delay) >= 0.5 * self.step)
                & (self.share_at_zero > ALIGN_GAIN * self.share_aligned))

    @property
    def bias(self) -> np.ndarray:
        """rad/s: the RMS velocity error the delay explains (what aligning removes)."""
        return self.motion * np.sqrt(np.maximum(self.share_at_zero**2
                                                - self.share_aligned**2, 0.0))


def check_band(segment) -> tuple[float, float] | None:
    """The segment's sampling rate (Hz, from its stamps) and the cut-off (Hz) the checks
    of its sensors low-pass at: ``CHECK_CUTOFF``, at most 0.2 x the rate; None when the
    stamps give no rate."""
    try:
        rate = sampling_rate(segment.t, segment.source)
    except ValueError:
        return None
    return rate, min(CHECK_CUTOFF, 0.2 * rate)


def velocity_lags(segments: list) -> VelocityLag | None:
    """The ``VelocityLag`` of the segments with measured velocities (sums over them; None
    when none is long enough: 8 delays of ``MAX_LAG`` beyond the filter's edges). The
    segments must be of one rate (``SAME_RATE``; ``lag_groups`` splits them): ValueError
    otherwise, never one rate's delays for another's."""
    n_joints = segments[0].n_joints if segments else 0
    products: np.ndarray | None = None
    energy = np.zeros((2, n_joints))  # measured^2, derived^2 at zero delay
    step = None
    first_rate = None
    rows = 0
    for segment in segments:
        band = None if segment.dq is None or segment.n_samples < 16 else check_band(segment)
        if band is None:
            continue
        rate, cut = band
        if first_rate is None:
            first_rate = rate
        elif abs(rate - first_rate) > SAME_RATE * first_rate:
            raise ValueError(f"{segment.source}: velocity lags of segments at {first_rate:.6g} "
                             f"and {rate:.6g} Hz: measure each rate on its own (lag_groups)")
        lags = int(np.ceil(MAX_LAG * first_rate))
        edge = int(np.ceil(3 * rate / cut)) + lags
        if segment.n_samples < 2 * edge + 8 * lags:
            continue
        if step is None:
            step = 1.0 / first_rate
            products = np.zeros((3, 2 * lags + 1, n_joints))
        m = lowpass(segment.dq, rate, cut)
        d = lowpass(np.gradient(segment.q, segment.t, axis=0), rate, cut)
        core = slice(edge, segment.n_samples - edge)
        for i, k in enumerate(range(-lags, lags + 1)):
            shifted = m[edge + k: segment.n_samples - edge + k]  # measured at t + k
            products[0, i] += np.sum(shifted * d[core], axis=0)
            products[1, i] += np.sum(shifted**2, axis=0)
            products[2, i] += np.sum((shifted - d[core]) ** 2, axis=0)
        energy += (np.sum(m[core] ** 2, axis=0), np.sum(d[core] ** 2, axis=0))
        rows += segment.n_samples - 2 * edge
    if step is None:
        return None
    lags = (products.shape[1] - 1) // 2
    correlation = products[0] / np.sqrt(np.maximum(products[1] * energy[1], 1e-300))
    best = np.argmax(correlation, axis=0)
    inner = np.clip(best, 1, 2 * lags - 1)
    columns = np.arange(n_joints)
    y0, y1, y2 = (correlation[inner - 1, columns], correlation[inner, columns],
                  correlation[inner + 1, columns])
    curvature = y0 - 2 * y1 + y2
    offset = np.divide(0.5 * (y0 - y2), curvature, out=np.zeros(n_joints), where=curvature < 0)
    delay = (inner + np.clip(offset, -1, 1) - lags) * step
    motion = np.maximum(energy[0], energy[1])  # the motion's energy over the core rows
    share = np.sqrt(np.divide(products[2], motion, out=np.zeros_like(products[2]),
                              where=motion > 0))
    return VelocityLag(delay, share[lags], share[best, columns],
                       np.sqrt(motion / max(rows, 1)), step)


@dataclass(frozen=True)
class LagGroup:
    """The segments of one file (``log_file``) at one rate (``indices`` into the list given to
    ``lag_groups``), their rate (Hz, the first one's) and their ``VelocityLag`` (None:
    too short to measure)."""

    source: str
    rate: float
    indices: list[int]
    lag: VelocityLag | None


def log_file(segment) -> str:
    """The file ``segment`` was read from (its ``file``, else its ``source``)."""
    return getattr(segment, "file", None) or segment.source


def lag_groups(segments: list) -> list[LagGroup]:
    """The velocity lag of ``segments`` per file (``log_file``) and per rate (rates
    within ``SAME_RATE`` are one), in the order each group first appears; segments without
    measured velocities or a rate from their stamps belong to none. The delay of one
    logger at one rate is never applied to another's: the groups do not depend on the order
    of the files."""
    groups: list[tuple[str, float, list[int]]] = []
    for index, segment in enumerate(segments):
        band = None if segment.dq is None or segment.n_samples < 16 else check_band(segment)
        if band is None:
            continue
        for source, rate, members in groups:
            if source == log_file(segment) and abs(band[0] - rate) <= SAME_RATE * rate:
                members.append(index)
                break
        else:
            groups.append((log_file(segment), band[0], [index]))
    return [LagGroup(source, rate, members, velocity_lags([segments[i] for i in members]))
            for source, rate, members in groups]
