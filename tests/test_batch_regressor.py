"""The batch regressor against Pinocchio's joint torque regressor, sample by sample."""

from __future__ import annotations

import pickle

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.robot import load_robot
from identification.regressor.batch import BatchEntries, BatchRegressor, BatchTorques, supports
from tests.conftest import named_robot


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def branched_model(seed: int) -> pin.Model:
    """A tree of every supported joint type on rotated, offset placements."""
    rng = np.random.default_rng(seed)
    kinds = [pin.JointModelRX(), pin.JointModelPY(), pin.JointModelRevoluteUnaligned(*_unit(rng)),
             pin.JointModelPrismaticUnaligned(*_unit(rng)), pin.JointModelRZ(),
             pin.JointModelRY(), pin.JointModelPZ(), pin.JointModelPX()]
    parents = [0, 1, 2, 3, 2, 5, 1, 7]  # two branches from joints 1 and 2
    model = pin.Model()
    for k, (joint, parent) in enumerate(zip(kinds, parents, strict=True)):
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3))
        index = model.addJoint(parent, joint, placement, f"j{k}")
        model.appendBodyToJoint(index, pin.Inertia.Random(), pin.SE3.Identity())
    return model


def random_states(model: pin.Model, n: int, seed: int):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-3.0, 3.0, (n, model.nv)), rng.normal(0.0, 2.0, (n, model.nv)),
            rng.normal(0.0, 5.0, (n, model.nv)))


def largest_error(model: pin.Model, columns=None, n: int = 150, seed: int = 0) -> float:
    """Largest difference to Pinocchio over n random states, relative to the largest entry."""
    q, qd, qdd = random_states(model, n, seed)
    batch = BatchRegressor(model, columns)
    w = batch.compute(q, qd, qdd, out=np.full((model.nv, batch.columns.size, n), np.nan))
    data = model.createData()
    reference = np.stack([pin.computeJointTorqueRegressor(model, data, q[k], qd[k], qdd[k])
                          for k in range(n)], axis=-1)[:, batch.columns]
    return float(np.max(np.abs(w - reference)) / np.max(np.abs(reference)))


@pytest.mark.parametrize("robot", ["hubo_arm", "ur5", "panda"])
def test_equals_pinocchio_on_the_known_robots(robot):
    assert largest_error(named_robot(robot).model) < 1e-14


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_equals_pinocchio_on_a_tree_of_every_joint_type(seed):
    assert largest_error(branched_model(seed), seed=seed) < 1e-14


def _link(name: str, xyz: str, rpy: str, mass: float, inertia: str) -> str:
    ixx, ixy, ixz, iyy, iyz, izz = inertia.split()
    return (f'<link name="{name}"><inertial><origin xyz="{xyz}" rpy="{rpy}"/>'
            f'<mass value="{mass}"/><inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" '
            f'iyy="{iyy}" iyz="{iyz}" izz="{izz}"/></inertial></link>')


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, rpy: str, axis: str,
           limit: str) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
            f'<limit {limit}/></joint>')


ODD_ARM_URDF = "\n".join([
    '<robot name="odd">', '<link name="base"/>',
    _link("l1", "0.01 0.02 0.1", "0.1 0.2 0.3", 2.0, "0.02 0.001 0.002 0.03 0.003 0.02"),
    _link("l2", "0.1 0 0.02", "0 0 0", 1.5, "0.01 0 0 0.02 0 0.015"),
    _link("l3", "0 0.05 0", "0 0 0", 1.0, "0.005 0 0 0.004 0 0.006"),
    _link("l4", "0 0 0.03", "0 0 0", 0.5, "0.001 0 0 0.002 0 0.001"),
    _joint("j1", "revolute", "base", "l1", "0 0 0.2", "0.3 -0.2 0.5", "0 0 -1",
           'lower="-2" upper="2" velocity="2" effort="50"'),
    _joint("j2", "continuous", "l1", "l2", "0.05 0 0.3", "1.5708 0 0", "0.6 0.8 0",
           'velocity="2" effort="30"'),
    _joint("j3", "prismatic", "l2", "l3", "0.2 0 0", "0 0 0", "0 -1 0",
           'lower="-0.1" upper="0.1" velocity="0.5" effort="100"'),
    _joint("j4", "revolute", "l3", "l4", "0 0.1 0", "0 0.4 0", "1 0 0",
           'lower="-2" upper="2" velocity="2" effort="10"'),
    "</robot>"])


def test_equals_pinocchio_on_a_urdf_with_negative_skewed_and_prismatic_axes(tmp_path):
    # a -z axis, a skewed axis on a continuous joint (made revolute by the loader), a
    # prismatic joint along -y, rotated origins: as a real robot's URDF may have them
    path = tmp_path / "odd.urdf"
    path.write_text(ODD_ARM_URDF)
    model = load_robot(path).model
    assert supports(model)
    assert largest_error(model) < 1e-14


def test_selected_columns_in_any_order_and_another_gravity():
    model = branched_model(4)
    model.gravity = pin.Motion(np.array([1.0, -2.0, -9.0, 0.0, 0.0, 0.0]))
    columns = np.random.default_rng(0).permutation(10 * model.nv)[:23]
    assert largest_error(model, columns) < 1e-14


def test_a_sample_does_not_depend_on_the_others():
    # the same state alone, first of many, and across a chunk boundary: bit for bit
    model = load_robot("hubo_arm").model
    batch = BatchRegressor(model)
    q, qd, qdd = random_states(model, 5000, 7)
    everything = batch.compute(q, qd, qdd)
    for k in (0, 4095, 4096, 4999):
        alone = batch.compute(q[k:k + 1], qd[k:k + 1], qdd[k:k + 1])[:, :, 0]
        assert np.array_equal(alone, everything[:, :, k])


def test_pickled_regressor_gives_the_same_numbers():
    model = branched_model(5)
    batch = BatchRegressor(model, [3, 17, 0, 44])
    copy = pickle.loads(pickle.dumps(batch))
    q, qd, qdd = random_states(model, 10, 1)
    assert np.array_equal(copy.compute(q, qd, qdd), batch.compute(q, qd, qdd))


def test_other_joints_are_refused_and_the_fallback_warned_once_per_model():
    import warnings

    from identification.regressor.batch import FallbackWarning

    humanoid = pin.buildSampleModelHumanoidRandom(True)  # free-flyer, spherical joints
    humanoid.name = "sample humanoid (batch fallback test)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert not supports(humanoid)
        assert not supports(humanoid)  # the same model again: no second warning
    fallback = [w for w in caught if issubclass(w.category, FallbackWarning)]
    assert len(fallback) == 1
    assert "JointModelFreeFlyer" in str(fallback[0].message)
    assert "one sample at a time" in str(fallback[0].message)
    with pytest.raises(ValueError, match="revolute and prismatic"):
        BatchRegressor(humanoid)
    assert supports(named_robot("panda").model)
    with pytest.raises(ValueError, match="columns must be in"):
        BatchRegressor(load_robot("hubo_arm").model, [60])


def test_chosen_entries_are_written_into_the_columns_of_a_block():
    model = branched_model(6)
    rng = np.random.default_rng(2)
    entries = [(int(r), int(c)) for r, c in zip(rng.integers(0, model.nv, 40),
                                                rng.integers(0, 10 * model.nv, 40), strict=True)]
    q, qd, qdd = random_states(model, 70, 3)
    block = np.full((70, len(entries) + 2), np.nan, order="F")
    BatchEntries(model, entries).compute_into(q, qd, qdd, [block[:, e] for e in
                                                           range(len(entries))])
    full = BatchRegressor(model).compute(q, qd, qdd)
    for e, (row, column) in enumerate(entries):
        assert np.array_equal(block[:, e], full[row, column])
    assert np.all(np.isnan(block[:, -2:]))


@pytest.mark.parametrize("robot", ["hubo_arm", "branched"])
def test_torques_equal_rnea(robot):
    model = load_robot(robot).model if robot != "branched" else branched_model(7)
    theta = np.concatenate([model.inertias[j].toDynamicParameters()
                            for j in range(1, model.njoints)])
    q, qd, qdd = random_states(model, 60, 4)
    tau = BatchTorques(model, theta).compute(q, qd, qdd)
    data = model.createData()
    expected = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(60)])
    assert np.max(np.abs(tau - expected)) < 1e-12 * np.max(np.abs(expected))
    with pytest.raises(ValueError, match="theta must have"):
        BatchTorques(model, theta[:-1])
