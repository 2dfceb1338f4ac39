"""How wrong a low-pass cut-off's state estimate makes a least-squares fit, measured from
the log alone: the motion the filter removes (signal loss) against the noise it lets
through (errors in the regressor).

Least squares on a regressor with errors is biased. In the scalar case ``tau = theta a``
fitted on ``g a + n`` (a gain ``g`` of the filter, white noise ``n`` of variance
``s_n^2`` on a motion of variance ``s_a^2``), ``theta_hat / theta = g s_a^2 / (g^2 s_a^2 +
s_n^2)``: the lost motion shifts it by about ``1 - g`` (its RMS over the motion's spectrum
bounds the shift: ``attenuation.attenuation_sums``), the noise attenuates it by the noise's
share of the estimate's power, ``s_n^2 / (s_a^2 + s_n^2)`` (errors-in-variables). A
cross-validated torque prediction on each cut-off's own states cannot see the second: the
model fitted on noisy states predicts noisy states best. So each candidate cut-off's
*state error* is its loss plus its noise share (the larger of the accelerations' and the
velocities'), both relative (parameter bias per unit), pooled over the joints (the
regressor's columns of one kind together: a still joint's own share does not decide) and
the segments (weighted by samples), and a candidate
whose noise share is material (above ``attenuation.ATTENUATION_WARNING``) and larger than a
lower candidate's whole state error is *noise-dominated*: going up to it adds more bias
than the motion it keeps removes.

Everything comes from one periodogram of the accelerations (the positions' second
differences; the measured velocities' first differences for their noise): the noise is the
white-noise floor measured where no arm moves (``attenuation.noise_floor``), per joint that
of the less noisy source (as the velocity source ``auto`` chooses), the motion the rest;
each cut-off weighs both by its low-pass's gain. The loss counts only the bins where the
motion stands well above the noise (``resolved_loss``): elsewhere the noise, not the
motion, would be counted. Units: Hz, s, rad; the results are ratios."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from identification.signal.attenuation import (
    ATTENUATION_WARNING,
    filter_gain,
    noise_floor,
)
from identification.signal.filters import DEFAULT_ORDER

MIN_SAMPLES_PER_ORDER = 8  # x (order + 1): filters.filtered_noise_std's own minimum


@dataclass(frozen=True)
class StateError:
    """One cut-off's state estimate (ratios, pooled over joints and segments): ``loss`` the
    relative RMS of the accelerations' motion (below the highest candidate) that the filter
    removes, ``noise_acceleration`` / ``noise_velocity`` the noise's share of the filtered
    accelerations' / velocities' power (the least-squares attenuation it causes)."""

    cutoff: float
    loss: float
    noise_acceleration: float
    noise_velocity: float

    @property
    def noise(self) -> float:
        """The larger noise share (velocity or acceleration columns)."""
        return max(self.noise_acceleration, self.noise_velocity)

    @property
    def total(self) -> float:
        """Loss plus noise share: the relative bias the states can put into the fit."""
        return self.loss + self.noise

    def to_dict(self) -> dict[str, float]:
        return {"cutoff": self.cutoff, "loss": self.loss,
                "noise_acceleration": self.noise_acceleration,
                "noise_velocity": self.noise_velocity, "total": self.total}


# a bin counts as motion when its power is this many times the noise floor's: a white
# noise's periodogram bin is exponentially distributed, above 10 x its mean with probability
# e^-10 (5e-5), so of a log's few thousand bins below the cut-offs hardly one is noise, and a
# floor misjudged by tens of percent moves nothing
MOTION_BIN_FACTOR = 10.0


def resolved_loss(f: np.ndarray, power: np.ndarray, floor: np.ndarray, rate: float,
                  cutoff: float, top: float, order: int = DEFAULT_ORDER
                  ) -> tuple[float, float]:
    """``(sum (1 - g)^2 (S - N), sum (S - N))`` over the joints and the frequency bins where
    the acceleration spectrum ``S`` (``attenuation.acceleration_spectrum``) stands
    ``MOTION_BIN_FACTOR`` above its noise floor ``N`` (``attenuation.noise_floor``) below
    ``top`` Hz (the highest cut-off: what every candidate cuts does not tell them apart), ``g``
    the gain of the zero-phase low-pass at ``cutoff`` Hz: the motion the filter removes
    and the motion, where the log resolves the motion at all (elsewhere the noise, not
    the motion, would be counted; ``attenuation_sums`` subtracts the noise's expected
    share instead, whose error swamps a fast motion's loss under a noisy band)."""
    motion = ((f > 0) & (f < top))[:, None] & (power > MOTION_BIN_FACTOR * floor)
    rows = motion.any(axis=1)
    if not rows.any():
        return 0.0, 0.0
    excess = np.where(motion[rows], power[rows] - floor[rows], 0.0)
    weight = (1.0 - filter_gain(f[rows], rate, cutoff, order))[:, None] ** 2
    return float((weight * excess).sum()), float(excess.sum())


def _rate(t: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t)))


def fast_length(n: int) -> int:
    """The largest length <= ``n`` whose real FFT is fast (2-3-5 smooth): a log's sample
    count can be twice a prime, whose FFT is ten times slower."""
    import scipy.fft  # slow to import: only when filtering

    m = n
    while m > 1 and scipy.fft.next_fast_len(m, real=True) != m:
        m -= 1
    return m


def difference_spectrum(x: np.ndarray, rate: float, differences: int, length: int
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequencies (Hz), the periodogram per channel of the first ``length`` of ``x``'s
    ``differences``-th differences (x rate^differences: the derivative's, to within 1 %
    below a tenth of the rate; mean removed, Hann window, as
    ``attenuation.acceleration_spectrum``) and its white-noise floor
    (``attenuation.noise_floor`` of that many differences)."""
    d = np.diff(x, n=differences, axis=0) if differences else np.array(x, dtype=float)
    d = d[:length] * rate**differences
    d -= d.mean(axis=0)
    d *= np.hanning(length)[:, None]
    power = np.abs(np.fft.rfft(d, axis=0)) ** 2
    f = np.fft.rfftfreq(length, 1.0 / rate)
    return f, power, noise_floor(f, power, rate, differences)


GAIN_BAND = 4.0  # x the cut-off: above it the low-pass's power gain is below 1e-9


def state_errors(segments: Sequence, cutoffs: Sequence[float], order: int = DEFAULT_ORDER
                 ) -> list[StateError] | None:
    """``StateError`` per cut-off (Hz) over ``segments`` (``t`` s, ``q`` rad, ``dq`` rad/s or
    None; only those whose derivatives are estimated belong here), from the spectrum of the
    accelerations (``difference_spectrum``: the positions' second differences, and the
    measured velocities' first): the loss on the motion below the highest cut-off where it
    stands above the noise (``resolved_loss``); the noise share ``sum g^2 N / sum g^2 S``
    (``g`` the low-pass's gain, ``N`` the noise floor of the source with the lower noise per
    joint, ``S - N`` the motion seen in the positions), of the velocities on the same
    spectra divided by the second difference's response ``(2 rate sin(pi f / rate))^2``.
    Ratios of sums of one kind of periodogram: no normalisation enters. None when no
    segment is long enough to filter at every cut-off."""
    top = max(cutoffs)
    sums = np.zeros((len(cutoffs), 6))  # lost, total, noise_a, motion_a, noise_v, motion_v
    seen = False
    for segment in segments:
        q = np.asarray(segment.q, dtype=float)
        if q.shape[0] < MIN_SAMPLES_PER_ORDER * (order + 1):
            continue
        rate = _rate(np.asarray(segment.t, dtype=float))
        if top >= 0.5 * rate:
            continue
        dq = getattr(segment, "dq", None)
        length = fast_length(q.shape[0] - 2)  # one length: one frequency grid for all
        f, power, floor = difference_spectrum(q, rate, 2, length)
        floors = [floor]
        if dq is not None:
            floors.append(difference_spectrum(dq, rate, 1, length)[2])
        band = (f > 0) & (f < min(GAIN_BAND * top, 0.5 * rate))
        f, power, floors = f[band], power[band], [x[band] for x in floors]
        to_velocity = (2.0 * rate * np.sin(np.pi * f / rate))[:, None] ** -2
        for i, c in enumerate(cutoffs):
            lost, total = resolved_loss(f, power, floors[0], rate, c, top, order)
            sums[i, :2] += lost, total
            g2 = filter_gain(f, rate, c, order)[:, None] ** 2
            for col, weight in ((2, g2), (4, g2 * to_velocity)):
                motion = np.maximum((weight * (power - floors[0])).sum(axis=0), 0.0)
                noise = np.min([(weight * x).sum(axis=0) for x in floors], axis=0)
                sums[i, col] += noise.sum()
                sums[i, col + 1] += motion.sum()
        seen = True
    if not seen:
        return None

    def ratio(a: float, b: float) -> float:
        return a / b if b > 0 else 0.0

    return [StateError(float(c), float(np.sqrt(ratio(s[0], s[1]))),
                       ratio(s[2], s[2] + s[3]), ratio(s[4], s[4] + s[5]))
            for c, s in zip(cutoffs, sums, strict=True)]


def noise_dominated(errors: Sequence[StateError],
                    material: float = ATTENUATION_WARNING) -> list[float]:
    """The cut-offs (Hz) of ``errors`` whose noise share is above ``material`` and above
    the whole state error (loss plus noise) of a lower cut-off: their states bias a fit more
    than that lower cut-off's lost motion does. The lowest cut-off is never among them."""
    ordered = sorted(errors, key=lambda e: e.cutoff)
    out = []
    for k, e in enumerate(ordered):
        lower = min((x.total for x in ordered[:k]), default=np.inf)
        if e.noise > material and e.noise > lower:
            out.append(e.cutoff)
    return out
