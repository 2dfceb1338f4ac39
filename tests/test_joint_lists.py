"""Positional per-joint lists (``--drive-gains G1,...,Gn``, ``--friction-offset F1,...,Fn``)
pair their k-th value with the k-th joint of ``--joints`` as typed, whatever the URDF's
order; the values are then used and recorded per joint name."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.robot import load_robot
from hubo_arm.stages.log_reading import (
    LogSettings,
    data_specs,
    import_for_identify,
    in_robot_order,
    typed_joints,
)
from identification.errors import InputError
from identification.logs.log_import import parse_drive_gains
from identification.logs.measurement import simulate_measurement
from tests.conftest import run_cli
from tests.test_measure import small_trajectory

# N m per A of each drive, by joint name (HUBO's joints, all different)
GAINS = {"LSP": 11.0, "LSR": 12.0, "LSY": 13.0, "LEP": 14.0, "LWY": 15.0, "LWP": 16.0}


@pytest.fixture(scope="module")
def reversed_hubo(hubo):
    """HUBO with every joint kept, --joints typed in reverse order."""
    return load_robot("hubo_arm", joints=list(reversed(hubo.joint_names)))


def current_log(robot, path):
    """A noise-free log of currents current_j = tau_j / gain_j (A) and the torques (N m)."""
    data = simulate_measurement(robot.model, small_trajectory(robot), robot.joint_names,
                                rate=50.0)
    columns = {"t": data.t}
    for j, name in enumerate(robot.joint_names):
        columns[f"q_{name}"] = data.q[:, j]
    for j, name in enumerate(robot.joint_names):
        columns[f"current_{name}"] = data.tau[:, j] / GAINS[name]
    table = np.column_stack(list(columns.values()))
    np.savetxt(path, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    return data.tau


def test_typed_order_is_kept_and_lists_follow_it(hubo, reversed_hubo):
    assert reversed_hubo.joint_names == hubo.joint_names  # the model keeps the URDF's order
    assert typed_joints(reversed_hubo) == list(reversed(hubo.joint_names))
    assert typed_joints(hubo) == hubo.joint_names
    typed = ",".join(str(GAINS[j]) for j in typed_joints(reversed_hubo))
    gains = parse_drive_gains(typed, hubo.joint_names, typed_joints(reversed_hubo))
    np.testing.assert_array_equal(gains, [GAINS[j] for j in hubo.joint_names])
    assert in_robot_order(typed, reversed_hubo) == ",".join(
        str(GAINS[j]) for j in hubo.joint_names)
    # a dict, one value or a list of another length are left as given (the stage explains)
    for value in ({"LSP": 1.0}, "0.3", "1,2", None):
        assert in_robot_order(value, reversed_hubo) == value
    with pytest.raises(InputError, match="5 gains for 6 joints .LWP, LWY"):
        parse_drive_gains("1,2,3,4,5", hubo.joint_names, typed_joints(reversed_hubo))


def test_identify_reads_drive_gains_in_the_order_of_joints_typed(reversed_hubo, tmp_path):
    path = tmp_path / "currents.csv"
    tau = current_log(reversed_hubo, path)
    typed = ",".join(f"{GAINS[j]:g}" for j in typed_joints(reversed_hubo))
    logs = import_for_identify(reversed_hubo, data_specs(str(path)),
                               LogSettings(drive_gains=typed))
    np.testing.assert_allclose(logs.segments[0].tau, tau, rtol=1e-12, atol=1e-12)


def test_measure_friction_offset_and_gains_follow_joints_typed(hubo, tmp_path):
    traj = tmp_path / "traj.json"
    traj.write_text(json.dumps(small_trajectory(hubo).to_dict()
                               | {"robot": "hubo_arm", "joint_names": hubo.joint_names}))
    typed = list(reversed(hubo.joint_names))
    offsets = {name: 0.1 * (k + 1) for k, name in enumerate(hubo.joint_names)}
    out = tmp_path / "m.csv"
    result = run_cli("measure", "--trajectory", str(traj), "--joints", ",".join(typed),
                     "--rate", "20", "--friction-offset",
                     ",".join(f"{offsets[j]:g}" for j in typed), "--drive-gains",
                     ",".join(f"{GAINS[j]:g}" for j in typed), "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    truth = json.loads((tmp_path / "m.csv.truth.json").read_text())
    names = truth["joint_names"]
    assert dict(zip(names, truth["friction"]["f0"], strict=True)) == pytest.approx(offsets)
    assert dict(zip(names, truth["drive_gains"], strict=True)) == pytest.approx(GAINS)
