"""Input files checked against their robot: one call per stage (issues 11 and 22).

``check_trajectory_for``: a trajectory (Fourier or point-to-point) against the robot's
position, velocity, acceleration and effort limits and its clearances (its own bodies and
the obstacles) on a dense grid (inverse dynamics of the nominal model), whatever the file's
own ``margins`` / ``feasible`` fields say: the one check of every file meant for the robot
(``measure``, ``sample``, ``point-to-point``, ``excite``), written or read. A violation is a
``LimitError`` naming the joint (or the bodies), the value, the limit and the time; with
``allow`` (``--allow-limit-violation``) each is a warning on stderr that ``--quiet`` does not
silence, and the caller records them in its file. ``warn_data_limits``: measured data beyond
the URDF's limits by more than a margin (wrong units), position jumps faster than the
velocity limit between two samples, and torques that explain no gravity. All speak in the
joint's units (rad or m, rad/s or m/s, N m or N).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot
from identification.excitation.check import clearance_violations
from identification.excitation.collision import CollisionChecker, parse_obstacles
from identification.logs.data import ExperimentData
from identification.logs.data_limits import DEFAULT_MARGIN, limit_warnings
from identification.trajectories.fourier import (
    LimitViolation,
    find_limit_violations,
    raise_or_warn,
)
from identification.urdf.checks import joint_units

MAX_WARNINGS = 3  # data-limit warnings shown per file; the rest are counted


def warn_always(message: str) -> None:
    """A ``hubo-arm: warning:`` line on stderr (not silenced by ``--quiet``)."""
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


def _warn(message: str) -> None:
    print(f"hubo-arm: warning: {message}", file=sys.stderr, flush=True)


def units_of(robot: Robot) -> list[dict[str, str]]:
    """The units of every joint (rad, rad/s, N m; m, m/s, N for prismatic joints)."""
    out = []
    for j in range(1, robot.model.njoints):
        short = robot.model.joints[j].shortname()
        out.append(joint_units("prismatic" if short.startswith("JointModelP") else "revolute"))
    return out


def state_units(robot: Robot) -> list[tuple[str, str]]:
    """Every joint's position and velocity units (``units_of``): rad, rad/s or m, m/s."""
    return [(u["position"], u["velocity"]) for u in units_of(robot)]


def inverse_dynamics(robot: Robot) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """``torques(q, qd, qdd)`` of the nominal model, one row per sample (N m)."""
    model, data = robot.model, robot.model.createData()

    def torques(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])

    return torques


def clearance_checker(robot: Robot, record: Any = None, obstacles: Sequence[Any] = (),
                      min_distance: float | None = None,
                      allowed_pairs: Sequence[Sequence[str]] = ()) -> CollisionChecker | None:
    """The clearances a trajectory of ``robot`` must keep: its own non-adjacent bodies and
    the obstacles, ``min_distance`` (m) apart, less the ``allowed_pairs`` the user lets come
    closer; by default the distance, obstacles and allowed pairs the file's ``collision``
    record was planned with (``record``), else contact (0 m: bodies never touch). None when
    the robot has no collision geometry."""
    listed = list(obstacles)
    allowed = [tuple(pair) for pair in allowed_pairs]
    distance = min_distance
    if isinstance(record, dict):
        recorded = record.get("min_distance")
        if distance is None and isinstance(recorded, (int, float)) and not isinstance(
                recorded, bool) and math.isfinite(recorded) and recorded >= 0:
            distance = float(recorded)
        if isinstance(record.get("obstacles"), list) and record["obstacles"]:
            known = {o.name for o in listed}
            listed += [o for o in parse_obstacles({"obstacles": record["obstacles"]},
                                                  "the trajectory's collision record")
                       if o.name not in known]
        for entry in record.get("allowed") or []:
            pair = entry.get("pair") if isinstance(entry, dict) else None
            if (isinstance(pair, list) and len(pair) == 2
                    and all(isinstance(x, str) for x in pair) and tuple(pair) not in allowed):
                allowed.append(tuple(pair))
    checker = robot.collision_checker(0.0 if distance is None else distance, listed,
                                      grid_margin=0.0, allowed_pairs=allowed)
    return checker if checker.n_pairs else None


def check_trajectory_for(
    robot: Robot,
    trajectory: Any,
    where: str,
    allow: bool = False,
    warn: Callable[[str], None] | None = None,
    accel_limit: float | np.ndarray | None = None,
    collision: CollisionChecker | None = None,
    acceleration: bool = True,
) -> list[LimitViolation]:
    """Refuse (LimitError naming ``where``, the joint, value, limit and time) a trajectory
    that leaves the robot's position, velocity, acceleration (``accel_limit``, rad/s^2;
    default the robot's, ``DEFAULT_ACCELERATION_LIMIT``; ``acceleration=False`` and no
    ``accel_limit``: not checked, as for a simulation) or effort limits, or comes closer
    than ``collision``'s clearances; with ``allow``, warn about each violation instead
    (stderr, whatever ``--quiet`` says). Returns the violations."""
    if trajectory.n_joints != robot.nv:
        raise HuboArmError(f"{where}: trajectory has {trajectory.n_joints} joints, "
                           f"robot {robot.name} has {robot.nv}")
    a_max = (np.broadcast_to(np.asarray(accel_limit, dtype=float), (robot.nv,))
             if accel_limit is not None else robot.a_max if acceleration else None)
    found = find_limit_violations(
        trajectory, robot.q_lower, robot.q_upper, robot.v_max, robot.joint_names,
        robot.tau_max, inverse_dynamics(robot), units=units_of(robot), a_max=a_max)
    if collision is not None and not (found and found[0].value == math.inf):
        found += clearance_violations(collision, trajectory)
    return raise_or_warn(found, where, allow, warn or _warn)


def violations_record(found: Sequence[LimitViolation]) -> list[dict[str, Any]]:
    """The violations allowed by ``--allow-limit-violation``, as a file records them."""
    return [{"joint": v.joint, "quantity": v.quantity, "value": v.value, "limit": v.limit,
             "time": v.time, "text": v.text} for v in found]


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


def warn_position_jumps(files: Sequence[dict[str, Any]], warn: Callable[[str], None] | None = None
                        ) -> list[str]:
    """Warn about the position jumps the log import flagged (``position_jumps`` of each
    file's summary): a step between two samples faster than the velocity limit allows."""
    warn = warn or _warn
    lines = []
    for summary in files:
        for jump in summary.get("position_jumps") or []:
            more = (f" ({jump['count'] - 1} more such steps in the column)"
                    if jump["count"] > 1 else "")
            lines.append(
                f"{jump['file']}: column {jump['column']} jumps {jump['step']:.6g} between two "
                f"samples at {jump['line_kind']} {jump['line']} (t = {jump['time']:.6g} s): its "
                f"velocity limit {jump['velocity_limit']:.4g} allows {jump['allowed']:.3g}{more}; "
                "an encoder glitch or a unit error? cut it out with a time window "
                "(--data file@T0:T1) or fix the file")
    for line in lines[:MAX_WARNINGS]:
        warn(line)
    if len(lines) > MAX_WARNINGS:
        warn(f"{len(lines) - MAX_WARNINGS} more columns jump faster than their velocity limit")
    return lines


GRAVITY_SAMPLES = 2000  # samples (spread over the logs) the gravity check looks at
GRAVITY_SIGNIFICANT = 0.05  # of the largest joint's gravity torque RMS: below it, not judged
ZERO_TORQUE = 0.01  # a measured torque RMS below this fraction of the gravity torque's
SIGN_CORRELATION = -0.5  # a correlation with the gravity torque below this: a flipped sign
# the gravity torque's spread over the log below this fraction of its RMS: the load hardly
# changes (a short log), so its changes are judged not against the torque's (mostly the
# motion's) but the load itself against the torque
STEADY_GRAVITY = 0.2


def warn_gravity(robot: Robot, segments: Sequence[ExperimentData],
                 warn: Callable[[str], None] | None = None) -> list[str]:
    """Warn about torque columns that explain no gravity: (near) zero where the nominal
    model needs a clear torque to hold the arm, or running against it (a flipped sign),
    judged on up to ``GRAVITY_SAMPLES`` samples against ``pinocchio``'s gravity torque of
    the nominal model. Joints whose gravity torque stays small (an axis along gravity) are
    not judged. Returns the warnings."""
    warn = warn or _warn
    total = sum(s.n_samples for s in segments)
    if total < 10:
        return []
    stride = max(1, total // GRAVITY_SAMPLES)
    q = np.concatenate([s.q[::stride] for s in segments])
    tau = np.concatenate([s.tau[::stride] for s in segments])
    model, data = robot.model, robot.model.createData()
    gravity = np.array([pin.computeGeneralizedGravity(model, data, qk) for qk in q])
    g_rms = np.sqrt(np.mean(gravity**2, axis=0))
    if not np.any(g_rms > 0):
        return []
    out = []
    source = segments[0].source.split(" (segment")[0]
    units = units_of(robot)
    for j, name in enumerate(robot.joint_names):
        if g_rms[j] < GRAVITY_SIGNIFICANT * g_rms.max():
            continue
        measured = tau[:, j]
        rms = float(np.sqrt(np.mean(measured**2)))
        unit = units[j]["effort"]
        if rms < ZERO_TORQUE * g_rms[j]:
            out.append(f"{source}: tau_{name} is {'zero' if rms == 0 else 'near zero'} (RMS "
                       f"{rms:.3g} {unit}) where the nominal model needs {g_rms[j]:.3g} {unit} "
                       "RMS against gravity: the fit explains no gravity; are these the "
                       "joint torques (units, columns)?")
            continue
        g, m = gravity[:, j], measured
        if np.std(g) >= STEADY_GRAVITY * g_rms[j]:  # poses that change the load: its shape
            g, m = g - g.mean(), m - m.mean()
        # else (a short or nearly still log): the load itself, whose sign a flip turns
        denominator = float(np.linalg.norm(g) * np.linalg.norm(m))
        correlation = float(g @ m) / denominator if denominator > 0 else 0.0
        if correlation < SIGN_CORRELATION:
            out.append(f"{source}: tau_{name} runs against gravity (correlation "
                       f"{correlation:.2f} with the nominal model's gravity torque): a flipped "
                       "sign? the fit would explain no gravity (a factor -1 in --columns, or "
                       "the drive gain's sign, turns it)")
    for line in out:
        warn(line)
    return out
