"""How much of a log's motion a zero-phase low-pass removes from the accelerations it
estimates: the part of the motion below the cut-off that the filter's roll-off attenuates
(above the cut-off, motion cannot be told from noise, so it is not counted; below it the
positions' own noise, measured where no arm moves, is taken out)."""

from __future__ import annotations

import numpy as np

from identification.signal.block_filter import filter_sections
from identification.signal.filters import DEFAULT_ORDER


def acceleration_spectrum(q: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and the power per joint of the accelerations of uniformly sampled
    positions ``q`` (n_samples, n) at ``rate`` Hz: their second differences (the exact
    second derivative's response to within 1 % below a tenth of the rate), mean removed,
    through a Hann window. Windowed accelerations, not the positions' spectrum weighted by
    ``(2 pi f)^4``: that weight would raise the window's leakage of a slow motion into the
    band near the cut-off."""
    ddq = np.diff(q, n=2, axis=0) * rate**2
    ddq = ddq - ddq.mean(axis=0)
    spectrum = np.fft.rfft(ddq * np.hanning(ddq.shape[0])[:, None], axis=0)
    return np.fft.rfftfreq(ddq.shape[0], 1.0 / rate), np.abs(spectrum) ** 2


def filter_gain(f: np.ndarray, rate: float, cutoff: float, order: int = DEFAULT_ORDER
                ) -> np.ndarray:
    """The zero-phase (forward and backward) Butterworth low-pass's gain at ``f`` (Hz):
    the squared magnitude of the filter ``lowpass`` applies twice."""
    import scipy.signal  # slow to import: only when filtering

    _, h = scipy.signal.sosfreqz(filter_sections(rate, cutoff, order), worN=f, fs=rate)
    return np.abs(h) ** 2


def attenuation_sums(q: np.ndarray, rate: float, cutoff: float,
                     order: int = DEFAULT_ORDER, gain_cutoff: float | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint ``(sum (1 - g)^2 S, sum S, var)`` over the frequencies below ``cutoff`` of
    the acceleration spectrum S of ``q`` less the positions' noise (``noise_floor``), g the
    gain of the low-pass at ``gain_cutoff`` (default ``cutoff``): summed over segments,
    ``sqrt(first / second)`` is the relative RMS error the filter puts into the
    accelerations of that motion, and ``var`` the variance the noise's scatter leaves in
    the first (a bin's noise power scatters by its mean; the Hann window's neighbouring
    bins overlap, counted twice)."""
    f, power = acceleration_spectrum(q, rate)
    band = (f > 0) & (f < cutoff)
    noise = noise_floor(f, power, rate)[band]
    gain = filter_gain(f[band], rate, cutoff if gain_cutoff is None else gain_cutoff, order)
    weight = (1.0 - gain)[:, None] ** 2
    # the noise's expected share taken out of the sums (not bin by bin: a bin's noise power
    # scatters about its mean, and clipping each at zero would leave its upper half)
    lost = np.maximum((weight * (power[band] - noise)).sum(axis=0), 0.0)
    return (lost, np.maximum((power[band] - noise).sum(axis=0), 0.0),
            2.0 * ((weight * noise) ** 2).sum(axis=0))


NOISE_BAND = 0.3  # of the rate: above it a log's spectrum is the sensors' noise alone


def noise_floor(f: np.ndarray, power: np.ndarray, rate: float, differences: int = 2
                ) -> np.ndarray:
    """The power (per joint, at ``f``) that the positions' white noise puts into their
    second differences: ``c sin^4(pi f / rate)`` (the response of the second difference),
    ``c`` from the median of ``power / sin^4`` above ``NOISE_BAND`` x the rate, where no arm
    moves; without it, differenced encoder noise below the cut-off would count as motion
    the filter cuts. ``differences``: of a signal differenced that many times (0, 1 or 2:
    ``sin^(2 differences)``)."""
    shape = np.sin(np.pi * f / rate) ** (2 * differences)
    top = f > NOISE_BAND * rate
    if not top.any():
        return np.zeros_like(power)
    # a periodogram bin of white noise is exponentially distributed: its median is ln 2 of
    # its mean (the median, robust to a stray line)
    level = np.median(power[top] / shape[top, None], axis=0) / np.log(2.0)
    return shape[:, None] * level


ATTENUATION_WARNING = 0.02  # of the accelerations' RMS: above it the filter, not a model, errs


def _rate(segment) -> float | None:
    """The segment's sampling rate (Hz) from its stamps, None when too short to say."""
    if segment.q.shape[0] < 8:
        return None
    return 1.0 / float(np.median(np.diff(segment.t)))


def motion_shares(segments: list, cutoff: float, order: int = DEFAULT_ORDER
                  ) -> tuple[np.ndarray, np.ndarray] | None:
    """Per joint over ``segments`` (``t`` s, ``q`` per joint): the share of the
    accelerations' motion below ``cutoff`` that the low-pass at it removes
    (``attenuation_sums``), and that share where it stands above the scatter the
    positions' noise leaves in it (3 sigma; 0 elsewhere). None when no segment can be
    filtered at ``cutoff``."""
    lost, total, scatter, seen_any = 0.0, 0.0, 0.0, False
    for segment in segments:
        rate = _rate(segment)
        if rate is None or cutoff >= 0.5 * rate:
            continue
        a, b, c = attenuation_sums(segment.q, rate, cutoff, order)
        lost, total, scatter, seen_any = lost + a, total + b, scatter + c, True
    if not seen_any:
        return None
    share = np.sqrt(np.divide(lost, total, out=np.zeros_like(lost), where=total > 0))
    return share, np.where(lost > 3.0 * np.sqrt(scatter), share, 0.0)


def keeping_cutoff(segments: list, cutoff: float, candidates: list[float],
                   order: int = DEFAULT_ORDER) -> float | None:
    """The lowest of ``candidates`` (Hz, above ``cutoff``, at most 0.4 x every segment's
    rate) whose low-pass removes under a quarter of ATTENUATION_WARNING of the motion
    below ``cutoff`` (where the motion is known) in every segment; None when none does."""
    rates = [r for r in (_rate(s) for s in segments) if r is not None]
    for c in sorted(x for x in candidates if x > cutoff):
        if not rates or c > 0.4 * min(rates):
            break
        worst = 0.0
        for segment in segments:
            rate = _rate(segment)
            if rate is None:
                continue
            a, b, _ = attenuation_sums(segment.q, rate, cutoff, order, gain_cutoff=c)
            worst = max(worst, float(np.max(np.sqrt(np.divide(
                a, b, out=np.zeros_like(a), where=b > 0)))))
        if worst < ATTENUATION_WARNING / 4:
            return c
    return None
