"""A random Fourier trajectory within the excitation limits, for validation on unseen motion.

The paper's test trajectory is "arbitrary within the constraints": random coefficients,
shrunk to a random 50-100 % of the largest scale that meets the position, velocity and
acceleration limits, redrawn until the torque limits hold too (checked on a dense grid).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from identification.excitation import ExcitationLimits, ExcitationProblem, verify_trajectory
from identification.fourier import FourierTrajectory


def random_test_trajectory(
    model: pin.Model,
    limits: ExcitationLimits,
    harmonics: int,
    period: float,
    seed: int,
    dense_rate: float,
    draws: int = 200,
) -> tuple[FourierTrajectory, dict, float]:
    """A trajectory drawn at random within ``limits`` (``harmonics``, ``period`` s), verified
    on a grid at ``dense_rate`` Hz. Returns (trajectory, margins, condition number);
    ValueError when none of ``draws`` draws meets every limit."""
    problem = ExcitationProblem(model, limits, harmonics=harmonics, period=period)
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        z = problem.initial_swarm(1, rng)
        values, violations = problem(z)
        if violations[0] > 0:
            continue
        trajectory = problem.trajectory(z[0])
        margins = verify_trajectory(model, trajectory, limits, dense_rate)
        if margins["feasible"]:
            return trajectory, margins, float(values[0])
    raise ValueError(f"no random test trajectory within the limits in {draws} draws "
                     f"(seed {seed})")
