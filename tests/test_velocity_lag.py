"""Measured velocities that lag the positions (a drive's filtered velocity): the delay is
found from the log alone, warned about, and the automatic velocity source then takes the
positions, whose fit is the better one on the true states."""

from __future__ import annotations

import numpy as np
import pytest

from identification.logs.data import ExperimentData
from identification.logs.velocity_lag import velocity_lags

RATE = 500.0


def _segment(delay_samples: int, seconds: float = 30.0, rate: float = RATE) -> ExperimentData:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, seconds, 1.0 / rate)
    w = 2 * np.pi * np.array([0.3, 0.5])
    q = np.column_stack([np.sin(w[0] * t) + 0.3 * np.sin(3 * w[0] * t), 0.5 * np.sin(w[1] * t)])
    dq = np.column_stack([w[0] * np.cos(w[0] * t) + 0.9 * w[0] * np.cos(3 * w[0] * t),
                          0.5 * w[1] * np.cos(w[1] * t)])
    late = np.vstack([dq[:1].repeat(delay_samples, axis=0), dq[: len(t) - delay_samples]])
    return ExperimentData(t=t, q=q + 1e-5 * rng.standard_normal(q.shape),
                          tau=np.zeros_like(q), joint_names=["a", "b"],
                          dq=late + 0.002 * rng.standard_normal(q.shape))


@pytest.mark.parametrize(("samples", "rate"), [(1, 100.0), (3, 1000.0), (3, RATE), (5, RATE),
                                              (12, RATE)])
def test_a_delay_is_found_to_a_fraction_of_a_sample(samples, rate):
    """Also one sample late at 100 Hz (dq_ read a cycle after q_), and 3 ms at 1 kHz, whose
    error is below 1 % of the motion (yet biases a fit), on every joint."""
    lag = velocity_lags([_segment(samples, rate=rate)])
    assert np.all(np.abs(lag.delay - samples / rate) < 0.2 / rate)
    assert lag.significant.all()
    assert np.all(lag.share_aligned < 0.2 * lag.share_at_zero)


def test_no_delay_is_not_significant():
    lag = velocity_lags([_segment(0)])
    assert np.all(np.abs(lag.delay) < 0.5 / RATE) and not lag.significant.any()


def test_identify_warns_and_takes_the_positions_for_lagging_velocities(hubo, tmp_path, capsys):
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.validate import run_validate
    from identification.logs.measurement import JointFriction, simulate_log, write_columns
    from tests.test_identify import fourier_trajectory

    n = hubo.nv
    friction = JointFriction(np.full(n, 1.0), np.full(n, 0.5), np.zeros(n), coulomb_speed=0.01)
    columns = simulate_log(hubo.model, fourier_trajectory(hubo, seed=5), hubo.joint_names,
                           rate=RATE, periods=3, torque_noise=0.01, position_noise=1e-5,
                           velocity_noise=0.002, friction=friction,
                           rng=np.random.default_rng(5))
    delay = 5  # samples: 10 ms
    for j in hubo.joint_names:
        dq = columns[f"dq_{j}"]
        columns[f"dq_{j}"] = np.concatenate([dq[:1].repeat(delay), dq[:-delay]])
    log = write_columns(tmp_path / "late.csv", columns)
    exact = write_columns(tmp_path / "exact.csv", simulate_log(
        hubo.model, fourier_trajectory(hubo, seed=6), hubo.joint_names, rate=100.0,
        friction=friction))
    options = dict(armature=False, friction_model="viscous-coulomb-offset",
                   coulomb_speed=0.01, cutoff=10.0)
    capsys.readouterr()
    auto = run_identify(hubo, log, tmp_path / "auto.json", **options)
    lines = [x for x in capsys.readouterr().err.splitlines() if " lags the derivative" in x]
    assert len(lines) == n and "10 ms" in lines[0] and hubo.joint_names[0] in lines[0]
    choice = auto.import_summary["velocity_source"]
    assert set(choice["joints"].values()) == {"positions"}
    assert choice["lagging_measured_velocities"] == {str(log): hubo.joint_names}
    run_identify(hubo, log, tmp_path / "measured.json", velocity_source="measured", **options)
    scores = [m.overall.normalised_rms for m in run_validate(
        hubo, [tmp_path / "auto.json", tmp_path / "measured.json"], exact).models]
    assert scores[0] < 0.5 * scores[1]  # the lag biased the measured-velocity fit
