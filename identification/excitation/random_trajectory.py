"""A random Fourier trajectory within the excitation limits, for validation on unseen motion.

The paper's test trajectory is "arbitrary within the constraints": random coefficients,
shrunk to a random 50-100 % of the largest scale that meets the position, velocity and
acceleration limits; a draw that breaks a torque limit or, with a collision checker, comes
too close to the body or an obstacle (a test motion is played on the real robot too) is
shrunk towards the rest pose until it meets them (:mod:`.feasibility`), on the grid and
then on the dense one. So a test trajectory exists whenever the rest pose is feasible.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin

from identification.errors import SolverError
from identification.excitation.check import verify_trajectory
from identification.excitation.collision import CollisionChecker
from identification.excitation.feasibility import FeasibleObjective, choose_rest_pose
from identification.excitation.problem import ExcitationLimits, ExcitationProblem
from identification.trajectories.fourier import FourierTrajectory

DENSE_SHRINK_STEP = 0.8  # a draw whose dense check fails is shrunk by this, a few times
DENSE_SHRINKS = 6


def random_test_trajectory(
    model: pin.Model,
    limits: ExcitationLimits,
    harmonics: int,
    period: float,
    seed: int,
    dense_rate: float,
    draws: int = 200,
    collision: CollisionChecker | None = None,
    rest_pose: np.ndarray | None = None,
    amplitude: float = 1.0,
    dense_shrinks: int = DENSE_SHRINKS,
) -> tuple[FourierTrajectory, dict, float]:
    """A trajectory drawn at random within ``limits`` (``harmonics``, ``period`` s), verified
    on a grid at ``dense_rate`` Hz; with ``collision``, clear of the body and obstacles
    too. A draw that breaks a limit is shrunk towards the rest pose (``rest_pose``, rad;
    default :func:`.feasibility.choose_rest_pose`) until it meets every one. Returns
    (trajectory, margins, condition number); LimitError when the rest pose is not
    feasible, SolverError when none of ``draws`` draws is (not seen while the rest pose
    is). ``amplitude`` (0, 1]: every draw scaled down by it first (the motion about the
    rest pose); ``dense_shrinks``: shrinks by :data:`DENSE_SHRINK_STEP` a draw whose dense
    check fails may take."""
    if not (np.isfinite(amplitude) and 0 < amplitude <= 1):
        raise ValueError(f"amplitude must be in (0, 1], got {amplitude}")
    rest = choose_rest_pose(model, limits, collision, 0.01, given=rest_pose, seed=seed)
    if collision is not None:
        collision = copy.copy(collision)
        collision.fit_margins(rest)
    problem = ExcitationProblem(model, limits, harmonics=harmonics, period=period,
                                collision=collision, rest_pose=rest)
    objective = FeasibleObjective(problem)
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        z = amplitude * problem.initial_swarm(1, rng)
        points, values, violations = objective.points(z)
        if violations[0] > 0:
            continue
        point = points[0]
        for _ in range(int(dense_shrinks) + 1):
            trajectory = problem.trajectory(point)
            margins = verify_trajectory(model, trajectory, limits, dense_rate,
                                        collision=collision)
            if margins["feasible"]:
                value = values[0] if np.array_equal(point, points[0]) else \
                    float(problem(point[None])[0][0])
                return trajectory, margins, float(value)
            point = point * DENSE_SHRINK_STEP
    clear = " and clear of collisions" if collision is not None else ""
    scaled = f" scaled down to {amplitude:.0%}" if amplitude < 1 else ""
    raise SolverError(f"no random test trajectory within the limits{clear} in {draws} draws"
                      f"{scaled} (seed {seed}), even shrunk towards the rest pose", value=draws)
