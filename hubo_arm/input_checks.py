"""Input files checked against their robot: one call per stage (issue 11).

``check_trajectory_for``: a Fourier trajectory against the robot's position, velocity
and effort limits on a dense grid (inverse dynamics of the nominal model), whatever
the file's own ``margins`` / ``feasible`` fields say. ``warn_data_limits``: measured
data beyond the URDF's limits by more than a margin (wrong units). Both speak in the
joint's units (rad or m, rad/s or m/s, N m or N).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot
from identification.logs.data import ExperimentData
from identification.logs.data_limits import DEFAULT_MARGIN, limit_warnings
from identification.trajectories.fourier import FourierTrajectory, check_trajectory_limits
from identification.urdf.checks import joint_units

MAX_WARNINGS = 3  # data-limit warnings shown per file; the rest are counted


def _warn(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


def units_of(robot: Robot) -> list[dict[str, str]]:
    """The units of every joint (rad, rad/s, N m; m, m/s, N for prismatic joints)."""
    out = []
    for j in range(1, robot.model.njoints):
        short = robot.model.joints[j].shortname()
        out.append(joint_units("prismatic" if short.startswith("JointModelP") else "revolute"))
    return out


def inverse_dynamics(robot: Robot) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """``torques(q, qd, qdd)`` of the nominal model, one row per sample (N m)."""
    model, data = robot.model, robot.model.createData()

    def torques(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])

    return torques


def check_trajectory_for(
    robot: Robot,
    trajectory: FourierTrajectory,
    where: str,
    allow: bool = False,
    warn: Callable[[str], None] | None = None,
) -> list[str]:
    """Refuse (LimitError naming ``where`` and the joint) a trajectory that leaves the
    robot's limits; with ``allow``, warn about each violation instead. Returns them."""
    if trajectory.n_joints != robot.nv:
        raise HuboArmError(f"{where}: trajectory has {trajectory.n_joints} joints, "
                           f"robot {robot.name} has {robot.nv}")
    return check_trajectory_limits(
        trajectory, where, robot.q_lower, robot.q_upper, robot.v_max, robot.joint_names,
        robot.tau_max, inverse_dynamics(robot), allow=allow, warn=warn or _warn,
        units=units_of(robot))


def warn_data_limits(
    robot: Robot,
    data: ExperimentData,
    warn: Callable[[str], None] | None = None,
    margin: float = DEFAULT_MARGIN,
) -> list[str]:
    """Warn (at most ``MAX_WARNINGS`` lines, then a count) about data columns beyond the
    robot's limits by more than ``margin``; returns every warning."""
    warn = warn or _warn
    found = limit_warnings(data, robot.q_lower, robot.q_upper, robot.v_max, robot.tau_max,
                           margin, units=units_of(robot))
    for line in found[:MAX_WARNINGS]:
        warn(line)
    if len(found) > MAX_WARNINGS:
        warn(f"{data.source}: {len(found) - MAX_WARNINGS} more columns beyond the limits")
    return found
