"""The velocity source of logs with measured velocities: measured dq_ or the positions."""

from __future__ import annotations

import numpy as np
import pytest

from identification.logs.data import ExperimentData, prepare
from identification.logs.velocity_source import (
    check_velocity_source,
    choose_velocity_source,
    velocity_sources_text,
)
from identification.signal.filters import filtered_noise_std, lowpass

RATE, CUTOFF = 100.0, 5.0


def _signals(n_samples: int = 3000):
    """Smooth known motion of 4 joints: q, dq, ddq (rad, rad/s, rad/s^2) at ``RATE``."""
    t = np.arange(n_samples) / RATE
    w = 2 * np.pi * np.array([0.2, 0.3, 0.45, 0.6])
    amplitude = np.array([1.0, 0.5, 0.8, 0.3])
    q = amplitude * np.sin(w * t[:, None])
    dq = amplitude * w * np.cos(w * t[:, None])
    ddq = -amplitude * w**2 * np.sin(w * t[:, None])
    return t, q, dq, ddq


def _log(position_noise, velocity_noise, seed=0):
    rng = np.random.default_rng(seed)
    t, q, dq, ddq = _signals()
    names = ["a", "b", "c", "d"]
    data = ExperimentData(t, q + np.asarray(position_noise) * rng.standard_normal(q.shape),
                          np.zeros_like(q), names,
                          dq=dq + np.asarray(velocity_noise) * rng.standard_normal(q.shape))
    return data, dq, ddq


def _errors(prepared, dq, ddq):
    idx = prepared.indices
    return (np.sqrt(np.mean((prepared.dq - dq[idx]) ** 2, axis=0)),
            np.sqrt(np.mean((prepared.ddq - ddq[idx]) ** 2, axis=0)))


def test_noise_estimate_of_each_derivative_matches_the_actual_noise():
    rng = np.random.default_rng(3)
    t, q, _, _ = _signals(4000)
    noise = 1e-3 * rng.standard_normal(q.shape)
    for derivatives in (0, 1, 2):
        actual = lowpass(noise, RATE, CUTOFF)
        for _ in range(derivatives):
            actual = np.gradient(actual, t, axis=0)
        estimate = filtered_noise_std(q + noise, RATE, CUTOFF, 4, derivatives)
        assert np.allclose(estimate, np.std(actual[200:-200], axis=0), rtol=0.2)


@pytest.mark.parametrize("position_noise, velocity_noise, expected", [
    (1e-5, 1e-2, "positions"),  # a fine encoder, a noisy velocity signal
    (1e-3, 1e-3, "measured"),  # a coarse encoder, a clean tachometer
])
def test_auto_takes_the_less_noisy_source(position_noise, velocity_noise, expected):
    data, dq, ddq = _log(position_noise, velocity_noise)
    (chosen,), choice = choose_velocity_source([data], CUTOFF, "auto")
    assert choice.sources == [expected] * 4
    # the oracle: the actual errors against the known motion, for both sources
    from_measured = _errors(prepare(data, CUTOFF), dq, ddq)
    from_positions = _errors(prepare(ExperimentData(data.t, data.q, data.tau,
                                                    data.joint_names), CUTOFF), dq, ddq)
    got = _errors(prepare(chosen, CUTOFF), dq, ddq)
    other = from_measured if expected == "positions" else from_positions
    assert np.all(got[0] < other[0]) and np.all(got[1] < other[1])
    # the noise estimates are the noise actually left (noisy minus noise-free estimate,
    # within 30 %)
    t, q, dq_true, _ = _signals()
    names = data.joint_names
    clean_measured = prepare(ExperimentData(t, q, data.tau, names, dq=dq_true), CUTOFF)
    clean_positions = prepare(ExperimentData(t, q, data.tau, names), CUTOFF)
    noisy_measured = prepare(data, CUTOFF)
    noisy_positions = prepare(ExperimentData(data.t, data.q, data.tau, names), CUTOFF)
    for k, name in enumerate(("dq", "ddq")):
        left_m = np.std(getattr(noisy_measured, name) - getattr(clean_measured, name), axis=0)
        left_p = np.std(getattr(noisy_positions, name) - getattr(clean_positions, name), axis=0)
        assert np.allclose(choice.noise_measured[k], left_m, rtol=0.3)
        assert np.allclose(choice.noise_positions[k], left_p, rtol=0.3)


def test_per_joint_choice_equals_differentiating_the_filtered_positions():
    position_noise = np.array([1e-5, 1e-5, 1e-3, 1e-3])
    data, dq, ddq = _log(position_noise, 1e-3)
    (chosen,), choice = choose_velocity_source([data], CUTOFF, "auto")
    assert choice.sources == ["positions", "positions", "measured", "measured"]
    assert "a, b" in choice.describe()
    mixed = prepare(chosen, CUTOFF)
    positions = prepare(ExperimentData(data.t, data.q, data.tau, data.joint_names), CUTOFF)
    measured = prepare(data, CUTOFF)
    # away from the trimmed edges, low-passing the differenced positions is differentiating
    # the low-passed positions (both linear and time-invariant)
    assert np.allclose(mixed.dq[:, :2], positions.dq[:, :2], atol=1e-6)
    assert np.allclose(mixed.ddq[:, :2], positions.ddq[:, :2], atol=1e-4)
    assert np.array_equal(mixed.dq[:, 2:], measured.dq[:, 2:])
    text = velocity_sources_text(mixed.sources, choice.to_dict()["joints"])
    assert "for a, b" in text["dq"] and "twice" in text["ddq"]


def test_forced_sources_and_bad_mode():
    data, _, _ = _log(1e-5, 1e-2)
    (kept,), choice = choose_velocity_source([data], CUTOFF, "measured")
    assert kept is data and not choice.changed
    (dropped,), choice = choose_velocity_source([data], CUTOFF, "positions")
    assert dropped.dq is None and choice.sources == ["positions"] * 4
    no_velocity = ExperimentData(data.t, data.q, data.tau, data.joint_names)
    assert choose_velocity_source([no_velocity], CUTOFF)[1] is None
    with pytest.raises(ValueError, match="unknown velocity source 'tacho'"):
        check_velocity_source("tacho")
