"""Point-to-point validation motion: smooth moves between random poses, rests between.

The robot starts at rest at ``start`` (default: the middle of the position
limits), rests ``rest`` s, then moves to each of N random poses in turn and back to
the start, resting ``rest`` s at every pose. Each move is the minimum-jerk quintic
``q = q_a + (q_b - q_a) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = (t - t_a) / T``, with zero
velocity and acceleration at both ends, so q, qd and qdd are continuous. The
duration T of a move is the shortest that keeps every joint within ``speed``
(fraction) of its velocity and acceleration limits (peak ``1.875 |dq| / T`` and
``5.7735 |dq| / T^2``), lengthened until the nominal model's torques stay within
the torque limits. Poses are drawn uniformly within the position limits shrunk
by ``margin`` (fraction of the range) from a seeded generator; a pose whose
static torque exceeds the torque limits is drawn again.

File (JSON): ``{"kind": "point-to-point", "poses": [[...], ...], "durations": [...],
"rest": s, "joint_names": [...]}`` (poses in rad, the first is the start and the
last equals it; one duration per move, s).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from identification.errors import DataError
from identification.io.json_file import numbers

KIND = "point-to-point"
PEAK_VELOCITY = 1.875  # max of d/ds (10 s^3 - 15 s^4 + 6 s^5)
PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)  # max of |d2/ds2|, 5.7735


def _profile(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk profile and its first two derivatives in s, for s in [0, 1]."""
    return (s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2,
            60 * s * (1 - s) * (1 - 2 * s))


@dataclass(frozen=True, eq=False)
class PointToPointTrajectory:
    """Rest, move, rest, ...: ``poses`` (N+1, n) rad, ``durations`` (N,) s, ``rest`` s."""

    poses: np.ndarray
    durations: np.ndarray
    rest: float

    def __post_init__(self) -> None:
        where = "point-to-point trajectory"
        poses = np.asarray(self.poses, dtype=float)
        durations = np.asarray(self.durations, dtype=float).reshape(-1)
        if poses.ndim != 2 or poses.shape[0] < 2 or poses.shape[1] < 1:
            raise DataError(f"{where}: 'poses' must be a list of at least 2 poses, each a list "
                             f"of one value per joint, got shape {poses.shape}", file=where)
        if durations.shape != (poses.shape[0] - 1,):
            raise DataError(f"{where}: {durations.size} durations for {poses.shape[0] - 1} "
                             "moves (one per move between consecutive poses)", file=where)
        if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(durations))):
            raise DataError(f"{where}: poses and durations must be finite", file=where)
        if np.any(durations <= 0):
            raise DataError(f"{where}: every move duration must be positive (s)", file=where)
        rest = float(self.rest)
        if not (math.isfinite(rest) and rest >= 0):
            raise DataError(f"{where}: 'rest' must be >= 0 s, got {self.rest}", file=where)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "durations", durations)
        object.__setattr__(self, "rest", rest)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self.poses.shape[1]

    @property
    def n_moves(self) -> int:
        """Number of moves."""
        return self.durations.shape[0]

    @property
    def move_starts(self) -> np.ndarray:
        """Start time of each move (s)."""
        return self.rest * np.arange(1, self.n_moves + 1) + np.concatenate(
            [[0.0], np.cumsum(self.durations)[:-1]])

    @property
    def period(self) -> float:
        """Whole duration (s): rests at every pose and all moves."""
        return float(self.rest * (self.n_moves + 1) + self.durations.sum())

    def rest_intervals(self) -> list[tuple[float, float]]:
        """The (start, end) times (s) where the robot rests, in order."""
        starts = self.move_starts
        ends = starts + self.durations
        begins = [0.0, *ends.tolist()]
        return [(b, b + self.rest) for b in begins]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (rad), velocities (rad/s), accelerations (rad/s^2), each (len(t), n);
        before 0 and after the period the robot rests at the first and last pose."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        starts = self.move_starts
        move = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, self.n_moves - 1)
        s = np.clip((t - starts[move]) / self.durations[move], 0.0, 1.0)
        before_first = t < starts[0]
        s[before_first] = 0.0
        p, dp, ddp = _profile(s)
        moving = (s > 0) & (s < 1)
        delta = self.poses[move + 1] - self.poses[move]
        big_t = self.durations[move][:, None]
        q = self.poses[move] + p[:, None] * delta
        qd = np.where(moving[:, None], dp[:, None] * delta / big_t, 0.0)
        qdd = np.where(moving[:, None], ddp[:, None] * delta / big_t**2, 0.0)
        return q, qd, qdd

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields, with ``kind``."""
        return {"kind": KIND, "poses": self.poses.tolist(), "durations": self.durations.tolist(),
                "rest": self.rest, "period": self.period,
                "rest_intervals": [list(r) for r in self.rest_intervals()]}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "trajectory") -> PointToPointTrajectory:
        """Build from ``to_dict`` output; one-line errors prefixed by ``where``."""
        if data.get("kind") != KIND:
            raise DataError(f"{where}: 'kind' must be '{KIND}'", file=where)
        for key in ("poses", "durations", "rest"):
            if key not in data:
                raise DataError(f"{where}: missing key '{key}'", file=where)
        values = {key: numbers(data[key], key, where) for key in ("poses", "durations", "rest")}
        if values["rest"].ndim != 0:
            raise DataError(f"{where}: 'rest' must be one number (s)", file=where)
        try:
            return cls(values["poses"], values["durations"], float(values["rest"]))
        except (TypeError, ValueError) as exc:
            message = str(exc).replace("point-to-point trajectory", where)
            raise ValueError(message if message.startswith(where)
                             else f"{where}: {message}") from exc


def _move_duration(delta: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """Shortest minimum-jerk duration (s) moving ``delta`` within v_max and a_max."""
    d = np.abs(delta)
    t_v = PEAK_VELOCITY * d / v_max
    t_a = np.sqrt(PEAK_ACCELERATION * d / a_max)
    return float(max(np.max(t_v), np.max(t_a), 1e-3))


def _torques(model: pin.Model, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    data = model.createData()
    return np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(q.shape[0])])


START_DRAWS = 1000  # random poses feasible_start tries after the candidates given


def static_margin(model: pin.Model, limits, q: np.ndarray) -> np.ndarray:
    """Per pose of q (P, n): the smallest fraction of a torque limit left when the arm is
    held still there (1 - max_j |g_j(q)| / tau_max_j; negative: over a limit)."""
    data = model.createData()
    q = np.atleast_2d(np.asarray(q, dtype=float))
    gravity = np.array([pin.computeGeneralizedGravity(model, data, pose) for pose in q])
    return 1.0 - np.max(np.abs(gravity) / limits.tau_max, axis=1)


def feasible_start(model: pin.Model, limits, clear: Callable[[np.ndarray], bool] | None,
                   rng: np.random.Generator, candidates=(), draws: int = START_DRAWS
                   ) -> np.ndarray:
    """A pose to start a point-to-point motion at (rad), held still within the position and
    torque limits and keeping ``clear``: the first of ``candidates`` (None skipped) that
    is, else of ``draws`` poses drawn within the limits the one with the most torque left
    (``static_margin``) that keeps ``clear``; ValueError when none does."""
    listed = [np.asarray(q, dtype=float) for q in candidates if q is not None]
    for q in listed:
        if (q.shape == (model.nv,) and np.all(q >= limits.q_lower) and np.all(q <= limits.q_upper)
                and static_margin(model, limits, q)[0] >= 0 and (clear is None or clear(q[None]))):
            return q
    poses = rng.uniform(limits.q_lower, limits.q_upper, size=(int(draws), model.nv))
    margins = static_margin(model, limits, poses)
    for k in np.argsort(-margins):
        if margins[k] < 0:
            break
        if clear is None or clear(poses[k][None]):
            return poses[k]
    raise ValueError(f"no start pose within the torque limits and clearances among "
                     f"{len(listed)} candidates and {draws} random poses")


NEARBY_WIDTHS = (0.25, 0.1, 0.03, 0.01)  # boxes about a feasible start: fractions of each range


def nearby_point_to_point(model: pin.Model, limits, n_points: int, rng: np.random.Generator,
                          start: np.ndarray, widths: tuple[float, ...] = NEARBY_WIDTHS,
                          **options: Any
                          ) -> PointToPointTrajectory:
    """``point_to_point`` from the feasible pose ``start`` through poses within a box about
    it, ``widths`` (fractions of each joint's range, tried in turn) on either side: a
    smaller box keeps the poses and moves nearer the start, which is feasible, so one of
    them is. ValueError naming the last failure when none is."""
    span = limits.q_upper - limits.q_lower
    error: ValueError | None = None
    for width in widths:
        box = dataclasses.replace(limits, q_lower=np.maximum(limits.q_lower, start - width * span),
                                  q_upper=np.minimum(limits.q_upper, start + width * span))
        try:
            return point_to_point(model, box, n_points, rng, start=start, margin=0.0, **options)
        except ValueError as exc:
            error = exc
    raise ValueError(f"{error} (poses within {widths[-1]:.0%} of each range about the start)")


def point_to_point(
    model: pin.Model,
    limits,
    n_points: int,
    rng: np.random.Generator,
    rest: float = 1.0,
    speed: float = 0.5,
    margin: float = 0.05,
    start: np.ndarray | None = None,
    check_rate: float = 200.0,
    max_draws: int = 200,
    clear: Callable[[np.ndarray], bool] | None = None,
) -> PointToPointTrajectory:
    """A point-to-point motion through ``n_points`` random poses and back to ``start``.

    ``limits``: an ``identification.excitation.problem.ExcitationLimits`` (positions rad,
    velocities rad/s, accelerations rad/s^2, torques N m). ``speed`` (0, 1]: fraction
    of the velocity and acceleration limits a move may use. Torques (``pinocchio.rnea``
    of ``model``) are checked at ``check_rate`` Hz; a move is slowed down until they
    fit, a pose whose static torque does not fit is drawn again (``max_draws``), as is one
    for which ``clear(q)`` (configurations (T, n) -> True when every clearance is kept, e.g.
    no self-collision) fails at the pose or along the straight joint-space move to it (and,
    for the last pose, back to the start).
    """
    if int(n_points) != n_points or n_points < 1:
        raise ValueError(f"number of points must be a whole number >= 1, got {n_points}")
    if not (math.isfinite(speed) and 0 < speed <= 1):
        raise ValueError(f"speed must be a fraction of the limits in (0, 1], got {speed}")
    if not (math.isfinite(margin) and 0 <= margin < 0.5):
        raise ValueError(f"position margin must be a fraction in [0, 0.5), got {margin}")
    if not (math.isfinite(rest) and rest >= 0):
        raise ValueError(f"rest time must be >= 0 s, got {rest}")
    n = model.nv
    span = limits.q_upper - limits.q_lower
    low, high = limits.q_lower + margin * span, limits.q_upper - margin * span
    q_start = 0.5 * (limits.q_lower + limits.q_upper) if start is None else np.asarray(
        start, dtype=float)
    if q_start.shape != (n,) or np.any(q_start < limits.q_lower) or np.any(
            q_start > limits.q_upper):
        raise ValueError("the start pose must have one value per joint within the limits")
    zeros = np.zeros((1, n))

    def static_ok(q: np.ndarray) -> bool:
        return bool(np.all(np.abs(_torques(model, q[None], zeros, zeros)[0]) <= limits.tau_max))

    if not static_ok(q_start):
        raise ValueError("the start pose needs more torque than the limits allow at rest")
    def path_clear(a: np.ndarray, b: np.ndarray) -> bool:
        if clear is None:
            return True
        steps = max(2, int(math.ceil(np.max(np.abs(b - a)) / 0.01)) + 1)  # 0.01 rad apart
        return bool(clear(a + np.linspace(0.0, 1.0, steps)[:, None] * (b - a)))

    if clear is not None and not clear(q_start[None]):
        raise ValueError("the start pose does not keep the clearances")
    poses = [q_start]
    for index in range(int(n_points)):
        last = index == int(n_points) - 1
        for _draw in range(max_draws):
            q = rng.uniform(low, high)
            if static_ok(q) and (clear is None or clear(q[None])) and path_clear(
                    poses[-1], q) and (not last or path_clear(q, q_start)):
                break
        else:
            raise ValueError(f"no random pose within the torque limits and clearances after "
                             f"{max_draws} draws")
        poses.append(q)
    poses.append(q_start.copy())
    durations = []
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        duration = _move_duration(b - a, speed * limits.v_max, speed * limits.a_max)
        for _ in range(60):
            trial = PointToPointTrajectory(np.array([a, b]), np.array([duration]), 0.0)
            t = np.linspace(0.0, duration, max(int(math.ceil(duration * check_rate)), 10) + 1)
            if np.all(np.abs(_torques(model, *trial.evaluate(t))) <= limits.tau_max):
                break
            duration *= 1.1
        else:
            raise ValueError("a move cannot be slowed down enough to fit the torque limits")
        durations.append(duration)
    return PointToPointTrajectory(np.array(poses), np.array(durations), float(rest))
