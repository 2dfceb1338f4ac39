"""The check that torque columns explain gravity: a flipped sign is named on long and on
short logs, and correct torques of a short, nearly still log are not flagged (there the
gravity load hardly changes, so its changes say nothing; the load itself does)."""

from __future__ import annotations

import numpy as np

from hubo_arm.input_checks import warn_gravity
from identification.logs.data import ExperimentData
from identification.logs.measurement import simulate_log
from tests.test_identify import fourier_trajectory


def _segment(hubo, rows: int, flip: int | None) -> ExperimentData:
    columns = simulate_log(hubo.model, fourier_trajectory(hubo, seed=7), hubo.joint_names,
                           rate=200.0, torque_noise=0.02, rng=np.random.default_rng(7))
    take = slice(400, 400 + rows)
    tau = np.column_stack([columns[f"tau_{j}"][take] for j in hubo.joint_names])
    if flip is not None:
        tau[:, flip] *= -1
    q = np.column_stack([columns[f"q_{j}"][take] for j in hubo.joint_names])
    return ExperimentData(t=columns["t"][take], q=q, tau=tau, joint_names=hubo.joint_names,
                          source="log.csv")


def test_a_flipped_sign_is_named_on_long_and_short_logs(hubo):
    shoulder = 0  # LSP carries the arm
    for rows in (30, 1500):
        said = warn_gravity(hubo, [_segment(hubo, rows, shoulder)], warn=lambda _m: None)
        assert any(f"tau_{hubo.joint_names[shoulder]} runs against gravity" in w
                   for w in said), rows


def test_correct_torques_of_a_short_log_are_not_flagged(hubo):
    for rows in (30, 1500):
        assert warn_gravity(hubo, [_segment(hubo, rows, None)], warn=lambda _m: None) == [], rows


def test_a_nearly_still_log_is_judged_on_the_load_not_its_changes(hubo):
    """0.15 s in which the shoulder's gravity load changes by a few tenths of a percent and its
    torque twice as much the other way (the arm decelerating): the changes run against each
    other, the load and the torque agree. No warning; with the torque's sign flipped, one."""
    import pinocchio as pin

    rows = 30
    t = np.arange(rows) / 200.0
    q = np.tile(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), (rows, 1))
    q[:, 0] += 0.05 + 0.01 * t / t[-1]
    data = hubo.model.createData()
    gravity = np.array([pin.computeGeneralizedGravity(hubo.model, data, row) for row in q])
    assert abs(gravity[:, 0]).min() > 1.0  # the shoulder holds the arm
    tau = gravity.copy()
    tau[:, 0] -= 3.0 * (gravity[:, 0] - gravity[0, 0])  # changes against the load's changes
    g = gravity[:, 0] - gravity[:, 0].mean()
    m = tau[:, 0] - tau[:, 0].mean()
    assert g @ m < -0.5 * np.linalg.norm(g) * np.linalg.norm(m)  # the changes disagree
    still = ExperimentData(t=t, q=q, tau=tau, joint_names=hubo.joint_names, source="still.csv")
    assert warn_gravity(hubo, [still], warn=lambda _m: None) == []
    flipped = ExperimentData(t=t, q=q, tau=-tau, joint_names=hubo.joint_names,
                             source="still.csv")
    said = warn_gravity(hubo, [flipped], warn=lambda _m: None)
    assert any(f"tau_{hubo.joint_names[0]} runs against gravity" in w for w in said)
