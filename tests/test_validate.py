"""Stage ``validate``: torque error metrics, report.json, plots, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure
from hubo_arm.stages.validate import run_validate
from identification.errors import LimitError
from identification.estimation.validation import ErrorSums, validation_metrics
from identification.trajectories.fourier import FourierTrajectory
from tests.conftest import run_cli


def test_metrics_against_hand_computation():
    measured = np.array([[1.0, 0.0], [-3.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    predicted = measured + np.array([[0.1, 0.0], [-0.1, 1e-3], [0.3, 0.0], [0.1, 0.0]])
    moving = np.array([[True, False], [True, False], [False, False], [True, False]])
    m = validation_metrics(measured, predicted, moving, ["a", "b"])
    a = m.all.joints["a"]
    assert a.rms_error == pytest.approx(np.sqrt((0.01 + 0.01 + 0.09 + 0.01) / 4))
    assert a.max_error == pytest.approx(0.3)
    assert a.normalised_rms == pytest.approx(a.rms_error / np.sqrt(14 / 4))
    # the variance about the mean 0: 14; explained 1 - 0.12 / 14
    assert a.variance_explained == pytest.approx(1 - 0.12 / 14)
    assert a.n_samples == 4
    b = m.all.joints["b"]
    assert b.max_error == pytest.approx(1e-3)
    assert b.normalised_rms is None and b.variance_explained is None  # zero torque
    pooled = m.all.overall
    assert pooled.max_error == pytest.approx(0.3) and pooled.n_samples == 8
    assert pooled.rms_error == pytest.approx(np.sqrt((0.12 + 1e-6) / 8))
    assert pooled.variance_explained == pytest.approx(1 - (0.12 + 1e-6) / 14)
    # the moving samples: joint a at rows 0, 1, 3 (mean -2/3), joint b never
    moved = m.moving.joints["a"]
    assert moved.n_samples == 3 and m.moving.joints["b"] is None
    assert moved.rms_error == pytest.approx(np.sqrt(0.03 / 3))
    centred = np.sum((np.array([1.0, -3.0, 0.0]) + 2 / 3) ** 2)
    assert moved.variance_explained == pytest.approx(1 - 0.03 / centred)
    assert m.moving.overall.n_samples == 3
    with pytest.raises(ValueError, match="differ in shape"):
        validation_metrics(measured[:2], predicted)
    with pytest.raises(ValueError, match="no samples"):
        validation_metrics(measured[:0], predicted[:0])


def test_metrics_streamed_in_blocks_equal_the_whole():
    """``ErrorSums`` over blocks (the stream) gives ``validation_metrics`` of the whole, the
    centred sums included (a large mean torque, a small variance: no cancellation)."""
    rng = np.random.default_rng(3)
    measured = 40.0 + rng.standard_normal((1001, 3))
    predicted = measured + 0.1 * rng.standard_normal((1001, 3))
    moving = rng.random((1001, 3)) > 0.4
    whole = validation_metrics(measured, predicted, moving)
    every, moved = ErrorSums(3), ErrorSums(3)
    for start in range(0, 1001, 97):
        sl = slice(start, start + 97)
        every.add(measured[sl], predicted[sl])
        moved.add(measured[sl], predicted[sl], moving[sl])
    for streamed, want in ((every.score(["0", "1", "2"]), whole.all),
                           (moved.score(["0", "1", "2"]), whole.moving)):
        for name in ("0", "1", "2"):
            for key, value in want.joints[name].to_dict().items():
                assert getattr(streamed.joints[name], key) == pytest.approx(value, rel=1e-12)
        assert streamed.overall.variance_explained == pytest.approx(
            want.overall.variance_explained, rel=1e-12)
    # and the hand formula of the variance explained, on a mean far from zero
    e = predicted - measured
    want = 1 - np.sum(e**2, axis=0) / np.sum((measured - measured.mean(axis=0)) ** 2, axis=0)
    got = [whole.all.joints[n].variance_explained for n in ("0", "1", "2")]
    np.testing.assert_allclose(got, want, rtol=1e-12)


def _trajectory_file(robot, path, seed: int, amplitude: float) -> None:
    rng = np.random.default_rng(seed)
    a = amplitude * rng.standard_normal((5, robot.nv))
    b = amplitude * rng.standard_normal((5, robot.nv))
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    content = FourierTrajectory(q0, a, b, 2 * np.pi / 10.0).to_dict()
    path.write_text(json.dumps(content | {"joint_names": robot.joint_names}))


@pytest.fixture(scope="module")
def files(hubo, tmp_path_factory):
    folder = tmp_path_factory.mktemp("validate")
    _trajectory_file(hubo, folder / "excite.json", seed=1, amplitude=0.1)
    _trajectory_file(hubo, folder / "other.json", seed=2, amplitude=0.08)
    run_measure(hubo, folder / "excite.json", folder / "excite.csv", ideal=True, rate=40.0,
                with_derivatives=True)
    run_measure(hubo, folder / "other.json", folder / "other.csv", ideal=True, rate=40.0,
                with_derivatives=True)
    # min_speed 0: every equation kept, so that validate's residuals on the same data are
    # identify's (the default drops the rows around velocity reversals)
    run_identify(hubo, folder / "excite.csv", folder / "params.json", method="ridge",
                 min_speed=0.0, armature=False)
    return folder


def test_noise_free_parameters_predict_another_trajectory(hubo, files, tmp_path):
    out = tmp_path / "report.json"
    report = run_validate(hubo, files / "params.json", files / "other.csv", out_path=out,
                          plot_dir=tmp_path / "plots")
    assert json.loads(out.read_text()) == report.to_json()
    assert report.n_samples == 400 and list(report.joints) == hubo.joint_names
    for metrics in report.joints.values():
        assert metrics.max_error < 1e-9
    # the prediction is not trivially small: the measured torques are N m
    # (the error's RMS over its normalised RMS is the measured torque's RMS)
    assert max(m.rms_error / m.normalised_rms for m in report.joints.values()) > 1.0
    assert report.overall.variance_explained == pytest.approx(1.0, abs=1e-12)
    for path in report.plots:
        assert open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_wrong_parameters_show_up_in_the_metrics(hubo, files, tmp_path):
    params = json.loads((files / "params.json").read_text())
    theta = np.array(params["standard_estimate"])
    i = params["base_indices"][0]
    theta[i] += 0.01  # 0.01 kg m on the first base parameter (mx_1)
    params["standard_estimate"] = theta.tolist()
    params["base_parameters"][0]["value"] += 0.01  # consistent: mx_1 is a base column
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(params))
    report = run_validate(hubo, wrong, files / "other.csv")
    lsp = report.joints["LSP"]
    assert lsp.max_error == pytest.approx(0.01 * 9.81, rel=0.05)  # g mx_1 at most
    assert report.joints["LWP"].max_error < 1e-9  # link 1 does not act on the wrist
    assert report.plots == ()


def test_validate_on_the_identification_data_gives_the_residuals(hubo, files):
    params = json.loads((files / "params.json").read_text())
    report = run_validate(None, files / "params.json", files / "excite.csv")
    rms = [report.joints[j].rms_error for j in hubo.joint_names]
    # noise-free data: both are round-off (~1e-14 N m), the reduced system's residual
    # energy agrees to a few 1e-15
    np.testing.assert_allclose(rms, params["residual_rms"], rtol=1e-6, atol=5e-15)


def test_bad_params_are_refused(hubo, panda, files, tmp_path):
    with pytest.raises(ValueError, match="parameters are for joints LSP"):
        run_validate(panda, files / "params.json", files / "other.csv")
    params = json.loads((files / "params.json").read_text())
    del params["standard_estimate"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(params))
    with pytest.raises(ValueError, match="missing key 'standard_estimate'"):
        run_validate(hubo, bad, files / "other.csv")
    params["standard_estimate"] = [0.0] * 5
    bad.write_text(json.dumps(params))
    columns = len(params["column_names"])  # the friction model the log chose (issue 26)
    with pytest.raises(ValueError, match=f"'standard_estimate' has 5 values for {columns} "
                       "columns"):
        run_validate(hubo, bad, files / "other.csv")


def test_cli_validate(files, tmp_path):
    out = tmp_path / "report.json"
    result = run_cli("validate", "--params", str(files / "params.json"), "--data",
                     str(files / "other.csv"), "--out", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "validation_plots" / "torque.png").is_file()
    assert (tmp_path / "validation_plots" / "torque_error.png").is_file()
    assert json.loads(out.read_text())["overall"]["max_error"] < 1e-9
    bad = run_cli("validate", "--params", str(tmp_path / "none.json"), "--data",
                  str(files / "other.csv"))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert "parameters file not found" in bad.stderr


def test_validate_reloads_a_robot_identified_on_some_joints(tmp_path):
    """identify --joints: validate (robot from the file) loads the same joints, the others
    locked, and predicts the torques of the kept joints exactly."""
    from hubo_arm.robot import load_robot

    joints = ["LSP", "LSR", "LEP"]
    arm = load_robot("hubo_arm", joints=joints)
    _trajectory_file(arm, tmp_path / "excite.json", seed=3, amplitude=0.1)
    _trajectory_file(arm, tmp_path / "other.json", seed=4, amplitude=0.08)
    run_measure(arm, tmp_path / "excite.json", tmp_path / "excite.csv", ideal=True, rate=40.0,
                with_derivatives=True)
    run_measure(arm, tmp_path / "other.json", tmp_path / "other.csv", ideal=True, rate=40.0,
                with_derivatives=True)
    identified = run_cli("identify", "--joints", ",".join(joints), "--data",
                         str(tmp_path / "excite.csv"), "--out", str(tmp_path / "p.json"),
                         "--quiet")
    assert identified.returncode == 0, identified.stderr
    report = run_validate(None, tmp_path / "p.json", tmp_path / "other.csv")
    assert list(report.joint_names) == joints and report.overall.max_error < 1e-9
    done = run_cli("validate", "--params", str(tmp_path / "p.json"), "--data",
                   str(tmp_path / "other.csv"), "--out", str(tmp_path / "r.json"), "--quiet")
    assert done.returncode == 0, done.stderr
    # the full arm is not what the parameters belong to
    with pytest.raises(ValueError, match="parameters are for joints LSP, LSR, LEP"):
        run_validate(load_robot("hubo_arm"), tmp_path / "p.json", tmp_path / "other.csv")


def test_a_failing_report_path_leaves_no_plots(files, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = run_cli("validate", "--params", str(files / "params.json"), "--data",
                     str(files / "other.csv"), "--out", str(blocker / "report.json"),
                     "--plots", str(tmp_path / "plots"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "is a file, not a folder" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
    with pytest.raises(ValueError, match="would overwrite a plot"):
        run_validate(None, files / "params.json", files / "other.csv",
                     out_path=tmp_path / "plots" / "torque.png", plot_dir=tmp_path / "plots")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_random_test_trajectory_keeps_clear_of_the_body_when_asked(hubo):
    # a random test motion is played on the robot too: among a few seeds one passes the
    # torso or its own links without the checker; with it, the same seed's trajectory
    # keeps every threshold on a dense grid (Pinocchio's distances, computed apart)
    from identification.excitation.check import dense_times
    from identification.excitation.collision import build_collision_checker
    from identification.excitation.problem import ExcitationLimits
    from identification.excitation.random_trajectory import random_test_trajectory

    checker = build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.02)
    limits = ExcitationLimits.build(6, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                    hubo.tau_max, 10.0, hubo.joint_names)
    times = dense_times(10.0, 200.0)

    def clearance(trajectory: FourierTrajectory) -> float:
        q, _, _ = trajectory.evaluate(times)
        return float(np.min(checker.distances(q) - checker.thresholds))

    for seed in range(16):
        free, _, _ = random_test_trajectory(hubo.model, limits, 5, 10.0, seed, 200.0)
        if clearance(free) < 0:
            break
    else:
        pytest.fail("no random trajectory of seeds 0-15 comes too close: the test shows nothing")
    checked, margins, _ = random_test_trajectory(hubo.model, limits, 5, 10.0, seed, 200.0,
                                                 collision=checker)
    assert margins["feasible"] and clearance(checked) >= 0
    assert margins["collision"]["closest"]["distance"] >= 0.02 - 1e-12
    # a minimum distance no full-size draw keeps: the draws are shrunk towards the rest
    # pose until they keep it (a motion always exists while the rest pose keeps it)
    tight = build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.5)
    small, margins, _ = random_test_trajectory(hubo.model, limits, 5, 10.0, seed, 200.0,
                                               draws=3, collision=tight)
    q, _, _ = small.evaluate(times)
    assert margins["feasible"] and np.min(tight.distances(q) - tight.thresholds) >= 0
    q_free, _, _ = free.evaluate(times)
    assert np.ptp(q, axis=0).max() < np.ptp(q_free, axis=0).max()
    # only a rest pose that breaks a limit leaves no test motion: one line naming it
    weak = ExcitationLimits.build(6, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                  np.full(6, 0.01), 10.0, hubo.joint_names)
    with pytest.raises(LimitError, match="no feasible rest pose: .* needs [0-9.]+ N m to hold"):
        random_test_trajectory(hubo.model, weak, 5, 10.0, seed, 200.0, draws=3)
