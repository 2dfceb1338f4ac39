"""Stage ``point-to-point``: the validation motion real users check a model on.

Smooth minimum-jerk moves from the middle of the excitation limits through N random
poses and back, with rests at every pose, within the position, velocity,
acceleration and (nominal model) torque limits (``identification.trajectories.point_to_point``).
Poses and moves keep the robot's clearances (its own bodies and the obstacles of
``obstacles``, ``min_distance`` apart; ``collision=False``: none). Writes a trajectory file
(JSON, ``"kind": "point-to-point"``) that ``measure``, ``view``, ``sample`` and ``validate``
(through ``measure``) accept, with the margins of every limit checked on a dense grid, after
the check every file meant for the robot gets (``input_checks.check_trajectory_for``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from hubo_arm.input_checks import check_trajectory_for, clearance_checker, violations_record
from hubo_arm.results.point_to_point import PointToPointResult, motion_fields
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import is_number, with_changes
from hubo_arm.software import software_versions
from hubo_arm.stages.measure import robot_source
from identification.errors import InputError, LimitError
from identification.excitation.check import verify_trajectory
from identification.excitation.collision import (
    DEFAULT_MIN_DISTANCE,
    CollisionChecker,
    load_obstacles,
)
from identification.excitation.problem import ExcitationLimits
from identification.io.atomic import OutputSet
from identification.io.provenance import check_outputs, inputs_record
from identification.trajectories.point_to_point import point_to_point

DEFAULT_POINTS = 8
DEFAULT_REST = 1.0  # s
DEFAULT_SPEED = 0.5  # fraction of the velocity and acceleration limits
DEFAULT_ACCEL = 3.0  # rad/s^2
DRAWS = 200  # random draws per pose (identification.trajectories.point_to_point's max_draws)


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
    collision: bool = True
    min_distance: float = DEFAULT_MIN_DISTANCE  # m
    obstacles: str | None = None  # JSON file of obstacles (base frame)
    allow_limit_violation: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.points, bool) or int(self.points) != self.points or not (
                1 <= self.points <= 1000):
            raise InputError(f"number of points must be a whole number from 1 to 1000, got "
                             f"{self.points}", value=self.points)
        if not (math.isfinite(self.accel_limit) and self.accel_limit > 0):
            raise InputError(f"acceleration limit must be positive (rad/s^2), got "
                             f"{self.accel_limit}", value=self.accel_limit)
        if not (is_number(self.min_distance) and 0 <= self.min_distance <= 1.0):
            raise InputError(f"min_distance must be between 0 and 1 m, got {self.min_distance}",
                             value=self.min_distance)
        if self.obstacles is not None and not self.collision:
            raise InputError("obstacles are given but the clearances are off (collision = "
                             "False)", file=str(self.obstacles))


def run_point_to_point(
    robot: Robot | str,
    out_path: str | os.PathLike,
    settings: PointToPointSettings | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> PointToPointResult:
    """Plan the point-to-point motion, write ``out_path`` (JSON) and return it."""
    say = progress or (lambda _msg: None)
    s = with_changes(PointToPointSettings, settings, changes)
    check_outputs({out_path: (".json",)}, [s.obstacles])
    robot = resolve_robot(robot)
    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, s.accel_limit, robot.joint_names)
    collision = None
    if s.collision:
        obstacles = load_obstacles(s.obstacles) if s.obstacles is not None else []
        collision = robot.collision_checker(s.min_distance, obstacles, grid_margin=0.0)
        if collision.n_pairs == 0:
            collision = None
    clear = None if collision is None else (lambda q: collision.shortfall(q) <= 0.0)
    check_start(robot, limits, collision)
    try:
        motion = point_to_point(robot.model, limits, int(s.points),
                                np.random.default_rng(s.seed), rest=s.rest, speed=s.speed,
                                margin=s.margin, clear=clear, max_draws=DRAWS)
    except ValueError as exc:
        if not str(exc).startswith("no random pose"):
            raise
        raise rejected_draws(robot, limits, collision, s) from exc
    margins = verify_trajectory(robot.model, motion, limits, rate=500.0,
                                joint_names=robot.joint_names)
    allowed = check_trajectory_for(robot, motion, str(out_path), s.allow_limit_violation,
                                   accel_limit=s.accel_limit,
                                   collision=collision or clearance_checker(robot))
    result = PointToPointResult(
        software=software_versions(), inputs=inputs_record([robot.urdf_path, s.obstacles]),
        **motion.to_dict(), joint_names=robot.joint_names, robot=robot_source(robot),
        settings={**s.__dict__},
        **motion_fields(limits, margins, collision, s.obstacles),
        limit_violations=({"allowed_by": "--allow-limit-violation",
                           "violations": violations_record(allowed)} if allowed else None),
        path=out_path)
    with OutputSet() as out:
        out.json(out_path, result.to_json())
    say(f"point-to-point: {s.points} poses, {motion.period:.4g} s, wrote {out_path}")
    return result


def _robot_file(robot: Robot) -> str:
    return str(robot.urdf_path)


def _worst_pair(collision: CollisionChecker, q: np.ndarray) -> tuple[tuple[str, str], float,
                                                                      float]:
    """The pair with the least clearance at the pose ``q``: names, distance and threshold
    (m)."""
    distances = collision.distances(q[None])[0]
    k = int(np.argmin(distances - collision.thresholds))
    return collision.pair_names[k], float(distances[k]), float(collision.thresholds[k])


def check_start(robot: Robot, limits: ExcitationLimits,
                collision: CollisionChecker | None) -> None:
    """The start pose (the middle of the excitation limits, where every motion starts and
    ends) must hold itself within the effort limits and keep the clearances: LimitError
    naming the joint (torque, limit) or the pair of bodies (distance, clearance) and the
    robot file."""
    q = 0.5 * (limits.q_lower + limits.q_upper)
    pose = f"[{', '.join(f'{v:.4g}' for v in q)}] rad"
    gravity = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    over = np.abs(gravity) - limits.tau_max
    j = int(np.argmax(over))
    if over[j] > 0:
        raise LimitError(
            f"{_robot_file(robot)}: the start pose (the middle of the excitation limits, "
            f"{pose}) needs {abs(gravity[j]):.4g} N m at joint {robot.joint_names[j]} to hold "
            f"itself, above its effort limit {limits.tau_max[j]:.4g}",
            file=_robot_file(robot), joint=robot.joint_names[j], value=float(abs(gravity[j])),
            limit=float(limits.tau_max[j]))
    if collision is None or collision.shortfall(q[None]) <= 0.0:
        return
    (a, b), distance, threshold = _worst_pair(collision, q)
    raise LimitError(
        f"{_robot_file(robot)}: the start pose (the middle of the excitation limits, {pose}) "
        f"does not keep the clearances: {a} and {b} are {distance:.4g} m apart, closer than "
        f"their clearance {threshold:.4g} m; move the obstacle, lower --min-distance, allow "
        "the pair in the obstacle file (allowed_pairs) or plan with --no-collision",
        file=_robot_file(robot), joint=f"{a} / {b}", value=distance, limit=threshold)


def rejected_draws(robot: Robot, limits: ExcitationLimits, collision: CollisionChecker | None,
                   s: PointToPointSettings) -> LimitError:
    """Why random poses were refused: ``DRAWS`` poses drawn as the planner draws them
    (uniform within the excitation limits less the margin; a generator of their own, seeded
    with the seed), each judged on its static torques (which joints above their effort
    limit) and its clearances (which pair too close); the error names the joint and the
    pair that refused most of them, with counts, and the robot file."""
    rng = np.random.default_rng(s.seed)
    span = limits.q_upper - limits.q_lower
    poses = rng.uniform(limits.q_lower + s.margin * span, limits.q_upper - s.margin * span,
                        size=(DRAWS, robot.nv))
    data = robot.model.createData()
    gravity = np.abs([pin.computeGeneralizedGravity(robot.model, data, q) for q in poses])
    over = gravity > limits.tau_max
    reasons = []
    torque_ok = ~over.any(axis=1)
    if over.any():
        j = int(np.argmax(over.sum(axis=0)))
        reasons.append(
            f"joint {robot.joint_names[j]}'s gravity torque is above its "
            f"{limits.tau_max[j]:.4g} N m effort limit in {int(over[:, j].sum())} of {DRAWS} "
            f"(up to {gravity[:, j].max():.4g} N m)")
        others = [f"{robot.joint_names[k]} {int(over[:, k].sum())}" for k in
                  np.argsort(-over.sum(axis=0)) if k != j and over[:, k].any()]
        if others:
            reasons[-1] += f"; other joints: {', '.join(others[:3])}"
    clear_ok = np.ones(DRAWS, dtype=bool)
    if collision is not None:
        distances = collision.distances(poses) - collision.thresholds
        clear_ok = distances.min(axis=1) >= 0.0
        if not clear_ok.all():
            worst = np.argmin(distances, axis=1)[~clear_ok]
            counts = np.bincount(worst, minlength=collision.n_pairs)
            k = int(np.argmax(counts))
            a, b = collision.pair_names[k]
            reasons.append(f"{a} and {b} closer than their {collision.thresholds[k]:.4g} m "
                           f"clearance in {int(counts[k])} of {DRAWS} (the pair most often "
                           f"too close; {int((~clear_ok).sum())} draws too close in all)")
    passed = int((torque_ok & clear_ok).sum())
    if passed:
        reasons.append(f"{passed} of {DRAWS} poses fit at rest, but the straight moves to "
                       "them from the pose before do not keep the clearances")
    first = int(np.argmax(over.sum(axis=0))) if over.any() else None
    return LimitError(
        f"{_robot_file(robot)}: no random pose within the torque limits and clearances after "
        f"{DRAWS} draws; of {DRAWS} poses drawn as the planner draws them: "
        f"{'; '.join(reasons)}",
        file=_robot_file(robot),
        joint=None if first is None else robot.joint_names[first],
        value=None if first is None else float(gravity[:, first].max()),
        limit=None if first is None else float(limits.tau_max[first]))
