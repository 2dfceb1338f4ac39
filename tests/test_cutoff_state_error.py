"""A cut-off's state error (``identification.signal.state_error``) and the rule that leaves a
noise-dominated cut-off out of identify's choice (review X2): the noise share and the lost
motion against oracles built from the signal and the noise apart, the rule on its own, and
a simulated fast log with encoder noise whose widest band's states bias the fit (the
parameters judged on a held-out run of exact states)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from identification.signal.attenuation import ATTENUATION_WARNING, filter_gain
from identification.signal.filters import lowpass
from identification.signal.state_error import StateError, noise_dominated, state_errors

RATE = 500.0  # Hz
CUTOFFS = [5.0, 10.0, 20.0]


class _Segment:
    def __init__(self, t, q, dq=None):
        self.t, self.q, self.dq = t, q, dq


def _lines(rng, n_joints: int):
    """Per joint harmonics of 0.8 Hz up to 4 Hz: (frequencies Hz, amplitudes rad)."""
    f = 0.8 * np.arange(1, 6)
    amplitude = 0.01 * rng.uniform(0.5, 1.5, (n_joints, f.size)) / np.arange(1, 6)
    return f, amplitude


def _motion(t, f, amplitude, phase):
    return sum(amplitude[:, k] * np.sin(2 * np.pi * f[k] * t[:, None] + phase[:, k])
               for k in range(f.size))


@pytest.fixture(scope="module")
def fast_log():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 20.0, 1.0 / RATE)
    f, amplitude = _lines(rng, 3)
    phase = rng.uniform(0, 2 * np.pi, amplitude.shape)
    clean = _motion(t, f, amplitude, phase)
    noise = 1e-3 * rng.standard_normal(clean.shape)
    return t, clean, noise, f, amplitude


def test_noise_share_is_the_filtered_noise_over_the_filtered_estimate(fast_log):
    """Oracle: the noise filtered and differentiated twice on its own, against the exact
    accelerations of the lines through the filter's gain (pooled over joints)."""
    t, clean, noise, f, amplitude = fast_log
    errors = state_errors([_Segment(t, clean + noise)], CUTOFFS)
    for e in errors:
        n = np.diff(lowpass(noise, RATE, e.cutoff), n=2, axis=0) * RATE**2
        noise_power = float(n[1000:-1000].var(axis=0).sum())
        gain = filter_gain(f, RATE, e.cutoff)
        signal_power = float((0.5 * (gain * amplitude * (2 * np.pi * f) ** 2) ** 2).sum())
        expected = noise_power / (noise_power + signal_power)
        assert e.noise_acceleration == pytest.approx(expected, rel=0.2), (e, expected)
    shares = [e.noise_acceleration for e in errors]
    assert shares[0] < shares[1] < shares[2]  # the noise grows with the band, f^5
    assert shares[2] > 10 * ATTENUATION_WARNING / 2  # and here it matters at 20 Hz


def test_loss_is_the_motion_the_filter_removes(fast_log):
    """Oracle: the lines' exact accelerations and the zero-phase filter's gain at them."""
    t, clean, noise, f, amplitude = fast_log
    errors = state_errors([_Segment(t, clean + noise)], CUTOFFS)
    power = (amplitude * (2 * np.pi * f) ** 2) ** 2
    for e in errors:
        gain = filter_gain(f, RATE, e.cutoff)
        expected = np.sqrt(((1 - gain) ** 2 * power).sum() / power.sum())
        assert e.loss == pytest.approx(expected, rel=0.1, abs=1e-4), (e, expected)
    assert errors[0].loss > ATTENUATION_WARNING  # 5 Hz cuts the 4 Hz line


def test_noise_free_states_have_no_noise_share(fast_log):
    t, clean, _, _, _ = fast_log
    errors = state_errors([_Segment(t, clean)], CUTOFFS)
    # what is left is the motion near the cut-off that the noise estimate takes for noise
    assert max(e.noise for e in errors) < ATTENUATION_WARNING / 20
    assert errors[2].noise < 1e-6
    assert noise_dominated(errors) == []


def test_noise_dominated_rule():
    def e(cutoff, loss, noise):
        return StateError(cutoff, loss, noise, 0.0)

    # the noise of 20 Hz biases more than 10 Hz loses: left out; 10 Hz's noise is immaterial
    assert noise_dominated([e(5, 0.09, 1e-4), e(10, 4e-4, 0.005), e(20, 0.0, 0.15)]) == [20]
    # the lowest candidate is never left out, however noisy
    assert noise_dominated([e(5, 0.0, 0.5), e(10, 0.0, 0.9)]) == [10]
    assert 5 not in noise_dominated([e(5, 0.0, 0.5)])
    # a lower cut-off that cuts more of the motion than the noise biases: kept
    assert noise_dominated([e(5, 0.3, 0.0), e(10, 0.2, 0.05), e(20, 0.0, 0.1)]) == []
    # material only above ATTENUATION_WARNING
    assert noise_dominated([e(5, 0.0, 0.0), e(10, 0.0, 0.9 * ATTENUATION_WARNING)]) == []


def test_measured_velocities_less_noisy_than_the_positions_count(fast_log):
    """With a measured velocity far less noisy than the differentiated positions, the noise
    share is that velocity's (the source ``auto`` would take)."""
    t, clean, noise, f, amplitude = fast_log
    phase_free = np.gradient(clean, 1.0 / RATE, axis=0)
    quiet = phase_free + 1e-5 * np.random.default_rng(1).standard_normal(clean.shape)
    with_dq = state_errors([_Segment(t, clean + noise, quiet)], CUTOFFS)
    without = state_errors([_Segment(t, clean + noise)], CUTOFFS)
    assert with_dq[2].noise_acceleration < 0.1 * without[2].noise_acceleration


# ------------------------------------------------------------------ identify on a known truth


def test_a_noise_dominated_cutoff_is_left_out_and_the_parameters_say_so(tmp_path):
    """A fast motion (harmonics to 4 Hz) of small amplitude with 1.5 mrad encoder noise at
    500 Hz: each cut-off on its own states, the 20 Hz states' noise (errors in the
    regressor) wins the torque prediction; the state error leaves 20 Hz out, and the
    choice predicts a held-out run of another trajectory with exact states (the parameters
    themselves) within 2 % of the best candidate, while the own-states winner does not."""
    from hubo_arm.robot import load_robot
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate
    from tests.test_settings_selection import _friction, _log

    robot = load_robot("hubo_arm")
    kwargs = dict(rate=RATE, period=1.25, harmonics=5, friction=_friction(robot, 0.01),
                  fraction=0.05)
    fit = _log(robot, tmp_path / "fit.csv", periods=8, seed=21, derivatives=False,
               torque_noise=0.02, position_noise=1.5e-3, **kwargs)
    exact = _log(robot, tmp_path / "exact.csv", periods=1, seed=22, derivatives=True,
                 torque_noise=0.0, position_noise=0.0, **kwargs)
    chosen = run_identify(robot, fit, tmp_path / "default.json", armature=False)
    record = chosen.settings_selection
    cutoff = record.choice("cutoff")
    grid = json.loads((tmp_path / "default.json").read_text())["settings_selection"]["grid"]
    own = {c: min(g["own_states_score"] for g in grid
                  if g["cutoff"] == c and g["own_states_score"] is not None)
           for c in cutoff.candidates}
    noisy = {g["cutoff"] for g in grid if g.get("noise_dominated")}
    own_best = min(own, key=own.get)
    assert own_best in noisy and chosen.cutoff not in noisy
    # validate's default 5 Hz low-pass cuts this motion: the friction settings are scored
    # on the lowest candidate's states that keep it and are not noise-dominated
    loss = {g["cutoff"]: g["states_loss"] for g in grid}
    assert loss[5.0] > ATTENUATION_WARNING > 4 * loss[10.0]
    assert {g.get("score_states_cutoff") for g in grid} == {10.0}
    paths = []
    for c in cutoff.candidates:
        paths.append(tmp_path / f"c{c:g}.json")
        run_identify(robot, fit, paths[-1], armature=False, cutoff=c,
                     coulomb_speed=chosen.coulomb_speed, friction_model=chosen.friction_model)
    scores = [m.overall.normalised_rms for m in run_validate(robot, paths, exact).models]
    mine = scores[cutoff.candidates.index(chosen.cutoff)]
    assert mine <= 1.02 * min(scores), scores
    assert scores[cutoff.candidates.index(own_best)] > 1.2 * mine, scores
