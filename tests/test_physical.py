"""Physically consistent identification: pseudo-inertia, log-Cholesky maps, the estimate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from identification import log_cholesky as lc
from identification.base_parameters import compute_base_parameters, random_states
from identification.physical import PhysicalProblem, physical_estimate
from identification.regressor import ColumnSet, observation_matrix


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


def test_log_cholesky_factor_reproduces_the_pseudo_inertia():
    rng = np.random.default_rng(2)
    for _ in range(10):
        eta = rng.normal(0.0, 1.0, 10)
        u, du = lc.upper_factor(eta)
        assert np.allclose(np.tril(u, -1), 0.0)
        np.testing.assert_allclose(u @ u.T, lc.pseudo_inertia(lc.to_dynamic_parameters(eta)),
                                   rtol=1e-12, atol=1e-12)
        h = 1e-7
        for p in range(10):
            step = h * np.eye(10)[p]
            fd = (lc.upper_factor(eta + step)[0] - lc.upper_factor(eta - step)[0]) / (2 * h)
            np.testing.assert_allclose(du[p], fd, rtol=1e-6, atol=1e-7)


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


def test_divergence_residuals_give_the_log_det_divergence_and_its_jacobian():
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(10):
        eta_ref = rng.normal(0.0, 0.5, 10)
        u_ref_inv = np.linalg.inv(lc.upper_factor(eta_ref)[0])
        r0, _ = lc.divergence_residuals(eta_ref, u_ref_inv)
        np.testing.assert_allclose(r0, 0.0, atol=1e-12)
        eta = eta_ref + rng.normal(0.0, 0.3, 10)
        r, jac = lc.divergence_residuals(eta, u_ref_inv)
        # independent: D = sum(lambda - 1 - log lambda) over eigenvalues of J_ref^-1 J
        j = lc.pseudo_inertia(lc.to_dynamic_parameters(eta))
        j_ref = lc.pseudo_inertia(lc.to_dynamic_parameters(eta_ref))
        lam = np.linalg.eigvals(np.linalg.solve(j_ref, j)).real
        assert r @ r == pytest.approx(np.sum(lam - 1 - np.log(lam)), rel=1e-9)
        fd = np.column_stack([
            (lc.divergence_residuals(eta + h * e, u_ref_inv)[0]
             - lc.divergence_residuals(eta - h * e, u_ref_inv)[0]) / (2 * h)
            for e in np.eye(10)
        ])
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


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


def test_problem_jacobian_matches_finite_differences(hubo_problem):
    p = hubo_problem
    noisy = p["tau"] + 0.05 * p["rng"].standard_normal(p["tau"].shape)
    problem = PhysicalProblem(p["w"], noisy, p["base"], p["prior"], p["n"], prior_weight=0.1)
    rng = np.random.default_rng(8)
    x = problem.x0 + rng.normal(0.0, 0.2, problem.x0.shape)
    x[problem.n_std :] = np.abs(x[problem.n_std :])
    jac = problem.jacobian(x)
    h = 1e-6
    fd = np.column_stack([
        (problem.residuals(x + h * e) - problem.residuals(x - h * e)) / (2 * h)
        for e in np.eye(x.size)
    ])
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_noise_free_physical_estimate_base_projection_equals_ols(hubo_problem):
    p = hubo_problem
    base = p["base"]
    ols = np.linalg.lstsq(base.base_regressor(p["w"]), p["tau"], rcond=None)[0]
    # noise-free: the data term is normalised by a floored OLS residual, so even the
    # default prior weight is negligible against it
    est = physical_estimate(p["w"], p["tau"], base, p["prior"], p["n"])
    assert est.success, est.message
    assert np.linalg.norm(est.base_values - ols) <= 1e-8 * np.linalg.norm(ols)
    np.testing.assert_allclose(est.base_values, base.project(est.theta), rtol=0, atol=0)
    assert not lc.inconsistent_links(est.theta, p["n"])


def test_noise_free_panda_base_projection_equals_ols(panda):
    rng = np.random.default_rng(9)
    n = panda.nv
    base = compute_base_parameters(panda.model, panda.q_lower, panda.q_upper)
    true = perturbed_links(panda.parameters(), n, rng)
    q, dq, ddq = random_states(rng, panda.q_lower, panda.q_upper, 200)
    w = observation_matrix(panda.model, panda.data, q, dq, ddq)
    tau = w @ true
    ols = np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0]
    est = physical_estimate(w, tau, base, panda.parameters(), n, prior_weight=1e-3)
    assert est.success, est.message
    assert np.linalg.norm(est.base_values - ols) <= 1e-8 * np.linalg.norm(ols)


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
    # the fit is as good as OLS's up to the prior's small bias
    residual = np.linalg.norm(p["w"] @ est.theta - tau)
    assert residual <= 1.01 * np.linalg.norm(base.base_regressor(p["w"]) @ ols - tau)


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
    assert ols_negative > 0  # the bounds were needed


def test_estimate_is_deterministic_and_invariant_to_uniform_weights(hubo_problem):
    p = hubo_problem
    tau = p["tau"] + 0.1 * np.random.default_rng(11).standard_normal(p["tau"].shape)
    args = (p["w"], tau, p["base"], p["prior"], p["n"])
    first = physical_estimate(*args)
    again = physical_estimate(*args)
    np.testing.assert_array_equal(first.theta, again.theta)
    weighted = physical_estimate(*args, weights=np.full(tau.shape, 3.0))
    np.testing.assert_allclose(weighted.theta, first.theta, rtol=1e-6,
                               atol=1e-9 * np.abs(first.theta).max())


def test_strong_prior_stays_at_the_nominal_and_inconsistent_nominal_is_repaired(hubo_problem):
    p = hubo_problem
    n = p["n"]
    tau = p["tau"] + 0.1 * np.random.default_rng(12).standard_normal(p["tau"].shape)
    strong = physical_estimate(p["w"], tau, p["base"], p["prior"], n, prior_weight=1e6)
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
