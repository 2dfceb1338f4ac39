"""A column map's {index} with --joints (the URDF's order of all its joints), joints locked by
--joints that the log holds (moving: refused; at rest: locked where the log holds them),
and the hint for a log of a --joints run read without it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.robot import load_robot
from hubo_arm.stages.log_reading import LOCK_TOLERANCE, LogSettings, import_for_identify
from identification.errors import DataError
from identification.logs.column_map import parse_column_map
from identification.logs.log_import import import_log, parse_data_spec
from identification.logs.measurement import simulate_log, write_columns
from identification.trajectories.fourier import FourierTrajectory
from tests.helpers import kuka_flat_columns

ROOT = Path(__file__).resolve().parents[1]
KUKA = next((folder / "shared" / "data" / "kuka_lwr4" for folder in ROOT.parents
             if (folder / "shared" / "data" / "kuka_lwr4").is_dir()), ROOT / "missing")
ARRAY_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
             "tau_{joint}=torques[{index}]")
KUKA_MAP = ARRAY_MAP + ",ddq_{joint}=accelerations[{index}]"


def _log(robot, seed: int = 3, amplitude: float = 0.2) -> dict[str, np.ndarray]:
    """A 100 Hz, 3 s log of ``robot`` on a Fourier trajectory about mid-range."""
    rng = np.random.default_rng(seed)
    n = robot.nv
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    a = amplitude * rng.standard_normal((2, n))
    b = amplitude * rng.standard_normal((2, n))
    trajectory = FourierTrajectory(q0, a, b, 2 * np.pi / 3.0)
    return simulate_log(robot.model, trajectory, robot.joint_names, rate=100.0,
                        velocity_noise=0.0)


def _arrays(columns: dict[str, np.ndarray], joints: list[str]) -> dict[str, np.ndarray]:
    """The log as N x n arrays, one per quantity, in ``joints`` order."""
    return {"times": columns["t"],
            "positions": np.column_stack([columns[f"q_{j}"] for j in joints]),
            "velocities": np.column_stack([columns[f"dq_{j}"] for j in joints]),
            "torques": np.column_stack([columns[f"tau_{j}"] for j in joints])}


def test_index_counts_the_urdf_order_of_a_two_d_log(tmp_path, hubo):
    """Kept joints LSY, LEP (URDF joints 2, 3) read array columns 2 and 3, not 0 and 1."""
    columns = _log(hubo)
    np.savez(tmp_path / "arrays.npz", **_arrays(columns, hubo.joint_names))
    kept = ["LSY", "LEP"]
    (segment,), _ = import_log(tmp_path / "arrays.npz", kept, column_map=parse_column_map(
        ARRAY_MAP), order=hubo.joint_names)
    for k, joint in enumerate(kept):
        assert np.array_equal(segment.q[:, k], columns[f"q_{joint}"])
        assert np.array_equal(segment.tau[:, k], columns[f"tau_{joint}"])
    # without the order (no --joints) {index} counts the joints given, as before
    (first, *_), _ = import_log(tmp_path / "arrays.npz", kept,
                                column_map=parse_column_map(ARRAY_MAP))
    assert np.array_equal(first.q[:, 0], columns["q_LSP"])


def test_robot_column_order():
    """{index} counts every URDF joint with --joints, the kept ones without."""
    full = load_robot("hubo_arm")
    assert full.urdf_joints is None and full.column_order == full.joint_names
    wrist = load_robot("hubo_arm", joints=["LWY", "LWP"])
    assert wrist.column_order == full.joint_names
    assert wrist.locked_at == dict.fromkeys(full.joint_names[:4], 0.0)


@pytest.mark.skipif(not KUKA.is_dir(), reason="KUKA LWR4+ logs not present")
def test_kuka_wrist_reads_columns_four_to_six(tmp_path):
    """The KUKA NPZ with joints 4-6 kept reads array columns 4-6: the same numbers as the
    plain 1-D columns of those joints."""
    every = [f"lwr_{k}_joint" for k in range(7)]
    wrist = every[4:]
    path = KUKA / "measurements_2.npz"
    np.savez(tmp_path / "wrist.npz", **kuka_flat_columns(path, wrist))
    mapped, summary = import_log(path, wrist, column_map=parse_column_map(KUKA_MAP),
                                 order=every)
    plain, _ = import_log(tmp_path / "wrist.npz", wrist)
    assert len(mapped) == len(plain)
    for a, b in zip(mapped, plain, strict=True):
        for name in ("t", "q", "dq", "ddq", "tau"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
    # the proximal joints move in this log: their spans are recorded, far above the tolerance
    held = summary["locked_joint_positions"]
    assert set(held) == set(every[:4])
    assert all(v["max"] - v["min"] > 100 * LOCK_TOLERANCE for v in held.values())


def test_moving_locked_joints_are_refused(tmp_path, hubo):
    """The wrist moves in the log; the robot keeps the first four joints: refused in one
    line naming both wrist joints, from an NPZ's arrays and from a CSV's q_ columns alike."""
    columns = _log(hubo)
    np.savez(tmp_path / "arrays.npz", **_arrays(columns, hubo.joint_names))
    write_columns(tmp_path / "log.csv", columns)
    for path, mapping in ((tmp_path / "arrays.npz", ARRAY_MAP), (tmp_path / "log.csv", None)):
        robot = load_robot("hubo_arm", joints=hubo.joint_names[:4])
        with pytest.raises(DataError) as caught:
            import_for_identify(robot, [parse_data_spec(path)], LogSettings(columns=mapping))
        text = str(caught.value)
        assert "LWY by" in text and "LWP by" in text and "\n" not in text
        assert "leave out --joints" in text and "where they rest" in text
        spans = [np.ptp(columns[f"q_{j}"]) for j in ("LWY", "LWP")]
        assert f"{spans[0]:.3g}" in text and f"{spans[1]:.3g}" in text
    # a CSV with a column of a joint the URDF does not have is still refused
    write_columns(tmp_path / "other.csv", {**columns, "q_elbow_2": columns["q_LEP"]})
    with pytest.raises(DataError, match="'elbow_2'.*not a joint of the robot"):
        import_for_identify(load_robot("hubo_arm", joints=hubo.joint_names[:4]),
                            [parse_data_spec(tmp_path / "other.csv")], LogSettings())


def _resting_wrist_log(tmp_path: Path, pose: dict[str, float]) -> tuple[Path, dict]:
    """A log of the first four joints moving, the wrist held at ``pose`` (rad), with the
    wrist's q_ columns (and torques simulated with the wrist there)."""
    arm = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"], lock_pose=pose)
    columns = _log(arm)
    n = columns["t"].shape[0]
    noise = np.random.default_rng(9).uniform(-1e-4, 1e-4, (n, 2))
    for k, joint in enumerate(pose):
        columns[f"q_{joint}"] = pose[joint] + noise[:, k]
    return write_columns(tmp_path / "rest.csv", columns), columns


def test_lock_pose_is_an_independent_full_model_pose():
    """A joint locked at ``lock_pose`` gives the torques of the full model at that pose."""
    pose = {"LWY": 0.4, "LWP": -0.3}
    arm = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"], lock_pose=pose)
    full = load_robot("hubo_arm")
    assert arm.locked_at == pose
    q = np.array([0.1, -0.2, 0.3, 0.5])
    q_full = np.concatenate([q, [pose["LWY"], pose["LWP"]]])
    tau = pin.rnea(arm.model, arm.model.createData(), q, np.zeros(4), np.zeros(4))
    tau_full = pin.rnea(full.model, full.model.createData(), q_full, np.zeros(6), np.zeros(6))
    assert np.allclose(tau, tau_full[:4], atol=1e-10)


def test_resting_locked_joints_lock_at_the_logged_pose(tmp_path):
    """The wrist rests at (0.4, -0.3) rad in the log: the robot is locked there (its gravity
    then explains the logged torques; at neutral it would not), and the lock pose is in
    the import summary that params.json records."""
    pose = {"LWY": 0.4, "LWP": -0.3}
    path, columns = _resting_wrist_log(tmp_path, pose)
    robot = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"])
    neutral = robot.model
    logs = import_for_identify(robot, [parse_data_spec(path)], LogSettings())
    record = logs.summary["locked_joints"]
    for joint, value in pose.items():
        assert abs(robot.locked_at[joint] - value) < 1e-4
        assert record[joint]["from"] == "the log (median)"
        assert abs(record[joint]["position"] - value) < 1e-4
    json.dumps(record)
    joints = robot.joint_names
    q = np.column_stack([columns[f"q_{j}"] for j in joints])
    dq = np.column_stack([columns[f"dq_{j}"] for j in joints])
    tau = np.column_stack([columns[f"tau_{j}"] for j in joints])
    k = q.shape[0] // 2  # mid-log: a finite-difference acceleration away from the ends
    ddq = (dq[k + 1] - dq[k - 1]) / (columns["t"][k + 1] - columns["t"][k - 1])
    err_new = np.abs(pin.rnea(robot.model, robot.model.createData(), q[k], dq[k], ddq) - tau[k])
    err_old = np.abs(pin.rnea(neutral, neutral.createData(), q[k], dq[k], ddq) - tau[k])
    assert err_new.max() < 0.1 * err_old.max()


def test_resting_locked_joints_at_the_lock_pose_stay(tmp_path):
    """A wrist resting within the tolerance of neutral leaves the robot as loaded."""
    path, _ = _resting_wrist_log(tmp_path, {"LWY": 0.0, "LWP": 0.0})
    robot = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"])
    model = robot.model
    logs = import_for_identify(robot, [parse_data_spec(path)], LogSettings())
    assert robot.model is model
    assert logs.summary["locked_joints"]["LWY"]["position"] == 0.0


def test_missing_joint_hints_at_a_joints_run(tmp_path, hubo):
    """A log with q_ columns for four of the six joints: the error says it may come from a
    --joints run and names the joints it has."""
    arm = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"])
    write_columns(tmp_path / "four.csv", _log(arm))
    with pytest.raises(DataError) as caught:
        import_log(tmp_path / "four.csv", hubo.joint_names)
    text = str(caught.value)
    assert "missing column q_LWY" in text and "--joints LSP,LSR,LSY,LEP" in text
    assert "--joints run" in text


def test_arrays_of_the_kept_joints_only_get_a_hint(tmp_path, hubo):
    """Arrays holding only the kept joints (another tool's --joints run): the missing column
    error says {index} counts the URDF's joints and how to shift it."""
    arm = load_robot("hubo_arm", joints=["LWY", "LWP"])
    np.savez(tmp_path / "wrist.npz", **_arrays(_log(arm), arm.joint_names))
    with pytest.raises(DataError) as caught:
        import_log(tmp_path / "wrist.npz", arm.joint_names,
                   column_map=parse_column_map(ARRAY_MAP), order=arm.column_order)
    text = str(caught.value)
    assert "has 2 columns" in text and "[{index}-4]" in text
    shifted = ARRAY_MAP.replace("{index}]", "{index}-4]")
    (segment,), _ = import_log(tmp_path / "wrist.npz", arm.joint_names,
                               column_map=parse_column_map(shifted), order=arm.column_order)
    assert segment.q.shape[1] == 2


def test_params_json_records_the_lock_pose(tmp_path):
    """identify on a log whose wrist rests at (0.4, -0.3) rad writes the lock pose into
    params.json (import.locked_joints)."""
    from hubo_arm.stages.identify import run_identify

    pose = {"LWY": 0.4, "LWP": -0.3}
    path, _ = _resting_wrist_log(tmp_path, pose)
    robot = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"])
    run_identify(robot, str(path), tmp_path / "params.json", method="ols", max_cond=1e12,
                 warn=lambda _message: None)
    record = json.loads((tmp_path / "params.json").read_text())["import"]["locked_joints"]
    assert {j: round(v["position"], 3) for j, v in record.items()} == pose
    # the later stages load the robot from params.json: locked where identify locked it
    from hubo_arm.params_file import read_params

    again = read_params(tmp_path / "params.json").load_robot(None)
    assert {j: round(v, 3) for j, v in again.locked_at.items()} == pose
    from hubo_arm.stages.params_robot import params_robot  # export, validate, payload

    used = params_robot(read_params(tmp_path / "params.json"), None, print, "export")
    assert {j: round(v, 3) for j, v in used.locked_at.items()} == pose
    q = np.array([0.1, -0.2, 0.3, 0.5])
    zero = np.zeros(4)
    assert np.allclose(pin.rnea(again.model, again.model.createData(), q, zero, zero),
                       pin.rnea(robot.model, robot.model.createData(), q, zero, zero),
                       atol=1e-12)


def test_locked_joints_at_two_poses_across_files_are_refused(tmp_path):
    """Two logs holding the wrist at different poses: no one lock pose fits both; refused
    naming both files."""
    first, _ = _resting_wrist_log(tmp_path, {"LWY": 0.0, "LWP": 0.0})
    second = first.with_name("second.csv")
    first.rename(second)
    other, _ = _resting_wrist_log(tmp_path, {"LWY": 0.2, "LWP": 0.0})
    robot = load_robot("hubo_arm", joints=["LSP", "LSR", "LSY", "LEP"])
    with pytest.raises(DataError) as caught:
        import_for_identify(robot, [parse_data_spec(second), parse_data_spec(other)],
                            LogSettings())
    text = str(caught.value)
    assert str(second) in text and str(other) in text and "LWY by 0.2" in text
    assert "LWP" not in text.split("(")[1].split(")")[0]
