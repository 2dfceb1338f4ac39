"""Feasibility first (identification.excitation.feasibility): the rest pose, candidates
shrunk towards it, a feasible trajectory at any budget; and the excitation criterion over
the columns identify fits (friction, offset, rotor inertia)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.stages.excite import run_excite
from identification.errors import LimitError
from identification.excitation.check import dense_times
from identification.excitation.criteria import criterion_value
from identification.excitation.feasibility import (
    FeasibleObjective,
    check_pose,
    choose_rest_pose,
)
from identification.excitation.problem import ExcitationLimits, ExcitationProblem
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.trajectories.fourier import load_trajectory
from tests.conftest import named_robot


def limits_of(robot, a_max=10.0):
    return ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper, robot.v_max,
                                  robot.tau_max, a_max, robot.joint_names)


@pytest.mark.parametrize("name", ["ur5", "talos_left_arm", "baxter_left_arm"])
def test_one_iteration_gives_a_trajectory_within_every_limit(name, tmp_path):
    """The issue's arms that found nothing on small budgets (UR5's base and upper arm,
    TALOS's torque, Baxter's middle pose too close): one iteration of a small swarm writes
    a trajectory that an independent check passes on a 500 Hz grid: positions, velocities
    and accelerations against the limits, rnea's torques, Pinocchio's distances."""
    robot = named_robot(name)
    out = tmp_path / "traj.json"
    summary = run_excite(robot, out, iterations=1, particles=8, plot=False, jobs=1)
    assert summary.feasible
    traj, doc = load_trajectory(out)
    t = dense_times(traj.period, 500.0)
    q, qd, qdd = traj.evaluate(t)
    lim = doc["limits"]
    assert np.all(q >= np.array(lim["q_lower"]) - 1e-9)
    assert np.all(q <= np.array(lim["q_upper"]) + 1e-9)
    assert np.all(np.abs(qd) <= np.array(lim["v_max"]) + 1e-9)
    assert np.all(np.abs(qdd) <= np.array(lim["a_max"]) + 1e-9)
    data = robot.model.createData()
    tau = np.array([pin.rnea(robot.model, data, *x) for x in zip(q, qd, qdd, strict=True)])
    assert np.all(np.abs(tau) <= np.array(lim["tau_max"]) + 1e-9)
    checker = robot.collision_checker()
    assert np.min(checker.distances(q[::5]) - checker.thresholds) >= -1e-6
    assert np.ptp(q, axis=0).max() > 0.05  # it moves
    assert len(doc["rest_pose"]) == robot.nv


def test_rest_pose_is_the_middle_when_feasible_else_a_feasible_pose_near_it(hubo):
    limits = limits_of(hubo)
    checker = hubo.collision_checker()
    middle = 0.5 * (limits.q_lower + limits.q_upper)
    np.testing.assert_array_equal(choose_rest_pose(hubo.model, limits, checker, 0.01), middle)
    # a minimum distance the middle does not keep (at 8 cm): another pose, which does
    tight = hubo.collision_checker(0.08)
    assert not check_pose(hubo.model, limits, middle, tight, 0.01, margin=True).feasible
    rest = choose_rest_pose(hubo.model, limits, tight, 0.01)
    assert check_pose(hubo.model, limits, rest, tight, 0.01, margin=True).feasible
    distances = tight.distances(rest[None])[0]
    assert np.all(distances >= tight.thresholds)  # Pinocchio's distances, apart
    # the torque that holds the arm still there (rnea), within the limits
    tau = pin.rnea(hubo.model, hubo.model.createData(), rest, np.zeros(6), np.zeros(6))
    assert np.all(np.abs(tau) <= 0.98 * limits.tau_max)
    # no pose can hold the arm: one line naming the joint and the torques
    weak = ExcitationLimits.build(6, limits.q_lower, limits.q_upper, limits.v_max,
                                  np.full(6, 0.01), 10.0, hubo.joint_names)
    with pytest.raises(LimitError, match="no feasible rest pose: at the middle of the limits "
                       r"(LSP|LSR|LSY|LEP|LWY|LWP) needs [0-9.]+ N m") as caught:
        choose_rest_pose(hubo.model, weak, checker, 0.01, hubo.joint_names)
    assert caught.value.limit == pytest.approx(0.01)
    with pytest.raises(LimitError, match="the rest pose is not feasible: .* under their "
                       "minimum"):
        choose_rest_pose(hubo.model, limits, tight, 0.01, given=middle)


def test_shrinking_keeps_the_shape_and_meets_every_limit(hubo):
    """A candidate beyond the limits (twice the largest kinematic scale, and the torque
    limits cut to a fifth): the objective evaluates it shrunk towards the rest pose, the
    same motion (proportional coefficients) and every constraint met."""
    limits = ExcitationLimits.build(6, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                    0.2 * hubo.tau_max, 10.0, hubo.joint_names)
    problem = ExcitationProblem(hubo.model, limits)
    rest_check = check_pose(hubo.model, limits, problem.rest_pose, safety=0.01, margin=True)
    if not rest_check.feasible:
        pytest.skip("the middle cannot hold the arm at a fifth of the torque limits")
    z = problem.initial_swarm(5, np.random.default_rng(2))
    z = 2.0 * z * problem.kinematic_scale(z)[:, None]
    _, before = problem(z)
    assert np.all(before > 0)
    objective = FeasibleObjective(problem)
    points, values, violations = objective.points(z)
    assert np.all(violations == 0) and np.all(np.isfinite(values))
    factor = np.linalg.norm(points, axis=1) / np.linalg.norm(z, axis=1)
    np.testing.assert_allclose(points, z * factor[:, None], rtol=1e-12)
    assert np.all((factor > 0) & (factor < 1)) and objective.shrink_evaluations >= len(z)
    _, again = problem(points)
    assert np.all(again == 0)


def test_criterion_over_identifys_columns_equals_an_svd_of_the_observation_matrix(hubo):
    """With friction (viscous, Coulomb, offset) and rotor-inertia columns, the batch
    criterion equals the SVD of identify's observation matrix of the same samples at the
    base columns, and the torques include the rotor inertia (rnea with armature)."""
    model = hubo.model.copy()
    model.armature = np.linspace(0.01, 0.06, 6)
    limits = limits_of(hubo)
    columns = ColumnSet(friction_model="viscous-coulomb-offset", armature=True,
                        coulomb_speed=0.05)
    base = compute_base_parameters(model, limits.q_lower, limits.q_upper, columns=columns)
    rigid = compute_base_parameters(model, limits.q_lower, limits.q_upper)
    assert base.n_base > rigid.n_base + 12  # friction columns are excited separately
    problem = ExcitationProblem(model, limits, base=base, columns=columns, n_samples=80)
    z = problem.initial_swarm(3, np.random.default_rng(5))
    values, _ = problem(z)
    _, q, qd, qdd = problem.kinematics(z)
    data = model.createData()
    for i in range(3):
        w = observation_matrix(model, data, q[i], qd[i], qdd[i], columns)
        expected = criterion_value(w[:, base.base_indices], "cond", 80)
        assert values[i] == pytest.approx(expected, rel=1e-8)
    # without the friction columns the criterion is another (the rigid body's)
    plain = ExcitationProblem(model, limits, base=rigid, n_samples=80)
    assert not np.allclose(plain(z)[0], values, rtol=1e-3)
    # torques: rnea with the rotor inertia, as the nominal model without friction
    tight = ExcitationLimits.build(6, limits.q_lower, limits.q_upper, limits.v_max,
                                   np.full(6, 1e-3), 10.0)
    torque_problem = ExcitationProblem(model, tight, base=base, columns=columns, n_samples=80)
    _, violations = torque_problem(z)
    for i in range(3):
        tau = np.array([pin.rnea(model, data, *x) for x in zip(q[i], qd[i], qdd[i],
                                                                strict=True)])
        peak = np.abs(tau).max(axis=0) / (1e-3 * 0.99) - 1.0
        assert violations[i] == pytest.approx(np.maximum(peak, 0).sum(), rel=1e-9)
    with pytest.raises(ValueError, match="base parameters must be of the 84 columns"):
        ExcitationProblem(model, limits, base=rigid, columns=columns)


def test_traj_json_records_the_rest_pose(tmp_path):
    out = tmp_path / "t.json"
    run_excite("hubo_arm", out, iterations=1, particles=6, plot=False, jobs=1)
    doc = json.loads(out.read_text())
    assert doc["shrink_evaluations"] >= 0 and doc["dense_shrink"] <= 1.0
    assert len(doc["rest_pose"]) == 6


def test_joint_amplitudes_scale_each_joint_and_stay_in_their_box(hubo):
    """With the distance constraint the search also carries one amplitude per joint: the
    point evaluated is the scaled candidate with each joint's coefficients times its
    amplitude (then shrunk as a whole only if a limit still breaks)."""
    from identification.excitation.search import scale_to_limits

    problem = ExcitationProblem(hubo.model, limits_of(hubo), collision=hubo.collision_checker())
    objective = FeasibleObjective(problem, scale_to_limits, amplitudes=True)
    assert objective.lower.size == problem.dim + 6 and np.all(objective.upper[-6:] == 1.0)
    start = objective.initial_swarm(4, np.random.default_rng(1))
    assert np.all(start[:, -6:] == 1.0)
    x = start.copy()
    x[:, -6:] = np.linspace(0.1, 1.0, 6)
    points, _, violations = objective.points(x)
    full = scale_to_limits(problem, x[:, :problem.dim]).reshape(4, 6, -1)
    expected = (full * np.linspace(0.1, 1.0, 6)[None, :, None]).reshape(4, -1)
    factor = np.linalg.norm(points, axis=1) / np.linalg.norm(expected, axis=1)
    np.testing.assert_allclose(points, expected * factor[:, None], rtol=1e-12)
    assert np.all(violations == 0) and np.all(factor <= 1.0)


def test_an_allowed_pair_reaches_traj_json_and_the_robot_check(tmp_path):
    """--allow-pair on the command line: traj.json lists the pair under collision.allowed,
    and the check of a file meant for the robot (measure's, from that record) leaves the
    pair out too, so a motion planned with it is not refused later; a malformed pair is
    one line, exit 2, no file."""
    from hubo_arm.cli import main
    from hubo_arm.input_checks import clearance_checker

    out = tmp_path / "traj.json"
    code = main(["excite", "--robot", "ur5", "--iterations", "1", "--particles", "8",
                 "--jobs", "1", "--no-plot", "--quiet", "--allow-pair",
                 "upper_arm_link,base_link", "--out", str(out)])
    assert code == 0
    record = json.loads(out.read_text())["collision"]
    assert [a["pair"] for a in record["allowed"]] == [["upper_arm_link", "base_link"]]
    assert ["base_link_0", "upper_arm_link_0"] not in record["pairs"]
    robot = named_robot("ur5")
    checker = clearance_checker(robot, record)
    assert ("base_link_0", "upper_arm_link_0") not in checker.pair_names
    assert ("base_link_0", "upper_arm_link_0") in clearance_checker(robot).pair_names
    bad = tmp_path / "bad.json"
    assert main(["excite", "--robot", "ur5", "--allow-pair", "upper_arm_link",
                 "--out", str(bad)]) == 2
    assert not bad.exists()
