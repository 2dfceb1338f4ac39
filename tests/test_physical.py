"""Physically consistent identification: pseudo-inertia, log-Cholesky maps, the estimate."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

from identification.errors import InputError, SolverError
from identification.physical import log_cholesky as lc
from identification.physical.blocks import BlockedAccumulator, dense_blocks
from identification.physical.estimate import FIT_TOLERANCE, physical_estimate
from identification.physical.plausibility import plausibility_report
from identification.physical.problem import PhysicalProblem
from identification.physical.selection import one_standard_error
from identification.regressor.base_parameters import compute_base_parameters, random_states
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.streaming.reduction import reduce_dense
from identification.urdf.export import check_exportable, split_parameters
from tests.conftest import named_robot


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


def test_symmetric_divergence_prices_a_link_s_times_light_as_one_s_times_heavy():
    """The prior's divergence S: the mean of the two log-det divergences, symmetric in its
    arguments, 2 (s + 1/s - 2) for a body scaled by s (so s and 1/s cost the same), and D
    to second order; the one-sided D prices a link at a third of its prior's mass at less
    than half a link at three times it."""
    rng = np.random.default_rng(9)
    for _ in range(5):
        a, b = random_consistent_inertia(rng), random_consistent_inertia(rng)
        d_ab, d_ba = lc.log_det_divergence(a, b), lc.log_det_divergence(b, a)
        assert lc.symmetric_divergence(a, b) == pytest.approx(0.5 * (d_ab + d_ba), rel=1e-9)
        assert lc.symmetric_divergence(a, b) == pytest.approx(lc.symmetric_divergence(b, a),
                                                              rel=1e-9)
        for s in (1.0 / 3.0, 3.0, 10.0):
            assert lc.symmetric_divergence(s * a, a) == pytest.approx(2 * (s + 1 / s - 2),
                                                                      rel=1e-8)
        near = a + 1e-4 * (b - a)  # the consistent set is convex
        assert lc.symmetric_divergence(near, a) == pytest.approx(lc.log_det_divergence(near, a),
                                                                 rel=1e-3)
        assert lc.log_det_divergence(a / 3, a) < 0.5 * lc.log_det_divergence(3 * a, a)
    assert lc.symmetric_divergence(np.array([-1.0] + [0.0] * 9), a) == np.inf


def test_problem_value_gradient_and_hessian_match_independent_oracles(hubo_problem):
    p = hubo_problem
    n = p["n"]
    noisy = p["tau"] + 0.05 * p["rng"].standard_normal(p["tau"].shape)
    problem = PhysicalProblem(p["w"], noisy, p["base"], p["prior"], n)
    problem.prior_weight = 3.0
    rng = np.random.default_rng(8)
    theta = np.concatenate([perturbed_links(p["prior"], n, rng, 0.2),
                            rng.uniform(0.1, 1.0, 3 * n)])
    # value: chi2 from the raw residual, divergences by eigenvalues (symmetric_divergence)
    ols = np.linalg.lstsq(p["w"], noisy, rcond=None)[0]
    sigma2 = np.sum((p["w"] @ ols - noisy) ** 2) / (noisy.size - p["base"].n_base)
    excess = (np.sum((p["w"] @ theta - noisy) ** 2) - np.sum((p["w"] @ ols - noisy) ** 2)) / sigma2
    assert problem.excess(theta) == pytest.approx(excess, rel=1e-7)
    divergences = [lc.symmetric_divergence(theta[10 * k : 10 * k + 10],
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

    return named_robot("ur5")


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


@pytest.fixture(scope="module")
def kinova():

    return named_robot("kinova")


def test_a_payload_the_prior_lacks_does_not_empty_a_light_link(kinova):
    """Kinova + 1 kg at the tool, the plain URDF (1 kg light at the last link) as the
    prior. The data see the payload but not how the wrist's links share their mass (the
    estimate and the truth differ there by about the noise); the prior decides, and since
    its divergence is symmetric in scale it does not empty a light link to make room for
    the payload. With the one-sided log-det divergence a 0.46 kg wrist link came out at
    0.15 kg (3.2x light) on the first of these draws."""
    for noise, seed in ((0.05, 20), (0.5, 21)):
        p = payload_problem(kinova, 1.0, noise, seed)
        base, n = p["base"], p["n"]
        est = physical_estimate(p["w"], p["tau"], base, p["prior"], n,
                                blocks=dense_blocks(p["w"], p["tau"], base, n))
        ratio = est.theta[0 : 10 * n : 10] / p["true"][0 : 10 * n : 10]
        assert np.max(np.maximum(ratio, 1.0 / ratio)) <= 2.5, (noise, ratio)
        assert abs(np.sum(est.theta[0 : 10 * n : 10]) / np.sum(p["true"][0 : 10 * n : 10])
                   - 1.0) <= 0.1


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
        # the weight is the largest on the path within the fit bound: at most
        # max(FIT_TOLERANCE, b) noise variances above the best consistent fit b
        assert est.prior_weight_automatic and est.prior_weight > 0
        limit = max(est.best_fit_excess, 0.0) + max(FIT_TOLERANCE, est.best_fit_excess)
        assert est.fit_limit == pytest.approx(limit, rel=1e-12)
        assert est.fit_excess <= limit
        larger = [s for s in est.path if s["weight"] > est.prior_weight]
        assert all(s["fit_excess"] > limit for s in larger)
        if name == "ur5" and noise == 0.05:  # a fixed weight of the OLS residual's size loses
            fixed = physical_estimate(p["w"], p["tau"], base, p["prior"], n,
                                      prior_weight=est.degrees_of_freedom / n)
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
    assert excess <= est.fit_limit + 1e-6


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
    # one run: the weight is chosen on time windows of it, within the fit bound
    assert record["weight_rule"] == "held-out blocks" and record["heldout_blocks"] == 5
    assert record["heldout_from"] == "5 time windows of one run"
    assert record["fit_excess"] <= record["fit_limit"]
    assert record["fit_limit"] == max(record["best_fit_excess"], 0.0) + max(
        FIT_TOLERANCE, record["best_fit_excess"])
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


# ---------------------------------------------------------------- issue 25: plausible


def rigid_problem(robot, true_links: np.ndarray, seed: int, samples: int = 300) -> dict:
    """Noise-free data of a consistent robot, rigid-body columns only (no friction)."""
    rng = np.random.default_rng(seed)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper)
    q, dq, ddq = random_states(rng, robot.q_lower, robot.q_upper, samples)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq)
    return {"base": base, "w": w, "tau": w @ true_links, "n": robot.nv, "true": true_links}


@pytest.fixture(scope="module")
def hubo_rigid(hubo):
    true = perturbed_links(hubo.parameters(), hubo.nv, np.random.default_rng(41))
    return rigid_problem(hubo, true, seed=42)


def test_perfect_prior_and_no_noise_give_the_truth_with_held_out_blocks(hubo_problem):
    p = hubo_problem
    blocks = dense_blocks(p["w"], p["tau"], p["base"], p["n"])
    est = physical_estimate(p["w"], p["tau"], p["base"], p["true"], p["n"], blocks=blocks)
    assert est.weight_rule == "held-out blocks" and est.n_blocks == len(blocks) == 5
    assert est.solver_status == "converged"
    np.testing.assert_allclose(est.theta, p["true"], rtol=1e-6,
                               atol=1e-9 * np.abs(p["true"]).max())


def divergence_gradient(theta: np.ndarray, prior: np.ndarray, n: int) -> np.ndarray:
    """d/dtheta sum_k S(J_k, J0_k) by central differences of ``symmetric_divergence``
    (eigenvalues of J0^-1 J: an implementation independent of the solver's)."""
    grad = np.empty(10 * n)
    for i in range(10 * n):
        k = i // 10
        h = 1e-6 * max(abs(theta[i]), 1e-3)
        up, down = theta[10 * k : 10 * k + 10].copy(), theta[10 * k : 10 * k + 10].copy()
        up[i % 10] += h
        down[i % 10] -= h
        reference = prior[10 * k : 10 * k + 10]
        grad[i] = (lc.symmetric_divergence(up, reference)
                   - lc.symmetric_divergence(down, reference)) / (2 * h)
    return grad


def test_doubled_prior_masses_leave_the_identifiable_part_to_the_data(hubo_rigid):
    """A prior whose links are twice as heavy (the whole body scaled, so it stays
    consistent): the base parameters are still OLS's, and in the regressor's null space
    the estimate is the point closest to the prior (the divergence's gradient has no
    component there: first-order optimality of 'closest to the prior among the
    estimates that fit')."""
    p = hubo_rigid
    base, n = p["base"], p["n"]
    prior = 2.0 * p["true"]
    ols = np.linalg.lstsq(base.base_regressor(p["w"]), p["tau"], rcond=None)[0]
    blocks = dense_blocks(p["w"], p["tau"], base, n)
    est = physical_estimate(p["w"], p["tau"], base, prior, n, blocks=blocks)
    assert np.linalg.norm(est.base_values - ols) <= 0.02 * np.linalg.norm(ols)
    null = scipy.linalg.null_space(base.projection)
    assert null.shape[1] == 10 * n - base.n_base
    grad = divergence_gradient(est.theta, prior, n)
    assert np.linalg.norm(null.T @ grad) <= 1e-3 * np.linalg.norm(grad)
    # the prior moved: the null-space part is not the truth's
    assert np.linalg.norm(null.T @ (est.theta - p["true"])) > 1e-3 * np.linalg.norm(p["true"])


def test_a_prior_off_the_truth_only_in_the_null_space_is_kept(hubo_rigid):
    p = hubo_rigid
    base, n = p["base"], p["n"]
    null = scipy.linalg.null_space(base.projection)
    # a consistent prior that fits the data exactly: a body-shaped change of every link
    # (log-Cholesky perturbation) with its identifiable part removed
    shaped = perturbed_links(p["true"], n, np.random.default_rng(43), 0.3) - p["true"]
    direction = null @ (null.T @ shaped)
    step = 1.0
    while lc.inconsistent_links(p["true"] + step * direction, n):
        step /= 2.0
    prior = p["true"] + step * direction
    atol = 1e-8 * np.abs(prior).max()
    assert np.abs(prior - p["true"]).max() > 1e4 * atol
    np.testing.assert_allclose(base.project(prior), base.project(p["true"]), rtol=1e-10,
                               atol=1e-12)
    est = physical_estimate(p["w"], p["tau"], base, prior, n,
                            blocks=dense_blocks(p["w"], p["tau"], base, n))
    np.testing.assert_allclose(est.theta, prior, rtol=1e-6, atol=atol)


def test_one_standard_error_rule_against_brute_force():
    rng = np.random.default_rng(44)
    for _ in range(50):
        table = rng.uniform(0.0, 10.0, (8, 6)) + np.linspace(5.0, 0.0, 8)[:, None] ** 2
        chosen, best, se = one_standard_error(table)
        totals = table.sum(axis=1)
        assert best == int(np.argmin(totals)) and chosen <= best
        errors = [np.sqrt(6) * np.std(table[i] - table[best], ddof=1) for i in range(8)]
        qualifying = [i for i in range(best + 1) if totals[i] - totals[best] <= errors[i]]
        assert chosen == qualifying[0] and se == pytest.approx(errors[chosen])


def test_held_out_weight_is_the_largest_within_one_standard_error(hubo_problem):
    p = hubo_problem
    tau = p["tau"] + 0.2 * np.random.default_rng(45).standard_normal(p["tau"].shape)
    blocks = dense_blocks(p["w"], tau, p["base"], p["n"])
    est = physical_estimate(p["w"], tau, p["base"], p["prior"], p["n"], blocks=blocks)
    assert est.weight_rule == "held-out blocks" and est.prior_weight_automatic
    table = np.array([step["heldout_blocks"] for step in est.path])
    assert table.shape[1] == 5 * p["n"]  # per block and joint
    totals = table.sum(axis=1)
    fits = np.array([step["fit_excess"] for step in est.path])
    chosen = [s["weight"] for s in est.path].index(est.prior_weight)
    best = int(np.argmin(totals))
    assert est.heldout_best == pytest.approx(totals[best])
    assert est.fit_limit == pytest.approx(fits.min() + max(FIT_TOLERANCE, fits.min()))
    assert fits[chosen] <= est.fit_limit
    # every larger weight predicts worse by more than its standard error, or fits worse
    # than the bound; the chosen one does neither (or is the first within the bound)
    for i in range(chosen):
        d = table[i] - table[best]
        assert d.sum() > np.sqrt(d.size) * np.std(d, ddof=1) or fits[i] > est.fit_limit
    d = table[chosen] - table[best]
    assert (d.sum() <= np.sqrt(d.size) * np.std(d, ddof=1) + 1e-9
            or fits[chosen - 1] > est.fit_limit)
    summary = est.summary()
    assert summary["weight_rule"] == "held-out blocks" and summary["heldout_blocks"] == 5
    assert summary["solver_status"] == "converged"


def test_blocks_that_are_not_the_system_are_refused(hubo_problem):
    p = hubo_problem
    args = (p["w"], p["tau"], p["base"], p["prior"], p["n"])
    blocks = dense_blocks(p["w"], p["tau"], p["base"], p["n"])
    with pytest.raises(InputError, match="at least 2 needed"):
        physical_estimate(*args, blocks=blocks[:1])
    with pytest.raises(InputError, match="rows, the system"):
        physical_estimate(*args, blocks=blocks[:3])
    other = dense_blocks(p["w"], 2.0 * p["tau"], p["base"], p["n"])
    with pytest.raises(InputError, match="not the system's rows"):
        physical_estimate(*args, blocks=other)
    with pytest.raises(InputError, match="n_blocks"):
        dense_blocks(p["w"], p["tau"], p["base"], p["n"], n_blocks=1)


@pytest.mark.parametrize("how", ["tolerance", "blocks", "given"])
def test_a_solve_that_does_not_converge_is_never_returned(hubo_problem, how):
    p = hubo_problem
    tau = p["tau"] + 0.1 * np.random.default_rng(46).standard_normal(p["tau"].shape)
    kwargs = {"blocks": dense_blocks(p["w"], tau, p["base"], p["n"])} if how == "blocks" \
        else {"prior_weight": 3.0} if how == "given" else {}
    with pytest.raises(SolverError, match=r"ended with status '(fold \d: )?iteration limit' "
                                          r"after 1 iterations \(limit 1\)") as caught:
        physical_estimate(p["w"], tau, p["base"], p["prior"], p["n"], max_iterations=1,
                          **kwargs)
    assert caught.value.limit == 1 and "\n" not in str(caught.value)
    with pytest.raises(InputError, match="max_iterations"):
        physical_estimate(p["w"], tau, p["base"], p["prior"], p["n"], max_iterations=0)


def test_blocked_accumulator_keeps_the_stream_apart_in_blocks(hubo):
    """Streaming a segment through ``BlockedAccumulator``: the whole system is the plain
    accumulator's, and each block is the reduction of its own samples."""
    from identification.logs.data import prepare, regression_system
    from identification.logs.measurement import simulate_measurement
    from identification.streaming.stream import new_accumulator, reduce_segment
    from identification.trajectories.fourier import FourierTrajectory

    rng = np.random.default_rng(47)
    trajectory = FourierTrajectory(np.zeros(hubo.nv), 0.05 * rng.standard_normal((3, hubo.nv)),
                                   0.05 * rng.standard_normal((3, hubo.nv)), 2 * np.pi / 4.0)
    data = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=100.0,
                                periods=2, torque_noise=0.01, rng=rng)
    columns = ColumnSet()
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    plain = new_accumulator(hubo.model, base, columns)
    reduce_segment(hubo.model, data, base, columns, plain, cutoff=5.0, block=70)
    blocked = BlockedAccumulator(new_accumulator(hubo.model, base, columns), 70)
    reduce_segment(hubo.model, data, base, columns, blocked, cutoff=5.0, block=70)
    whole, parts = plain.system(), blocked.block_systems()
    assert len(parts) >= 3 and sum(b.n_samples for b in parts) == whole.n_samples
    k = base.projection
    gram = whole.physical_factor(k).T @ whole.physical_factor(k)
    np.testing.assert_allclose(sum(b.physical_factor(k).T @ b.physical_factor(k) for b in parts),
                               gram, rtol=1e-9, atol=1e-9 * np.abs(gram).max())
    combined = blocked.system()
    np.testing.assert_allclose(combined.physical_factor(k).T @ combined.physical_factor(k),
                               gram, rtol=1e-9, atol=1e-9 * np.abs(gram).max())
    # the first block alone: the dense reduction of its samples, the first ones kept
    w, tau = regression_system(hubo.model, hubo.data, prepare(data, cutoff=5.0), columns)
    rows = parts[0].n_samples * hubo.nv
    first = reduce_dense(base.base_regressor(w[:rows]), tau[:rows], hubo.nv)
    np.testing.assert_allclose(parts[0].physical_factor(k).T @ parts[0].physical_factor(k),
                               first.physical_factor(k).T @ first.physical_factor(k),
                               rtol=1e-9, atol=1e-9 * np.abs(gram).max())


def test_plausibility_flags_heavy_links_far_centres_of_mass_and_the_total(hubo):
    prior = hubo.parameters()
    n = hubo.nv
    clean = plausibility_report(prior, prior, hubo.model, hubo.collision_model)
    assert clean.plausible and clean.worst_mass_ratio == 1.0
    assert all(k.extent_source == "collision shapes" for k in clean.links)
    theta = prior.copy()
    theta[10:20] *= 4.0  # link 2 four times heavier (same shape: still consistent)
    mass, com, inertia_c = lc.inertia_about_com(theta[40:50])
    far = com + np.array([0.0, 0.0, 2.0])  # link 5's CoM 2 m away
    theta[40:50] = pin.Inertia(mass, far, inertia_c).toDynamicParameters()
    report = plausibility_report(theta, prior, hubo.model, hubo.collision_model,
                                 hubo.joint_names)
    flagged = {k.link: k.flags for k in report.links if k.flags}
    assert set(flagged) == {2, 5}
    assert "link 2 (LSR): mass" in flagged[2][0] and "4x the prior's" in flagged[2][0]
    assert "centre of mass" in flagged[5][0] and report.links[4].com_outside > 1.5
    total = float(theta[0 : 10 * n : 10].sum())
    assert report.total_mass == pytest.approx(total)
    assert report.total_mass_error == pytest.approx(total / prior[0::10].sum() - 1.0)
    assert any(f.startswith("total moving mass") for f in report.flags)
    assert json.dumps(report.to_dict())  # JSON-able record
    # without collision shapes the extent comes from the joint placements: it holds the
    # joint origin and every child joint's origin
    bare = plausibility_report(prior, prior, hubo.model, None)
    assert bare.plausible
    for k, link in enumerate(bare.links, start=1):
        assert link.extent_source == "joint placements"
        lower, upper = np.array(link.extent_lower), np.array(link.extent_upper)
        assert np.all(lower <= 0.0) and np.all(upper >= 0.0)
        for child in range(1, hubo.model.njoints):
            if hubo.model.parents[child] == k:
                origin = hubo.model.jointPlacements[child].translation
                assert np.all(origin >= lower - 1e-12) and np.all(origin <= upper + 1e-12)


# ---------------------------------------------------------------- issue 25: the stages


def scaled_urdf(robot, factor: float, path) -> str:
    """A copy of the robot's URDF whose masses and inertias are ``factor`` times its own:
    a prior that is wrong about the robot."""
    import re

    def times(match: re.Match) -> str:
        return f'{match.group(1)}="{float(match.group(2)) * factor!r}"'

    text = robot.urdf_path.read_text()
    text = re.sub(r'(<mass value)="([^"]+)"', times, text)
    text = re.sub(r"<inertia [^>]*>", lambda m: re.sub(r'(i[xyz]{2})="([^"]+)"', times,
                                                       m.group(0)), text)
    path.write_text(text)
    return str(path)


def test_an_implausible_estimate_is_flagged_in_params_json_on_stderr_and_by_export(
        measured, hubo, tmp_path, capsys):
    """Data of the HUBO arm, prior from a URDF whose masses are 0.4 x the robot's: the data
    see the masses (gravity), so the total is flagged; params.json holds the plausibility
    report of its own estimate, every flag is one warning line, and export repeats them
    and still writes the URDF."""
    from hubo_arm.cli import main
    from hubo_arm.robot import load_robot
    from hubo_arm.stages.export import run_export

    light = scaled_urdf(hubo, 0.4, tmp_path / "light.urdf")
    out = tmp_path / "params.json"
    code = main(["identify", "--robot", light, "--data", str(measured / "data.npz"), "--method",
                 "physical", "--friction", "--armature", "--out", str(out)])
    assert code == 0
    stdout, stderr = capsys.readouterr()
    params = json.loads(out.read_text())
    check = params["plausibility"]
    robot = load_robot(light)
    prior = np.concatenate([robot.parameters(), np.zeros(len(params["column_names"]) - 60)])
    expected = plausibility_report(np.array(params["standard_estimate"]), prior, robot.model,
                                   robot.collision_model, robot.joint_names).to_dict()
    assert json.loads(json.dumps(expected)) == check
    assert check["total_mass"] == pytest.approx(sum(params["standard_estimate"][0:60:10]))
    assert check["prior_total_mass"] == pytest.approx(0.4 * hubo.parameters()[0::10].sum())
    assert any(flag.startswith("total moving mass") for flag in check["flags"])
    warnings = [line for line in stderr.splitlines() if line.startswith("hubo-arm: warning:")]
    assert warnings == [f"hubo-arm: warning: {flag}" for flag in check["flags"]]
    estimator = params["estimator"]
    assert (f"identify: physical: prior weight {estimator['prior_weight']:.4g} (held-out "
            f"blocks, 5 time windows of one run), solver converged "
            f"({estimator['solver_iterations']} Newton iterations)") in stderr
    assert (f"identify: total moving mass {check['total_mass']:.4g} kg (prior "
            f"{check['prior_total_mass']:.4g} kg, +") in stderr
    assert f"{len(check['flags'])} plausibility flag(s)" in stdout
    # --quiet silences the progress, not the flags
    main(["identify", "--robot", light, "--data", str(measured / "data.npz"), "--method",
          "physical", "--friction", "--armature", "--quiet", "--out", str(tmp_path / "q.json")])
    assert capsys.readouterr().err.splitlines() == warnings
    repeated: list[str] = []
    summary = run_export(light, out, tmp_path / "light_id.urdf", warn=repeated.append)
    assert repeated == [f"{flag} (exported as identified: the user decides)"
                        for flag in check["flags"]]
    assert (tmp_path / "light_id.urdf").is_file() and summary.plausibility == check


def test_a_physical_solve_that_does_not_converge_fails_the_stage_in_one_line(
        measured, hubo, tmp_path):
    from hubo_arm.stages.identify import run_identify

    out = tmp_path / "params.json"
    with pytest.raises(SolverError, match="ended with status 'iteration limit' after 1 "
                                          r"iterations \(limit 1\)") as caught:
        run_identify(hubo, measured / "data.npz", out, method="physical", friction=True,
                     armature=True, max_iterations=1)
    assert "\n" not in str(caught.value) and not out.exists()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_short_run_without_blocks_keeps_the_masses_near_the_truth(hubo, seed):
    # 40 samples: too few to cut into held-out blocks; OLS fits the noise in weakly
    # excited directions, so no consistent estimate fits as well (b >> 1). The fit bound
    # max(1, b) keeps every link within 0.3x-3x of the truth; the old bound (one noise
    # variance above the best consistent fit) let the masses run away on the same path.
    rng = np.random.default_rng(seed)
    n = hubo.nv
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    true = np.concatenate([perturbed_links(hubo.parameters(), n, rng),
                           rng.uniform(0.2, 1.0, n), rng.uniform(0.1, 0.5, n)])
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 40)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    tau = w @ true + 0.3 * rng.standard_normal(w.shape[0])
    prior = np.concatenate([hubo.parameters(), np.zeros(2 * n)])
    est = physical_estimate(w, tau, base, prior, n)
    assert est.weight_rule == "fit tolerance" and est.best_fit_excess > 5 * FIT_TOLERANCE
    true_masses = true[0 : 10 * n : 10]
    ratio = np.array([link["mass"] for link in est.links]) / true_masses
    assert np.all((ratio > 1 / 3) & (ratio < 3)), ratio
    assert abs(est.theta[0 : 10 * n : 10].sum() / true_masses.sum() - 1) < 0.25
    old = next(s for s in est.path if s["fit_excess"] <= est.best_fit_excess + FIT_TOLERANCE)
    assert abs(sum(old["masses"]) / true_masses.sum() - 1) > 0.3


def test_a_stall_below_a_twentieth_of_a_noise_variance_counts_as_converged():
    # rounding stops the line search; what is left is below anything the weight path
    # compares (the fit bound is at least one noise variance): converged, else stalled
    from identification.physical.problem import STALL_TOLERANCE, _stalled

    assert STALL_TOLERANCE <= 0.1 * FIT_TOLERANCE
    theta = np.zeros(3)
    done = _stalled(theta, 8, 0.012, 2.0 * STALL_TOLERANCE)  # TIAGo quick: 0.006 left
    assert done.converged and done.status == "converged" and done.decrement == 0.006
    stuck = _stalled(theta, 8, 0.5, 2.0 * STALL_TOLERANCE)
    assert not stuck.converged and stuck.status == "line search stalled"
