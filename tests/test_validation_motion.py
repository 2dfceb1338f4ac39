"""The pipeline's validation motion always exists: random draws, draws scaled down, then a
point-to-point motion about a feasible pose (hubo_arm.pipeline)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.input_checks import check_trajectory_for, clearance_checker
from hubo_arm.layout import LAYOUT
from hubo_arm.pipeline import PipelineSettings, _Run
from hubo_arm.report import RunFiles
from hubo_arm.results.point_to_point import PointToPointResult
from hubo_arm.robot import load_robot
from identification.errors import LimitError
from identification.excitation.problem import DEFAULT_ACCEL_LIMIT, ExcitationLimits
from identification.excitation.random_trajectory import random_test_trajectory
from identification.trajectories.point_to_point import PointToPointTrajectory
from identification.trajectories.trajectory_file import load_any_trajectory

# A planar arm swinging in a vertical plane whose shoulder may hold 0.05 N m of the 11.8 N m
# gravity needs at the middle of its range: it can only rest with its centre of mass nearly
# above or below the shoulder (0.2 % of the poses within the limits).
TIGHT_ARM = """<robot name="tight">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.25 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-3.1" upper="3.1" effort="0.05" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="2"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def tight(tmp_path_factory):
    path = tmp_path_factory.mktemp("tight") / "tight.urdf"
    path.write_text(TIGHT_ARM)
    return load_robot(str(path))


def test_the_random_draws_fail_on_the_tight_arm(tight):
    """The oracle: the random test draws (the pipeline's seed 0 + 1) find no rest pose."""
    limits = ExcitationLimits.build(tight.nv, tight.q_exc_lower, tight.q_exc_upper,
                                    tight.v_max, tight.tau_max, DEFAULT_ACCEL_LIMIT)
    with pytest.raises(LimitError, match="no feasible rest pose"):
        random_test_trajectory(tight.model, limits, 3, 4.0, 1, dense_rate=500.0)


def test_a_validation_motion_exists_where_random_draws_fail(tight, tmp_path):
    """The pipeline's step writes a point-to-point motion, says why, and the motion keeps
    every limit of the robot (the check of every file meant for it, and rnea on a 1 kHz
    grid as an independent oracle)."""
    run = _Run(tight, tmp_path, PipelineSettings.for_run(quick=True), seed=0,
               say=lambda message: None)
    result = run.validation_trajectory()
    assert isinstance(result, PointToPointResult)
    assert result.generator.startswith("point-to-point") and "no feasible rest pose" in \
        result.generator
    motion, data = load_any_trajectory(result.path)
    assert isinstance(motion, PointToPointTrajectory) and data["kind"] == "point-to-point"
    assert data["generator"] == result.generator
    assert result.verification["feasible"]
    assert check_trajectory_for(tight, motion, str(result.path), accel_limit=DEFAULT_ACCEL_LIMIT,
                                collision=clearance_checker(tight)) == []
    t = np.arange(0.0, motion.period, 1e-3)
    q, qd, qdd = motion.evaluate(t)
    assert np.all(q >= tight.q_lower) and np.all(q <= tight.q_upper)
    assert np.all(np.abs(qd) <= tight.v_max) and np.all(np.abs(qdd) <= DEFAULT_ACCEL_LIMIT)
    data_pin = tight.model.createData()
    tau = np.array([pin.rnea(tight.model, data_pin, q[k], qd[k], qdd[k])
                    for k in range(0, len(t), 5)])
    assert np.all(np.abs(tau) <= tight.tau_max)
    assert np.ptp(motion.poses, axis=0).max() > 0  # it moves
    # the report reads it as the test motion
    files = RunFiles.read(tmp_path, dict(LAYOUT))
    assert isinstance(files.test_trajectory, PointToPointResult)
