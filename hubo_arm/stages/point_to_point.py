"""Stage ``point-to-point``: the validation motion real users check a model on.

Smooth minimum-jerk moves from the middle of the excitation limits through N random
poses and back, with rests at every pose, within the position, velocity,
acceleration and (nominal model) torque limits (``identification.trajectories.point_to_point``).
Writes a trajectory file (JSON, ``"kind": "point-to-point"``) that ``measure``,
``view``, ``sample`` and ``validate`` (through ``measure``) accept, with the margins
of every limit checked on a dense grid.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import with_changes
from hubo_arm.stages.measure import robot_source
from identification.excitation.check import verify_trajectory
from identification.excitation.problem import ExcitationLimits
from identification.io.atomic import OutputSet
from identification.trajectories.point_to_point import point_to_point

DEFAULT_POINTS = 8
DEFAULT_REST = 1.0  # s
DEFAULT_SPEED = 0.5  # fraction of the velocity and acceleration limits
DEFAULT_ACCEL = 3.0  # rad/s^2


@dataclass(frozen=True)
class PointToPointSettings:
    """``points`` random poses; ``rest`` (s) at each pose; ``speed`` (0, 1]: fraction of
    the velocity and acceleration limits a move may use; ``accel_limit`` (rad/s^2);
    ``margin``: fraction of each joint's range kept free at both ends; ``seed``."""

    points: int = DEFAULT_POINTS
    rest: float = DEFAULT_REST
    speed: float = DEFAULT_SPEED
    accel_limit: float = DEFAULT_ACCEL
    margin: float = 0.05
    seed: int = 0


def run_point_to_point(
    robot: Robot | str,
    out_path: str | os.PathLike,
    settings: PointToPointSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Plan the point-to-point motion and write ``out_path`` (JSON)."""
    say = progress or (lambda _msg: None)
    s = with_changes(PointToPointSettings, settings, changes)
    if isinstance(s.points, bool) or int(s.points) != s.points or not 1 <= s.points <= 1000:
        raise HuboArmError(f"number of points must be a whole number from 1 to 1000, got "
                           f"{s.points}")
    if not (math.isfinite(s.accel_limit) and s.accel_limit > 0):
        raise HuboArmError(f"acceleration limit must be positive (rad/s^2), got {s.accel_limit}")
    if str(out_path).lower().endswith(".json") is False:
        raise HuboArmError(f"{out_path}: the trajectory is written as JSON; give a name ending "
                           "in .json")
    robot = resolve_robot(robot)
    try:
        limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                        robot.v_max, robot.tau_max, s.accel_limit,
                                        robot.joint_names)
        motion = point_to_point(robot.model, limits, int(s.points),
                                np.random.default_rng(s.seed), rest=s.rest, speed=s.speed,
                                margin=s.margin)
    except ValueError as exc:
        raise HuboArmError(str(exc)) from exc
    margins = verify_trajectory(robot.model, motion, limits, rate=500.0,
                                joint_names=robot.joint_names)
    document = {
        **motion.to_dict(),
        "joint_names": robot.joint_names,
        "robot": robot_source(robot),
        "settings": {**s.__dict__},
        "limits": {**limits.to_dict(), "units": {"q": "rad", "v_max": "rad/s",
                                                 "a_max": "rad/s^2", "tau_max": "N m"}},
        "verification": margins,
        "units": {"poses": "rad", "durations": "s", "rest": "s", "period": "s"},
    }
    with OutputSet() as out:
        out.json(out_path, document)
    say(f"point-to-point: {s.points} poses, {motion.period:.4g} s, wrote {out_path}")
    return {"trajectory": str(out_path), "points": int(s.points), "period": motion.period,
            "feasible": bool(margins["feasible"]), "worst": margins["worst"]}
