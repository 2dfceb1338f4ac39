"""Excite stage: Fourier trajectories, the particle swarm, the excitation problem, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.cli import main as cli_main
from hubo_arm.robot import load_robot
from hubo_arm.stages.excite import run_excite, table3_trajectory
from identification.errors import LimitError
from identification.excitation.check import verify_trajectory
from identification.excitation.criteria import criterion_from_gram, criterion_value
from identification.excitation.feasibility import FeasibleObjective
from identification.excitation.optimiser import optimise_excitation
from identification.excitation.problem import ExcitationLimits, ExcitationProblem
from identification.excitation.pso import CMASearch, cma_polish, local_polish, minimize
from identification.excitation.search import ScaledObjective, race_plan, scale_to_limits
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import observation_matrix
from identification.trajectories.fourier import (
    FourierTrajectory,
    centred_offsets,
    coefficients_from_free,
    free_from_coefficients,
    load_trajectory,
    rest_basis,
)
from tests.conftest import named_robot


@pytest.fixture(scope="module")
def hubo_base(hubo):
    return compute_base_parameters(hubo.model, hubo.q_exc_lower, hubo.q_exc_upper)


def random_trajectory(rng, n=3, harmonics=4, omega=0.7):
    return FourierTrajectory(rng.normal(size=n), rng.normal(size=(harmonics, n)),
                             rng.normal(size=(harmonics, n)), omega)


# --- Fourier series -------------------------------------------------------------------------
def test_eq18_positions_and_analytic_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng)
    t = np.linspace(0.3, 8.0, 57)
    q, qd, qdd = traj.evaluate(t)
    # eq. 18 written out term by term for one joint
    j, w = 1, traj.omega_f
    expected = traj.q0[j] + sum(
        traj.a[k, j] / ((k + 1) * w) * np.sin((k + 1) * w * t)
        - traj.b[k, j] / ((k + 1) * w) * np.cos((k + 1) * w * t) for k in range(traj.harmonics))
    np.testing.assert_allclose(q[:, j], expected, rtol=0, atol=1e-12)
    h = 1e-5
    qp, qdp, _ = traj.evaluate(t + h)
    qm, qdm, _ = traj.evaluate(t - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), rtol=0, atol=1e-7)
    assert traj.period == pytest.approx(2 * math.pi / 0.7)
    assert q.shape == qd.shape == qdd.shape == (57, 3)


def test_rest_basis_gives_rest_at_both_ends_and_spans_the_constraint_null_space():
    rng = np.random.default_rng(2)
    for harmonics in (2, 3, 5, 8):
        basis = rest_basis(harmonics)
        assert basis.shape == (2 * harmonics, 2 * harmonics - 2)
        np.testing.assert_allclose(basis.T @ basis, np.eye(2 * harmonics - 2), atol=1e-12)
        n = 4
        free = rng.normal(size=n * (2 * harmonics - 2))
        a, b = coefficients_from_free(free, basis, n)
        traj = FourierTrajectory(np.zeros(n), a, b, 0.2 * np.pi)
        _, qd, qdd = traj.evaluate(np.array([0.0, traj.period]))
        np.testing.assert_allclose(qd, 0.0, atol=1e-12)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
        np.testing.assert_allclose(free_from_coefficients(a, b, basis), free, atol=1e-12)
        # but it does move in between
        _, qd_mid, _ = traj.evaluate(np.linspace(0, traj.period, 50))
        assert np.abs(qd_mid).max() > 0.1
    # any rest-to-rest coefficient set is reachable (the basis spans the whole null space)
    a = rng.normal(size=(5, 1))
    a -= a.mean()
    b = rng.normal(size=(5, 1))
    k = np.arange(1, 6)[:, None]
    b[0] -= (k * b).sum()
    basis = rest_basis(5)
    a2, b2 = coefficients_from_free(free_from_coefficients(a, b, basis), basis, 1)
    np.testing.assert_allclose(a2, a, atol=1e-12)
    np.testing.assert_allclose(b2, b, atol=1e-12)
    with pytest.raises(ValueError, match="harmonics must be >= 2"):
        rest_basis(1)


def test_centred_offsets_put_the_motion_in_the_middle_of_asymmetric_limits():
    rng = np.random.default_rng(3)
    traj = random_trajectory(rng)
    lower, upper = np.array([-1.0, 0.0, -2.6]), np.array([3.0, 3.1, 0.0])
    t = np.linspace(0, traj.period, 5001)
    q0 = centred_offsets(traj, lower, upper, t)
    q, _, _ = FourierTrajectory(q0, traj.a, traj.b, traj.omega_f).evaluate(t)
    np.testing.assert_allclose(0.5 * (q.max(0) + q.min(0)), 0.5 * (lower + upper), atol=1e-12)


def test_trajectory_file_round_trip_and_clear_errors(tmp_path):
    rng = np.random.default_rng(4)
    traj = random_trajectory(rng)
    path = tmp_path / "traj.json"
    path.write_text(json.dumps({**traj.to_dict(), "joint_names": ["a", "b", "c"]}))
    loaded, data = load_trajectory(path)
    np.testing.assert_array_equal(loaded.a, traj.a)
    np.testing.assert_array_equal(loaded.q0, traj.q0)
    assert data["joint_names"] == ["a", "b", "c"]

    def broken(change, match):
        doc = {**traj.to_dict(), **change}
        for key in [k for k, v in change.items() if v is None]:
            doc.pop(key)
        bad = tmp_path / "bad.json"
        bad.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=match) as info:
            load_trajectory(bad)
        assert "bad.json" in str(info.value) and "\n" not in str(info.value)

    broken({"b": None}, "missing key 'b'")
    broken({"a": [1.0, 2.0, 3.0]}, "'a' must be a list of harmonics")
    broken({"a": [[1.0, 2.0]] * 4}, r"'a' \(4, 2\) and 'b' \(4, 3\) differ in shape")
    broken({"q0": [0.0, 1.0]}, "'q0' has 2 values but 'a' and 'b' have 3 joints")
    broken({"joint_names": ["a", "b"]}, "'joint_names' must list 3 names")
    broken({"q0": [0.0, float("nan"), 1.0]}, "'q0' has non-finite values")
    broken({"omega_f": -1.0}, "'omega_f' must be one positive number")
    broken({"harmonics": 7}, "'harmonics' is 7")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ValueError, match="junk.json: not valid JSON"):
        load_trajectory(tmp_path / "junk.json")
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00{")
    with pytest.raises(ValueError, match="binary.json: not a text"):
        load_trajectory(tmp_path / "binary.json")
    with pytest.raises(ValueError, match="trajectory file not found"):
        load_trajectory(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="omega_f must be positive"):
        FourierTrajectory(np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2)), 0.0)


# --- particle swarm ------------------------------------------------------------------------
def test_pso_finds_the_minimum_of_the_sphere_and_rosenbrock():
    sphere = minimize(lambda x: (x**2).sum(axis=1), -5 * np.ones(6), 5 * np.ones(6),
                      vectorized=True, max_iterations=300, stagnation_iterations=None, rng=1)
    assert sphere.value < 1e-8
    np.testing.assert_allclose(sphere.x, 0.0, atol=1e-4)

    def rosenbrock(x):
        return 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2

    ros = minimize(rosenbrock, [-2.0, -1.0], [2.0, 3.0], max_iterations=400,
                   stagnation_iterations=None, rng=2)
    assert ros.value < 1e-6
    np.testing.assert_allclose(ros.x, [1.0, 1.0], atol=1e-3)
    assert len(ros.history_value) == ros.iterations + 1
    assert all(b <= a for a, b in zip(ros.history_value, ros.history_value[1:], strict=False))


def test_pso_repeats_exactly_with_the_same_seed_and_stays_in_bounds():
    seen = []

    def shifted(x):
        seen.append(x.copy())
        return ((x - 0.3) ** 2).sum(axis=1) + np.sin(5 * x).sum(axis=1)

    lower, upper = -np.ones(4), 2 * np.ones(4)
    runs = [minimize(shifted, lower, upper, vectorized=True, max_iterations=40,
                     particles=20, rng=np.random.default_rng(7)) for _ in range(2)]
    assert runs[0].history_value == runs[1].history_value
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    other = minimize(shifted, lower, upper, vectorized=True, max_iterations=40,
                     particles=20, rng=8)
    assert other.history_value != runs[0].history_value
    points = np.concatenate(seen)
    assert np.all(points >= lower) and np.all(points <= upper)
    assert runs[0].evaluations == 20 * (runs[0].iterations + 1)


def test_pso_feasible_first_constraints_target_and_stagnation():
    # minimise x0^2 + x1^2 subject to x0 >= 1 (optimum (1, 0) on the constraint)
    calls = []

    def objective(x):
        calls.append(1)
        return float(x[0] ** 2 + x[1] ** 2), max(0.0, 1.0 - x[0])

    res = minimize(objective, [-3, -3], [3, 3], max_iterations=300, rng=0,
                   stagnation_iterations=None)
    assert res.feasible and res.violation == 0.0
    np.testing.assert_allclose(res.x, [1.0, 0.0], atol=1e-3)
    assert len(calls) == res.evaluations
    # the progress callback sees every iteration; the target stops early
    states = []
    hit = minimize(lambda x: float((x**2).sum()), -np.ones(3), np.ones(3), target=1e-2,
                   max_iterations=500, rng=0, progress=states.append)
    assert hit.stop_reason == "target" and hit.value <= 1e-2 and hit.iterations < 500
    assert [s.iteration for s in states] == list(range(hit.iterations + 1))
    assert hit.evaluations_to_target == hit.evaluations
    flat = minimize(lambda x: 1.0, -np.ones(2), np.ones(2), max_iterations=500,
                    stagnation_iterations=10, rng=0)
    assert flat.stop_reason == "stagnation" and flat.iterations == 10
    # an impossible constraint: the swarm reports the least violating point
    never = minimize(lambda x: (0.0, 1.0 + float(abs(x[0]))), -np.ones(2), np.ones(2),
                     max_iterations=50, rng=0)
    assert not never.feasible and never.violation >= 1.0
    with pytest.raises(ValueError, match="empty search space"):
        minimize(lambda x: 0.0, [0.0, 1.0], [1.0, 1.0])


def test_cma_polish_finds_the_minimum_of_a_rotated_ill_conditioned_ellipsoid():
    """CMA-ES learns the ellipsoid's axes; the (1, samples) strategy at the same number of
    evaluations does not get near (why the excitation polish uses it)."""
    d = 10
    rotation, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((d, d)))
    hessian = rotation @ np.diag(np.logspace(0, 3, d)) @ rotation.T  # cond 1e3
    centre = np.linspace(-1.0, 1.5, d)
    calls = []

    def ellipsoid(x):
        calls.append(len(x))
        e = x - centre
        return np.einsum("pi,ij,pj->p", e, hessian, e), np.zeros(len(x))

    lower, upper, start = -5 * np.ones(d), 5 * np.ones(d), np.full(d, 4.0)
    value0 = float(ellipsoid(start[None])[0][0])
    calls.clear()
    runs = [cma_polish(ellipsoid, start, value0, 0.0, lower, upper, steps=200, samples=20,
                       rng=np.random.default_rng(5), sigma0=0.1) for _ in range(2)]
    x, value, violation, history = runs[0]
    assert sum(calls) == 2 * 200 * 20  # exactly steps x samples evaluations per run
    assert value < 1e-6 and violation == 0.0
    np.testing.assert_allclose(x, centre, atol=1e-4)
    assert len(history) == 200 and history[-1] == (value, 0.0)
    assert all(b[0] <= a[0] for a, b in zip(history, history[1:], strict=False))
    np.testing.assert_array_equal(runs[1][0], x)  # the same generator: the same search
    _, es_value, _, _ = local_polish(ellipsoid, start, value0, 0.0, lower, upper, steps=200,
                                     samples=20, rng=np.random.default_rng(5), sigma0=0.1)
    assert es_value > 1e3 * value


def test_cma_polish_is_feasible_first_stays_in_the_box_and_keeps_an_unbeaten_start():
    seen = []

    def constrained(x):  # min |x|^2 subject to x0 >= 1: optimum (1, 0, 0) on the boundary
        seen.append(x.copy())
        return (x**2).sum(axis=1), np.maximum(1.0 - x[:, 0], 0.0)

    lower, upper = np.array([-3.0, -3.0, -3.0]), np.array([3.0, 0.5, 3.0])
    start = np.array([-2.0, 0.4, 2.0])  # infeasible
    x, value, violation, _ = cma_polish(constrained, start, 8.16, 3.0, lower, upper,
                                        steps=150, samples=12, rng=np.random.default_rng(0))
    assert violation == 0.0
    np.testing.assert_allclose(x, [1.0, 0.0, 0.0], atol=1e-4)
    assert value == pytest.approx(float((x**2).sum()))
    points = np.concatenate(seen)
    assert np.all(points >= lower) and np.all(points <= upper)
    # nothing beats the start: it is returned as it was
    flat = cma_polish(lambda z: (np.ones(len(z)), np.zeros(len(z))), start, 0.5, 0.0, lower,
                      upper, steps=5, samples=4, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(flat[0], start)
    assert flat[1:3] == (0.5, 0.0)


# --- excitation problem --------------------------------------------------------------------
def hubo_limits(robot, accel=10.0, tau=None):
    return ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper, robot.v_max,
                                  robot.tau_max if tau is None else tau, accel,
                                  robot.joint_names)


def test_problem_criterion_and_torques_match_independent_computations(hubo, hubo_base):
    model = pin.Model(hubo.model)
    model.armature[:] = 0.02  # rnea includes it; the problem must too
    problem = ExcitationProblem(model, hubo_limits(hubo), base=hubo_base, n_samples=60)
    z = problem.initial_swarm(3, np.random.default_rng(0))
    values, violations = problem(z)
    traj = problem.trajectory(z[1])
    q, qd, qdd = traj.evaluate(problem.times)
    data = model.createData()
    w = observation_matrix(model, data, q, qd, qdd)
    wb = hubo_base.base_regressor(w)
    assert values[1] == pytest.approx(np.linalg.cond(wb), rel=1e-8)
    tau = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    tau_problem = (w @ problem.theta).reshape(len(q), -1) + problem.armature * qdd
    np.testing.assert_allclose(tau_problem, tau, atol=1e-10)
    # the fast (Gram) criteria agree with the SVD ones
    for name in ("cond", "cond-scaled", "logdet"):
        assert criterion_from_gram(wb.T @ wb, name, len(q)) == pytest.approx(
            criterion_value(wb, name, len(q)), rel=1e-7)
    scaled = wb / np.linalg.norm(wb, axis=0)
    assert criterion_value(wb, "cond-scaled", len(q)) == pytest.approx(np.linalg.cond(scaled))
    sign, logdet = np.linalg.slogdet(wb.T @ wb / len(q))
    assert criterion_value(wb, "logdet", len(q)) == pytest.approx(-logdet)
    # the initial swarm meets the kinematic limits; centring puts the motion mid-range
    _, qq, _, _ = problem.kinematics(z)
    np.testing.assert_allclose(0.5 * (qq.max(1) + qq.min(1)),
                               np.broadcast_to(problem._centre, (3, 6)), atol=1e-12)


@pytest.mark.parametrize("path", ["batch regressor", "pinocchio"])
@pytest.mark.parametrize("criterion", ["cond", "cond-scaled", "logdet"])
def test_batch_criteria_equal_an_svd_of_the_base_regressor(hubo, hubo_base, criterion, path):
    # the fast path (the batch regressor's base columns, or Pinocchio's gathered into a
    # buffer; chunked Gram, eigenvalues or Cholesky of the whole batch) against an SVD of
    # the base regressor built apart
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=50,
                                criterion=criterion)
    assert problem._batch_regressor is not None
    if path == "pinocchio":
        problem._batch_regressor = None
    z = problem.initial_swarm(4, np.random.default_rng(3))
    z = np.vstack([z, 1e-6 * z[:1]])  # almost still: a near-singular regressor
    values, _ = problem(z)
    _, q, qd, qdd = problem.kinematics(z)
    data = hubo.model.createData()
    for i in range(len(z)):
        w = observation_matrix(hubo.model, data, q[i], qd[i], qdd[i])
        expected = criterion_value(hubo_base.base_regressor(w), criterion, q.shape[1])
        assert values[i] == pytest.approx(expected, rel=1e-10)
    assert values[-1] > 100 * values[:-1].max()  # the still one is far worse
    # the same numbers one particle at a time (no batch effect)
    for i in range(len(z)):
        assert problem(z[i:i + 1])[0][0] == values[i]


@pytest.mark.parametrize("order", ["sorted", "shuffled"])
def test_gram_of_the_reachable_blocks_equals_the_dense_product(order):
    # a branched robot with a free-flyer (rows of 6 dofs per root joint, subtrees of
    # several legs): the rows' supports against the dense Gram of a random state's rows;
    # shuffled columns make the supports non-contiguous (the fancy-index path)
    from identification.excitation.gram import row_supports, sparse_gram, supports_hold

    model = pin.buildSampleModelHumanoidRandom(True)
    data = model.createData()
    rng = np.random.default_rng(5)
    columns = np.arange(10 * (model.njoints - 1))
    if order == "shuffled":
        columns = rng.permutation(columns)
    supports = row_supports(model, columns)
    samples = []
    for _ in range(30):
        q = pin.integrate(model, pin.neutral(model), rng.standard_normal(model.nv))
        sample = pin.computeJointTorqueRegressor(model, data, q, rng.standard_normal(model.nv),
                                                 rng.standard_normal(model.nv))
        assert supports_hold(sample, columns, supports)
        samples.append(sample[:, columns])
    wb = np.stack(samples)  # (samples, nv, c)
    dense = wb.reshape(-1, len(columns)).T @ wb.reshape(-1, len(columns))
    gram = sparse_gram(wb, supports, np.full_like(dense, np.nan))
    assert np.max(np.abs(gram - dense)) <= 1e-13 * np.max(np.abs(dense))
    assert any(s.block is None for s in supports) == (order == "shuffled")
    # a row reaching a column outside its support is caught
    broken = samples[0].copy()
    last = supports[-1]
    outside = np.setdiff1d(np.arange(len(columns)), last.columns)[0]
    broken[last.row, outside] = 1.0
    full = np.zeros((model.nv, 10 * (model.njoints - 1)))
    full[:, columns] = broken
    assert not supports_hold(full, columns, supports)


@pytest.mark.parametrize("path", ["batch regressor", "pinocchio"])
def test_torque_violations_equal_those_of_rnea(hubo, hubo_base, path):
    # torque limits at half the swarm's peak torques: every particle violates; the
    # problem's violations (torques from the base parameters on the batch path) against
    # Pinocchio's rnea with the rotor inertias
    model = pin.Model(hubo.model)
    model.armature[:] = np.linspace(0.01, 0.06, model.nv)
    problem = ExcitationProblem(model, hubo_limits(hubo), base=hubo_base, n_samples=40)
    if path == "pinocchio":
        problem._batch_regressor = None
    z = problem.initial_swarm(4, np.random.default_rng(8))
    _, q, qd, qdd = problem.kinematics(z)
    data = model.createData()
    peaks = np.array([[np.abs(pin.rnea(model, data, q[i, k], qd[i, k], qdd[i, k]))
                       for k in range(q.shape[1])] for i in range(len(z))]).max(axis=1)
    for scale in (0.5, 2.0):
        limits = dataclasses.replace(problem.limits, tau_max=scale * peaks.max(axis=0))
        torque_only = ExcitationProblem(model, limits, base=hubo_base, n_samples=40,
                                        safety=0.0)
        if path == "pinocchio":
            torque_only._batch_regressor = None
        _, violations = torque_only(z)
        expected = np.maximum(peaks / limits.tau_max - 1.0, 0.0).sum(axis=1) \
            + torque_only.kinematic_violation(q, qd, qdd)
        np.testing.assert_allclose(violations, expected, rtol=1e-10, atol=1e-12)
        assert np.all(violations > 0) == (scale < 1)


def test_constraint_checks_catch_violations(hubo, hubo_base):
    limits = hubo_limits(hubo)
    problem = ExcitationProblem(hubo.model, limits, base=hubo_base, n_samples=100)
    z = problem.initial_swarm(1, np.random.default_rng(1))
    _, ok = problem(z)
    assert ok[0] == 0.0
    _, big = problem(3.0 * z)  # three times the motion breaks the position range
    assert big[0] > 0
    traj = problem.trajectory(3.0 * z[0])
    report = verify_trajectory(hubo.model, traj, limits, 1000.0, hubo.joint_names)
    assert not report["feasible"]
    kinds = {v["constraint"] for v in report["violations"]}
    assert kinds & {"position_lower", "position_upper"}
    # a velocity limit below the motion's peak is caught on that joint only
    fine = problem.trajectory(z[0])
    peak = verify_trajectory(hubo.model, fine, limits, 1000.0)["peaks"]["velocity"]
    v_max = limits.v_max.copy()
    v_max[2] = 0.9 * peak[2]
    tight = ExcitationLimits.build(6, limits.q_lower, limits.q_upper, v_max, limits.tau_max,
                                   limits.a_max, hubo.joint_names)
    report = verify_trajectory(hubo.model, fine, tight, 1000.0, hubo.joint_names)
    assert [(v["joint"], v["constraint"]) for v in report["violations"]] == [("LSY", "velocity")]
    _, viol = ExcitationProblem(hubo.model, tight, base=hubo_base, n_samples=100)(z)
    assert viol[0] > 0
    # torques: a limit below the gravity load of the shoulder
    low_tau = ExcitationLimits.build(6, limits.q_lower, limits.q_upper, limits.v_max,
                                     np.full(6, 0.05), limits.a_max, hubo.joint_names)
    _, viol = ExcitationProblem(hubo.model, low_tau, base=hubo_base, n_samples=100)(z)
    assert viol[0] > 0
    report = verify_trajectory(hubo.model, fine, low_tau, 1000.0, hubo.joint_names)
    assert "torque" in {v["constraint"] for v in report["violations"]}
    assert report["rest"]["qd_start"] < 1e-12 and report["rest"]["qdd_end"] < 1e-12


def test_optimised_hubo_trajectory_meets_target_and_every_limit(hubo, hubo_base):
    # properties, not the optimiser's outcome: the paper's target of 130 is met by any
    # scaled initial swarm on HUBO (its candidates start below 40), so the run stops at
    # the first iteration whose best meets it, with a criterion under it
    result = optimise_excitation(
        hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max,
        particles=16, iterations=25, target=130.0, seed=3, base=hubo_base,
        joint_names=hubo.joint_names)
    assert result.target_reached and result.criterion_value < 130.0
    assert result.stop_reason == "target" and result.iterations < 25
    assert result.feasible
    for name, margin in result.margins["margins"].items():
        assert min(margin) >= 0.0, name
    assert result.margins["rate_hz"] >= 1000.0
    # independent check on a dense 1 kHz grid with Pinocchio's rnea
    traj = result.trajectory
    t = np.linspace(0.0, traj.period, 10001)
    q, qd, qdd = traj.evaluate(t)
    assert np.all(q >= hubo.q_exc_lower) and np.all(q <= hubo.q_exc_upper)
    assert np.all(np.abs(qd) <= hubo.v_max) and np.all(np.abs(qdd) <= 10.0)
    data = hubo.model.createData()
    tau = np.array([pin.rnea(hubo.model, data, q[k], qd[k], qdd[k]) for k in range(0, 10001, 7)])
    assert np.all(np.abs(tau) <= hubo.tau_max)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[[0, -1]], 0.0, atol=1e-12)
    # the reported criterion is the plain condition number of the base regressor (eq. 19)
    ts = np.linspace(0.0, traj.period, 200, endpoint=False)
    w = observation_matrix(hubo.model, data, *traj.evaluate(ts))
    assert result.criterion_value == pytest.approx(np.linalg.cond(hubo_base.base_regressor(w)))
    finite = [v for v in result.history if math.isfinite(v)]
    assert all(b <= a for a, b in zip(finite, finite[1:], strict=False))  # best so far
    # same seed, same trajectory
    again = [optimise_excitation(hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                 hubo.tau_max, particles=6, iterations=2, seed=11,
                                 base=hubo_base) for _ in range(2)]
    np.testing.assert_array_equal(again[0].trajectory.a, again[1].trajectory.a)
    assert again[0].history == again[1].history


def test_scale_to_limits_puts_every_joint_at_its_tightest_limit(hubo, hubo_base):
    limits = hubo_limits(hubo)
    problem = ExcitationProblem(hubo.model, limits, base=hubo_base, n_samples=60)
    rng = np.random.default_rng(5)
    z = rng.uniform(problem.lower, problem.upper, size=(5, problem.dim))
    z[:2] *= 0.05  # small motions: scaled up
    z[1, :problem.free_per_joint] = 0.0  # a joint that does not move stays still
    scaled = scale_to_limits(problem, z)
    for i in range(len(z)):  # each row depends on itself alone
        np.testing.assert_array_equal(scale_to_limits(problem, z[i:i + 1])[0], scaled[i])
    assert np.all(np.abs(scaled) <= problem.upper * (1 + 1e-12))  # inside the search box
    per_joint = scaled.reshape(len(z), problem.n, -1)
    original = z.reshape(len(z), problem.n, -1)
    shrink = 1.0 - problem.safety
    for i in range(len(z)):
        q, qd, qdd = problem.trajectory(scaled[i]).evaluate(problem.times)
        ratio = np.max([(q.max(0) - q.min(0)) / ((limits.q_upper - limits.q_lower) * shrink),
                        np.abs(qd).max(0) / (limits.v_max * shrink),
                        np.abs(qdd).max(0) / (limits.a_max * shrink)], axis=0)
        assert np.all(ratio <= 1.0)
        for j in range(problem.n):
            if not np.any(original[i, j]):
                assert not np.any(per_joint[i, j]) and ratio[j] == 0.0
                continue
            factor = per_joint[i, j] / np.where(original[i, j] != 0, original[i, j], np.nan)
            np.testing.assert_allclose(factor, np.nanmean(factor), rtol=1e-12)  # same shape
            at_box = np.max(np.abs(per_joint[i, j]) / problem.upper.reshape(problem.n, -1)[j])
            assert ratio[j] == pytest.approx(1.0, abs=1e-8) or at_box == pytest.approx(1.0)
    # the scaled points meet the kinematic limits: only torques could be violated
    _, violations = ScaledObjective(problem)(z)
    tight = ExcitationLimits.build(hubo.nv, limits.q_lower, limits.q_upper, limits.v_max,
                                   1e6, limits.a_max, hubo.joint_names)
    _, kinematic = ScaledObjective(ExcitationProblem(hubo.model, tight, base=hubo_base,
                                                     n_samples=60))(z)
    np.testing.assert_array_equal(kinematic, 0.0)
    assert np.all(violations >= 0.0)


def test_restarts_share_the_budget_and_keep_the_best_swarm(hubo, hubo_base):
    args = (hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max)
    kw = {"particles": 6, "iterations": 11, "seed": 2, "base": hubo_base,
          "stagnation_iterations": None, "identification_rate": 20.0, "n_samples": 60}
    three = optimise_excitation(*args, restarts=3, polish_fraction=0.0, **kw)
    assert three.evaluations == 6 * 12 and len(three.history) == 12
    assert all(b <= a for a, b in zip(three.history, three.history[1:], strict=False))
    assert three.history[-1] == pytest.approx(three.criterion_value, rel=1e-6)
    # the same three swarms by hand (4 swarm evaluations each): the result is their best
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=60)
    objective = FeasibleObjective(problem, scale_to_limits)
    rng, values = np.random.default_rng(2), []
    for _ in range(3):
        run = minimize(objective, objective.lower, objective.upper, particles=6, max_iterations=3,
                       stagnation_iterations=None, rng=rng,
                       initial=objective.initial_swarm(6, rng), vectorized=True)
        assert run.feasible
        values.append(run.value)
    assert three.criterion_value == pytest.approx(min(values), rel=1e-6)
    assert len(set(values)) == 3  # three different swarms
    # too small a budget for three swarms of two iterations: fewer swarms, same budget
    small = optimise_excitation(*args, restarts=3, polish_fraction=0.0,
                                **{**kw, "iterations": 2})
    assert small.evaluations == 6 * 3
    with pytest.raises(ValueError, match="restarts must be an integer >= 1, got 0"):
        optimise_excitation(*args, restarts=0, **kw)


def test_without_scaling_and_restarts_the_previous_strategy_is_unchanged(hubo, hubo_base):
    """scale_to_limits=False, restarts=1, the evolution strategy on the last 30 %, no
    shrinking towards the rest pose: the swarm then the polish of its best (the
    benchmark's 'before' method), rebuilt from the public pieces."""
    args = (hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max)
    result = optimise_excitation(*args, particles=6, iterations=10, seed=7, base=hubo_base,
                                 n_samples=60, identification_rate=20.0, restarts=1,
                                 scale_to_limits=False, stagnation_iterations=None,
                                 polish_fraction=0.3, polish_method="es",
                                 feasible_first=False)
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=60)
    rng = np.random.default_rng(7)
    swarm = minimize(problem, problem.lower, problem.upper, particles=6, max_iterations=7,
                     stagnation_iterations=None, rng=rng,
                     initial=problem.initial_swarm(6, rng), vectorized=True)
    x, _, _, _ = local_polish(problem, swarm.x, swarm.value, swarm.violation, problem.lower,
                              problem.upper, steps=3, samples=6, rng=rng, sigma0=0.05)
    np.testing.assert_array_equal(result.trajectory.a, problem.trajectory(x).a)
    assert result.evaluations == 6 * 11


def test_default_polish_is_cma_on_the_last_70_percent_of_the_iterations(hubo, hubo_base):
    """One swarm: the scaled swarm, then CMA-ES from its best point for 70 % of the 11
    batches (8) at the same evaluations per iteration, rebuilt from the public pieces."""
    args = (hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max)
    result = optimise_excitation(*args, particles=6, iterations=10, seed=3, base=hubo_base,
                                 n_samples=60, identification_rate=20.0, restarts=1,
                                 stagnation_iterations=None)
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=60)
    objective, rng = FeasibleObjective(problem, scale_to_limits), np.random.default_rng(3)
    swarm = minimize(objective, objective.lower, objective.upper, particles=6, max_iterations=2,
                     stagnation_iterations=None, rng=rng,
                     initial=objective.initial_swarm(6, rng), vectorized=True)
    x, value, _, _ = cma_polish(objective, swarm.x, swarm.value, swarm.violation,
                                objective.lower, objective.upper, steps=8, samples=6, rng=rng,
                                sigma0=0.05)
    # the best point, shrunk as the stage's dense-grid check asks (0.9 per step; whether it
    # must shrink at all depends on where the search lands: BLAS kernels differ by CPU)
    assert 0.05 < result.dense_shrink <= 1.0
    np.testing.assert_allclose(result.trajectory.a, problem.trajectory(
        objective.point(x) * result.dense_shrink).a, rtol=1e-12, atol=0)
    assert result.evaluations == 6 * 11 and result.iterations == 10
    assert value <= swarm.value and result.history[-1] == pytest.approx(value, rel=1e-9)
    es = optimise_excitation(*args, particles=6, iterations=10, seed=3, base=hubo_base,
                             n_samples=60, identification_rate=20.0, restarts=1,
                             stagnation_iterations=None, polish_method="es")
    assert es.evaluations == 6 * 11 and not np.array_equal(es.trajectory.a,
                                                            result.trajectory.a)


def test_polish_race_polishes_the_best_two_swarms_then_only_the_leader(hubo, hubo_base):
    """3 swarms; the best points of the best two start a CMA search each, taking turns for
    3 iterations each; then the search with the better point alone for the other 9
    iterations: rebuilt by hand, with every evaluation counted."""
    assert race_plan(15, 2, 0.2) == (2, 3) and race_plan(3, 2, 0.14) == (2, 1)
    assert race_plan(1, 2, 0.14) == (1, 0) and race_plan(0, 2, 0.14) == (1, 0)
    assert race_plan(15, 8, 0.2) == (5, 3)  # no more starts than the budget holds
    args = (hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max)
    kw = {"particles": 6, "iterations": 20, "seed": 5, "base": hubo_base, "n_samples": 60,
          "identification_rate": 20.0, "stagnation_iterations": None, "restarts": 3}
    result = optimise_excitation(*args, polish_race=2, polish_race_fraction=0.2, **kw)
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=60)
    objective, rng = FeasibleObjective(problem, scale_to_limits), np.random.default_rng(5)
    runs = [minimize(objective, objective.lower, objective.upper, particles=6, max_iterations=1,
                     stagnation_iterations=None, rng=rng,
                     initial=objective.initial_swarm(6, rng), vectorized=True)
            for _ in range(3)]  # 6 batches of the 21: 15 for the polish
    assert all(run.feasible for run in runs) and len({run.value for run in runs}) == 3
    worst = int(np.argmax([run.value for run in runs]))
    starts = [run for i, run in enumerate(runs) if i != worst]  # the best two, in run order
    searches = [CMASearch(run.x, run.value, run.violation, objective.lower, objective.upper,
                          samples=6, sigma0=0.05) for run in starts]
    for _ in range(3):
        for search in searches:
            search.tell(*objective(search.ask(rng)))
    leader = min(searches, key=lambda search: search.best_value)
    for _ in range(9):
        leader.tell(*objective(leader.ask(rng)))
    assert problem.evaluations - objective.shrink_evaluations == result.evaluations == 6 * 21
    assert result.iterations == 20 and len(result.history) == 21
    np.testing.assert_array_equal(
        result.trajectory.a, problem.trajectory(objective.point(leader.best_x)).a)
    assert result.history[-1] == leader.best_value <= min(run.value for run in runs)
    assert all(b <= a for a, b in zip(result.history, result.history[1:], strict=False))
    # the race's batches split over two processes: the same search, bit for bit
    two = optimise_excitation(*args, polish_race=2, polish_race_fraction=0.2, jobs=2, **kw)
    np.testing.assert_array_equal(two.trajectory.a, result.trajectory.a)
    assert two.history == result.history
    # without the race (one start): a different search, the same evaluations
    single = optimise_excitation(*args, polish_race=1, **kw)
    assert single.evaluations == 6 * 21
    assert not np.array_equal(single.trajectory.a, result.trajectory.a)


@pytest.mark.parametrize("criterion", ["cond-scaled", "logdet"])
def test_other_criteria_optimise_and_are_reported_by_svd(hubo, hubo_base, criterion):
    result = optimise_excitation(
        hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max,
        particles=8, iterations=4, criterion=criterion, seed=0, base=hubo_base)
    assert result.feasible and result.criterion == criterion
    traj = result.trajectory
    ts = np.linspace(0.0, traj.period, 200, endpoint=False)
    wb = hubo_base.base_regressor(observation_matrix(hubo.model, hubo.model.createData(),
                                                     *traj.evaluate(ts)))
    assert result.criterion_value == pytest.approx(criterion_value(wb, criterion, 200))
    assert result.history[-1] == pytest.approx(result.criterion_value, rel=1e-6)


def test_bad_input_gets_clear_errors(hubo, hubo_base, tmp_path):
    args = (hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max)
    with pytest.raises(ValueError, match="period must be positive"):
        optimise_excitation(*args, period=0.0, base=hubo_base)
    with pytest.raises(ValueError, match="period must be positive"):
        optimise_excitation(*args, period=-3.0, base=hubo_base)
    with pytest.raises(ValueError, match="harmonics must be an integer >= 1"):
        optimise_excitation(*args, harmonics=0, base=hubo_base)
    with pytest.raises(ValueError, match="harmonics must be >= 2"):
        optimise_excitation(*args, harmonics=1, base=hubo_base)
    with pytest.raises(ValueError, match="unknown criterion 'aopt'"):
        optimise_excitation(*args, criterion="aopt", base=hubo_base)
    with pytest.raises(ValueError, match="unknown excitation setting 'particle' "):
        optimise_excitation(*args, particle=3, base=hubo_base)
    with pytest.raises(ValueError, match="polish_fraction must be in"):
        optimise_excitation(*args, polish_fraction=1.0, base=hubo_base)
    with pytest.raises(ValueError, match="unknown polish method 'nelder' "):
        optimise_excitation(*args, polish_method="nelder", base=hubo_base)
    with pytest.raises(ValueError, match="polish_race must be an integer >= 1, got 0"):
        optimise_excitation(*args, polish_race=0, base=hubo_base)
    with pytest.raises(ValueError, match="polish_race_fraction must be in"):
        optimise_excitation(*args, polish_race_fraction=0.7, base=hubo_base)
    upper = hubo.q_exc_upper.copy()
    upper[3] = hubo.q_exc_lower[3]
    with pytest.raises(ValueError, match="infeasible limits: LEP position limits are empty"):
        optimise_excitation(hubo.model, hubo.q_exc_lower, upper, hubo.v_max, hubo.tau_max,
                            joint_names=hubo.joint_names, base=hubo_base)
    with pytest.raises(ValueError, match="infeasible limits: .* a_max must be positive"):
        optimise_excitation(*args, accel_max=0.0, base=hubo_base)
    # limits no trajectory can meet: the shoulder cannot even hold the arm against gravity
    weak = load_robot("hubo_arm")
    weak.tau_max = np.full(6, 0.01)
    with pytest.raises(LimitError, match="no feasible rest pose: .* LSR needs [0-9.]+ N m to "
                       "hold the arm still there, above its limit 0.01 N m") as caught:
        run_excite(weak, tmp_path / "t.json", particles=8, iterations=5, plot=False)
    assert caught.value.joint == "LSR" and caught.value.limit == pytest.approx(0.01)
    assert not (tmp_path / "t.json").exists()


# --- stage and CLI -------------------------------------------------------------------------
def test_cli_excite_writes_a_valid_trajectory_file(tmp_path, capsys):
    out = tmp_path / "traj.json"
    code = cli_main(["excite", "--particles", "10", "--iterations", "3", "--seed", "1",
                     "--quiet", "--json", "--out", str(out)])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    traj, doc = load_trajectory(out)
    for key in ("robot", "joint_names", "harmonics", "omega_f", "q0", "a", "b", "criterion",
                "criterion_value", "margins", "history", "paper_table3", "limits"):
        assert key in doc, key
    assert doc["robot"] == "hubo_arm" and len(doc["joint_names"]) == 6
    assert doc["harmonics"] == 5 and doc["omega_f"] == pytest.approx(0.2 * np.pi)
    assert np.array(doc["a"]).shape == (5, 6)
    assert doc["criterion"] == "cond" and doc["criterion_value"] < 130.0
    assert doc["margins"]["feasible"] and summary["feasible"]
    assert doc["paper_table3"]["criteria"]["cond"] > 0
    assert (tmp_path / "traj.png").stat().st_size > 10_000
    _, qd, qdd = traj.evaluate([0.0, traj.period])
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)


def test_paper_table3_preset_is_written_in_chain_order(hubo, tmp_path):
    from hubo_arm.hubo.paper import table3_coefficients

    summary = run_excite(hubo, tmp_path / "t3.json", preset="paper-table3", plot=False)
    traj, doc = load_trajectory(tmp_path / "t3.json")
    a, b = table3_coefficients()
    np.testing.assert_array_equal(traj.a, a)
    np.testing.assert_array_equal(traj.b, b)
    assert doc["preset"] == "paper-table3" and doc["rest_to_rest"] is False
    np.testing.assert_allclose(traj.q0, table3_trajectory(hubo).q0)
    assert summary.criterion_value == pytest.approx(doc["paper_table3"]["criteria"]["cond"])


@pytest.mark.parametrize("argv, message", [
    (["--period", "0"], "period must be positive"),
    (["--harmonics", "0"], "harmonics must be an integer >= 1"),
    (["--criterion", "foo"], "unknown criterion 'foo'"),
    (["--preset", "nope"], "unknown preset 'nope'"),
    (["--accel-limit", "-1"], "acceleration limit must be positive"),
    (["--target-cond", "-1"], "target_cond must be >= 0"),
    (["--max-cond", "0.5"], "max_cond must be > 1"),
    (["--samples", "100000000"], "n_samples 100000000: the regressor would have"),
    (["--particles", "100000000"], "particles: the swarm's sampled signals would have"),
    (["--period", "1e6"], "period 1e+06 s: the 100 Hz identification grid would have"),
    (["--min-distance", "-0.01"], "min_distance must be between 0 and 1 m, got -0.01"),
    (["--jobs", "0"], "jobs must be an integer >= 1"),
    (["--restarts", "0"], "restarts must be an integer >= 1, got 0"),
    (["--obstacles", "/no/such/obstacles.json"], "obstacles.json: obstacle file not found"),
    (["--obstacles", "/dev/null", "--no-collision"], "/dev/null: not valid JSON"),
    # 1 ms period: 200 samples of an almost still robot, a near-singular regressor
    (["--period", "1e-3", "--particles", "4", "--iterations", "1", "--no-plot"],
     "base regressor is near-singular: condition number"),
])
def test_cli_bad_arguments_give_one_line_and_exit_2(tmp_path, capsys, argv, message):
    code = cli_main(["excite", "--quiet", *argv, "--out", str(tmp_path / "x.json")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("hubo-arm: error:") and message in err and "\n" not in err
    assert not (tmp_path / "x.json").exists()


def test_plot_suffix_cannot_overwrite_the_trajectory(tmp_path, capsys):
    out = tmp_path / "x.png"
    code = cli_main(["excite", "--quiet", "--preset", "paper-table3", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "give a name ending in .json" in err
    assert not out.exists()


def test_same_seed_writes_the_same_bytes_and_no_timings(hubo, tmp_path):
    kw = dict(particles=6, iterations=2, seed=3, plot=False, target_cond=0.0)
    first = run_excite(hubo, tmp_path / "a.json", **kw)
    run_excite(hubo, tmp_path / "b.json", **kw)
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    doc = json.loads((tmp_path / "a.json").read_text())
    assert "wall_time" not in doc and "time_to_target" not in doc
    assert first.wall_time > 0  # timings stay in the returned result
    assert doc["condition_number"] == pytest.approx(first.condition_number)
    assert 1 < doc["condition_number"] <= doc["max_cond"]


# --- collision-free excitation (issue 15) and parallel evaluation (issue 12) ---------------
from identification.excitation.collision import (  # noqa: E402
    build_collision_checker,
    load_obstacles,
)


@pytest.fixture(scope="module")
def hubo_checker(hubo):
    return build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.02)


def test_collision_pairs_skip_adjacent_bodies_and_list_the_neutral_overlaps(hubo, hubo_checker):
    checker = hubo_checker
    body = {g.name: g.parentJoint for g in hubo.collision_model.geometryObjects}
    for a, b in checker.pair_names:
        ja, jb = body[a], body[b]
        assert ja != jb and hubo.model.parents[ja] != jb and hubo.model.parents[jb] != ja
    # the torso against the hand is checked; the torso against the first link is not
    assert ("torso_0", "Body_palm_0") in checker.pair_names
    assert not any("Body_LSP" in a + b and "torso" in a + b for a, b in checker.pair_names)
    # the shoulder housing overlaps the upper arm at q = 0: excluded, with its distance
    [excluded] = checker.excluded
    assert excluded["pair"] == ["Body_LSP_0", "Body_LSY_0"] and excluded["distance"] < 0
    assert "neutral" in excluded["reason"]
    assert checker.n_pairs > 20 and checker.clearances(np.zeros((1, 6)))[0] > 0


def test_pairs_closer_than_the_minimum_at_rest_keep_half_their_rest_distance(hubo):
    # at 8 cm some HUBO pairs are closer than D at q = 0: their threshold is half the
    # distance there (measured here with Pinocchio's own distances), the others keep D
    checker = build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.08)
    at_rest = dict(zip(checker.pair_names, checker.distances(np.zeros((1, 6)))[0], strict=True))
    reduced = {tuple(entry["pair"]): entry for entry in checker.reduced}
    assert reduced
    for pair, threshold in zip(checker.pair_names, checker.thresholds, strict=True):
        if pair in reduced:
            assert at_rest[pair] < 0.08
            assert threshold == pytest.approx(0.5 * at_rest[pair], abs=2e-6)
            assert reduced[pair]["threshold"] == threshold
        else:
            assert at_rest[pair] >= 0.08 and threshold == 0.08


def through_torso(hubo):
    """Elbow bent 90 deg, the shoulder yaw swinging the forearm from in front of the chest
    (clear) to across it (through the torso) and back: eq. 18 with one harmonic on LSY."""
    clear = np.radians([0.0, 0.0, 0.0, -90.0, 0.0, 0.0])
    inside = np.radians([0.0, 0.0, -90.0, -90.0, 0.0, 0.0])
    omega = 2 * np.pi / 10.0
    a, b = np.zeros((2, 6)), np.zeros((2, 6))
    b[0] = omega * (clear - inside) / 2  # q(0) = inside, q(T/2) = clear
    return FourierTrajectory((clear + inside) / 2, a, b, omega)


def test_shortfall_equals_exact_distances_with_pairs_close_from_the_first_sample(hubo,
                                                                               hubo_base):
    # at 8 cm several pairs are within threshold + grid margin at the first sample: they
    # get exact distances at every sample, the margin check covers the others
    checker = build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.08)
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=40)
    _, q, _, _ = problem.kinematics(problem.initial_swarm(4, np.random.default_rng(0)))
    for x in q:
        gaps = (checker.thresholds + checker.grid_margin) - checker.distances(x)
        shortfall = checker.shortfall(x)
        assert shortfall > 0.0
        assert shortfall == pytest.approx(gaps.max(), abs=2e-6)  # GJK tolerance 1e-6 m
        assert checker.shortfall(x) == shortfall  # depends on the trajectory alone
    assert all(checker.geometry_data.activeCollisionPairs)  # left-out pairs restored


def test_dense_check_refuses_a_trajectory_through_the_torso_naming_the_pair(hubo, hubo_checker,
                                                                            hubo_base):
    traj = through_torso(hubo)
    limits = ExcitationLimits.build(6, hubo.q_lower, hubo.q_upper, hubo.v_max, hubo.tau_max,
                                    10.0, hubo.joint_names)
    report = verify_trajectory(hubo.model, traj, limits, 500.0, hubo.joint_names,
                               collision=hubo_checker)
    assert not report["feasible"]
    [violation] = report["violations"]
    assert violation["constraint"] == "distance" and "torso_0" in violation["pair"]
    assert violation["joint"] == " / ".join(violation["pair"])
    assert violation["distance"] < 0 and 0.0 <= violation["time"] <= 10.0
    closest = report["collision"]["closest"]
    assert closest["distance"] == pytest.approx(violation["distance"])
    # at the reported time, that pair is that deep (independent geometry, pair by pair)
    q_at, _, _ = traj.evaluate(np.array([violation["time"]]))
    assert independent_min_distance(hubo, [tuple(violation["pair"])], q_at)[0] == pytest.approx(
        violation["distance"], abs=1e-9)
    # the stage's refusal names the pair, the distance and the time
    from hubo_arm.stages.excite import _describe_worst

    message = _describe_worst(report)
    assert violation["pair"][0] in message and violation["pair"][1] in message
    assert f"t = {violation['time']:.3f} s" in message and "minimum 0.02 m" in message
    # the same trajectory without the checker passes every other limit
    assert verify_trajectory(hubo.model, traj, limits, 500.0)["feasible"]
    # the swarm's objective sees it too: a rest-to-rest swing of the shoulder yaw about
    # -45 deg (+-91 deg), the elbow at -90 deg (limits centred there)
    centre = np.radians([0.0, 0.0, -45.0, -90.0, 0.0, 0.0])
    wide = ExcitationLimits.build(6, centre - 2.0, centre + 2.0, hubo.v_max, hubo.tau_max, 10.0)
    problem = ExcitationProblem(hubo.model, wide, base=hubo_base, harmonics=2, n_samples=50,
                                collision=hubo_checker)
    a, b = np.zeros((2, 6)), np.zeros((2, 6))
    b[:, 2] = [1.0, -0.5]  # sum_k a_k = sum_k k b_k = 0: at rest at both ends
    z = free_from_coefficients(a, b, problem.basis)[None]
    _, q, _, _ = problem.kinematics(z)
    assert q[0, :, 2].min() < np.radians(-130)
    _, with_distance = problem(z)
    assert hubo_checker.violation(q[0]) > 0
    problem.collision = None
    _, without = problem(z)
    assert with_distance[0] == pytest.approx(without[0] + hubo_checker.violation(q[0]))


def independent_min_distance(robot, pairs, q):
    """Smallest distance over the named pairs at every row of q, with a geometry model
    built afresh from the URDF and pin.computeDistance pair by pair."""
    gm = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path), pin.GeometryType.COLLISION,
                               package_dirs=robot.package_dirs)
    index = {g.name: i for i, g in enumerate(gm.geometryObjects)}
    for a, b in pairs:
        gm.addCollisionPair(pin.CollisionPair(index[a], index[b]))
    data, gd = robot.model.createData(), pin.GeometryData(gm)
    out = np.empty(len(q))
    for k, qk in enumerate(q):
        pin.forwardKinematics(robot.model, data, qk)
        pin.updateGeometryPlacements(robot.model, data, gm, gd)
        out[k] = min(pin.computeDistance(gm, gd, p).min_distance for p in range(len(pairs)))
    return out


def test_optimised_trajectory_keeps_the_minimum_distance_on_a_dense_grid(hubo, hubo_base):
    checker = build_collision_checker(hubo.model, hubo.collision_model, min_distance=0.03)
    result = optimise_excitation(
        hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max, hubo.tau_max,
        particles=12, iterations=10, seed=1, base=hubo_base, collision=checker,
        identification_rate=50.0,
        joint_names=hubo.joint_names)
    assert result.feasible
    t = np.linspace(0.0, result.trajectory.period, 2501) + 0.0013  # off the swarm's grid
    q, _, _ = result.trajectory.evaluate(t)
    distance = independent_min_distance(hubo, checker.pair_names, q)
    assert distance.min() >= 0.03 - 1e-9
    closest = result.margins["collision"]["closest"]
    assert closest["distance"] >= 0.03 and closest["distance"] <= distance.min() + 2e-3
    # (that the swarm's objective sees a collision at all is a property of its own, checked
    # on a trajectory through the torso: where an unconstrained run happens to end up is an
    # optimiser outcome, which differs between CPUs)


def test_obstacles_from_the_json_file_are_where_it_says(hubo, tmp_path):
    path = tmp_path / "obstacles.json"
    path.write_text(json.dumps({"obstacles": [
        {"name": "table", "type": "box", "size": [0.4, 0.6, 0.02],
         "position": [0.45, 0.2, -0.35]},
        {"name": "lamp", "type": "sphere", "radius": 0.05, "position": [0.3, 0.5, 0.1]},
        {"name": "floor", "type": "halfspace", "normal": [0, 0, 2], "offset": -1.6},
    ]}))
    obstacles = load_obstacles(path)
    assert [o.kind for o in obstacles] == ["box", "sphere", "halfspace"]
    # a 1 cm ball held at a known point of the palm frame
    frame = hubo.model.getFrameId("Body_palm")
    ball = pin.GeometryObject("probe", hubo.model.frames[frame].parentJoint, frame,
                              hubo.model.frames[frame].placement, coal.Sphere(0.01))
    gm = pin.GeometryModel()
    gm.addGeometryObject(ball)
    checker = build_collision_checker(hubo.model, gm, min_distance=0.0, obstacles=obstacles)
    assert [p[1] for p in checker.pair_names] == ["table", "lamp", "floor"]
    q = np.radians([[0.0, 30.0, 0.0, -60.0, 0.0, 0.0], [-90.0, 10.0, 20.0, -30.0, 0.0, 0.0]])
    data = hubo.model.createData()
    for qk in q:
        pin.framesForwardKinematics(hubo.model, data, qk)
        x, y, z = data.oMf[frame].translation
        box = np.linalg.norm(np.maximum(np.abs([x - 0.45, y - 0.2, z + 0.35])
                                        - [0.2, 0.3, 0.01], 0.0))
        expected = [box - 0.01, np.linalg.norm([x - 0.3, y - 0.5, z - 0.1]) - 0.05 - 0.01,
                    (z + 0.8) - 0.01]
        np.testing.assert_allclose(checker.distances(qk[None])[0], expected, atol=1e-6)
    assert checker.distances(q).shape == (2, 3)


@pytest.mark.parametrize("doc, message", [
    ({"obstacle": []}, "expected a list under the key 'obstacles'"),
    ({"obstacles": [{"type": "cone"}]}, "obstacle 0: unknown type 'cone'"),
    ({"obstacles": [{"name": "t", "type": "box", "size": [1, 1], "position": [0, 0, 0]}]},
     "obstacle 't': 'size' must be a list of 3 numbers"),
    ({"obstacles": [{"name": "t", "type": "box", "size": [1, -1, 1], "position": [0, 0, 0]}]},
     "obstacle 't': 'size' must be positive"),
    ({"obstacles": [{"name": "s", "type": "sphere", "position": [0, 0, 0]}]},
     "obstacle 's': missing key 'radius'"),
    ({"obstacles": [{"name": "f", "type": "halfspace", "normal": [0, 0, 0], "offset": 0}]},
     "obstacle 'f': 'normal' must not be zero"),
])
def test_bad_obstacle_files_get_one_line_errors(tmp_path, doc, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message) as info:
        load_obstacles(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_two_jobs_give_bit_identical_trajectories(hubo, hubo_base):
    checker = build_collision_checker(hubo.model, hubo.collision_model)
    runs = [optimise_excitation(hubo.model, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                hubo.tau_max, particles=9, iterations=5, seed=4, base=hubo_base,
                                collision=checker, identification_rate=20.0, jobs=jobs)
            for jobs in (1, 2)]
    for name in ("q0", "a", "b"):
        np.testing.assert_array_equal(getattr(runs[0].trajectory, name),
                                      getattr(runs[1].trajectory, name))
    assert runs[0].history == runs[1].history
    assert runs[0].history_violation == runs[1].history_violation
    assert runs[0].evaluations == runs[1].evaluations == 9 * 6
    assert runs[0].margins == runs[1].margins  # the dense-grid check ran in the workers
    # a particle's numbers do not depend on the batch it is evaluated in
    problem = ExcitationProblem(hubo.model, hubo_limits(hubo), base=hubo_base, n_samples=40,
                                collision=checker)
    z = problem.initial_swarm(7, np.random.default_rng(0))
    values, violations = problem(z)
    for part in (slice(0, 1), slice(2, 7), slice(3, 5)):
        v, h = problem(z[part])
        np.testing.assert_array_equal(v, values[part])
        np.testing.assert_array_equal(h, violations[part])
    # a distance does not depend on the configurations computed before it (no GJK guess
    # cached between queries), so neither on the batch nor on the worker
    q_all = problem.kinematics(z[:2])[1].reshape(-1, hubo.nv)
    np.testing.assert_array_equal(checker.distances(q_all[37:])[0], checker.distances(q_all)[37])
    # the dense-grid distances split over the workers: the checker's own numbers
    from identification.compute.blas import blas_threads

    q_dense = problem.kinematics(z[:2])[1].reshape(-1, hubo.nv)
    threads = blas_threads()
    with problem.parallel(2):
        np.testing.assert_array_equal(problem.collision_distances(q_dense),
                                      checker.distances(q_dense))
        # this process evaluates a chunk too: its BLAS at one thread meanwhile
        assert all(count == 1 for count in blas_threads().values())
    assert blas_threads() == threads
    # where processes are spawned (no fork), the problem travels by pickle: same numbers
    import pickle

    copy = pickle.loads(pickle.dumps(problem))
    v, h = copy(z)
    np.testing.assert_array_equal(v, values)
    np.testing.assert_array_equal(h, violations)


def test_cli_excite_keeps_clear_of_the_obstacles_of_the_file(tmp_path, capsys, hubo):
    obstacles = tmp_path / "table.json"
    obstacles.write_text(json.dumps({"obstacles": [
        {"name": "table", "type": "box", "size": [0.6, 0.8, 0.04],
         "position": [0.35, 0.25, -0.45]}]}))
    out = tmp_path / "traj.json"
    code = cli_main(["excite", "--particles", "8", "--iterations", "3", "--seed", "2",
                     "--target-cond", "0", "--obstacles", str(obstacles), "--min-distance",
                     "0.03", "--jobs", "2", "--no-plot", "--quiet", "--json", "--out",
                     str(out)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["jobs"] == 2
    traj, doc = load_trajectory(out)
    record = doc["collision"]
    assert record["min_distance"] == 0.03 and record["obstacles"][0]["name"] == "table"
    assert ["Body_palm_0", "table"] in record["pairs"]
    assert ["Body_LSP_0", "Body_LSY_0"] in [e["pair"] for e in record["excluded"]]
    assert doc["inputs"][0]["path"] == str(obstacles) and len(doc["inputs"][0]["sha256"]) == 64
    assert record["closest"]["distance"] >= 0.03 and doc["margins"]["feasible"]
    # independently: the palm stays 3 cm above the table top over the whole period
    t = np.linspace(0.0, traj.period, 3001)
    q, _, _ = traj.evaluate(t)
    checker = hubo.collision_checker(0.03, load_obstacles(obstacles))
    table = [i for i, p in enumerate(checker.pair_names) if p[1] == "table"]
    assert checker.distances(q)[:, table].min() >= 0.03 - 1e-9


def test_collision_geometry_of_a_urdf_loads_with_meshes_as_convex_hulls():
    from identification.excitation.collision import load_collision_model

    ur5 = named_robot("ur5")
    geometry = load_collision_model(ur5.model, ur5.urdf_path, ur5.package_dirs)
    assert geometry.ngeoms == ur5.collision_model.ngeoms
    kinds = {type(g.geometry).__name__ for g in geometry.geometryObjects}
    assert "BVHModelOBBRSS" not in kinds and "Convex" in kinds
    # a hull contains its mesh: distances to the base are never larger than the mesh's
    checker = build_collision_checker(ur5.model, geometry, min_distance=0.0)
    meshes = ur5.collision_model.copy()
    meshes.removeAllCollisionPairs()
    index = {g.name: i for i, g in enumerate(meshes.geometryObjects)}
    for a, b in checker.pair_names:
        meshes.addCollisionPair(pin.CollisionPair(index[a], index[b]))
    q = np.random.default_rng(5).uniform(-2.0, 2.0, size=(3, 6))
    data, gd = ur5.model.createData(), pin.GeometryData(meshes)
    for k, qk in enumerate(q):
        pin.computeDistances(ur5.model, data, meshes, gd, qk)
        mesh = np.array([r.min_distance for r in gd.distanceResults])
        hull = checker.distances(qk[None])[0]
        clear = mesh > 1e-6  # (a mesh pair in contact reports 0, a hull pair its depth)
        assert np.all(hull[clear] <= mesh[clear] + 1e-9), k
    with pytest.raises(ValueError, match="cannot load its collision geometry"):
        load_collision_model(ur5.model, "/no/such.urdf")


def test_a_trajectory_identify_would_refuse_is_warned_about_naming_the_joint(hubo, capsys):
    from hubo_arm.stages.excite import warn_if_identify_refuses
    from identification.estimation.estimators import check_conditioning
    from identification.excitation.check import trajectory_regressor
    from identification.regressor.observation import ColumnSet

    columns = ColumnSet(friction=True, armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    table3 = table3_trajectory(hubo)
    assert warn_if_identify_refuses(hubo, base, table3, columns) is None
    a, b = np.array(table3.a), np.array(table3.b)
    a[:, 5] = 0.0
    b[:, 5] = 0.0  # LWP never moves: its friction and rotor inertia get no signal
    still = FourierTrajectory(np.array(table3.q0), a, b, table3.omega_f)
    message = warn_if_identify_refuses(hubo, base, still, columns)
    assert message is not None and "identify will refuse" in message and "_6" in message
    assert capsys.readouterr().err.count("hubo-arm: warning:") == 1
    w = trajectory_regressor(hubo.model, base, still, 200, columns)
    with pytest.raises(ValueError, match="rank deficient|ill-conditioned"):  # the oracle
        check_conditioning(w, names=base.names)


def test_a_condition_number_accepted_only_with_unit_columns_is_warned_about(
        hubo, capsys, monkeypatch):
    import hubo_arm.stages.excite as excite_stage
    from identification.estimation.estimators import equilibrated_condition
    from identification.excitation.check import trajectory_regressor
    from identification.regressor.observation import ColumnSet
    from identification.streaming.reduced_estimators import scaled_condition
    from identification.streaming.reduction import reduce_dense

    columns = ColumnSet(friction=True, armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    table3 = table3_trajectory(hubo)
    w = trajectory_regressor(hubo.model, base, table3, 200, columns)
    s = np.linalg.svd(w, compute_uv=False)
    raw, unit = s[0] / s[-1], equilibrated_condition(w)
    assert unit < 0.5 * raw  # the units make part of Table III's condition number
    limit = float(np.sqrt(raw * unit))  # between the two: identify accepts and warns
    monkeypatch.setattr(excite_stage, "DEFAULT_MAX_CONDITION", limit)
    message = excite_stage.warn_if_identify_refuses(hubo, base, table3, columns)
    assert message is not None and "accepts it only because with unit columns" in message
    assert capsys.readouterr().err.count("hubo-arm: warning:") == 1
    rng = np.random.default_rng(0)
    system = reduce_dense(w, rng.standard_normal(w.shape[0]), hubo.nv)
    scaled, weakest = scaled_condition(system, list(base.names))
    assert scaled == pytest.approx(unit, rel=1e-8) and weakest
