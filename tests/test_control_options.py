"""control: --no-gain-cap uses the preset K_D as given (finding M), a diverging run ends in
one error without numpy warnings (N), a point-to-point file is tracked (P)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from control.gain_rule import largest_loop_gain, mass_matrices
from hubo_arm.stages.control import ControlSettings, choose_gains, run_control
from identification.trajectories.point_to_point import PointToPointTrajectory


def _poses(robot) -> np.ndarray:
    mid = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    return mid + 0.1 * np.random.default_rng(0).standard_normal((5, robot.nv))


def test_no_gain_cap_uses_the_preset_kd_as_given_with_a_warning(hubo, capsys):
    preset = np.asarray(hubo.profile.control_gains(hubo.joint_names).kd, float) * np.ones(6)
    dt = 1.0 / 50.0
    poses = _poses(hubo)
    # the preset is unstable at 50 Hz on HUBO's inertia (crba): the cap lowers it...
    assert largest_loop_gain(mass_matrices(hubo.model, poses), preset, dt) > 2.0
    capped = choose_gains(hubo, None, poses, dt, ControlSettings(init="cad", gains="preset"),
                          lambda _m: None)
    assert np.all(capped.kd <= preset) and capped.capped and capped.loop_gain < 2.0
    assert capsys.readouterr().err == ""
    # ...and --no-gain-cap keeps it, as asked, and says the loop is unstable
    given = choose_gains(hubo, None, poses, dt,
                         ControlSettings(init="cad", gains="preset", cap_gains=False),
                         lambda _m: None)
    np.testing.assert_array_equal(given.kd, preset)
    assert given.loop_gain == pytest.approx(
        largest_loop_gain(mass_matrices(hubo.model, poses), preset, dt))
    err = capsys.readouterr().err
    assert "--no-gain-cap: the preset K_D is used as given" in err and "unstable" in err


def test_uncapped_preset_run_diverges_with_one_error_and_no_numpy_warning(hubo, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ValueError, match=r"simulation diverged at t = [0-9.]+ s"):
            run_control(hubo, init="cad", duration=0.5, gains="preset", cap_gains=False,
                        rate=50.0, out_dir=tmp_path / "run", plots=False)


def test_a_run_that_overflows_raises_no_runtime_warning(hubo, tmp_path):
    # a huge adaptation gain: the estimate overflows (inf, then nan) within a few steps,
    # before the state check runs; the check, not numpy, reports it
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(ValueError, match=r"simulation diverged at t = [0-9.]+ s"):
            run_control(hubo, init="cad", duration=1.0, gamma=1e3, out_dir=tmp_path / "run",
                        plots=False)


def test_a_point_to_point_file_is_tracked(hubo, tmp_path):
    start = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    motion = PointToPointTrajectory(np.array([start, start + 0.1, start]),
                                    np.array([0.3, 0.3]), 0.05)
    path = tmp_path / "p2p.json"
    path.write_text(json.dumps(motion.to_dict() | {"robot": "hubo_arm",
                                                   "joint_names": hubo.joint_names}))
    out = tmp_path / "run"
    summary = run_control(hubo, init="cad", duration=1.0, trajectory_path=path, out_dir=out,
                          plots=False)
    assert summary.settings.trajectory["trajectory_kind"] == "point-to-point"
    data = np.load(out / "control.npz")
    expected = motion.evaluate(data["t"])[0]  # after its period: at rest at the start pose
    np.testing.assert_allclose(data["q_d"], expected, atol=1e-12)
    assert np.ptp(data["q_d"], axis=0).min() > 0.09  # the moves are in the run
    assert np.max(np.abs(data["q"] - data["q_d"])) < 0.05  # and tracked
