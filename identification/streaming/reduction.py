"""The regression system ``W_base theta = tau`` reduced to small triangular factors.

Rows are added in blocks (``QRAccumulator.add``) and folded into one R factor per joint
(incremental Householder QR, i.e. TSQR over the blocks): for joint j,
``[W_j | tau_j] = Q_j R_j`` with ``W_j`` the rows of joint j restricted to its non-zero
base columns. Orthogonal transformations keep every quantity the estimators need:

- ``||W_j theta - tau_j||^2 = ||R_j [theta_j; -1]||^2`` for any theta (per-joint residuals,
  hence WLS weights and residual RMS, without a second pass over the data);
- for per-joint weights ``1 / sigma_j`` the weighted system's R is the R of the stacked
  ``R_j / sigma_j``: at most ``sum_j (c_j + 1)`` rows whatever the number of samples;
- its last column holds ``Q^T tau`` and, in its last row, the least-squares residual norm,
  without the cancellation of ``|tau|^2 - |Q^T tau|^2``.

The normal equations ``W^T W`` would square the condition number; R does not (the
benchmark and ``tests/test_streaming.py`` show the difference).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _fold(r: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """R of ``[r; rows]`` (Householder QR, LAPACK), square (c x c), zero-padded if short."""
    stacked = np.vstack([r, rows]) if r.size else rows
    out = np.linalg.qr(stacked, mode="r")
    if out.shape[0] < out.shape[1]:
        out = np.vstack([out, np.zeros((out.shape[1] - out.shape[0], out.shape[1]))])
    return out


@dataclass
class ReducedSystem:
    """Per-joint R factors of ``[W_base | tau]`` and the counts the estimators need.

    ``columns[j]``: indices (into the ``n_base`` base columns) of joint j's non-zero
    columns; ``factors[j]``: the (c_j + 1) x (c_j + 1) upper-triangular R of
    ``[W_j[:, columns[j]] | tau_j]``. ``n_samples`` samples of ``n_joints`` joints;
    ``equations[j]``: joint j's equations folded in (fewer than ``n_samples`` when a mask
    left some out; None: ``n_samples`` each). Counts such as ``rows`` and the estimators'
    degrees of freedom use ``n_samples``, as the zero rows of a masked dense system do.
    """

    n_base: int
    n_joints: int
    n_samples: int
    columns: list[np.ndarray]
    factors: list[np.ndarray]
    equations: np.ndarray | None = None

    def joint_equations(self) -> np.ndarray:
        """Equations folded in per joint (integers)."""
        if self.equations is None:
            return np.full(self.n_joints, self.n_samples, dtype=int)
        return np.asarray(self.equations, dtype=int)

    @property
    def rows(self) -> int:
        """Number of equations (samples x joints)."""
        return self.n_samples * self.n_joints

    def joint_factor(self, j: int) -> np.ndarray:
        """Joint j's factor over all base columns plus tau: (c_j + 1, n_base + 1)."""
        r = self.factors[j]
        out = np.zeros((r.shape[0], self.n_base + 1))
        out[:, self.columns[j]] = r[:, :-1]
        out[:, -1] = r[:, -1]
        return out

    def factor(self, joint_weights: np.ndarray | None = None) -> np.ndarray:
        """R (n_base + 1 square, upper triangular) of the system with joint j's rows
        multiplied by ``joint_weights[j]`` (default 1): ``R[:p, :p]`` is the base
        regressor's R, ``R[:p, p]`` is ``Q^T tau``, ``|R[p, p]|`` the residual norm."""
        weights = np.ones(self.n_joints) if joint_weights is None else np.asarray(joint_weights)
        stacked = np.vstack([weights[j] * self.joint_factor(j) for j in range(self.n_joints)])
        return _fold(np.zeros((0, self.n_base + 1)), stacked)

    def joint_residual_energy(self, values: np.ndarray) -> np.ndarray:
        """``||W_j theta - tau_j||^2`` per joint (N^2 m^2) for base values ``theta``."""
        values = np.asarray(values, dtype=float)
        out = np.empty(self.n_joints)
        for j in range(self.n_joints):
            r = self.factors[j]
            v = r[:, :-1] @ values[self.columns[j]] - r[:, -1]
            out[j] = float(v @ v)
        return out

    def residual_rms(self, values: np.ndarray) -> np.ndarray:
        """RMS of ``tau - W theta`` per joint (N m), as ``estimators.per_joint_rms``."""
        return np.sqrt(self.joint_residual_energy(values) / max(self.n_samples, 1))

    def physical_factor(self, projection: np.ndarray) -> np.ndarray:
        """A factor of ``[W | tau]`` over all columns, for ``physical``'s compressed problem:
        ``[R K | Q^T tau; 0 | rho]`` with ``K`` the base projection (``W = W_base K``), so
        ``||factor [theta; -1]|| = ||W theta - tau||`` for every full vector theta."""
        r = self.factor()
        p = self.n_base
        out = np.zeros((p + 1, projection.shape[1] + 1))
        out[:, :-1] = r[:, :p] @ projection
        out[:, -1] = r[:, p]
        return out

    def combine(self, other: ReducedSystem) -> ReducedSystem:
        """The system of both sets of rows (e.g. two files, or two segments)."""
        if other.n_base != self.n_base or other.n_joints != self.n_joints:
            raise ValueError("cannot combine reduced systems of different base parameters")
        columns, factors = [], []
        for j in range(self.n_joints):
            cols = np.union1d(self.columns[j], other.columns[j])
            parts = []
            for system in (self, other):
                r = system.factors[j]
                embedded = np.zeros((r.shape[0], len(cols) + 1))
                embedded[:, np.searchsorted(cols, system.columns[j])] = r[:, :-1]
                embedded[:, -1] = r[:, -1]
                parts.append(embedded)
            columns.append(cols)
            factors.append(_fold(np.zeros((0, len(cols) + 1)), np.vstack(parts)))
        return ReducedSystem(self.n_base, self.n_joints, self.n_samples + other.n_samples,
                             columns, factors,
                             self.joint_equations() + other.joint_equations())


class QRAccumulator:
    """Builds a ``ReducedSystem`` from blocks of rows: ``add(w_base_block, tau_block)``.

    ``columns[j]``: the base columns that can be non-zero in joint j's rows (default all);
    entries outside them must be zero (checked). Memory: the factors only.
    """

    def __init__(self, n_base: int, n_joints: int, columns: list[np.ndarray] | None = None):
        self.n_base = int(n_base)
        self.n_joints = int(n_joints)
        if columns is None:
            columns = [np.arange(self.n_base)] * self.n_joints
        self.columns = [np.asarray(c, dtype=int) for c in columns]
        self.factors = [np.zeros((0, len(c) + 1)) for c in self.columns]
        self.n_samples = 0
        self.equations = np.zeros(self.n_joints, dtype=int)

    def add(self, w_base: np.ndarray, tau: np.ndarray) -> None:
        """Fold in samples: ``w_base`` (n * n_joints, n_base) sample-major, ``tau`` (n * n_joints,)
        or (n, n_joints); or ``w_base`` already shaped (n, n_joints, n_base)."""
        w = np.asarray(w_base, dtype=float)
        w = w.reshape(-1, self.n_joints, self.n_base)
        y = np.asarray(tau, dtype=float).reshape(-1, self.n_joints)
        if y.shape[0] != w.shape[0]:
            raise ValueError(f"{w.shape[0]} samples of regressor rows but {y.shape[0]} of torques")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(y))):
            raise ValueError("regressor or torques contain NaN or inf")
        if w.shape[0] == 0:
            return
        for j in range(self.n_joints):
            outside = np.setdiff1d(np.arange(self.n_base), self.columns[j])
            if outside.size and np.any(w[:, j, outside]):
                raise ValueError(f"joint {j + 1}'s rows have non-zero values outside its columns")
            cols = self.columns[j]
            block = np.empty((w.shape[0], len(cols) + 1))
            block[:, :-1] = w[:, j, cols]
            block[:, -1] = y[:, j]
            self.factors[j] = _fold(self.factors[j], block)
        self.n_samples += w.shape[0]
        self.equations += w.shape[0]

    def add_joint_rows(self, j: int, rows: np.ndarray) -> None:
        """Fold in rows of joint j already restricted to ``columns[j]``, tau last
        ((n, c_j + 1)); call ``count`` once per block of samples."""
        self.factors[j] = _fold(self.factors[j], rows)
        self.equations[j] += rows.shape[0]

    def count(self, n_samples: int) -> None:
        """Record ``n_samples`` more samples added through ``add_joint_rows``."""
        self.n_samples += int(n_samples)

    def system(self) -> ReducedSystem:
        """The reduced system of every row added so far."""
        factors = []
        for r in self.factors:
            c = r.shape[1]
            if r.shape[0] < c:
                r = np.vstack([r, np.zeros((c - r.shape[0], c))])
            factors.append(r)
        return ReducedSystem(self.n_base, self.n_joints, self.n_samples,
                             [c.copy() for c in self.columns], factors, self.equations.copy())


def reduce_dense(w_base: np.ndarray, tau: np.ndarray, n_joints: int) -> ReducedSystem:
    """The reduced system of an observation matrix held in memory (all columns per joint)."""
    w = np.asarray(w_base, dtype=float)
    accumulator = QRAccumulator(w.shape[1], n_joints)
    accumulator.add(w, tau)
    return accumulator.system()
