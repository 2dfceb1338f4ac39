"""Stage ``identify``: observation matrix, base parameters, estimators, params.json, CLI."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure
from identification.estimation.estimators import (
    check_conditioning,
    equilibrated_condition,
    estimate,
    ols,
    ridge,
    truncated_svd,
    wls,
)
from identification.logs.data import prepare, read_data, regression_system
from identification.logs.measurement import harmonic_drive_friction, simulate_measurement
from identification.regressor.base_parameters import (
    COMBINATION,
    IDENTIFIABLE,
    UNIDENTIFIABLE,
    compute_base_parameters,
    random_states,
)
from identification.regressor.observation import ColumnSet, observation_matrix, stack_torques
from identification.trajectories.fourier import FourierTrajectory, centred_offsets
from tests.conftest import run_cli


def fourier_trajectory(robot, seed: int, harmonics: int = 5, period: float = 10.0,
                       fraction: float = 0.8) -> FourierTrajectory:
    """A random eq. 18 trajectory whose motion fits in ``fraction`` of the excitation range."""
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi / period
    a = rng.standard_normal((harmonics, robot.nv))
    b = rng.standard_normal((harmonics, robot.nv))
    t = np.linspace(0.0, period, 1001)
    span = FourierTrajectory(np.zeros(robot.nv), a, b, omega).zero_mean_positions(t)
    width = span.max(axis=0) - span.min(axis=0)
    scale = fraction * (robot.q_exc_upper - robot.q_exc_lower) / width
    a, b = a * scale, b * scale
    trajectory = FourierTrajectory(np.zeros(robot.nv), a, b, omega)
    q0 = centred_offsets(trajectory, robot.q_exc_lower, robot.q_exc_upper, t)
    return FourierTrajectory(q0, a, b, omega)


def write_trajectory(robot, path, seed: int) -> FourierTrajectory:
    trajectory = fourier_trajectory(robot, seed)
    content = trajectory.to_dict() | {"robot": robot.name, "joint_names": robot.joint_names}
    path.write_text(json.dumps(content))
    return trajectory


def states(robot, n: int, seed: int):
    return random_states(np.random.default_rng(seed), robot.q_lower, robot.q_upper, n)


# ---------------------------------------------------------------- observation matrix


@pytest.mark.parametrize("name", ["hubo", "panda"])
def test_regressor_times_parameters_is_rnea(name, request):
    robot = request.getfixturevalue(name)
    q, dq, ddq = states(robot, 25, seed=1)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq)
    assert w.shape == (25 * robot.nv, 10 * robot.nv)
    tau = np.array([pin.rnea(robot.model, robot.data, q[k], dq[k], ddq[k]) for k in range(25)])
    np.testing.assert_allclose(w @ robot.parameters(), tau.reshape(-1), atol=1e-10)


def test_friction_and_armature_columns_match_rnea_with_armature(hubo):
    columns = ColumnSet(friction=True, armature=True)
    names = columns.names(hubo.nv)
    assert names[60:] == [f"{p}_{j}" for p in ("fv", "fc", "Ia") for j in range(1, 7)]
    q, dq, ddq = states(hubo, 20, seed=2)
    friction = harmonic_drive_friction([145, 100, 100, 100, 100, 100])
    model = hubo.model.copy()
    model.armature[:] = friction.armature  # Pinocchio adds armature * ddq itself
    data = model.createData()
    rnea = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(20)])
    expected = rnea + friction.viscous * dq + friction.coulomb * np.sign(dq)
    theta = np.concatenate([hubo.parameters(), friction.column_values(columns)])
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    np.testing.assert_allclose(w @ theta, expected.reshape(-1), atol=1e-10)


def test_bad_state_shapes_are_refused(hubo):
    with pytest.raises(ValueError, match="6 joint values"):
        observation_matrix(hubo.model, hubo.data, np.zeros((3, 5)), np.zeros((3, 5)),
                           np.zeros((3, 5)))


# ---------------------------------------------------------------- base parameters


@pytest.mark.parametrize("name,friction", [("hubo", False), ("hubo", True), ("panda", False)])
def test_base_count_and_column_space_match_an_independent_rank(name, friction, request):
    robot = request.getfixturevalue(name)
    columns = ColumnSet(friction=friction, armature=friction)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=0)
    # fresh states, another seed: an independent SVD rank of the full W
    q, dq, ddq = states(robot, 150, seed=99)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    assert base.n_base == np.linalg.matrix_rank(w)
    w_base = base.base_regressor(w)
    assert np.linalg.matrix_rank(w_base) == base.n_base  # independent columns
    assert np.linalg.matrix_rank(np.hstack([w_base, w])) == base.n_base  # same column space
    # every column folds into the base ones: W = W_base K, so W theta = W_base (K theta)
    np.testing.assert_allclose(w, w_base @ base.projection, atol=1e-9 * np.abs(w).max())
    theta = np.random.default_rng(3).standard_normal(w.shape[1])
    np.testing.assert_allclose(w @ theta, w_base @ base.project(theta), atol=1e-8)
    np.testing.assert_allclose(base.project(base.standard_from_base(base.project(theta))),
                               base.project(theta), atol=1e-12)


def test_classification_follows_the_papers_column_test(hubo):
    """Zero column: unidentifiable; dropping it keeps the rank: combination; else identifiable."""
    columns = ColumnSet(friction=True, armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    q, dq, ddq = states(hubo, 120, seed=7)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    rank = np.linalg.matrix_rank(w)
    groups = base.classification()
    assert list(groups) == base.column_names
    for j, name in enumerate(base.column_names):
        if np.linalg.norm(w[:, j]) < 1e-12:
            expected = UNIDENTIFIABLE
        elif np.linalg.matrix_rank(np.delete(w, j, axis=1)) == rank:
            expected = COMBINATION
        else:
            expected = IDENTIFIABLE
        assert groups[name] == expected, name
    # HUBO's first joint is a horizontal pitch axis: the link-1 mass is invisible,
    # its first moments about the axis are not.
    assert groups["m_1"] == UNIDENTIFIABLE and groups["my_1"] == UNIDENTIFIABLE
    assert groups["mz_1"] == IDENTIFIABLE
    assert groups["Ia_1"] == COMBINATION  # rotor inertia adds to Iyy_1


def test_expressions_name_the_combinations(hubo):
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper)
    text = dict(zip(base.names, base.expressions(), strict=True))
    assert text["mz_1"] == "mz_1"
    assert text["Iyy_1"].startswith("Iyy_1 ") and "Izz_2" in text["Iyy_1"]
    assert "0.0269 m_2" in text["mx_1"]  # the LSR offset along x, 0.0269 m


# ---------------------------------------------------------------- estimators


@pytest.fixture(scope="module")
def hubo_system(hubo):
    """Base regressor and exact torques of the HUBO arm on a Fourier trajectory."""
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper)
    experiment = simulate_measurement(hubo.model, fourier_trajectory(hubo, seed=5),
                                      hubo.joint_names, rate=50.0, with_derivatives=True)
    w = observation_matrix(hubo.model, hubo.data, experiment.q, experiment.dq, experiment.ddq)
    return base, base.base_regressor(w), stack_torques(experiment.tau), base.project(
        hubo.parameters())


@pytest.mark.parametrize("name", ["hubo", "panda"])
def test_noise_free_recovery(name, request):
    robot = request.getfixturevalue(name)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    experiment = simulate_measurement(robot.model, fourier_trajectory(robot, seed=11),
                                      robot.joint_names, rate=50.0, with_derivatives=True)
    w = base.base_regressor(observation_matrix(
        robot.model, robot.data, experiment.q, experiment.dq, experiment.ddq))
    truth = base.project(robot.parameters())
    for method in ("ols", "wls", "svd"):
        result = estimate(method, w, stack_torques(experiment.tau), robot.nv)
        np.testing.assert_allclose(result.base_values, truth, rtol=1e-7,
                                   atol=1e-9 * np.abs(truth).max())
        assert np.all(result.residual_rms < 1e-9)


def test_estimators_agree_with_ols_at_negligible_regularisation(hubo_system):
    _, w, tau, _ = hubo_system
    noisy = tau + 0.05 * np.random.default_rng(0).standard_normal(tau.shape)
    reference = ols(w, noisy, 6)
    s_min = np.linalg.svd(w, compute_uv=False)[-1]
    tiny_ridge = ridge(w, noisy, 6, epsilon=1e-12 * s_min**2)
    full_svd = truncated_svd(w, noisy, 6, rtol=1e-12)
    equal_wls = wls(w, noisy, 6)
    scale = np.abs(reference.base_std)
    for other in (tiny_ridge, full_svd):
        assert np.all(np.abs(other.base_values - reference.base_values) <= 1e-6 * scale)
        np.testing.assert_allclose(other.base_std, reference.base_std, rtol=1e-5)
    assert full_svd.extras["rank"] == w.shape[1]
    # equal noise on every joint: the weights are nearly equal, the estimate nearly OLS
    assert np.all(np.abs(equal_wls.base_values - reference.base_values) <= 0.2 * scale)


def test_ols_matches_normal_equations_and_cramer_rao(hubo_system):
    _, w, tau, truth = hubo_system
    rng = np.random.default_rng(1)
    noisy = tau + 0.02 * rng.standard_normal(tau.shape)
    result = ols(w, noisy, 6)
    np.testing.assert_allclose(result.base_values, np.linalg.solve(w.T @ w, w.T @ noisy),
                               rtol=1e-6, atol=1e-12)
    residual = noisy - w @ result.base_values
    sigma2 = residual @ residual / (w.shape[0] - w.shape[1])
    np.testing.assert_allclose(result.covariance, sigma2 * np.linalg.inv(w.T @ w), rtol=1e-6)
    np.testing.assert_allclose(result.residual_rms,
                               np.sqrt(np.mean(residual.reshape(-1, 6) ** 2, axis=0)))
    assert result.condition_number == pytest.approx(np.linalg.cond(w), rel=1e-9)
    z = (result.base_values - truth) / result.base_std
    assert np.all(np.abs(z) < 4.5)


def test_wls_estimates_each_joints_noise_and_weights_by_it(hubo_system):
    _, w, tau, _ = hubo_system
    sigma = np.array([0.2, 0.01, 0.05, 0.01, 0.002, 0.002])
    noise = sigma * np.random.default_rng(2).standard_normal((tau.size // 6, 6))
    noisy = tau + noise.reshape(-1)
    result = wls(w, noisy, 6)
    np.testing.assert_allclose(result.extras["joint_sigma"], sigma, rtol=0.1)
    weights = np.tile(1.0 / np.asarray(result.extras["joint_sigma"]), tau.size // 6)
    explicit = np.linalg.lstsq(w * weights[:, None], noisy * weights, rcond=None)[0]
    np.testing.assert_allclose(result.base_values, explicit, rtol=1e-6, atol=1e-12)
    # weighting by the noise beats OLS on these heteroscedastic data (smaller covariance)
    assert np.trace(result.covariance) < 0.5 * np.trace(ols(w, noisy, 6).covariance)


def test_ridge_closed_form_and_gcv(hubo_system):
    _, w, tau, truth = hubo_system
    noisy = tau + 0.05 * np.random.default_rng(4).standard_normal(tau.shape)
    eps = 1e-2 * np.linalg.svd(w, compute_uv=False)[-1] ** 2
    result = ridge(w, noisy, 6, epsilon=eps)
    closed = np.linalg.solve(w.T @ w + eps * np.eye(w.shape[1]), w.T @ noisy)
    np.testing.assert_allclose(result.base_values, closed, rtol=1e-6, atol=1e-12)
    big = ridge(w, noisy, 6, epsilon=1e6 * eps)
    assert np.linalg.norm(big.base_values) < np.linalg.norm(result.base_values)  # shrinkage
    auto = ridge(w, noisy, 6)
    assert auto.extras["epsilon_chosen_by"] == "gcv" and auto.extras["epsilon"] > 0
    # GCV does not regularise a well-conditioned problem into bias
    assert np.max(np.abs(auto.base_values - truth) / ols(w, noisy, 6).base_std) < 5
    exact = ridge(w, tau, 6)  # noise-free: GCV picks a negligible epsilon
    np.testing.assert_allclose(exact.base_values, truth, rtol=1e-6, atol=1e-9)


def test_truncated_svd_drops_small_singular_values(hubo_system):
    _, w, tau, _ = hubo_system
    u, s, vt = np.linalg.svd(w, full_matrices=False)
    result = truncated_svd(w, tau, 6, rtol=0.5 * (s[-3] + s[-2]) / s[0])
    assert result.extras["rank"] == len(s) - 2
    explicit = vt[:-2].T @ ((u[:, :-2].T @ tau) / s[:-2])  # eq. 25 on the kept values
    np.testing.assert_allclose(result.base_values, explicit, rtol=1e-9, atol=1e-14)


def test_estimator_inputs_are_checked(hubo_system):
    _, w, tau, _ = hubo_system
    with pytest.raises(ValueError, match="unknown estimation method 'lasso'"):
        estimate("lasso", w, tau, 6)
    with pytest.raises(ValueError, match="'epsilon' does not apply"):
        estimate("ols", w, tau, 6, epsilon=1.0)
    with pytest.raises(ValueError, match="rank deficient"):
        ols(np.hstack([w, w[:, :1]]), tau, 6)
    with pytest.raises(ValueError, match="rows"):
        ols(w, tau[:-6], 6)


# ---------------------------------------------------------------- stage and params.json


@pytest.fixture(scope="module")
def hubo_files(hubo, tmp_path_factory):
    folder = tmp_path_factory.mktemp("identify")
    write_trajectory(hubo, folder / "traj.json", seed=21)
    run_measure(hubo, folder / "traj.json", folder / "exact.csv", ideal=True, rate=50.0,
                with_derivatives=True)
    run_measure(hubo, folder / "traj.json", folder / "noisy.npz", ideal=True,
                with_derivatives=False, rate=100.0, torque_noise=0.02, position_noise=2e-5,
                friction=True, armature=True, seed=3)
    return folder


def test_params_file_follows_the_contract(hubo, hubo_files):
    out = hubo_files / "params.json"
    summary = run_identify(hubo, hubo_files / "exact.csv", out, method="ols",
                           ideal=True)
    params = json.loads(out.read_text())
    for key in ("robot", "joint_names", "method", "friction", "armature", "column_names",
                "base_indices", "base_parameters", "standard_estimate", "classification",
                "condition_number", "residual_rms", "n_samples"):
        assert key in params, key
    assert params["robot"] == "hubo_arm" and params["joint_names"] == hubo.joint_names
    assert params["column_names"] == hubo.parameter_names
    assert len(params["base_parameters"]) == summary.n_base == 38
    assert set(params["classification"]) == set(params["column_names"])
    entry = params["base_parameters"][0]
    assert set(entry) >= {"name", "expression", "value", "std", "relative_std_percent",
                          "true_value"}
    values = np.array([p["value"] for p in params["base_parameters"]])
    truth = np.array([p["true_value"] for p in params["base_parameters"]])
    np.testing.assert_allclose(values, truth, rtol=1e-8, atol=1e-12)
    names = [params["column_names"][i] for i in params["base_indices"]]
    assert names == [p["name"] for p in params["base_parameters"]]
    # the standard estimate reproduces the fit: W theta = W_base theta_base on new states
    q, dq, ddq = states(hubo, 30, seed=5)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq)
    np.testing.assert_allclose(w @ np.array(params["standard_estimate"]),
                               w[:, params["base_indices"]] @ values, atol=1e-9)
    assert max(params["residual_rms"]) < 1e-9


@pytest.mark.parametrize("method", ["ols", "wls", "ridge", "svd"])
def test_noisy_friction_identification_is_consistent(hubo, hubo_files, method, tmp_path):
    """Estimated derivatives + parallel filtering: estimates within a few std of the truth."""
    out = tmp_path / "params.json"
    run_identify(hubo, hubo_files / "noisy.npz", out, method=method, friction=True,
                 armature=True)
    params = json.loads(out.read_text())
    assert params["derivatives"] == "estimated" and params["friction"] and params["armature"]
    z = np.array([(p["value"] - p["true_value"]) / p["std"] for p in params["base_parameters"]])
    assert np.max(np.abs(z)) < 4.5
    assert 0.4 < np.std(z) < 1.6  # the reported std describe the actual errors
    fc = {p["name"]: p for p in params["base_parameters"] if p["name"].startswith("fc_")}
    assert fc["fc_2"]["value"] == pytest.approx(0.8, rel=0.05)


def test_physical_method_reports_a_consistent_full_vector(hubo, hubo_files, tmp_path):
    out = tmp_path / "params.json"
    run_identify(hubo, hubo_files / "exact.csv", out, method="physical", ideal=True)
    params = json.loads(out.read_text())
    theta = np.array(params["standard_estimate"])
    assert params["method"] == "physical" and len(params["links"]) == hubo.nv
    q, dq, ddq = states(hubo, 30, seed=6)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq)
    values = np.array([p["value"] for p in params["base_parameters"]])
    np.testing.assert_allclose(w @ theta, w[:, params["base_indices"]] @ values, atol=1e-6)
    masses = theta[0::10][: hubo.nv]
    assert np.all(masses > 0)


def test_stale_truth_is_not_reported(hubo, hubo_files, tmp_path):
    data = tmp_path / "exact.csv"
    data.write_text((hubo_files / "exact.csv").read_text())
    (tmp_path / "exact.csv.truth.json").write_text(
        (hubo_files / "exact.csv.truth.json").read_text())
    run_identify(hubo, data, tmp_path / "a.json")
    assert json.loads((tmp_path / "a.json").read_text())["base_parameters"][0]["true_value"]
    data.write_text(data.read_text().replace("\n0,", "\n0.0,", 1))  # same numbers, new bytes
    run_identify(hubo, data, tmp_path / "b.json")
    params = json.loads((tmp_path / "b.json").read_text())
    assert all(p["true_value"] is None for p in params["base_parameters"])


def test_failed_identification_leaves_the_old_output(hubo, hubo_files, tmp_path):
    out = tmp_path / "params.json"
    out.write_text("old")
    bad = tmp_path / "bad.csv"
    text = (hubo_files / "exact.csv").read_text().splitlines()
    bad.write_text("\n".join(text[:4]) + "\n")
    with pytest.raises(ValueError, match="too few for 38 base parameters"):
        run_identify(hubo, bad, out, ideal=True)
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "params.json"]


def test_cli_identify(hubo_files, tmp_path):
    out = tmp_path / "p.json"
    result = run_cli("identify", "--data", str(hubo_files / "exact.csv"), "--method", "ridge",
                     "--epsilon", "1e-12", "--ideal", "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["method"] == "ridge" and summary["n_base"] == 38
    assert json.loads(out.read_text())["estimator"]["epsilon"] == 1e-12


# every kind of bad file is checked on the library in test_measure.py; here through the CLI
@pytest.mark.parametrize("problem,match", [
    ("missing", "missing column tau_LEP"),
    ("joint", "joint 'LXX' (column q_LXX) is not a joint of the robot"),
])
def test_cli_bad_data_gives_one_line_and_exit_2(hubo_files, tmp_path, problem, match):
    lines = (hubo_files / "exact.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:40]]
    if problem == "missing":
        k = header.index("tau_LEP")
        header.pop(k)
        for row in rows:
            row.pop(k)
    else:
        header[header.index("q_LEP")] = "q_LXX"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    out = tmp_path / "p.json"
    result = run_cli("identify", "--data", str(bad), "--out", str(out), "--quiet")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("hubo-arm: error: ")
    assert match in result.stderr and str(bad) in result.stderr
    assert not out.exists()


def _scaled_trajectory_data(hubo, folder, scale: float, name: str):
    """Data of the seed-21 trajectory with its motion scaled by ``scale`` (0: at rest)."""
    trajectory = fourier_trajectory(hubo, 21)
    small = FourierTrajectory(trajectory.q0, scale * trajectory.a, scale * trajectory.b,
                              trajectory.omega_f)
    path = folder / f"{name}.json"
    path.write_text(json.dumps(small.to_dict() | {"joint_names": hubo.joint_names}))
    run_measure(hubo, path, folder / f"{name}.csv", ideal=True, rate=50.0, with_derivatives=True)
    return folder / f"{name}.csv"


@pytest.fixture(scope="module")
def poor_files(hubo, tmp_path_factory):
    folder = tmp_path_factory.mktemp("poor")
    return {"still": _scaled_trajectory_data(hubo, folder, 0.0, "still"),
            "small": _scaled_trajectory_data(hubo, folder, 0.01, "small")}


@pytest.mark.parametrize("method", ["ols", "wls", "ridge", "svd", "physical"])
def test_poorly_excited_data_are_refused_by_every_method(hubo, poor_files, method, tmp_path):
    out = tmp_path / "p.json"
    with pytest.raises(ValueError, match=r"rank deficient \(rank 6 of 38"):
        run_identify(hubo, poor_files["still"], out, method=method, ideal=True)
    too_high = (r"ill-conditioned \(condition number 1\.\d+e\+07, \S+ with its columns scaled "
                r"to unit norm > 1e\+04")
    with pytest.raises(ValueError, match=too_high):
        run_identify(hubo, poor_files["small"], out, method=method, ideal=True)
    assert not out.exists()


def test_max_cond_overrides_the_refusal(hubo, poor_files, tmp_path):
    """1 % of the motion: cond ~1e7, refused by default; accepted when asked (noise-free
    data still give the true base parameters); a robot at rest never."""
    out = tmp_path / "p.json"
    refused = run_cli("identify", "--friction-model", "none", "--data", str(poor_files["small"]),
                      "--method", "ridge", "--out", str(out), "--quiet")
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "condition number 1.14e+07, " in refused.stderr and "max_cond" in refused.stderr
    assert "with its columns scaled to unit norm > 1e+04" in refused.stderr
    assert not out.exists()
    done = run_cli("identify", "--friction-model", "none", "--data", str(poor_files["small"]),
                   "--method", "ols", "--max-cond", "1e8", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    params = json.loads(out.read_text())
    assert params["max_condition_number"] == 1e8 and params["condition_number"] > 1e7
    values = np.array([p["value"] for p in params["base_parameters"]])
    truth = np.array([p["true_value"] for p in params["base_parameters"]])
    np.testing.assert_allclose(values, truth, rtol=1e-4, atol=1e-6)
    still = run_cli("identify", "--friction-model", "none", "--data", str(poor_files["still"]),
                    "--method", "svd", "--max-cond", "inf", "--out", str(out.with_name("s.json")))
    assert still.returncode == 2 and "rank deficient" in still.stderr
    bad = run_cli("identify", "--data", str(poor_files["small"]), "--max-cond", "0.5",
                  "--out", str(out.with_name("b.json")))
    assert bad.returncode == 2 and "max_cond" in bad.stderr


def test_svd_truncation_is_reported_and_warned(hubo, hubo_files, tmp_path):
    out = tmp_path / "p.json"
    warnings: list[str] = []
    summary = run_identify(hubo, hubo_files / "exact.csv", out, method="svd", rtol=0.5,
                           ideal=True,
                           warn=warnings.append)
    params = json.loads(out.read_text())
    estimator = params["estimator"]
    rank = summary.estimator["rank"]
    assert rank == estimator["rank"] < 38 and summary.estimator["dropped"] == 38 - rank
    assert summary.summary()["rank"] == rank  # the --json summary says so too
    truncation = [w for w in warnings if w.startswith("svd kept")]
    assert len(truncation) == 1 and f"kept {rank} of 38" in truncation[0]
    # the dropped directions leave M(q) without inertia there: said, as not determined
    assert all("do not determine" in w for w in warnings if "joint-space inertia" in w)
    prepared = prepare(read_data(hubo_files / "exact.csv", hubo.joint_names))
    w, _ = regression_system(hubo.model, hubo.data, prepared)
    s = np.linalg.svd(w[:, params["base_indices"]], compute_uv=False)  # the oracle
    kept = s[s > 0.5 * s[0]]
    assert len(kept) == rank
    assert summary.estimator["truncated_condition_number"] == pytest.approx(kept[0] / kept[-1])
    assert params["condition_number"] == pytest.approx(s[0] / s[-1])
    quiet: list[str] = []
    run_identify(hubo, hubo_files / "exact.csv", out, method="svd", warn=quiet.append,
                 ideal=True)
    assert quiet == []  # the default rtol keeps every singular value of good data


def test_same_seed_gives_byte_identical_params(hubo, hubo_files, tmp_path):
    for method in ("ridge", "physical"):
        a, b = tmp_path / f"{method}_a.json", tmp_path / f"{method}_b.json"
        run_identify(hubo, hubo_files / "noisy.npz", a, method=method, seed=7)
        run_identify(hubo, hubo_files / "noisy.npz", b, method=method, seed=7)
        assert a.read_bytes() == b.read_bytes()


def test_check_conditioning_on_known_singular_values():
    rng = np.random.default_rng(0)
    u, _ = np.linalg.qr(rng.standard_normal((60, 5)))
    v, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    singular = np.array([3.0, 1.0, 0.5, 0.1, 3e-4])  # condition number 1e4
    w = (u * singular) @ v.T
    assert check_conditioning(w, 2e4) == pytest.approx(1e4, rel=1e-9)
    scaled = equilibrated_condition(w)
    assert 1.0 <= scaled <= 1e4 * np.sqrt(5)  # van der Sluis: unit columns are near-best
    with pytest.raises(ValueError, match=re.escape(
            f"ill-conditioned (condition number 1e+04, {scaled:.3g} with its columns scaled "
            "to unit norm > 1e+03)")):
        check_conditioning(w, 1e3)
    singular[-1] = 0.0
    with pytest.raises(ValueError, match=r"rank deficient \(rank 4 of 5"):
        check_conditioning((u * singular) @ v.T, float("inf"))
    # a column with no signal (a joint that never moves) is named; else the weakest mix
    names = ["a", "b", "c", "fv_6", "Ia_6"]
    empty = w.copy()
    empty[:, 3:] = 0.0
    with pytest.raises(ValueError, match=r"rank 3 of 5, .*no signal at all in fv_6, Ia_6\)"):
        check_conditioning(empty, float("inf"), names)
    mixed = w.copy()
    mixed[:, 4] = 2.0 * mixed[:, 0]  # Ia_6 = 2 a: the least excited mix names both
    with pytest.raises(ValueError, match=r"least excited: .*Ia_6.*a|least excited: .*a.*Ia_6"):
        check_conditioning(mixed, float("inf"), names)
    with pytest.raises(ValueError, match="must be a number >= 1"):
        check_conditioning(w, float("nan"))


def test_a_parameters_size_alone_is_no_ill_conditioning():
    """Columns of very different sizes (a tiny link's inertia next to a mass) but well
    excited: raw condition number above 1e7, accepted and reported as it is; two columns
    nearly parallel: refused, naming both numbers."""
    rng = np.random.default_rng(1)
    w = rng.standard_normal((200, 4)) * np.array([1.0, 3.0, 1e-4, 1e-8])
    raw = np.linalg.cond(w)
    assert raw > 1e7 and equilibrated_condition(w) < 10
    assert check_conditioning(w, 1e4) == pytest.approx(raw, rel=1e-9)
    near = w.copy()
    near[:, 1] = 3.0 * near[:, 0] + 1e-6 * rng.standard_normal(200)
    assert equilibrated_condition(near) > 1e5
    with pytest.raises(ValueError, match="with its columns scaled to unit norm > 1e"):
        check_conditioning(near, 1e4)


# --- issue 27: the friction masks ----------------------------------------------------------
def test_counted_mask_is_the_segment_mask_with_its_counts():
    """The stage's counted mask keeps exactly the equations ``segment_mask`` keeps, and its
    counts split the dropped ones by mask (slow and reversals, bursts, widening)."""
    from identification.logs.masks import counted_mask
    from identification.logs.segments import segment_mask
    from identification.regressor.friction import speed_mask

    rng = np.random.default_rng(4)
    t = np.arange(2000) / 200.0
    dq = np.column_stack([np.sin(2 * np.pi * f * t) for f in (0.3, 0.7, 1.1)])
    residual = rng.normal(scale=0.01, size=dq.shape)
    residual[[300, 900, 1500], [0, 1, 2]] = 1.0  # three bursts
    for filtered in (True, False):
        expected = segment_mask(t, dq, filtered, 5.0, 0.05, torque_residual=residual)
        keep, counts = counted_mask(t, dq, filtered, 5.0, 0.05, residual)
        np.testing.assert_array_equal(keep, expected)
        assert counts.dropped["slow"] == int((~speed_mask(dq, 0.05)).sum()) > 0
        assert counts.total_dropped == int((~expected).sum())
        assert (counts.dropped["bursts"] > 0) == filtered
        assert (counts.dropped["widened"] > 0) == filtered
    assert counted_mask(t, dq, True, 5.0, 0.0)[0] is None
    keep, counts = counted_mask(t, dq, True, 5.0, 0.05, residual, level="slow only")
    np.testing.assert_array_equal(keep, speed_mask(dq, 0.05))
    assert counted_mask(t, dq, True, 5.0, 0.05, residual, level="none")[1].total_dropped == 0


def test_masks_are_reported_and_never_make_a_well_excited_log_ill_conditioned(hubo, hubo_files,
                                                                              tmp_path):
    """params.json says what each friction mask dropped, adding up to the equations the fit
    left out; a minimum speed so high that the masks leave the base regressor
    ill-conditioned does not fail a log that is well excited without them: the masks are
    relaxed with one warning naming the level kept, and the fit is the one without masks."""
    out, warnings = tmp_path / "p.json", []
    run_identify(hubo, hubo_files / "noisy.npz", out, friction=True, armature=True,
                 warn=warnings.append)
    params = json.loads(out.read_text())
    masks = params["friction_masks"]
    assert masks["level"] == "all" and masks["dropped"]["slow"] > 0 and not warnings
    assert masks["kept"] == masks["equations"] - sum(masks["dropped"].values())
    kept = sum(sum(f["equations_kept"]) for f in params["files"])
    assert kept == masks["kept"]
    fast = hubo.v_max.max()  # no sample of any joint is this fast: every equation dropped
    fixed = {"friction": True, "armature": True, "coulomb_speed": 0.01, "cutoff": 5.0}
    # (the settings fixed: a cross-validated choice may differ with the masks)
    relaxed = run_identify(hubo, hubo_files / "noisy.npz", tmp_path / "r.json",
                           min_speed=float(fast), warn=warnings.append, **fixed)
    none = run_identify(hubo, hubo_files / "noisy.npz", tmp_path / "n.json", min_speed=0.0,
                        **fixed)
    record = json.loads((tmp_path / "r.json").read_text())["friction_masks"]
    assert record["level"] == "none" and record["kept"] == record["equations"]
    assert len(warnings) == 1 and "masks: none" in warnings[0]
    np.testing.assert_allclose(relaxed.standard_estimate, none.standard_estimate, rtol=1e-12,
                               atol=1e-12)
