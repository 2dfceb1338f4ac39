"""The share of a motion's accelerations a zero-phase low-pass removes: against the
Butterworth response and against the filter itself, and validate's warning when its
low-pass cuts into the logged motion (and not when it does not)."""

from __future__ import annotations

import numpy as np
import pytest

from identification.signal.attenuation import attenuation_sums
from identification.signal.filters import DEFAULT_ORDER, lowpass

RATE = 500.0


def _sines(frequencies, seconds=12.0):
    t = np.arange(0.0, seconds, 1.0 / RATE)
    return t, np.column_stack([np.sin(2 * np.pi * f * t + 0.3) for f in frequencies])


@pytest.mark.parametrize("frequency", [1.0, 3.0, 4.0])
def test_a_sine_loses_what_the_butterworth_response_says(frequency):
    _, q = _sines([frequency])
    lost, total, _ = attenuation_sums(q, RATE, 5.0)
    share = np.sqrt(lost / total)[0]
    analog = 1.0 - 1.0 / (1.0 + (frequency / 5.0) ** (2 * DEFAULT_ORDER))  # zero phase: |H|^2
    assert share == pytest.approx(analog, rel=0.05, abs=1e-4)


def test_the_share_is_the_relative_error_of_the_filtered_accelerations():
    """Two harmonics (1 and 4 Hz): the low-passed positions differentiated twice err from
    the exact accelerations by the share the spectrum gives (away from the ends)."""
    t, q = _sines([1.0, 4.0])
    q = q.sum(axis=1, keepdims=True)
    exact = -(2 * np.pi) ** 2 * (np.sin(2 * np.pi * t + 0.3)
                                 + 16 * np.sin(8 * np.pi * t + 0.3))
    filtered = np.gradient(np.gradient(lowpass(q, RATE, 5.0)[:, 0], t), t)
    inner = slice(int(RATE), -int(RATE))
    error = np.sqrt(np.mean((filtered - exact)[inner] ** 2) / np.mean(exact[inner] ** 2))
    lost, total, _ = attenuation_sums(q, RATE, 5.0)
    assert np.sqrt(lost / total)[0] == pytest.approx(error, rel=0.1)
    assert error > 0.1  # the 4 Hz harmonic is cut: the check can fail


def test_validate_warns_when_its_low_pass_cuts_the_motion(hubo, tmp_path, capsys):
    from hubo_arm.stages.validate import run_validate
    from identification.logs.measurement import simulate_log, write_columns
    from identification.trajectories.fourier import FourierTrajectory

    n = hubo.nv
    said = {}
    k = np.arange(1, 5)[:, None]
    for name, period in (("slow", 10.0), ("fast", 1.0)):  # harmonics up to 0.4 / 4 Hz
        omega = 2 * np.pi / period
        # every harmonic with the same acceleration amplitude (0.3 omega rad/s^2)
        motion = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper),
                                   0.3 / k * np.ones((4, n)), np.zeros((4, n)), omega)
        columns = simulate_log(hubo.model, motion, hubo.joint_names, rate=RATE,
                               periods=int(10 / period), torque_noise=0.01,
                               position_noise=1e-5, rng=np.random.default_rng(3))
        path = write_columns(tmp_path / f"{name}.csv", columns)
        capsys.readouterr()
        result = run_validate(hubo, "nominal", path)
        said[name] = (capsys.readouterr().err, result.states["motion_attenuation"])
    err, shares = said["fast"]
    assert max(shares.values()) > 0.02
    assert "low-pass of the states removes" in err and "--cutoff 10" in err
    assert err.count("\n") == 1
    err, shares = said["slow"]
    assert max(shares.values()) < 0.01 and "low-pass of the states" not in err


def test_validate_says_when_a_log_is_the_models_own_identification_log(hubo, tmp_path):
    """A log whose SHA-256 is among the params file's inputs: warned (an in-sample score),
    recorded in samples.identification_logs, and not warned with fit_data (the pipeline's
    fit report); another log is neither."""
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate
    from identification.logs.measurement import simulate_log, write_columns
    from tests.test_identify import fourier_trajectory

    logs = [write_columns(tmp_path / f"log{seed}.csv", simulate_log(
        hubo.model, fourier_trajectory(hubo, seed=seed), hubo.joint_names, rate=100.0,
        torque_noise=0.02, rng=np.random.default_rng(seed))) for seed in (1, 2)]
    params = tmp_path / "params.json"
    run_identify(hubo, logs[0], params, friction=False, armature=False, cutoff=5.0,
                 warn=lambda _m: None)
    for log, fit_data, expected in ((logs[0], False, 1), (logs[0], True, 0), (logs[1], False, 0)):
        warned: list[str] = []
        result = run_validate(hubo, params, log, warn=warned.append, fit_data=fit_data)
        said = [w for w in warned if "was identified on" in w]
        assert len(said) == expected and all(str(log) in w for w in said)
        recorded = result.samples.get("identification_logs", [])
        assert [r["file"] for r in recorded] == ([str(log)] if log == logs[0] else [])


def test_encoder_noise_is_not_counted_as_motion_the_filter_cuts(hubo, tmp_path, capsys):
    """A slow motion (harmonics below 0.5 Hz) with 1 mrad of encoder noise at 1 kHz: the
    twice-differenced noise rises as f^4 below the cut-off, but it is taken out (its floor
    measured above 0.3 x the rate) and what is left within its scatter: no warning at 5 or
    10 Hz, where the motion loses nothing."""
    from hubo_arm.stages.validate import run_validate
    from identification.logs.measurement import simulate_log, write_columns
    from tests.test_identify import fourier_trajectory

    columns = simulate_log(hubo.model, fourier_trajectory(hubo, seed=3), hubo.joint_names,
                           rate=1000.0, torque_noise=0.01, position_noise=1e-3,
                           rng=np.random.default_rng(3))
    path = write_columns(tmp_path / "noisy.csv", columns)
    for cutoff in (5.0, 10.0):
        capsys.readouterr()
        run_validate(hubo, "nominal", path, cutoff=cutoff)
        assert "low-pass of the states removes" not in capsys.readouterr().err, cutoff
