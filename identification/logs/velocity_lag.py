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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from identification.signal.filters import lowpass, sampling_rate

CHECK_CUTOFF = 5.0  # Hz (the default identification cut-off), at most 0.2 x the rate
MAX_LAG = 0.05  # s
ALIGN_GAIN = 2.0  # the difference at zero delay over the one at the delay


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
    when none is long enough: 8 delays of ``MAX_LAG`` beyond the filter's edges)."""
    n_joints = segments[0].n_joints if segments else 0
    products: np.ndarray | None = None
    energy = np.zeros((2, n_joints))  # measured^2, derived^2 at zero delay
    step = None
    rows = 0
    for segment in segments:
        band = None if segment.dq is None or segment.n_samples < 16 else check_band(segment)
        if band is None:
            continue
        rate, cut = band
        lags = int(np.ceil(MAX_LAG * rate))
        edge = int(np.ceil(3 * rate / cut)) + lags
        if segment.n_samples < 2 * edge + 8 * lags:
            continue
        if step is None:
            step = 1.0 / rate
            products = np.zeros((3, 2 * lags + 1, n_joints))
        if products.shape[1] != 2 * lags + 1:
            continue  # another rate: the first rate's delays only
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
