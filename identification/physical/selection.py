"""Choosing the prior weight by held-out prediction on blocks of the identification log.

For a weight ``lambda`` of the path (``estimate``), each block k is predicted by the
estimate fitted to the other blocks at the same balance of data and prior (the fold's
weight ``lambda * rows_-k / rows``, the unit of both the whole problem's noise
variance), and its residual energy ``E_k(lambda)`` (noise variances) is the held-out
error. The weight kept is the largest whose total held-out error is within one standard
error of the smallest on the path (the one-standard-error rule of cross-validation):
estimates that predict equally well, within what the blocks can tell apart, are
equally good, and the one closest to the prior is preferred. The standard error is
that of the paired differences ``E_u(lambda) - E_u(lambda_best)`` over the units u of
the held-out error, ``sqrt(U) * std_u``: the joints of every block when the blocks are
ReducedSystems (per-joint energies; two runs still give 2 n units), else the blocks.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from identification.physical.problem import PhysicalProblem, SolveResult
from identification.regressor.base_parameters import BaseParameters
from identification.streaming.reduction import ReducedSystem


class HeldOutPrediction:
    """The fold problems of a block cross-validation, warm-started along a weight path."""

    def __init__(self, blocks: Sequence[tuple[np.ndarray, int]], base: BaseParameters,
                 theta_prior: np.ndarray, n_joints: int, noise_variance: float, n_rows: int,
                 systems: Sequence[ReducedSystem | None] | None = None):
        self.held_out = [factor for factor, _ in blocks]
        self.systems = list(systems) if systems is not None else [None] * len(blocks)
        self.base = base
        self.noise_variance = float(noise_variance)
        self.folds: list[PhysicalProblem] = []
        self.shares: list[float] = []
        for k, (_, rows) in enumerate(blocks):
            # the other blocks' rows as one triangular factor (at most n_columns + 1 rows)
            others = np.linalg.qr(np.vstack([f for i, (f, _) in enumerate(blocks) if i != k]),
                                  mode="r")
            self.folds.append(PhysicalProblem(
                None, None, base, theta_prior, n_joints, factor=others, n_rows=n_rows - rows,
                noise_variance=noise_variance))
            self.shares.append((n_rows - rows) / n_rows)
        self.starts = [fold.theta0 for fold in self.folds]

    @property
    def n_blocks(self) -> int:
        """Number of blocks (folds)."""
        return len(self.folds)

    def energies(self, weight: float, tol: float,
                 max_iterations: int) -> tuple[np.ndarray, list[SolveResult]]:
        """Held-out residual energy of every unit (a block's joints, or the block) in noise
        variances at ``weight``, and the fold solves (each warm-started from its solve at
        the previous weight)."""
        out = []
        results = []
        for k, fold in enumerate(self.folds):
            fold.prior_weight = weight * self.shares[k]
            result = fold.solve(self.starts[k], tol, max_iterations)
            self.starts[k] = result.theta
            system = self.systems[k]
            if system is not None:  # per joint: the units of the standard error
                out.append(system.joint_residual_energy(self.base.project(result.theta))
                           / self.noise_variance)
            else:
                residual = self.held_out[k][:, :-1] @ result.theta - self.held_out[k][:, -1]
                out.append(np.array([float(residual @ residual) / self.noise_variance]))
            results.append(result)
        return np.concatenate(out), results


def standard_error(table: np.ndarray, i: int, best: int) -> float:
    """Standard error of ``sum_u (E_u[i] - E_u[best])`` over the units (noise variances)."""
    d = np.asarray(table[i]) - np.asarray(table[best])
    return float(np.sqrt(d.size) * np.std(d, ddof=1)) if d.size > 1 else 0.0


def one_standard_error(table: np.ndarray) -> tuple[int, int, float]:
    """``(chosen, best, se)`` for held-out energies ``table`` (steps in order of
    decreasing weight, units): ``best`` has the smallest total, ``chosen`` is the first
    step (largest weight) whose total exceeds it by at most its standard error ``se``."""
    table = np.asarray(table, dtype=float)
    totals = table.sum(axis=1)
    best = int(np.argmin(totals))
    for i in range(best + 1):
        se = standard_error(table, i, best)
        if totals[i] - totals[best] <= se:
            return i, best, se
    return best, best, 0.0  # not reached: i = best always qualifies
