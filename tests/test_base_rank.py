"""The base parameters' rank decision (identification.regressor.base_parameters): a column
that only the rounding of URDF numbers makes independent is folded, a real one is kept."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from identification.errors import DataError
from identification.estimation.estimators import check_conditioning, equilibrated_condition
from identification.regressor.base_parameters import (
    NEGLIGIBLE,
    compute_base_parameters,
    random_states,
    unit_scales,
)
from identification.regressor.observation import ColumnSet, observation_matrix
from tests.conftest import named_robot

ARMATURE = ColumnSet(armature=True, friction_model="viscous-coulomb-offset")
LINK = """
  <link name="{name}">
    <inertial><origin xyz="0.05 0.02 0.1" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.001" izz="0.01"/>
    </inertial>
  </link>"""
JOINT = """
  <joint name="j{k}" type="revolute">
    <parent link="l{parent}"/><child link="l{k}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="2"/>
  </joint>"""


def arm(base_tilt: float = 0.0, shoulder_tilt: float = 0.0) -> pin.Model:
    """A 4-joint arm: a vertical base axis (tilted by ``base_tilt`` rad about x), a
    shoulder axis at right angles to it (``pi/2 + shoulder_tilt``), an elbow parallel to
    the shoulder and a wrist roll."""
    links = "".join(LINK.format(name=f"l{k}", mass=m)
                    for k, m in enumerate((5.0, 3.0, 2.5, 1.5, 0.5)))
    joints = "".join([
        JOINT.format(k=1, parent=0, xyz="0 0 0.1", rpy=f"{base_tilt!r} 0 0", axis="0 0 1"),
        JOINT.format(k=2, parent=1, xyz="0 0.05 0.2", rpy=f"{np.pi / 2 + shoulder_tilt!r} 0 0",
                     axis="0 0 1"),
        JOINT.format(k=3, parent=2, xyz="0.3 0 0.02", rpy="0 0 0", axis="0 0 1"),
        JOINT.format(k=4, parent=3, xyz="0.25 0 0", rpy="0 1.5707963267948966 0",
                     axis="0 0 1"),
    ])
    return pin.buildModelFromXML(f'<robot name="arm">{links}{joints}\n</robot>')


def limits(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    return model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()


def fresh_base_regressor(model: pin.Model, base, columns: ColumnSet) -> np.ndarray:
    q, dq, ddq = random_states(np.random.default_rng(42), *limits(model), 300)
    return base.base_regressor(observation_matrix(model, model.createData(), q, dq, ddq,
                                                  columns))


def unit_condition(w: np.ndarray, names: list[str]) -> float:
    """Condition number of ``w`` with each column in units of the largest of its unit."""
    s = np.linalg.svd(w / unit_scales(w, names), compute_uv=False)
    return float(s[0] / s[-1])


@pytest.mark.parametrize("columns,tilt", [
    (ColumnSet(), {"base_tilt": 1e-6}),  # first moments of link 1 under gravity: tiny columns
    (ARMATURE, {"base_tilt": 1e-6}),
    (ARMATURE, {"shoulder_tilt": 3e-6}),  # Ia_2 next to Izz_2: nearly the same column
    (ColumnSet(), {"base_tilt": 6.3e-6, "shoulder_tilt": -4e-6}),
    (ARMATURE, {"base_tilt": 6.3e-6, "shoulder_tilt": -4e-6}),
])
def test_a_rounding_tilt_keeps_the_exact_arms_base_parameters(columns, tilt):
    """Axes off by a URDF's rounding (1.57079 for pi/2 is 6.3e-6 rad off): the base set is the
    exact arm's and well conditioned; the purely numerical rank keeps more columns and an
    ill-conditioned set (the oracle that the tilt matters numerically)."""
    exact = compute_base_parameters(arm(), *limits(arm()), columns)
    model = arm(**tilt)
    base = compute_base_parameters(model, *limits(model), columns)
    numerical = compute_base_parameters(model, *limits(model), columns, tol=1e-10)
    assert base.n_base == exact.n_base
    assert numerical.n_base > exact.n_base
    w_base = fresh_base_regressor(model, base, columns)
    w_numerical = fresh_base_regressor(model, numerical, columns)
    assert unit_condition(w_base, base.names) < 100
    assert equilibrated_condition(w_base) < 100
    assert unit_condition(w_numerical, numerical.names) > 1e4
    # the folded columns change the torques by a negligible part of the largest ones
    q, dq, ddq = random_states(np.random.default_rng(7), *limits(model), 200)
    w = observation_matrix(model, model.createData(), q, dq, ddq, columns)
    theta = np.abs(np.random.default_rng(1).standard_normal(w.shape[1]))
    error = w @ theta - base.base_regressor(w) @ base.project(theta)
    assert np.abs(error).max() < 10 * NEGLIGIBLE * np.abs(w @ theta).max()


@pytest.mark.parametrize("columns", [ColumnSet(), ARMATURE])
def test_a_real_tilt_is_identified(columns):
    """A base axis 0.05 rad off vertical: gravity acts on the first link's moments, and the
    base set is the full numerical rank's."""
    model = arm(base_tilt=0.05)
    base = compute_base_parameters(model, *limits(model), columns)
    numerical = compute_base_parameters(model, *limits(model), columns, tol=1e-10)
    exact = compute_base_parameters(arm(), *limits(arm()), columns)
    assert base.n_base == numerical.n_base > exact.n_base


@pytest.mark.parametrize("name,counts", [("hubo_arm", (38, 60)), ("ur5", (36, 58)),
                                         ("panda", (43, 69))])
def test_known_arms_keep_their_base_parameters(name, counts):
    """On arms without rounding artefacts the decision is the numerical rank's (same count
    and columns as a 1e-10 tolerance), with and without friction and rotor inertia."""
    robot = named_robot(name)
    for columns, count in zip((ColumnSet(), ARMATURE), counts, strict=True):
        base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
        numerical = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns,
                                            tol=1e-10)
        assert base.n_base == count
        assert np.array_equal(base.base_indices, numerical.base_indices)


def test_the_refusal_names_the_least_excited_combination():
    """With the numerical rank's base set, the shoulder's Izz and rotor inertia differ by the
    tilt only: the refusal names both."""
    model = arm(shoulder_tilt=3e-6)
    numerical = compute_base_parameters(model, *limits(model), ARMATURE, tol=1e-10)
    w = fresh_base_regressor(model, numerical, ARMATURE)
    with pytest.raises(DataError, match="ill-conditioned") as info:
        check_conditioning(w, names=numerical.names)
    message = str(info.value)
    weakest = message.split("least excited: ")[1]
    assert "Izz_2" in weakest and "Ia_2" in weakest
