"""The block filters against SciPy's zero-phase filter and an extended-precision one."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from identification.signal.block_filter import BlockFiltFilt, SampledFiltFilt, pad_length
from identification.signal.filters import lowpass


def scipy_lowpass(x: np.ndarray, rate: float, cutoff: float, order: int) -> np.ndarray:
    """The oracle: scipy's sosfiltfilt with ``data.lowpass``'s padding."""
    sos = scipy.signal.butter(order, cutoff, btype="low", fs=rate, output="sos")
    return scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=pad_length(len(x), rate, cutoff,
                                                                      order))


def sampled(x: np.ndarray, rate: float, cutoff: float, order: int, rows: range, push: int,
            block: int | None = None) -> np.ndarray:
    """SampledFiltFilt's rows, pushed ``push`` samples at a time; checks the pieces'
    indices (consecutive, all rows, each once)."""
    filt = SampledFiltFilt(len(x), x.shape[1], rate, cutoff, order, rows, block)
    out, done = [], 0
    for k in range(0, len(x), push):
        for first, values in filt.push(np.asfortranarray(x[k:k + push])):
            assert first == done
            out.append(values.copy())
            done += len(values)
    assert filt.done and done == len(rows)
    return np.concatenate(out) if out else np.zeros((0, x.shape[1]))


@pytest.mark.parametrize("rate,cutoff,order,n,rows,push,block", [
    (1000.0, 5.0, 4, 20000, range(600, 19400, 20), 4096, None),  # the default at 1 kHz
    (1000.0, 5.0, 4, 20000, range(600, 19400, 20), 333, 2000),  # small pushes and passes
    (500.0, 2.0, 6, 16000, range(750, 15250, 7), 5000, None),  # order 6, 500 Hz
    (1000.0, 5.0, 8, 16000, range(600, 15400, 10), 4096, None),  # order 8
    (100.0, 5.0, 4, 5000, range(60, 4940, 2), 137, None),
    (200.0, 8.0, 2, 3001, range(75, 2926, 3), 1000, 1500),
    (1000.0, 50.0, 4, 6000, range(0, 6000, 1), 999, None),  # every sample, edges included
    (100.0, 5.0, 4, 200, range(5, 195, 1), 7, None),  # barely longer than the padding
    (100.0, 5.0, 4, 3000, range(1500, 1501, 5), 700, None),  # a single row
])
def test_sampled_filter_equals_scipy_sosfiltfilt(rate, cutoff, order, n, rows, push, block):
    rng = np.random.default_rng(n + order)
    x = np.cumsum(rng.standard_normal((n, 4)), axis=0) + 3.0
    x[:, 3] = np.sin(2 * np.pi * 0.3 * np.arange(n) / rate)  # a smooth channel
    whole = scipy_lowpass(x, rate, cutoff, order)
    want = whole[rows.start:rows.stop:rows.step]
    got = sampled(x, rate, cutoff, order, rows, push, block)
    # round-off of the recursion itself: sosfiltfilt is off the exact result by 1e-13
    # at 1 kHz and 5 Hz (test below); ``filtfilt`` on the ba form by 3e-10
    for j in range(x.shape[1]):
        assert np.max(np.abs(got[:, j] - want[:, j])) < 2e-12 * np.max(np.abs(whole[:, j]))


def test_block_filter_and_lowpass_are_scipy_sosfiltfilt():
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.standard_normal((12000, 3)), axis=0)
    want = scipy_lowpass(x, 1000.0, 5.0, 4)
    np.testing.assert_array_equal(lowpass(x, 1000.0, 5.0), want)
    filt = BlockFiltFilt(len(x), 3, 1000.0, 5.0, 4)
    out = np.full_like(x, np.nan)
    for k in range(0, len(x), 1000):
        first, y = filt.push(x[k:k + 1000])
        out[first:first + len(y)] = y
    assert np.max(np.abs(out - want)) < 1e-12 * np.max(np.abs(want))


def _sosfiltfilt_extended(sos: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """sosfiltfilt (odd padding, steady-state starts) in long double, sample by sample."""
    ld = np.longdouble
    x = x.astype(ld)
    ext = np.concatenate([2 * x[0] - x[padlen:0:-1], x, 2 * x[-1] - x[-2:-padlen - 2:-1]])
    zi = scipy.signal.sosfilt_zi(sos).astype(ld)

    def run(signal: np.ndarray) -> np.ndarray:
        y = signal.copy()
        for section, (b0, b1, b2, _, a1, a2) in enumerate(sos.astype(ld)):
            z0, z1 = zi[section, 0] * signal[0], zi[section, 1] * signal[0]
            out = np.empty_like(y)
            for k in range(len(y)):
                out[k] = b0 * y[k] + z0
                z0 = b1 * y[k] - a1 * out[k] + z1
                z1 = b2 * y[k] - a2 * out[k]
            y = out
        return y

    forward = run(ext)
    return run(forward[::-1].copy())[::-1][padlen:-padlen]


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="no extended precision")
def test_ill_conditioned_case_is_round_off_against_extended_precision():
    """1 kHz, 5 Hz cut-off, order 4, decimation 20: the sampled filter is as close to the
    exact zero-phase filter as scipy's sosfiltfilt; filtfilt on the ba form is not."""
    rate, cutoff, order = 1000.0, 5.0, 4
    n = 8000
    rng = np.random.default_rng(11)
    x = np.cumsum(rng.standard_normal((n, 2)), axis=0) + 3.0
    sos = scipy.signal.butter(order, cutoff, btype="low", fs=rate, output="sos")
    padlen = pad_length(n, rate, cutoff, order)
    exact = _sosfiltfilt_extended(sos, x, padlen).astype(float)
    rows = range(600, n - 600, 20)
    scale = np.max(np.abs(exact))
    got = sampled(x, rate, cutoff, order, rows, 4096)
    ours = np.max(np.abs(got - exact[rows.start:rows.stop:rows.step])) / scale
    theirs = np.max(np.abs(scipy_lowpass(x, rate, cutoff, order) - exact)) / scale
    b, a = scipy.signal.butter(order, cutoff, fs=rate)
    ba = np.max(np.abs(scipy.signal.filtfilt(b, a, x, axis=0, padlen=padlen) - exact)) / scale
    assert ours < 1e-12 and theirs < 1e-12
    assert ba > 100 * max(ours, theirs)


def test_sampled_filter_refuses_bad_rows_and_blocks():
    with pytest.raises(ValueError, match="rows"):
        SampledFiltFilt(500, 2, 100.0, 5.0, 4, range(0, 600, 2))
    with pytest.raises(ValueError, match="too few"):
        SampledFiltFilt(1, 2, 100.0, 5.0, 4, range(0, 1))
    filt = SampledFiltFilt(500, 2, 100.0, 5.0, 4, range(10, 490, 3))
    with pytest.raises(ValueError, match="shape"):
        filt.push(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="announced"):
        filt.push(np.zeros((501, 2)))
