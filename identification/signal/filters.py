"""Signal processing of sampled joint signals: the zero-phase low-pass, its noise
bandwidth, the sampling rate of uniform stamps and the white noise left after filtering.

Units: rates and cut-offs in Hz, times in s; signals in their own units."""

from __future__ import annotations

import math

import numpy as np

DEFAULT_CUTOFF = 5.0  # Hz: 10x the top harmonic of a 5-harmonic, 10 s Fourier trajectory
DEFAULT_ORDER = 4  # Butterworth order (applied twice by the zero-phase filter)


def sampling_rate(t: np.ndarray, source: str = "data", tolerance: float = 0.01) -> float:
    """Rate (Hz) of uniformly sampled times; refuses jitter above ``tolerance`` of the step."""
    steps = np.diff(t)
    step = float(np.median(steps))
    if np.max(np.abs(steps - step)) > tolerance * step:
        raise ValueError(
            f"{source}: sampling is not uniform (steps from {steps.min():.6g} to "
            f"{steps.max():.6g} s); resample it or provide dq_ and ddq_ columns"
        )
    return 1.0 / step


def noise_bandwidth(rate: float, cutoff: float, order: int = DEFAULT_ORDER) -> float:
    """Noise-equivalent bandwidth (Hz) of the zero-phase filter: integral of |H(f)|^4."""
    import scipy.signal  # slow to import: only when filtering

    b, a = scipy.signal.butter(order, cutoff, btype="low", fs=rate)
    f, h = scipy.signal.freqz(b, a, worN=8192, fs=rate)
    return float(np.trapezoid(np.abs(h) ** 4, f))


def lowpass(x: np.ndarray, rate: float, cutoff: float, order: int = DEFAULT_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (``sosfiltfilt``); rate, cutoff in Hz.

    Second-order sections: the ``ba`` form's recursion (``filtfilt``) loses accuracy at
    low cut-offs (3e-10 of the signal at 5 Hz and 1 kHz, order 4; 5e-6 at order 6).
    The ends are padded by odd reflection over three cut-off periods (scipy's default
    of 3 (order + 1) samples leaves a longer start-up transient).
    """
    import scipy.signal  # slow to import: only when filtering

    from identification.signal.block_filter import filter_sections, pad_length

    padlen = pad_length(x.shape[0], rate, cutoff, order)
    return scipy.signal.sosfiltfilt(filter_sections(rate, cutoff, order), x, axis=0,
                                    padlen=padlen)


def velocity_noise_std(
    raw: np.ndarray, rate: float, cutoff: float, order: int, differentiate: bool
) -> np.ndarray:
    """Per-joint standard deviation (rad/s) of the noise left in the velocity estimate.

    ``raw`` (n_samples, n) are the signals the velocity comes from: measured
    velocities (rad/s, ``differentiate`` False) or positions (rad, True). See
    ``filtered_noise_std``.
    """
    return filtered_noise_std(raw, rate, cutoff, order, 1 if differentiate else 0)


def filtered_noise_std(
    raw: np.ndarray, rate: float, cutoff: float, order: int, derivatives: int = 0
) -> np.ndarray:
    """Per-channel standard deviation of the white noise of ``raw`` (n_samples, n) left
    after the zero-phase low-pass at ``cutoff`` Hz and ``derivatives`` (0, 1 or 2) time
    derivatives (units of ``raw`` per s^derivatives).

    The white noise of ``raw`` is measured robustly above the cut-off (median absolute
    deviation of ``raw - lowpass(raw)``, corrected for the part of the spectrum that
    difference keeps), then propagated through the zero-phase low-pass (and each
    derivative, gain ``2 pi f``) on its frequency response.
    """
    import scipy.signal


    raw = np.atleast_2d(np.asarray(raw, dtype=float))
    if raw.shape[0] < 8 * (order + 1):
        return np.zeros(raw.shape[1])
    b, a = scipy.signal.butter(order, cutoff, btype="low", fs=rate)
    f, h = scipy.signal.freqz(b, a, worN=4096, fs=rate)
    power = np.abs(h) ** 4  # filtfilt applies |h|^2, the power gain is its square
    nyquist = 0.5 * rate
    kept_fraction = float(np.trapezoid((1.0 - np.abs(h) ** 2) ** 2, f)) / nyquist
    mad = np.empty(raw.shape[1])
    for j in range(raw.shape[1]):  # one column at a time: temporaries of one signal
        residual = raw[:, j] - lowpass(raw[:, j], rate, cutoff, order)
        residual -= np.median(residual)
        mad[j] = np.median(np.abs(residual, out=residual))
    sigma_raw = 1.4826 * mad / math.sqrt(max(kept_fraction, 1e-12))
    gain = power * (2.0 * math.pi * f) ** (2 * int(derivatives))
    return sigma_raw * math.sqrt(float(np.trapezoid(gain, f)) / nyquist)
