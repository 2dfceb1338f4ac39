"""Stage ``measure``: the simulated experiment, data files (CSV / NPZ), derivative estimation."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.stages.measure import load_truth, run_measure, truth_path
from identification.logs.data import ExperimentData, prepare, read_data, write_data
from identification.logs.measurement import (
    JointFriction,
    harmonic_drive_friction,
    simulate_measurement,
)
from identification.trajectories.fourier import FourierTrajectory
from tests.conftest import run_cli

JOINTS = ["LSP", "LSR", "LSY", "LEP", "LWY", "LWP"]


def small_trajectory(robot, seed: int = 0, period: float = 10.0) -> FourierTrajectory:
    """A 5-harmonic eq. 18 trajectory of about +-0.3 rad around the middle of the limits."""
    rng = np.random.default_rng(seed)
    a = 0.08 * rng.standard_normal((5, robot.nv))
    b = 0.08 * rng.standard_normal((5, robot.nv))
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    return FourierTrajectory(q0, a, b, 2 * np.pi / period)


@pytest.fixture(scope="module")
def trajectory_file(hubo, tmp_path_factory):
    path = tmp_path_factory.mktemp("measure") / "traj.json"
    content = small_trajectory(hubo).to_dict() | {"robot": "hubo_arm",
                                                  "joint_names": hubo.joint_names}
    path.write_text(json.dumps(content))
    return path


# ---------------------------------------------------------------- simulation


def test_noise_free_torques_are_rnea_and_friction(hubo):
    trajectory = small_trajectory(hubo, seed=1)
    friction = harmonic_drive_friction([145, 100, 100, 100, 100, 100])
    data = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=20.0,
                                friction=friction, with_derivatives=True)
    t = np.arange(200) / 20.0
    np.testing.assert_array_equal(data.t, t)
    q, dq, ddq = trajectory.evaluate(t)
    np.testing.assert_array_equal(data.q, q)
    np.testing.assert_array_equal(data.dq, dq)
    model = hubo.model.copy()
    model.armature[:] = friction.armature  # Pinocchio's own rotor-inertia term
    pdata = model.createData()
    rnea = np.array([pin.rnea(model, pdata, q[k], dq[k], ddq[k]) for k in range(len(t))])
    expected = rnea + friction.viscous * dq + friction.coulomb * np.sign(dq)
    np.testing.assert_allclose(data.tau, expected, atol=1e-11)


def test_harmonic_drive_values():
    f = harmonic_drive_friction([145.0, 100.0])
    np.testing.assert_allclose(f.armature, [145**2 * 5e-6, 100**2 * 5e-6])
    np.testing.assert_allclose(f.viscous, [1.45, 1.0])
    np.testing.assert_allclose(f.coulomb, [1.16, 0.8])
    assert not np.any(harmonic_drive_friction([100.0], armature=False).armature)
    with pytest.raises(ValueError, match="gear ratios"):
        harmonic_drive_friction([0.0])


def test_noise_is_gaussian_with_the_given_std_and_seeded(hubo):
    trajectory = small_trajectory(hubo, seed=2)
    clean = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0)
    noisy = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                                 torque_noise=0.1, position_noise=1e-3,
                                 rng=np.random.default_rng(5))
    again = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                                 torque_noise=0.1, position_noise=1e-3,
                                 rng=np.random.default_rng(5))
    other = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                                 torque_noise=0.1, position_noise=1e-3,
                                 rng=np.random.default_rng(6))
    np.testing.assert_array_equal(noisy.tau, again.tau)
    assert not np.array_equal(noisy.tau, other.tau)
    torque_error = noisy.tau - clean.tau
    position_error = noisy.q - clean.q
    np.testing.assert_allclose(torque_error.std(axis=0), 0.1, rtol=0.08)
    np.testing.assert_allclose(position_error.std(axis=0), 1e-3, rtol=0.08)
    assert abs(torque_error.mean()) < 0.01
    assert noisy.dq is None and noisy.ddq is None  # a real robot gives positions only


def test_sampling_and_periods(hubo):
    trajectory = small_trajectory(hubo, period=2.0)
    data = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=50.0, periods=3)
    assert data.n_samples == 300 and data.t[-1] == pytest.approx(6.0 - 0.02)
    with pytest.raises(ValueError, match="whole number"):
        simulate_measurement(hubo.model, trajectory, hubo.joint_names, periods=0)
    with pytest.raises(ValueError, match="torque noise"):
        simulate_measurement(hubo.model, trajectory, hubo.joint_names, torque_noise=-1.0)


# ---------------------------------------------------------------- files


def experiment(n: int = 50, derivatives: bool = True, seed: int = 0) -> ExperimentData:
    rng = np.random.default_rng(seed)
    arrays = [rng.standard_normal((n, 6)) for _ in range(4)]
    return ExperimentData(t=0.01 * np.arange(n), q=arrays[0], tau=arrays[1],
                          joint_names=list(JOINTS), dq=arrays[2] if derivatives else None,
                          ddq=arrays[3] if derivatives else None)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize("derivatives", [True, False])
def test_round_trip_is_exact(tmp_path, suffix, derivatives):
    original = experiment(derivatives=derivatives)
    path = tmp_path / f"data{suffix}"
    write_data(path, original)
    back = read_data(path, JOINTS)
    assert back.joint_names == JOINTS and back.has_derivatives == derivatives
    for field in ("t", "q", "tau", "dq", "ddq"):
        a, b = getattr(original, field), getattr(back, field)
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(a, b)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left


def test_csv_layout(tmp_path):
    path = write_data(tmp_path / "d.csv", experiment(n=3, derivatives=False))
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["t", *[f"q_{j}" for j in JOINTS], *[f"tau_{j}" for j in JOINTS]]


def test_joint_order_follows_the_robot_not_the_file(tmp_path):
    original = experiment()
    columns = original.columns()
    shuffled = dict(reversed(list(columns.items())))
    path = tmp_path / "d.npz"
    np.savez(path, **shuffled)
    back = read_data(path, JOINTS)
    np.testing.assert_array_equal(back.q, original.q)


def _bad_csv(tmp_path, problem: str):
    path = write_data(tmp_path / "bad.csv", experiment(n=20, derivatives=False))
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:]]
    if problem == "missing":
        k = header.index("tau_LEP")
        header.pop(k)
        rows = [r[:k] + r[k + 1:] for r in rows]
    elif problem == "nan":
        rows[6][header.index("q_LWY")] = "nan"
    elif problem == "inf":
        rows[2][header.index("tau_LSP")] = "-inf"
    elif problem == "time":
        rows[9][0] = rows[7][0]
    elif problem == "joint":
        header = [h.replace("_LSY", "_WAIST") for h in header]
    elif problem == "short":
        rows = rows[:2]
    elif problem == "text":
        rows[4][3] = "abc"
    elif problem == "ragged":
        rows[4] = rows[4][:-1]
    elif problem == "half-derivatives":
        header.append("dq_LSP")
        rows = [r + ["0"] for r in rows]
    elif problem == "blank-then-nan":  # numpy skips blank lines: they still count as lines
        rows[6][header.index("q_LWY")] = "nan"
        rows.insert(3, [""])
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    return path


@pytest.mark.parametrize("problem,match", [
    ("missing", "missing column tau_LEP"),
    ("nan", "NaN in column q_LWY at line 8"),  # the header is line 1
    ("inf", "inf in column tau_LSP at line 4"),
    ("time", "time not strictly increasing at line 11"),
    ("blank-then-nan", "NaN in column q_LWY at line 9"),
    ("joint", "joint 'WAIST' (column q_WAIST) is not a joint of the robot"),
    ("short", "2 samples x 6 joints = 12 equations, fewer than the 38 parameters"),
    ("text", "line 6, column q_LSY: 'abc' is not a number"),
    ("ragged", "line 6 has 12 values, the header has 13 columns"),
    ("half-derivatives", "missing column dq_LSR"),
])
def test_bad_files_get_one_line_errors_naming_the_problem(tmp_path, problem, match):
    path = _bad_csv(tmp_path, problem)
    with pytest.raises(ValueError, match=re.escape(match)) as info:
        read_data(path, JOINTS, n_parameters=38)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    assert "usecols" not in message and "row" not in message  # no NumPy hint, no 0-based rows


def test_bad_npz_and_unknown_format(tmp_path):
    path = tmp_path / "d.npz"
    columns = experiment().columns()
    columns["q_LSR"] = columns["q_LSR"][:-1]
    np.savez(path, **columns)
    with pytest.raises(ValueError, match="different lengths"):
        read_data(path, JOINTS)
    (tmp_path / "x.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a readable NPZ"):
        read_data(tmp_path / "x.npz", JOINTS)
    # a member name flagged UTF-8 whose bytes are not (one byte of the archive damaged)
    np.savez(tmp_path / "u.npz", **{"t": np.arange(3.0), "q_\u00e9": np.zeros(3)})
    raw = (tmp_path / "u.npz").read_bytes()
    assert raw.count("\u00e9".encode()) == 2  # the local header's and the directory's
    (tmp_path / "u.npz").write_bytes(raw.replace("\u00e9".encode(), b"\xc3\x28"))
    with pytest.raises(ValueError, match="u.npz: not a readable NPZ"):
        read_data(tmp_path / "u.npz", JOINTS)
    (tmp_path / "d.txt").write_text("t\n0\n")
    with pytest.raises(ValueError, match="unknown data format '.txt'"):
        read_data(tmp_path / "d.txt", JOINTS)
    with pytest.raises(ValueError, match="data file not found"):
        read_data(tmp_path / "none.csv", JOINTS)


# ---------------------------------------------------------------- derivative estimation


def test_estimated_derivatives_match_the_exact_ones(hubo):
    trajectory = small_trajectory(hubo, seed=3)
    exact = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                                 with_derivatives=True)
    positions_only = ExperimentData(exact.t, exact.q, exact.tau, exact.joint_names)
    prepared = prepare(positions_only, cutoff=5.0)
    assert prepared.derivatives == "estimated" and prepared.decimate == 4
    idx = prepared.indices
    assert idx[0] == 120 and np.all(np.diff(idx) == 4)  # 3 cut-off periods trimmed per end
    assert idx[-1] <= exact.n_samples - 121
    scale_v = np.abs(exact.dq).max()
    scale_a = np.abs(exact.ddq).max()
    assert np.max(np.abs(prepared.dq - exact.dq[idx])) < 1e-4 * scale_v
    assert np.max(np.abs(prepared.ddq - exact.ddq[idx])) < 1e-3 * scale_a
    np.testing.assert_allclose(prepared.tau_measured, exact.tau[idx])
    measured = prepare(exact)
    assert measured.derivatives == "measured" and measured.n_samples == exact.n_samples
    with pytest.raises(ValueError, match="Nyquist"):
        prepare(positions_only, cutoff=150.0)


def test_non_uniform_sampling_is_refused_when_differentiating():
    data = experiment(n=100, derivatives=False)
    data.t = np.cumsum(np.r_[0.0, np.full(99, 0.01)])
    data.t[50:] += 0.005
    with pytest.raises(ValueError, match="sampling is not uniform"):
        prepare(data)


# ---------------------------------------------------------------- stage and CLI


def test_run_measure_writes_data_and_truth(hubo, trajectory_file, tmp_path):
    out = tmp_path / "data.csv"
    summary = run_measure(hubo, trajectory_file, out, ideal=True, with_derivatives=False,
                          rate=20.0, periods=2, torque_noise=0.01,
                          friction=True, seed=4)
    assert summary.n_samples == 400 and summary.duration == pytest.approx(20.0)
    data = read_data(out, hubo.joint_names)
    assert not data.has_derivatives
    truth = load_truth(out)
    assert truth is not None and truth_path(out).name == "data.csv.truth.json"
    np.testing.assert_allclose(truth["standard_parameters"], hubo.parameters())
    np.testing.assert_allclose(truth["friction"]["fv"], [1.45, 1, 1, 1, 1, 1])
    assert truth["friction"]["Ia"] == [0.0] * 6  # rotor inertia only with armature=True
    again = tmp_path / "again.csv"
    run_measure(hubo, trajectory_file, again, ideal=True, with_derivatives=False,
                rate=20.0, periods=2, torque_noise=0.01,
                friction=True, seed=4)
    assert again.read_bytes() == out.read_bytes()
    assert truth_path(again).read_bytes() == truth_path(out).read_bytes()  # same seed, same bytes


def test_trajectory_for_another_robot_is_refused(hubo, tmp_path):
    path = tmp_path / "traj.json"
    trajectory = FourierTrajectory(np.zeros(7), np.zeros((5, 7)), np.zeros((5, 7)), 0.6)
    path.write_text(json.dumps(trajectory.to_dict()))
    with pytest.raises(ValueError, match="trajectory has 7 joints, robot hubo_arm has 6"):
        run_measure(hubo, path, tmp_path / "d.csv")
    assert not (tmp_path / "d.csv").exists()


def test_cli_measure(trajectory_file, tmp_path):
    out = tmp_path / "data.npz"
    result = run_cli("measure", "--trajectory", str(trajectory_file), "--rate", "10",
                     "--with-derivatives", "--torque-noise", "0.1", "--seed", "2",
                     "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["n_samples"] == 100 and summary["with_derivatives"]
    assert read_data(out, JOINTS).has_derivatives
    bad = run_cli("measure", "--trajectory", str(tmp_path / "none.json"), "--out",
                  str(tmp_path / "x.csv"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert "trajectory file not found" in bad.stderr


def test_sizes_that_do_not_fit_in_memory_are_refused(hubo, trajectory_file, tmp_path):
    out = tmp_path / "huge.csv"
    with pytest.raises(ValueError, match=r"more than 3e\+06 values; lower the rate"):
        run_measure(hubo, trajectory_file, out, rate=1e9)
    with pytest.raises(ValueError, match="more than 3e"):
        run_measure(hubo, trajectory_file, out, rate=100.0, periods=10**7)
    with pytest.raises(ValueError, match="sampling rate must be a positive"):
        run_measure(hubo, trajectory_file, out, rate=float("nan"))
    assert not out.exists() and not truth_path(out).exists()
    refused = run_cli("measure", "--trajectory", str(trajectory_file), "--rate", "1e9",
                      "--out", str(out))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "MemoryError" not in refused.stderr and not out.exists()


def test_joint_friction_zero():
    zero = JointFriction.zero(3)
    assert not np.any(zero.torque(np.ones((2, 3)), np.ones((2, 3))))


def test_hand_mass_makes_the_true_robot_heavier_at_the_palm(hubo, trajectory_file, tmp_path):
    out = tmp_path / "hand.csv"
    run_measure(hubo, trajectory_file, out, ideal=True,
                rate=20.0, hand_mass=0.25, with_derivatives=True)
    data = read_data(out, hubo.joint_names)
    # Oracle: rnea of the URDF model with a 0.25 kg point added at the palm centre, built
    # here from the palm frame's placement in its parent joint.
    model = hubo.model.copy()
    palm = model.frames[model.getFrameId("Body_palm")]
    model.inertias[palm.parentJoint] += pin.Inertia(0.25, palm.placement.translation,
                                                    np.zeros((3, 3)))
    d = model.createData()
    expected = np.array([pin.rnea(model, d, q, v, a)
                         for q, v, a in zip(data.q, data.dq, data.ddq, strict=True)])
    np.testing.assert_allclose(data.tau, expected, atol=1e-12)
    nominal = np.array([pin.rnea(hubo.model, hubo.data, q, v, a)
                        for q, v, a in zip(data.q, data.dq, data.ddq, strict=True)])
    assert np.abs(data.tau - nominal)[:, 5].max() > 1e-3  # the wrist pitch feels the hand
    truth = load_truth(out)
    assert truth["hand_mass"] == 0.25
    assert truth["standard_parameters"][50] == pytest.approx(hubo.parameters()[50] + 0.25)
    result = run_cli("measure", "--trajectory", str(trajectory_file), "--out",
                     str(tmp_path / "bad.csv"), "--hand-mass", "-1")
    assert result.returncode == 2 and "tool mass" in result.stderr
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "bad.csv").exists()
