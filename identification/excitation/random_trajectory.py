"""A random Fourier trajectory within the excitation limits, for validation on unseen motion.

The paper's test trajectory is "arbitrary within the constraints": random coefficients,
shrunk to a random 50-100 % of the largest scale that meets the position, velocity and
acceleration limits, redrawn until the torque limits hold too (checked on a dense grid),
and, with a collision checker, until every checked pair keeps its distance (a test motion
is played on the real robot too).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from identification.excitation.check import verify_trajectory
from identification.excitation.collision import CollisionChecker
from identification.excitation.problem import ExcitationLimits, ExcitationProblem
from identification.trajectories.fourier import FourierTrajectory


def random_test_trajectory(
    model: pin.Model,
    limits: ExcitationLimits,
    harmonics: int,
    period: float,
    seed: int,
    dense_rate: float,
    draws: int = 200,
    collision: CollisionChecker | None = None,
) -> tuple[FourierTrajectory, dict, float]:
    """A trajectory drawn at random within ``limits`` (``harmonics``, ``period`` s), verified
    on a grid at ``dense_rate`` Hz; with ``collision``, clear of the body and obstacles
    too (on the optimisation grid, then on the dense one). Returns (trajectory, margins,
    condition number); ValueError when none of ``draws`` draws meets every constraint."""
    problem = ExcitationProblem(model, limits, harmonics=harmonics, period=period,
                                collision=collision)
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        z = problem.initial_swarm(1, rng)
        values, violations = problem(z)
        if violations[0] > 0:
            continue
        trajectory = problem.trajectory(z[0])
        margins = verify_trajectory(model, trajectory, limits, dense_rate,
                                    collision=collision)
        if margins["feasible"]:
            return trajectory, margins, float(values[0])
    clear = " and clear of collisions" if collision is not None else ""
    raise ValueError(f"no random test trajectory within the limits{clear} in {draws} draws "
                     f"(seed {seed})")
