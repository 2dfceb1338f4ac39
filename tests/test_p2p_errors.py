"""point-to-point's refusals name what refused: the joint and its effort limit or the pair
of bodies and their distance, and the robot file (review finding J)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from hubo_arm.robot import load_robot
from hubo_arm.stages.point_to_point import run_point_to_point
from identification.errors import LimitError
from tests.conftest import two_joint_urdf


def _start(robot) -> np.ndarray:
    return 0.5 * (robot.q_exc_lower + robot.q_exc_upper)


# Two joints: a yaw (no gravity torque) and a pitch holding a 1 kg link upright at q = 0,
# the middle of its limits: the pitch needs 1.47 sin(q2) N m, beyond its 1e-5 N m effort
# limit anywhere but within 7e-6 rad of upright (a random draw lands there once in 1e5).
WEAK_URDF = two_joint_urdf(1e-5)


def test_a_weak_joint_is_named_with_its_limit_and_counts(tmp_path):
    urdf = tmp_path / "weak.urdf"
    urdf.write_text(WEAK_URDF)
    robot = load_robot(str(urdf))
    assert robot.joint_names == ["yaw", "pitch"] and robot.tau_max[1] == pytest.approx(1e-5)
    with pytest.raises(LimitError) as caught:
        run_point_to_point(robot, tmp_path / "p2p.json", points=2, collision=False)
    text = str(caught.value)
    assert text.startswith(str(robot.urdf_path))
    assert "joint pitch's gravity torque is above its 1e-05 N m effort limit in 200 of 200" \
        in text
    assert "yaw" not in text  # the joint that needs no torque at rest is not blamed
    # the largest gravity torque of the draws: at most the upright link's 1.47 N m
    peak = float(text.split("(up to ")[1].split(" N m")[0])
    assert 1.0 < peak <= 1.0 * 9.81 * 0.15 + 1e-9
    assert caught.value.joint == "pitch" and caught.value.limit == pytest.approx(1e-5)
    assert not (tmp_path / "p2p.json").exists()


def test_a_start_pose_too_close_to_an_obstacle_names_the_pair(hubo, tmp_path):
    model = hubo.model
    data = model.createData()
    q = _start(hubo)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    point = data.oMi[model.njoints - 1].translation  # the last joint's origin at the start
    obstacles = tmp_path / "ball.json"
    obstacles.write_text(json.dumps({"obstacles": [
        {"type": "sphere", "radius": 0.02, "position": point.tolist(), "name": "ball"}]}))
    with pytest.raises(LimitError, match=r"the start pose .* does not keep the clearances: "
                       r".*ball.* m apart, closer than their clearance 0\.02 m") as caught:
        run_point_to_point(hubo, tmp_path / "p2p.json", points=2, obstacles=str(obstacles))
    assert "ball" in caught.value.joint and caught.value.value < 0.02
    assert str(caught.value).startswith(str(hubo.urdf_path))
