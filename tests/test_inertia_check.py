"""The joint-space inertia an estimate predicts (identification/regressor/joint_inertia.py):
against Pinocchio's crba, and identify's warning when a log asks for one that no rigid body
has."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.stages.identify import run_identify
from identification.logs.measurement import write_columns
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.joint_inertia import (
    check_joint_inertia,
    inertia_maps,
    spread_poses,
)
from identification.regressor.observation import ColumnSet
from identification.trajectories.fourier import (
    FourierTrajectory,
    coefficients_from_free,
    rest_basis,
)

ARMATURE = np.array([0.02, 0.05, 0.01, 0.03, 0.004, 0.002])  # kg m^2


def random_poses(robot, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.q_exc_lower, robot.q_exc_upper, size=(count, robot.nv))


def true_vector(robot, columns: ColumnSet) -> np.ndarray:
    """The URDF's links, no friction, ``ARMATURE`` as rotor inertia, in ``columns``' order."""
    names = columns.names(robot.nv)
    theta = np.zeros(len(names))
    theta[: 10 * robot.nv] = robot.parameters()
    for j, value in enumerate(ARMATURE):
        theta[names.index(f"Ia_{j + 1}")] = value
    return theta


def crba_with_armature(robot, q: np.ndarray) -> np.ndarray:
    model = robot.model.copy()
    model.armature = ARMATURE
    m = pin.crba(model, model.createData(), q)
    return np.triu(m) + np.triu(m, 1).T


def test_the_maps_give_crba_with_the_rotor_inertia(hubo):
    columns = ColumnSet(friction_model="viscous-coulomb-offset", armature=True)
    theta = true_vector(hubo, columns)
    poses = random_poses(hubo, 5, 1)
    maps = inertia_maps(hubo.model, poses, columns.names(hubo.nv))
    for q, m in zip(poses, maps @ theta, strict=True):
        np.testing.assert_allclose(m, crba_with_armature(hubo, q), atol=1e-12)


def test_a_true_base_estimate_is_simulable_and_its_least_eigenvalue_is_crbas(hubo):
    columns = ColumnSet(friction_model="viscous", armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    values = base.project(true_vector(hubo, columns))
    poses = random_poses(hubo, 8, 2)
    check = check_joint_inertia(hubo.model, base, values, poses, None, hubo.joint_names)
    least = min(np.linalg.eigvalsh(crba_with_armature(hubo, q))[0] for q in poses)
    assert check.simulable and check.poses == 8 and not check.determined
    assert check.least_eigenvalue == pytest.approx(least, rel=1e-9)


def test_a_negative_rotor_inertia_is_named_and_judged_by_its_uncertainty(hubo):
    columns = ColumnSet(friction_model="viscous", armature=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    theta = true_vector(hubo, columns)
    k = columns.names(hubo.nv).index("Ia_5")
    theta[k] -= 0.5  # far beyond the wrist's own inertia
    values = base.project(theta)
    poses = random_poses(hubo, 6, 3)
    small = check_joint_inertia(hubo.model, base, values, poses,
                                np.full(base.n_base, 1e-4), hubo.joint_names)
    assert small.not_positive_definite == 6 and small.joint == hubo.joint_names[4]
    assert small.least_eigenvalue < -0.4 and small.determined
    assert hubo.joint_names[4] in small.describe("ols")
    large = check_joint_inertia(hubo.model, base, values, poses,
                                np.full(base.n_base, 10.0), hubo.joint_names)
    assert not large.determined and large.least_eigenvalue_std > 1.0


def test_spread_poses_keeps_the_ends_and_at_most_the_count():
    samples = np.arange(300.0).reshape(100, 3)
    out = spread_poses(samples, 10)
    assert len(out) == 10 and out[0, 0] == 0.0 and out[-1, 0] == 297.0
    assert spread_poses(samples[:4], 10).shape == (4, 3)


def sensor_log(robot, missing_inertia: float, path) -> str:
    """A 200 Hz torque-sensor log (measured dq and ddq) of the URDF on a Fourier run whose
    torque of joint 5 lacks ``missing_inertia`` (kg m^2) times its acceleration: a sensor
    that sees less inertia than the links have."""
    basis = rest_basis(5)
    a, b = coefficients_from_free(0.25 * np.random.default_rng(4).standard_normal(
        robot.nv * 8), basis, robot.nv)
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    trajectory = FourierTrajectory(q0, a, b, 2 * np.pi / 6.0)
    t = np.arange(0.0, 12.0, 0.005)
    q, dq, ddq = trajectory.evaluate(t)
    data = robot.model.createData()
    tau = np.array([pin.rnea(robot.model, data, *s) for s in zip(q, dq, ddq, strict=True)])
    tau[:, 4] -= missing_inertia * ddq[:, 4]
    tau += 0.005 * np.random.default_rng(5).standard_normal(tau.shape)
    columns = {"t": t}
    for j, name in enumerate(robot.joint_names):
        columns.update({f"q_{name}": q[:, j], f"dq_{name}": dq[:, j],
                        f"ddq_{name}": ddq[:, j], f"tau_{name}": tau[:, j]})
    write_columns(path, columns)
    return str(path)


@pytest.mark.parametrize("missing", [0.0, 0.2])
def test_identify_warns_when_the_log_asks_for_an_inertia_no_body_has(hubo, tmp_path, missing):
    own = max(crba_with_armature(hubo, q)[4, 4] - ARMATURE[4]
              for q in random_poses(hubo, 20, 6))
    assert missing == 0.0 or missing > 2 * own  # the wrist's links have less than that
    log = sensor_log(hubo, missing, tmp_path / "log.csv")
    warnings: list[str] = []
    out = tmp_path / "params.json"
    run_identify(hubo, log, out, friction_model="viscous",
                 warn=warnings.append)
    record = json.loads(out.read_text())["joint_inertia"]
    said = [w for w in warnings if "joint-space inertia" in w]
    if missing == 0.0:
        assert record["not_positive_definite"] == 0 and not said
        return
    assert record["not_positive_definite"] == record["poses"] > 0
    assert record["determined"] and record["joint"] == hubo.joint_names[4]
    assert record["least_eigenvalue"] < -0.5 * (missing - own)
    assert len(said) == 1 and hubo.joint_names[4] in said[0]
