"""measure without --robot simulates the robot the trajectory file names (as sample does)."""

from __future__ import annotations

import json

import numpy as np

from hubo_arm.stages.measure import load_truth
from identification.trajectories.fourier import FourierTrajectory
from tests.conftest import run_cli, two_joint_urdf

TWO_JOINTS = two_joint_urdf()


def test_measure_uses_the_trajectory_files_robot(tmp_path):
    urdf = tmp_path / "two.urdf"
    urdf.write_text(TWO_JOINTS)
    trajectory = FourierTrajectory(np.zeros(2), np.full((2, 2), 0.05), np.zeros((2, 2)),
                                   2 * np.pi / 2.0)
    path = tmp_path / "traj.json"
    path.write_text(json.dumps(trajectory.to_dict() | {"robot": str(urdf),
                                                       "joint_names": ["yaw", "pitch"]}))
    out = tmp_path / "m.csv"
    done = run_cli("measure", "--trajectory", str(path), "--rate", "50", "--out", str(out),
                   "--quiet")
    assert done.returncode == 0, done.stderr
    truth = load_truth(out)
    assert truth["joint_names"] == ["yaw", "pitch"] and truth["robot"].endswith("two.urdf")
    # --robot still decides when given: the HUBO arm has 6 joints, the file 2
    other = run_cli("measure", "--trajectory", str(path), "--robot", "hubo_arm", "--out",
                    str(tmp_path / "h.csv"))
    assert other.returncode == 2 and "robot hubo_arm has 6" in other.stderr
