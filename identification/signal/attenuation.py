"""How much of a log's motion a zero-phase low-pass removes from the accelerations it
estimates: the part of the motion below the cut-off that the filter's roll-off attenuates
(above the cut-off, motion cannot be told from noise, so it is not counted)."""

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
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per joint ``(sum (1 - g)^2 S, sum S)`` over the frequencies below ``cutoff`` of the
    acceleration spectrum S of ``q``, g the gain of the low-pass at ``gain_cutoff`` (default
    ``cutoff``): summed over segments, ``sqrt(first / second)`` is the relative RMS error
    the filter puts into the accelerations of that motion."""
    f, power = acceleration_spectrum(q, rate)
    band = (f > 0) & (f < cutoff)
    gain = filter_gain(f[band], rate, cutoff if gain_cutoff is None else gain_cutoff, order)
    lost = ((1.0 - gain)[:, None] ** 2 * power[band]).sum(axis=0)
    return lost, power[band].sum(axis=0)
