"""measure checks the torques of the simulated robot (hand, friction, rotor inertia) against
the URDF's effort limits, not only the nominal model's (review finding F)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.stages.measure import load_truth, run_measure
from identification.logs.data import read_data
from identification.trajectories.fourier import FourierTrajectory

PERIOD = 10.0  # s


def _trajectory(robot) -> FourierTrajectory:
    rng = np.random.default_rng(3)
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    return FourierTrajectory(q0, 0.08 * rng.standard_normal((5, robot.nv)),
                             0.08 * rng.standard_normal((5, robot.nv)), 2 * np.pi / PERIOD)


@pytest.fixture(scope="module")
def setup(hubo, tmp_path_factory):
    """The trajectory file, the nominal model's peak torques and the data's (noise-free)
    peak torques on the 1 kHz grid, per joint (N m)."""
    folder = tmp_path_factory.mktemp("efforts")
    trajectory = _trajectory(hubo)
    path = folder / "traj.json"
    path.write_text(json.dumps(trajectory.to_dict() | {"robot": "hubo_arm",
                                                       "joint_names": hubo.joint_names}))
    t = np.linspace(0.0, PERIOD, int(PERIOD * 1000) + 1)
    q, qd, qdd = trajectory.evaluate(t)
    data = hubo.model.createData()
    nominal = np.abs([pin.rnea(hubo.model, data, *row) for row in zip(q, qd, qdd, strict=True)]
                     ).max(axis=0)
    out = folder / "exact.csv"
    run_measure(hubo, path, out, rate=1000.0, torque_noise=0.0, position_noise=0.0)
    true = np.abs(read_data(out, hubo.joint_names).tau).max(axis=0)
    return path, nominal, true


def _weak(hubo, nominal, true):
    """The robot with one joint's effort limit between the nominal and the true peak."""
    j = int(np.argmax(true - nominal))
    assert true[j] - nominal[j] > 0.1  # friction and the hand need more than the URDF
    tau_max = np.maximum(hubo.tau_max, 2 * true)
    tau_max[j] = 0.5 * (nominal[j] + true[j])
    return replace(hubo, tau_max=tau_max), j


def test_true_torques_beyond_the_effort_limit_are_warned_and_recorded(hubo, setup, tmp_path,
                                                                     capsys):
    """Warned (not refused: the trajectory keeps the URDF model's limits, the simulation's
    additions are the settings'), once per joint, with the data's own peak and the limit,
    and recorded in the truth sidecar; the ideal robot (the URDF's model) is not."""
    path, nominal, true = setup
    weak, j = _weak(hubo, nominal, true)
    for allow in (False, True):
        out = tmp_path / f"m{allow}.csv"
        run_measure(weak, path, out, rate=100.0, allow_limit_violation=allow)
        lines = [line for line in capsys.readouterr().err.splitlines() if "effort" in line]
        assert len(lines) == 1 and f"joint {hubo.joint_names[j]}: effort" in lines[0]
        assert "simulated robot" in lines[0] and "--ideal" in lines[0]
        recorded = load_truth(out)["limit_violations"]
        assert [v["joint"] for v in recorded] == [hubo.joint_names[j]]
        assert recorded[0]["value"] == pytest.approx(true[j], rel=1e-3)  # the data's peak
        assert recorded[0]["limit"] == pytest.approx(weak.tau_max[j])
        assert 0.0 <= recorded[0]["time"] <= PERIOD
    run_measure(weak, path, tmp_path / "ideal.csv", rate=100.0, ideal=True)
    assert "effort" not in capsys.readouterr().err


def test_true_torques_within_the_limits_pass(hubo, setup, tmp_path, capsys):
    path, _nominal, true = setup
    roomy = replace(hubo, tau_max=np.maximum(hubo.tau_max, 1.01 * true))
    run_measure(roomy, path, tmp_path / "m.csv", rate=100.0)
    assert "effort" not in capsys.readouterr().err
