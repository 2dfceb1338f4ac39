"""Feasibility first: the rest pose every excitation motion shrinks towards, and candidates
shrunk towards it until they meet every limit and clearance.

An excitation trajectory of the problem is its rest pose r plus a zero-mean-range motion
(the offsets q0 put the middle of each joint's motion at r). Scaling the motion's
coefficients by s in (0, 1] keeps the same shape with s times the amplitude: positions
stay within the limits (the range shrinks around r), velocities and accelerations scale by
s, and torques and distances tend to those of the arm held still at r. So when r itself
meets the torque limits (gravity there) and every clearance, every candidate has a
feasible shrunk version, at any budget: :class:`FeasibleObjective` evaluates each
candidate at the largest factor of 1, 1/2, 1/4, ... (then one step of bisection) that
meets every constraint on the grid, and the optimiser verifies the best on the dense grid,
shrinking further if a peak between grid samples breaks a limit.

The rest pose (:func:`choose_rest_pose`): the middle of the excitation limits when it is
feasible; else the nearest feasible point on the way from there to the URDF's zero
(``pin.neutral``, clipped into the limits), where the collision thresholds were set; an
error naming the joint's torque or the pair's distance when neither is. Units: rad, N m, m.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from identification.errors import LimitError
from identification.excitation.collision import CollisionChecker

if TYPE_CHECKING:
    from identification.excitation.problem import ExcitationLimits, ExcitationProblem

REST_MARGIN_FRACTION = 0.25  # a rest pose keeps min(grid margin, 1/4 distance) per pair
AMPLITUDE_MIN = 0.05  # smallest per-joint amplitude the search may choose
HALVINGS = 12  # shrink factors 1/2 .. 1/4096 before a candidate counts as infeasible
BISECTION_STEPS = 20  # rest pose: bisection steps on the way towards the zero pose
PATH_POINTS = 16  # rest pose: points tried on the way from the middle to the zero pose
RANDOM_POSES = 64  # rest pose: poses drawn within the limits when the way has none


@dataclass(frozen=True)
class RestCheck:
    """What a pose held still violates: the worst relative excess and its description."""

    feasible: bool
    worst: float  # largest relative excess (0 when feasible)
    message: str  # one line naming the joint and torque or the pair and distance
    joint: str | None = None
    value: float | None = None
    limit: float | None = None


def check_pose(model: pin.Model, limits: ExcitationLimits, pose: np.ndarray,
               collision: CollisionChecker | None = None, safety: float = 0.0,
               joint_names: list[str] | None = None, margin: bool = False) -> RestCheck:
    """Does the arm held still at ``pose`` meet its limits: positions, the torque that
    holds it against gravity (within ``1 - safety`` of the limits, as the grid check) and,
    with ``collision``, every pair's threshold? With ``margin``, strictly, so that small
    motions round the pose meet them too: the torque within ``1 - 2 safety``, each pair
    ``min(grid margin, distance / 4)`` clear of its threshold (:data:`REST_MARGIN_FRACTION`)."""
    names = joint_names or [model.names[j] for j in range(1, model.njoints)]
    pose = np.asarray(pose, dtype=float)
    worst, message, facts = 0.0, "", {}
    outside = np.maximum(limits.q_lower - pose, pose - limits.q_upper)
    if np.any(outside > 0):
        j = int(np.argmax(outside))
        return RestCheck(False, float(outside[j]), f"{names[j]} at {pose[j]:.4g} rad is outside "
                         f"its limits [{limits.q_lower[j]:.4g}, {limits.q_upper[j]:.4g}] rad",
                         names[j], float(pose[j]), float(limits.q_upper[j]))
    zero = np.zeros(model.nv)
    tau = np.abs(pin.rnea(model, model.createData(), pose, zero, zero))
    bound = limits.tau_max * (1.0 - (2.0 if margin else 1.0) * safety)
    excess = tau / bound - 1.0
    j = int(np.argmax(excess))
    if excess[j] > 0:
        worst = float(excess[j])
        message = (f"{names[j]} needs {tau[j]:.4g} N m to hold the arm still there, above its "
                   f"limit {limits.tau_max[j]:.4g} N m" + (f" (less {100 * safety:g} %)"
                                                          if safety else ""))
        facts = {"joint": names[j], "value": float(tau[j]), "limit": float(limits.tau_max[j])}
    if collision is not None and collision.n_pairs:
        distance = collision.distances(pose[None])[0]
        need = collision.thresholds.copy()
        if margin:
            need += np.minimum(collision.grid_margin,
                               REST_MARGIN_FRACTION * np.maximum(distance, 0.0))
        short = (need - distance) / collision.violation_scale
        k = int(np.argmax(short))
        if short[k] > 0 and short[k] > worst:
            worst = float(short[k])
            a, b = collision.pair_names[k]
            message = (f"{a} and {b} are {distance[k]:.4g} m apart there, under their minimum "
                       f"{collision.thresholds[k]:.4g} m" + (" and its margin" if margin and
                                                           distance[k] >= collision.thresholds[k]
                                                           else "")
                       + " (--allow-pair to let them come closer)")
            facts = {"joint": f"{a} / {b}", "value": float(distance[k]),
                     "limit": float(collision.thresholds[k])}
    return RestCheck(worst <= 0.0, worst, message, **facts)


def choose_rest_pose(model: pin.Model, limits: ExcitationLimits,
                     collision: CollisionChecker | None = None, safety: float = 0.0,
                     joint_names: list[str] | None = None,
                     given: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """The rest pose of the excitation (rad): ``given`` if any (LimitError if it is not
    feasible), else the middle of the limits if it is feasible (strictly: ``check_pose``
    with ``margin``, so that motions round it are too), else the feasible pose
    nearest to it (in fractions of each joint's range) among the points of the way from
    there to the URDF's zero (clipped into the limits; bisected to
    :data:`BISECTION_STEPS` steps) and :data:`RANDOM_POSES` poses drawn within the limits
    (seeded). LimitError naming the middle's violation when none is feasible."""
    if given is not None:
        pose = np.asarray(given, dtype=float).reshape(-1)
        if pose.shape != (model.nv,) or not np.all(np.isfinite(pose)):
            raise LimitError(f"rest pose must be {model.nv} finite values (rad), got "
                             f"{pose.tolist()}", value=pose.tolist())
        check = check_pose(model, limits, pose, collision, safety, joint_names, margin=True)
        if not check.feasible:
            raise LimitError(f"the rest pose is not feasible: {check.message}",
                             joint=check.joint, value=check.value, limit=check.limit)
        return pose
    middle = 0.5 * (limits.q_lower + limits.q_upper)
    first = check_pose(model, limits, middle, collision, safety, joint_names, margin=True)
    if first.feasible:
        return middle

    def feasible(pose: np.ndarray) -> bool:
        return check_pose(model, limits, pose, collision, safety, joint_names,
                          margin=True).feasible

    width = limits.q_upper - limits.q_lower
    found: list[np.ndarray] = []
    zero = np.clip(pin.neutral(model), limits.q_lower, limits.q_upper)
    fractions = np.linspace(0.0, 1.0, PATH_POINTS + 1)[1:]
    on_path = [f for f in fractions if feasible(middle + f * (zero - middle))]
    if on_path:  # bisect between the first feasible point and the one before it
        low, high = on_path[0] - 1.0 / PATH_POINTS, on_path[0]
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (low + high)
            if feasible(middle + mid * (zero - middle)):
                high = mid
            else:
                low = mid
        found.append(middle + high * (zero - middle))
    rng = np.random.default_rng(seed)
    for pose in rng.uniform(limits.q_lower, limits.q_upper, size=(RANDOM_POSES, model.nv)):
        if feasible(pose):
            found.append(pose)
    if not found:
        raise LimitError(f"no feasible rest pose: at the middle of the limits {first.message}; "
                         f"neither the way to the URDF's zero pose nor {RANDOM_POSES} poses "
                         "drawn within the limits are feasible", joint=first.joint,
                         value=first.value, limit=first.limit)
    distance = [float(np.max(np.abs(pose - middle) / width)) for pose in found]
    return found[int(np.argmin(distance))]


class FeasibleObjective:
    """The problem's batch objective at candidates shrunk towards the rest pose until they
    meet every constraint on the grid (see the module docstring); ``scale`` (e.g.
    :func:`.search.scale_to_limits`) maps a candidate to the point shrunk, first. Each
    row's result depends on that row alone. ``shrink_evaluations`` counts the extra
    evaluations.

    ``amplitudes``: a candidate also carries one amplitude per joint, in
    [:data:`AMPLITUDE_MIN`, 1] (the last n coordinates; ``lower``, ``upper`` and
    :meth:`initial_swarm` give the box and a start with every amplitude 1), which scales
    that joint's motion after ``scale``: the search can keep the joints at their limits
    and shrink only the one that brings two links together (UR5's shoulder lift swings
    the upper arm through its base over its whole range), where the shrinking towards
    the rest pose shrinks every joint alike.
    """

    def __init__(self, problem: ExcitationProblem,
                 scale: Callable[[ExcitationProblem, np.ndarray], np.ndarray] | None = None,
                 halvings: int = HALVINGS, amplitudes: bool = False) -> None:
        self.problem = problem
        self.scale = scale
        self.halvings = int(halvings)
        self.amplitudes = bool(amplitudes)
        self.shrink_evaluations = 0
        self.lower, self.upper = problem.lower, problem.upper  # the box searched
        if self.amplitudes:
            self.lower = np.concatenate([problem.lower, np.full(problem.n, AMPLITUDE_MIN)])
            self.upper = np.concatenate([problem.upper, np.ones(problem.n)])

    def initial_swarm(self, particles: int, rng: np.random.Generator) -> np.ndarray:
        """The problem's initial swarm, with every joint's amplitude 1."""
        z = self.problem.initial_swarm(particles, rng)
        return np.hstack([z, np.ones((len(z), self.problem.n))]) if self.amplitudes else z

    def points(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(points evaluated (P, dim), values (P,), violations (P,)) of candidates z."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        problem = self.problem
        amplitude = None
        if self.amplitudes:
            z, amplitude = z[:, :problem.dim], np.clip(z[:, problem.dim:], AMPLITUDE_MIN, 1.0)
        x = self.scale(problem, z) if self.scale is not None else z.copy()
        if amplitude is not None:
            x = (x.reshape(len(x), problem.n, problem.free_per_joint)
                 * amplitude[:, :, None]).reshape(x.shape)
        values, violations = self.problem(x)
        factor = np.ones(len(x))
        bad = np.flatnonzero(violations > 0)
        halved = np.zeros(len(x), dtype=bool)
        for _ in range(self.halvings):
            if bad.size == 0:
                break
            factor[bad] *= 0.5
            halved[bad] = True
            values[bad], violations[bad] = self._evaluate(x[bad] * factor[bad, None])
            bad = bad[violations[bad] > 0]
        # one bisection step for those shrunk: half way back towards the factor that failed
        trial = np.flatnonzero(halved & (violations <= 0))
        if trial.size:
            v, h = self._evaluate(x[trial] * (1.5 * factor[trial])[:, None])
            better = h <= 0
            factor[trial[better]] *= 1.5
            values[trial[better]] = v[better]
            violations[trial[better]] = h[better]
        return x * factor[:, None], values, violations

    def _evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.shrink_evaluations += len(x)
        return self.problem(x)

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, values, violations = self.points(z)
        return values, violations

    def point(self, z: np.ndarray) -> np.ndarray:
        """The point a candidate is evaluated at (dim,)."""
        return self.points(np.asarray(z, dtype=float)[None])[0][0]
