"""Physically consistent identification: pseudo-inertia, log-Cholesky maps, the estimate."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from identification.physical import log_cholesky as lc
from identification.physical.estimate import FIT_TOLERANCE, physical_estimate
from identification.physical.problem import PhysicalProblem
from identification.regressor.base_parameters import compute_base_parameters, random_states
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.urdf.export import check_exportable, split_parameters


def random_consistent_inertia(rng: np.random.Generator) -> np.ndarray:
    """Ten standard parameters of a random rigid body, built with Pinocchio (oracle)."""
    mass = rng.uniform(0.1, 5.0)
    com = rng.normal(0.0, 0.1, 3)
    rotation = pin.Quaternion(rng.normal(size=4)).normalized().matrix()
    second_moments = mass * rng.uniform(1e-4, 1e-2, 3)  # of the density about the CoM
    sigma_c = rotation @ np.diag(second_moments) @ rotation.T
    inertia_c = np.trace(sigma_c) * np.eye(3) - sigma_c
    return np.array(pin.Inertia(mass, com, inertia_c).toDynamicParameters())


def perturbed_links(theta_nominal: np.ndarray, n: int, rng: np.random.Generator,
                    size: float = 0.1) -> np.ndarray:
    """A consistent 'true' robot near the nominal: log-Cholesky parameters perturbed by
    ``size`` (logarithms of mass and lengths) and ``size`` x the link's radius of gyration
    (off-diagonal lengths and CoM)."""
    blocks = []
    for k in range(n):
        block = lc.nearest_consistent(theta_nominal[10 * k : 10 * k + 10])
        radius = np.sqrt(0.5 * (block[4] + block[6] + block[9]) / block[0])
        scale = size * np.r_[np.ones(4), np.full(6, radius)]
        eta = lc.from_dynamic_parameters(block)
        blocks.append(lc.to_dynamic_parameters(eta + scale * rng.standard_normal(10)))
    return np.concatenate(blocks)


@pytest.fixture(scope="module")
def hubo_problem(hubo):
    """HUBO with friction and armature columns: base parameters, a true robot, data."""
    rng = np.random.default_rng(7)
    n = hubo.nv
    columns = ColumnSet(friction=True, armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    true = np.concatenate([
        perturbed_links(hubo.parameters(), n, rng),
        rng.uniform(0.5, 1.5, n), rng.uniform(0.3, 1.2, n), rng.uniform(0.03, 0.1, n),
    ])
    true[10 * n + n] = 0.0  # no Coulomb friction on joint 1: its estimate must stay >= 0
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 300)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    prior = np.zeros(len(base.column_names))
    prior[: 10 * n] = hubo.parameters()
    return {"base": base, "true": true, "w": w, "tau": w @ true, "prior": prior, "n": n,
            "rng": rng}


def test_pseudo_inertia_matches_pinocchio():
    rng = np.random.default_rng(0)
    for _ in range(20):
        theta = random_consistent_inertia(rng)
        expected = pin.PseudoInertia.FromDynamicParameters(theta).toMatrix()
        np.testing.assert_allclose(lc.pseudo_inertia(theta), expected, rtol=0, atol=1e-14)
        back = lc.dynamic_parameters_from_pseudo_inertia(lc.pseudo_inertia(theta))
        np.testing.assert_allclose(back, theta, rtol=0, atol=1e-14)


def test_log_cholesky_maps_are_inverse_to_each_other():
    rng = np.random.default_rng(1)
    for _ in range(50):
        theta = random_consistent_inertia(rng)
        eta = lc.from_dynamic_parameters(theta)
        np.testing.assert_allclose(lc.to_dynamic_parameters(eta), theta, rtol=1e-12,
                                   atol=1e-14 * np.abs(theta).max())
        # and from the other side: any real eta is a consistent inertia
        eta = rng.normal(0.0, 1.0, 10)
        theta = lc.to_dynamic_parameters(eta)
        assert lc.is_physically_consistent(theta)[0]
        np.testing.assert_allclose(lc.from_dynamic_parameters(theta), eta, rtol=1e-10,
                                   atol=1e-10)


def test_log_cholesky_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(10):
        eta = rng.normal(0.0, 0.7, 10)
        jac = lc.jacobian(eta)
        fd = np.column_stack([
            (lc.to_dynamic_parameters(eta + h * e) - lc.to_dynamic_parameters(eta - h * e))
            / (2 * h)
            for e in np.eye(10)
        ])
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8 * np.abs(fd).max())


def test_consistency_check_names_the_violated_condition():
    rng = np.random.default_rng(5)
    theta = random_consistent_inertia(rng)
    assert lc.is_physically_consistent(theta) == (True, "consistent")

    zero = theta.copy()
    zero[0] = 0.0
    ok, reason = lc.is_physically_consistent(zero)
    assert not ok and "mass not positive" in reason

    # a thin rod along x has principal moments (0, I, I); shrink one of the large ones
    rod = np.array([1.0, 0, 0, 0, 1e-4, 0, 1.0, 0, 0, 0.5])
    ok, reason = lc.is_physically_consistent(rod)
    assert not ok and "triangle inequality" in reason and "min eigenvalue -" in reason

    negative = np.array([1.0, 0, 0, 0, -1e-3, 0, 1.0, 0, 0, 1.0])  # Ixx < 0 at the CoM
    ok, reason = lc.is_physically_consistent(negative)
    assert not ok and "not positive definite" in reason

    with pytest.raises(ValueError, match="triangle inequality"):
        lc.from_dynamic_parameters(rod)

    # the check agrees with the definition (pseudo-inertia positive definite) at random
    for _ in range(200):
        candidate = random_consistent_inertia(rng) + rng.normal(0.0, 0.01, 10)
        min_eig = np.linalg.eigvalsh(
            pin.PseudoInertia.FromDynamicParameters(candidate).toMatrix())[0]
        assert lc.is_physically_consistent(candidate)[0] == (min_eig > 0)

    full = np.concatenate([theta, zero, rod])
    assert [link for link, _ in lc.inconsistent_links(full, 3)] == [2, 3]


def test_nearest_consistent_makes_any_link_consistent():
    rng = np.random.default_rng(6)
    for _ in range(20):
        theta = rng.normal(0.0, 1.0, 10)
        assert lc.is_physically_consistent(lc.nearest_consistent(theta))[0]
    consistent = random_consistent_inertia(rng)
    np.testing.assert_array_equal(lc.nearest_consistent(consistent), consistent)


def test_problem_value_gradient_and_hessian_match_independent_oracles(hubo_problem):
    p = hubo_problem
    n = p["n"]
    noisy = p["tau"] + 0.05 * p["rng"].standard_normal(p["tau"].shape)
    problem = PhysicalProblem(p["w"], noisy, p["base"], p["prior"], n)
    problem.prior_weight = 3.0
    rng = np.random.default_rng(8)
    theta = np.concatenate([perturbed_links(p["prior"], n, rng, 0.2),
                            rng.uniform(0.1, 1.0, 3 * n)])
    # value: chi2 from the raw residual, divergences by eigenvalues (log_det_divergence)
    ols = np.linalg.lstsq(p["w"], noisy, rcond=None)[0]
    sigma2 = np.sum((p["w"] @ ols - noisy) ** 2) / (noisy.size - p["base"].n_base)
    excess = (np.sum((p["w"] @ theta - noisy) ** 2) - np.sum((p["w"] @ ols - noisy) ** 2)) / sigma2
    assert problem.excess(theta) == pytest.approx(excess, rel=1e-7)
    divergences = [lc.log_det_divergence(theta[10 * k : 10 * k + 10],
                                         p["prior"][10 * k : 10 * k + 10]) for k in range(n)]
    np.testing.assert_allclose(problem.divergences(theta), divergences, rtol=1e-9)
    grad, hess = problem.gradient_hessian(theta)
    steps = 1e-7 * np.maximum(np.abs(theta), 1e-3)
    fd_grad = np.empty_like(theta)
    fd_hess = np.empty((theta.size, theta.size))
    for i, h in enumerate(steps):
        e = np.zeros_like(theta)
        e[i] = h
        fd_grad[i] = (problem.value(theta + e) - problem.value(theta - e)) / (2 * h)
        fd_hess[:, i] = (problem.gradient_hessian(theta + e)[0]
                         - problem.gradient_hessian(theta - e)[0]) / (2 * h)
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-4, atol=1e-6 * np.abs(grad).max())
    np.testing.assert_allclose(hess, fd_hess, rtol=1e-4, atol=1e-6 * np.abs(hess).max())


def test_noise_free_physical_estimate_base_projection_equals_ols(hubo_problem):
    p = hubo_problem
    base = p["base"]
    ols = np.linalg.lstsq(base.base_regressor(p["w"]), p["tau"], rcond=None)[0]
    est = physical_estimate(p["w"], p["tau"], base, p["prior"], p["n"])
    assert est.success, est.message
    assert np.linalg.norm(est.base_values - ols) <= 1e-6 * np.linalg.norm(ols)
    np.testing.assert_allclose(est.base_values, base.project(est.theta), rtol=0, atol=0)
    assert not lc.inconsistent_links(est.theta, p["n"])


def test_perfect_prior_and_no_noise_give_the_truth(hubo_problem):
    p = hubo_problem
    est = physical_estimate(p["w"], p["tau"], p["base"], p["true"], p["n"])
    assert est.success, est.message
    np.testing.assert_allclose(est.theta, p["true"], rtol=1e-6,
                               atol=1e-9 * np.abs(p["true"]).max())


def test_noise_free_panda_base_projection_equals_ols(panda):
    rng = np.random.default_rng(9)
    n = panda.nv
    base = compute_base_parameters(panda.model, panda.q_lower, panda.q_upper)
    true = perturbed_links(panda.parameters(), n, rng)
    q, dq, ddq = random_states(rng, panda.q_lower, panda.q_upper, 200)
    w = observation_matrix(panda.model, panda.data, q, dq, ddq)
    tau = w @ true
    ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
    est = physical_estimate(w, tau, base, panda.parameters(), n)
    assert est.success, est.message
    assert np.linalg.norm(est.base_values - ols) <= 1e-6 * np.linalg.norm(ols)


@pytest.fixture(scope="module")
def ur5():
    from hubo_arm.robot import load_robot

    return load_robot("ur5")


def payload_problem(robot, payload: float, noise: float, seed: int) -> dict:
    """Data of the robot carrying an unmodelled point mass at its tool, friction columns,
    the plain URDF as the prior, and noise-free held-out data on other states."""
    rng = np.random.default_rng(seed)
    n = robot.nv
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    from identification.regressor.parameters import standard_parameters

    true = np.concatenate([standard_parameters(robot.model_with_tool_mass(payload)),
                           rng.uniform(0.2, 1.0, n), rng.uniform(0.1, 0.5, n)])
    q, dq, ddq = random_states(rng, robot.q_lower, robot.q_upper, 400)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    q, dq, ddq = random_states(rng, robot.q_lower, robot.q_upper, 200)
    w_val = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    prior = np.concatenate([robot.parameters(), np.zeros(2 * n)])
    tau = w @ true + noise * rng.standard_normal(w.shape[0])
    return {"w": w, "tau": tau, "base": base, "prior": prior, "n": n, "true": true,
            "w_val": w_val, "tau_val": w_val @ true}


@pytest.mark.parametrize(("name", "payload"), [("ur5", 2.0), ("hubo", 0.25)])
def test_wrong_prior_costs_nothing_against_ols_on_a_consistent_robot(name, payload, request):
    robot = request.getfixturevalue(name)
    for noise, seed in ((0.05, 20), (0.5, 21)):
        p = payload_problem(robot, payload, noise, seed)
        base, n = p["base"], p["n"]
        ols = base.standard_from_base(
            np.linalg.lstsq(base.base_regressor(p["w"]), p["tau"], rcond=None)[0])
        est = physical_estimate(p["w"], p["tau"], base, p["prior"], n)
        assert est.success, est.message
        assert not lc.inconsistent_links(est.theta, n)
        assert np.all(est.theta[10 * n :] >= 0.0)
        check_exportable(split_parameters(est.theta, base.column_names, n), robot.joint_names)
        held_out = np.sqrt(np.mean((p["w_val"] @ est.theta - p["tau_val"]) ** 2))
        held_out_ols = np.sqrt(np.mean((p["w_val"] @ ols - p["tau_val"]) ** 2))
        assert held_out <= 1.02 * held_out_ols, (noise, held_out, held_out_ols)
        # the weight is the largest on the path that fits within the tolerance
        assert est.prior_weight_automatic and est.prior_weight > 0
        assert est.fit_excess <= max(est.best_fit_excess, 0.0) + FIT_TOLERANCE
        larger = [s for s in est.path if s["weight"] > est.prior_weight]
        assert all(s["fit_excess"] > est.best_fit_excess + FIT_TOLERANCE for s in larger)
        if name == "ur5" and noise == 0.05:  # the old fixed weight (0.1 x OLS residual) loses
            fixed = physical_estimate(p["w"], p["tau"], base, p["prior"], n,
                                      prior_weight=0.1 * est.degrees_of_freedom / n)
            held_out_fixed = np.sqrt(np.mean((p["w_val"] @ fixed.theta - p["tau_val"]) ** 2))
            assert held_out_fixed > 1.1 * held_out_ols


def test_automatic_weight_is_reported_reproducible_and_overridable(hubo_problem):
    p = hubo_problem
    tau = p["tau"] + 0.1 * np.random.default_rng(11).standard_normal(p["tau"].shape)
    args = (p["w"], tau, p["base"], p["prior"], p["n"])
    first = physical_estimate(*args)
    again = physical_estimate(*args)
    assert first.prior_weight_automatic
    assert np.isfinite(first.prior_weight) and first.prior_weight > 0
    assert first.prior_weight == again.prior_weight
    np.testing.assert_array_equal(first.theta, again.theta)
    assert first.summary()["prior_weight"] == first.prior_weight
    assert [s["weight"] for s in first.path] == [s["weight"] for s in again.path]
    # a uniform row weight changes neither the weight nor the estimate
    weighted = physical_estimate(*args, weights=np.full(tau.shape, 3.0))
    assert weighted.prior_weight == pytest.approx(first.prior_weight, rel=1e-9)
    np.testing.assert_allclose(weighted.theta, first.theta, rtol=1e-6,
                               atol=1e-9 * np.abs(first.theta).max())
    given = physical_estimate(*args, prior_weight=0.5 * first.prior_weight)
    assert not given.prior_weight_automatic
    assert given.prior_weight == 0.5 * first.prior_weight
    assert given.fit_excess <= first.fit_excess + 1e-6  # weaker prior: fits at least as well


def test_noisy_estimate_is_consistent_with_non_negative_friction(hubo_problem):
    p = hubo_problem
    n, base = p["n"], p["base"]
    rng = np.random.default_rng(10)
    tau = p["tau"] + 0.3 * rng.standard_normal(p["tau"].shape)
    ols = np.linalg.lstsq(base.base_regressor(p["w"]), tau, rcond=None)[0]
    assert lc.inconsistent_links(base.standard_from_base(ols), n)  # OLS: not a physical model
    est = physical_estimate(p["w"], tau, base, p["prior"], n)
    assert est.success, est.message
    for link in range(n):
        assert lc.is_physically_consistent(est.theta[10 * link : 10 * link + 10])[0]
    extras = est.theta[10 * n :]
    assert np.all(extras >= 0.0)
    for k, report in enumerate(est.links):
        block = est.theta[10 * k : 10 * k + 10]
        assert report["link"] == k + 1
        assert report["mass"] == block[0] > 0
        np.testing.assert_allclose(report["com"], block[1:4] / block[0], rtol=1e-12)
        inertia = pin.Inertia.FromDynamicParameters(block)
        np.testing.assert_allclose(report["principal_moments"],
                                   np.linalg.eigvalsh(inertia.inertia), rtol=1e-9, atol=1e-15)
        assert report["min_pseudo_inertia_eigenvalue"] > 0
        assert report["distance_to_nominal"] >= 0
    # the fit is within the tolerance of the best consistent fit, in noise variances
    sigma2 = np.sum((base.base_regressor(p["w"]) @ ols - tau) ** 2) / (tau.size - base.n_base)
    excess = (np.sum((p["w"] @ est.theta - tau) ** 2)
              - np.sum((base.base_regressor(p["w"]) @ ols - tau) ** 2)) / sigma2
    assert excess == pytest.approx(est.fit_excess, rel=1e-6, abs=1e-6)
    assert excess <= max(est.best_fit_excess, 0.0) + FIT_TOLERANCE + 1e-6


def test_friction_stays_non_negative_where_ols_goes_negative(hubo_problem):
    p = hubo_problem
    n, base = p["n"], p["base"]
    true = p["true"].copy()
    true[10 * n] = 0.0  # fv_1 = 0 (and fc_1 = 0 already)
    clean = p["w"] @ true
    index = [base.column_names.index(name) for name in ("fv_1", "fc_1")]
    base_rows = [list(base.base_indices).index(i) for i in index]
    ols_negative = 0
    for seed in range(4):
        tau = clean + 0.3 * np.random.default_rng(100 + seed).standard_normal(clean.shape)
        ols = np.linalg.lstsq(base.base_regressor(p["w"]), tau, rcond=None)[0]
        ols_negative += int(np.sum(ols[base_rows] < 0))
        est = physical_estimate(p["w"], tau, base, p["prior"], n)
        assert est.success, est.message
        assert np.all(est.theta[index] >= 0.0)
        assert np.all(est.theta[10 * n :] >= 0.0)
        assert not lc.inconsistent_links(est.theta, n)
    assert ols_negative > 0  # the bounds were needed


def test_strong_prior_stays_at_the_nominal_and_inconsistent_nominal_is_repaired(hubo_problem):
    p = hubo_problem
    n = p["n"]
    tau = p["tau"] + 0.1 * np.random.default_rng(12).standard_normal(p["tau"].shape)
    strong = physical_estimate(p["w"], tau, p["base"], p["prior"], n, prior_weight=1e12)
    assert max(link["distance_to_nominal"] for link in strong.links) < 1e-2
    bad_prior = p["prior"].copy()
    bad_prior[0:10] = 0.0  # a massless nominal link 1 (e.g. the paper's zeros)
    est = physical_estimate(p["w"], tau, p["base"], bad_prior, n)
    assert not lc.inconsistent_links(est.theta, n)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"w": np.zeros((6, 3))}, "observation matrix has shape"),
        ({"tau": np.zeros(5)}, "torques for"),
        ({"theta_prior": np.zeros(4)}, "theta_prior has 4 values"),
        ({"prior_weight": 0.0}, "prior_weight must be positive"),
        ({"prior_weight": float("nan")}, "prior_weight must be positive"),
        ({"weights": -np.ones(1800)}, "weights must be finite and non-negative"),
        ({"tau_nan": True}, "torque has a NaN"),
    ],
)
def test_bad_inputs_are_refused(hubo_problem, change, message):
    p = hubo_problem
    kwargs = {"w": p["w"], "tau": p["tau"].copy(), "base": p["base"],
              "theta_prior": p["prior"], "n_joints": p["n"]}
    if change.pop("tau_nan", False):
        kwargs["tau"][3] = np.nan
    kwargs.update(change)
    with pytest.raises(ValueError, match=message):
        physical_estimate(**kwargs)


@pytest.fixture(scope="module")
def measured(hubo, tmp_path_factory):
    """A noisy HUBO measurement with friction and rotor inertia (measure stage)."""
    from hubo_arm.stages.measure import run_measure
    from identification.trajectories.fourier import FourierTrajectory, centred_offsets

    folder = tmp_path_factory.mktemp("physical_cli")
    rng = np.random.default_rng(31)
    omega = 2 * np.pi / 10.0
    a, b = rng.standard_normal((2, 5, hubo.nv))
    t = np.linspace(0.0, 10.0, 1001)
    span = FourierTrajectory(np.zeros(hubo.nv), a, b, omega).zero_mean_positions(t)
    scale = 0.8 * (hubo.q_exc_upper - hubo.q_exc_lower) / np.ptp(span, axis=0)
    shape = FourierTrajectory(np.zeros(hubo.nv), a * scale, b * scale, omega)
    q0 = centred_offsets(shape, hubo.q_exc_lower, hubo.q_exc_upper, t)
    trajectory = FourierTrajectory(q0, a * scale, b * scale, omega)
    content = trajectory.to_dict() | {"robot": hubo.name, "joint_names": hubo.joint_names}
    (folder / "traj.json").write_text(json.dumps(content))
    run_measure(hubo, folder / "traj.json", folder / "data.npz", ideal=True,
                rate=100.0, torque_noise=0.05,
                friction=True, armature=True, with_derivatives=True, seed=4)
    return folder


def test_cli_reports_the_automatic_weight_accepts_a_given_one_and_exports(measured, tmp_path):
    from tests.conftest import run_cli

    data = str(measured / "data.npz")
    common = ("identify", "--data", data, "--method", "physical", "--friction", "--armature",
              "--json")
    auto = run_cli(*common, "--out", str(tmp_path / "auto.json"))
    assert auto.returncode == 0, auto.stderr
    summary = json.loads(auto.stdout)
    params = json.loads((tmp_path / "auto.json").read_text())
    record = params["estimator"]
    assert summary["prior_weight_automatic"] is True and record["prior_weight_automatic"]
    assert summary["prior_weight"] == record["prior_weight"] > 0
    assert record["fit_excess"] <= max(record["best_fit_excess"], 0.0) + FIT_TOLERANCE
    assert record["path"][-1]["weight"] <= record["prior_weight"]
    # the same data and seed give the same weight and estimate (library call)
    from hubo_arm.stages.identify import run_identify

    again = run_identify("hubo_arm", data, tmp_path / "again.json", method="physical",
                         friction=True, armature=True)
    assert again.estimator["prior_weight"] == summary["prior_weight"]
    assert (json.loads((tmp_path / "again.json").read_text())["standard_estimate"]
            == params["standard_estimate"])
    given = run_cli(*common, "--prior-weight", "2.5", "--out", str(tmp_path / "given.json"))
    assert given.returncode == 0, given.stderr
    record = json.loads((tmp_path / "given.json").read_text())["estimator"]
    assert record["prior_weight"] == 2.5 and record["prior_weight_automatic"] is False
    bad = run_cli(*common, "--prior-weight", "0", "--out", str(tmp_path / "bad.json"))
    assert bad.returncode == 2 and "positive number or 'auto'" in bad.stderr
    assert bad.stderr.count("\n") <= 2 and not (tmp_path / "bad.json").exists()
    exported = run_cli("export", "--params", str(tmp_path / "auto.json"), "--out",
                       str(tmp_path / "robot.urdf"), "--quiet")
    assert exported.returncode == 0, exported.stderr
    assert (tmp_path / "robot.urdf").is_file()
