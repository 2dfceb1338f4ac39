"""Optimal excitation trajectories (paper section III.C-D): the problem the swarm solves.

Decision vector: per joint, the 2N - 2 free coordinates of ``fourier.rest_basis`` (the
coefficients that leave the robot at rest at t = 0 and t = T), joint-major. Offsets q0
put the middle of each joint's motion (on the optimisation grid) at the middle of its
limits, so the position constraint is ``range_j <= width_j``.

Criteria over the base regressor Wb (the base columns of W stacked over the samples):
``cond`` (eq. 19, sigma_max / sigma_min), ``cond-scaled`` (the same with every column
scaled to unit norm) and ``logdet`` (D-optimality, ``-log det(Wb^T Wb / n_samples)``).
Constraints (on the optimisation grid, with a small safety factor, then verified on a
dense grid): positions within limits, |qd| <= v_max, |qdd| <= a_max, |tau| <= tau_max
with tau from the nominal model (``W @ theta + armature * qdd``, which is Pinocchio's rnea).
Units: rad, rad/s, rad/s^2, N m, s.

The criteria live in ``criteria``, the search strategy (scaling, restarts, polish) in
``search``, the dense-grid check in ``check`` and the optimiser that runs them all in
``optimiser``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import repeat
from typing import Any

import numpy as np
import pinocchio as pin

from identification.compute.blas import limit_blas_threads, single_blas_thread
from identification.compute.worker_group import WorkerGroup, fork_available
from identification.excitation.collision import CollisionChecker
from identification.excitation.criteria import (
    CRITERIA,
    criteria_from_grams,
    criterion_value,
)
from identification.excitation.gram import (
    RowSupport,
    row_supports,
    sparse_gram,
    sparse_gram_of_rows,
    supports_hold,
)
from identification.regressor.base_parameters import BaseParameters, compute_base_parameters
from identification.regressor.batch import BatchRegressor, supports
from identification.regressor.friction import smooth_sign
from identification.regressor.observation import ColumnSet, extra_columns
from identification.regressor.parameters import standard_parameters
from identification.trajectories.fourier import (
    FourierTrajectory,
    coefficients_from_free,
    rest_basis,
)

DEFAULT_ACCEL_LIMIT = 10.0  # rad/s^2, every joint (see docs/design/excitation.md)
DEFAULT_PERIOD = 10.0  # s (omega_f = 0.2 pi rad/s, the paper's)
DEFAULT_HARMONICS = 5
DEFAULT_SAMPLES = 200  # optimisation grid over one period
DEFAULT_SAFETY = 0.01  # limits are shrunk by 1 % on the optimisation grid
CONSTRAINTS = ("position", "velocity", "acceleration", "torque")


@dataclass(frozen=True)
class ExcitationLimits:
    """Per-joint limits: positions (rad), |qd| (rad/s), |qdd| (rad/s^2), |tau| (N m)."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def build(cls, n: int, q_lower, q_upper, v_max, tau_max, a_max, joint_names=None):
        """Broadcast and check the limits of an ``n``-joint model; one-line errors."""
        names = list(joint_names) if joint_names is not None else [f"joint {j + 1}"
                                                                    for j in range(n)]
        arrays = {}
        for key, value in (("q_lower", q_lower), ("q_upper", q_upper), ("v_max", v_max),
                           ("a_max", a_max), ("tau_max", tau_max)):
            array = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() \
                if np.ndim(value) == 0 else np.asarray(value, dtype=float).reshape(-1)
            if array.shape != (n,):
                raise ValueError(f"limit '{key}' must have {n} values (one per joint), "
                                 f"got {array.size}")
            if not np.all(np.isfinite(array)):
                j = int(np.flatnonzero(~np.isfinite(array))[0])
                raise ValueError(f"limit '{key}' of {names[j]} is not finite ({array[j]})")
            arrays[key] = array
        for j in range(n):
            if arrays["q_upper"][j] <= arrays["q_lower"][j]:
                raise ValueError(
                    f"infeasible limits: {names[j]} position limits are empty "
                    f"([{arrays['q_lower'][j]:.4g}, {arrays['q_upper'][j]:.4g}] rad)"
                )
            for key, unit in (("v_max", "rad/s"), ("a_max", "rad/s^2"), ("tau_max", "N m")):
                if arrays[key][j] <= 0:
                    raise ValueError(f"infeasible limits: {names[j]} {key} must be positive, "
                                     f"got {arrays[key][j]:.4g} {unit}")
        return cls(**arrays)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-able lists."""
        return {k: getattr(self, k).tolist()
                for k in ("q_lower", "q_upper", "v_max", "a_max", "tau_max")}


class ExcitationProblem:
    """Decision vector -> trajectory, criterion and constraint violation (vectorised).

    ``collision`` (a :class:`.collision.CollisionChecker`) adds the distance
    constraint: at every sample of the grid every checked pair keeps its threshold.
    ``parallel(jobs)`` evaluates the swarm in ``jobs`` processes; each particle's result
    does not depend on how the swarm is split, so any ``jobs`` gives the same numbers.

    ``rest_pose`` (rad; default the middle of the limits): the middle of every joint's
    motion, so the position constraint is ``range_j <= 2 min(upper_j - r_j, r_j - lower_j)``
    and a decision vector scaled towards 0 shrinks the motion towards the arm held still
    there (:mod:`.feasibility`). ``columns``: the columns the criterion covers, as
    identify fits them (``identification.regressor.observation.ColumnSet``: rigid body,
    then friction, offset and rotor inertia per joint; default the rigid body alone); the
    base parameters are those of these columns.
    """

    def __init__(
        self,
        model: pin.Model,
        limits: ExcitationLimits,
        *,
        harmonics: int = DEFAULT_HARMONICS,
        period: float = DEFAULT_PERIOD,
        n_samples: int = DEFAULT_SAMPLES,
        criterion: str = "cond",
        base: BaseParameters | None = None,
        theta: np.ndarray | None = None,
        safety: float = DEFAULT_SAFETY,
        base_seed: int = 0,
        collision: CollisionChecker | None = None,
        rest_pose: np.ndarray | None = None,
        columns: ColumnSet | None = None,
    ) -> None:
        if criterion not in CRITERIA:
            raise ValueError(f"unknown criterion '{criterion}' (choose from {', '.join(CRITERIA)})")
        if isinstance(harmonics, bool) or int(harmonics) != harmonics or harmonics < 1:
            raise ValueError(f"harmonics must be an integer >= 1, got {harmonics}")
        if harmonics < 2:
            raise ValueError(
                f"harmonics must be >= 2: with {harmonics} harmonic the rest constraints "
                "(qd = qdd = 0 at both ends) leave no motion"
            )
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be positive and finite (s), got {period}")
        if n_samples < 2:
            raise ValueError(f"n_samples must be >= 2, got {n_samples}")
        if not 0 <= safety < 0.5:
            raise ValueError(f"safety must be in [0, 0.5), got {safety}")
        self.model = model
        self.data = model.createData()
        self.n = model.nv
        self.limits = limits
        self.harmonics = int(harmonics)
        self.period = float(period)
        self.omega_f = 2.0 * math.pi / self.period
        self.n_samples = int(n_samples)
        self.criterion = criterion
        self.safety = float(safety)
        self.collision = collision
        self.columns = ColumnSet() if columns is None else columns
        column_names = self.columns.names(self.n)
        if base is None:
            base = compute_base_parameters(model, limits.q_lower, limits.q_upper,
                                           columns=self.columns, seed=base_seed)
        if list(base.column_names) != column_names:
            raise ValueError(f"the base parameters must be of the {len(column_names)} columns "
                             f"{column_names[0]} .. {column_names[-1]} (the criterion's), got "
                             f"{len(base.column_names)}")
        self.base = base
        self.base_indices = np.asarray(base.base_indices, dtype=np.intp)
        self.theta = standard_parameters(model) if theta is None else np.asarray(theta, float)
        self.armature = np.asarray(model.armature, dtype=float).copy()
        n10 = 10 * self.n
        # base columns beyond the rigid body: (position among the base columns, joint,
        # kind), each non-zero in its joint's row only
        self._rigid_count = int(np.sum(self.base_indices < n10))
        self._extras = [(k, *_extra_column(column_names[int(i)]))
                        for k, i in enumerate(self.base_indices) if i >= n10]
        # the nominal model's values of every column: no friction, its rotor inertia
        theta_columns = np.zeros(len(column_names))
        theta_columns[:n10] = self.theta
        if self.columns.armature:
            theta_columns[column_names.index("Ia_1"):][:self.n] = self.armature
        self._armature_in_base = self.columns.armature
        self._supports = self._row_supports()
        # the rigid base columns of many samples at once (numpy), when the joints allow it
        self._batch_regressor = (BatchRegressor(model, self.base_indices[:self._rigid_count])
                                 if supports(model) else None)
        self._theta_base = base.project(theta_columns)

        self.basis = rest_basis(self.harmonics)  # (2N, 2N-2)
        self.free_per_joint = self.basis.shape[1]
        self.dim = self.n * self.free_per_joint
        self.times = np.linspace(0.0, self.period, self.n_samples, endpoint=False)
        kw = self.omega_f * np.arange(1, self.harmonics + 1)
        phase = np.outer(self.times, kw)
        s, c = np.sin(phase), np.cos(phase)
        # Per free coordinate of a joint: its position, velocity and acceleration signals.
        a_part, b_part = self.basis[: self.harmonics], self.basis[self.harmonics:]
        self._pos = (s / kw) @ a_part - (c / kw) @ b_part  # (T, 2N-2)
        self._vel = c @ a_part + s @ b_part
        self._acc = -(s * kw) @ a_part + (c * kw) @ b_part
        # one product per particle gives all three signals: (2N-2, 3T)
        self._signals = np.ascontiguousarray(np.vstack([self._pos, self._vel, self._acc]).T)
        if rest_pose is None:  # the middle of the limits: the whole range
            rest_pose = 0.5 * (limits.q_upper + limits.q_lower)
            room = limits.q_upper - limits.q_lower
        else:
            rest_pose = np.asarray(rest_pose, dtype=float).reshape(-1)
            if rest_pose.shape != (self.n,) or not np.all(
                    (rest_pose >= limits.q_lower) & (rest_pose <= limits.q_upper)):
                raise ValueError(f"rest pose must be {self.n} values within the position "
                                 f"limits (rad), got {np.asarray(rest_pose).tolist()}")
            room = 2.0 * np.minimum(limits.q_upper - rest_pose, rest_pose - limits.q_lower)
        self.rest_pose = rest_pose
        self._width = room * (1.0 - self.safety)
        self._centre = rest_pose
        self._v_lim = limits.v_max * (1.0 - self.safety)
        self._a_lim = limits.a_max * (1.0 - self.safety)
        self._tau_lim = limits.tau_max * (1.0 - self.safety)
        bound = np.minimum.reduce([
            limits.v_max,
            limits.a_max / self.omega_f,
            self.omega_f * np.maximum(room, 1e-12) / 2.0,
        ])
        self.upper = np.repeat(bound, self.free_per_joint)  # rad/s, joint-major
        self.lower = -self.upper
        self._blocks = np.empty((self.n_samples, self.n, 10 * self.n))
        # particles evaluated per batch (bounded memory of the stacked signals)
        self._batch = max(1, _BATCH_VALUES // (self.n_samples * self.n * 10))
        self._w_buffer: np.ndarray | None = None  # see _workspace
        self._wb_buffer: np.ndarray | None = None
        self._rows_buffer: np.ndarray | None = None  # see base_rows
        self.evaluations = 0
        self._pool = None
        self.jobs = 1

    # --- decision vector <-> trajectory -------------------------------------------------
    def signals(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For a swarm z (P, dim): q0 (P, n) and q, qd, qdd on the grid, each (P, n, T)
        (joint-major; one matrix product per particle, independent of P)."""
        zz = np.asarray(z, dtype=float).reshape(-1, self.n, self.free_per_joint)
        sig = np.matmul(zz, self._signals)  # (P, n, 3T)
        t = self.n_samples
        p, qd, qdd = sig[:, :, :t], sig[:, :, t:2 * t], sig[:, :, 2 * t:]
        q0 = self._centre - 0.5 * (p.max(axis=2) + p.min(axis=2))
        return q0, p + q0[:, :, None], qd, qdd

    def kinematics(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For a swarm z (P, dim): q0 (P, n) and q, qd, qdd on the grid, each (P, T, n)."""
        q0, q, qd, qdd = self.signals(z)
        return (q0, *(np.ascontiguousarray(x.transpose(0, 2, 1)) for x in (q, qd, qdd)))

    def trajectory(self, z: np.ndarray) -> FourierTrajectory:
        """The (rest-to-rest, centred) trajectory of one decision vector."""
        a, b = coefficients_from_free(z, self.basis, self.n)
        q0, _, _, _ = self.signals(np.asarray(z).reshape(1, -1))
        return FourierTrajectory(q0[0], a, b, self.omega_f)

    def kinematic_violation(self, q, qd, qdd, axis: int = 1) -> np.ndarray:
        """Sum over joints of the relative excess of range, |qd| and |qdd| (P,); the
        samples run along ``axis`` (1: (P, T, n) arrays, 2: (P, n, T))."""
        rng = q.max(axis=axis) - q.min(axis=axis)
        v = np.abs(qd).max(axis=axis)
        a = np.abs(qdd).max(axis=axis)
        excess = (np.maximum(rng / self._width - 1.0, 0.0)
                  + np.maximum(v / self._v_lim - 1.0, 0.0)
                  + np.maximum(a / self._a_lim - 1.0, 0.0))
        return excess.sum(axis=1)

    def kinematic_scale(self, z: np.ndarray) -> np.ndarray:
        """Largest factor s (P,) such that s z meets the position, velocity and accel limits."""
        _, q, qd, qdd = self.signals(z)
        rng = q.max(axis=2) - q.min(axis=2)
        ratios = np.concatenate([
            rng / self._width, np.abs(qd).max(axis=2) / self._v_lim,
            np.abs(qdd).max(axis=2) / self._a_lim], axis=1)
        worst = ratios.max(axis=1)
        return np.where(worst > 0, 1.0 / np.maximum(worst, 1e-300), np.inf)

    # --- regressor, torque, criterion ----------------------------------------------------
    def regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                  out: np.ndarray | None = None) -> np.ndarray:
        """Stacked joint torque regressor (T n, 10 n) of one sampled trajectory ((T, n) each)."""
        blocks = self._blocks if out is None else out
        # Pinocchio returns a new array per call: each is copied into the buffer while it
        # is in the cache (3-4 % faster than keeping them all for one concatenate);
        # repeat() instead of a partial saves one call layer per sample
        count = q.shape[0]
        for k, sample in enumerate(map(pin.computeJointTorqueRegressor,
                                       repeat(self.model, count), repeat(self.data, count),
                                       q, qd, qdd)):
            blocks[k] = sample
        return blocks.reshape(count * self.n, 10 * self.n)

    def _row_supports(self) -> list[RowSupport]:
        """The rigid base columns each regressor row can reach (its joint's subtree),
        checked on one regressor sample at a fixed generic state; every rigid column for
        every row if the check fails (then the Gram matrix is the dense product). The
        friction and rotor-inertia columns reach their own joint's row only."""
        rigid = self.base_indices[:self._rigid_count]
        supports = row_supports(self.model, rigid)
        state = np.random.default_rng(12345).uniform(-1.0, 1.0, size=(3, self.n))
        q = pin.neutral(self.model)
        if self.model.nq == self.n:  # revolute and prismatic joints: away from zero too
            q = q + state[0]
        sample = pin.computeJointTorqueRegressor(self.model, self.data, q, state[1], state[2]
                                                 ).reshape(self.n, -1)  # 1-D for one joint
        if supports_hold(sample, rigid, supports):
            return supports
        everything = np.arange(len(rigid))
        block = slice(0, len(rigid))
        return [RowSupport(row, everything, block) for row in range(self.n)]

    def _extra_values(self, qd: np.ndarray, qdd: np.ndarray, out: np.ndarray) -> None:
        """The friction and rotor-inertia base columns into ``out`` (n, c, S) (their
        joint's row; zero elsewhere) from qd, qdd (S, n)."""
        for k, joint, kind in self._extras:
            out[:, k, :] = 0.0
            if kind == "fv":
                out[joint, k, :] = qd[:, joint]
            elif kind == "fc":
                out[joint, k, :] = smooth_sign(qd[:, joint], self.columns.coulomb_speed)
            elif kind == "f0":
                out[joint, k, :] = 1.0
            else:  # Ia
                out[joint, k, :] = qdd[:, joint]

    def _gram_extras(self, rows: np.ndarray, samples: slice, out: np.ndarray) -> None:
        """The friction and rotor-inertia rows and columns of one trajectory's Gram matrix
        (``out``, its rigid block already filled): each extra column meets the rigid
        columns in its joint's row only, and the other extras of that joint."""
        c_r = self._rigid_count
        by_joint: dict[int, list[int]] = {}
        for k, joint, _ in self._extras:
            by_joint.setdefault(joint, []).append(k)
        out[c_r:, :] = 0.0
        out[:, c_r:] = 0.0
        for joint, positions in by_joint.items():
            values = rows[joint, positions, samples]  # (k, T)
            cross = rows[joint, :c_r, samples] @ values.T  # (c_r, k)
            out[:c_r, positions] = cross
            out[positions, :c_r] = cross.T
            out[np.ix_(positions, positions)] = values @ values.T

    def evaluate_one(self, q, qd, qdd) -> tuple[float, float]:
        """Criterion and torque violation of one sampled trajectory ((T, n) arrays)."""
        values, violations = self._evaluate_batch(q[None], qd[None], qdd[None])
        return float(values[0]), float(violations[0])

    def _workspace(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Buffers for ``t`` samples, kept between calls (a fresh array costs its page
        faults every time): the regressor (t, n, 10 n) and its base columns (t n, c)."""
        if self._w_buffer is None or self._w_buffer.shape[0] != t:
            n, c = self.n, len(self.base_indices)
            self._w_buffer = np.empty((t, n, 10 * n))
            self._wb_buffer = np.empty((t * n, c))
        return self._w_buffer, self._wb_buffer

    def base_rows(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Base columns of the regressor of trajectories q, qd, qdd (P, T, n), by the batch
        regressor: (n, c, P T), row i and base column c of sample p T + t (a view of a
        buffer kept for the next calls: a fresh array costs its page faults every time)."""
        count, t, n = q.shape
        samples = count * t
        if self._rows_buffer is None or self._rows_buffer.shape[2] < samples:
            self._rows_buffer = np.empty((n, len(self.base_indices), samples))
        rows = self._rows_buffer[:, :, :samples]
        qd2, qdd2 = qd.reshape(-1, n), qdd.reshape(-1, n)
        self._batch_regressor.compute(q.reshape(-1, n), qd2, qdd2,
                                      out=rows[:, :self._rigid_count]
                                      if self._extras else rows)
        if self._extras:
            self._extra_values(qd2, qdd2, rows)
        return rows

    def _evaluate_batch(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray]:
        """Criteria and torque (+ distance) violations of trajectories q, qd, qdd (P, T, n).

        The base columns of every sample at once (:meth:`base_rows`; Pinocchio one
        sample at a time when the batch regressor does not take the model's joints);
        the torques from them and the base parameters (``W theta = Wb theta_b``); per
        particle the Gram matrix of its base columns (symmetric rank-k products, each
        joint's rows only into the block of the columns they reach: ``regressor_gram``);
        then the criteria of all the Gram matrices in one call (LAPACK per matrix). Every
        particle's numbers come from operations on that particle alone, so they do not
        depend on the batch it is in.
        """
        if self._batch_regressor is None:
            values, tau = self._criteria_by_pinocchio(q, qd, qdd)
        else:
            count, t, n = q.shape
            rows = self.base_rows(q, qd, qdd)
            tau = np.matmul(self._theta_base, rows).reshape(n, count, t).transpose(1, 2, 0)
            c, c_r = rows.shape[1], self._rigid_count
            gram = np.empty((count, c, c))
            for i in range(count):
                part = slice(i * t, (i + 1) * t)
                sparse_gram_of_rows(rows[:, :c_r] if self._extras else rows, part,
                                    self._supports, gram[i, :c_r, :c_r])
                if self._extras:
                    self._gram_extras(rows, part, gram[i])
            values = criteria_from_grams(gram, self.criterion, t)
        t = q.shape[1]
        if not self._armature_in_base:  # else in the rotor-inertia columns already
            tau = tau + self.armature * qdd
        violations = np.maximum(np.abs(tau).max(axis=1) / self._tau_lim - 1.0, 0.0).sum(axis=1)
        if np.any(np.isnan(values)):
            w3, _ = self._workspace(t)
            w = w3.reshape(t * q.shape[2], -1)
            for i in np.flatnonzero(np.isnan(values)):
                self.regressor(q[i], qd[i], qdd[i], out=w3)
                values[i] = criterion_value(self._with_extras(w, qd[i], qdd[i]),
                                            self.criterion, t)
        if self.collision is not None:
            violations = violations + self.collision.violations(q)
        return values, violations

    def _with_extras(self, w: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The base columns of a stacked rigid-body regressor w (T n, 10 n) of samples
        qd, qdd (T, n), with the friction and rotor-inertia columns when there are any."""
        if not self.columns.has_extra:
            return w[:, self.base_indices]
        return np.hstack([w, extra_columns(qd, qdd, self.columns)])[:, self.base_indices]

    def _criteria_by_pinocchio(self, q, qd, qdd) -> tuple[np.ndarray, np.ndarray]:
        """Criteria (nan: use the SVD) and rigid-body torques (P, T, n) with Pinocchio's
        regressor, one particle at a time while its regressor is in the cache."""
        count, t, n = q.shape
        w3, wb = self._workspace(t)
        w = w3.reshape(t * n, 10 * n)
        c = wb.shape[1]
        tau = np.empty((count, t * n))
        gram = np.empty((count, c, c))
        for i in range(count):
            self.regressor(q[i], qd[i], qdd[i], out=w3)
            np.matmul(w, self.theta, out=tau[i])
            if self._extras:  # friction and rotor inertia: the dense product
                wb_i = self._with_extras(w, qd[i], qdd[i])
                gram[i] = wb_i.T @ wb_i
                if self._armature_in_base:
                    tau[i] += (self.armature * qdd[i]).reshape(-1)
                continue
            # mode="clip": no bounds check (the indices are in range by construction)
            np.take(w, self.base_indices, axis=1, out=wb, mode="clip")
            sparse_gram(wb.reshape(t, n, c), self._supports, gram[i])
        return criteria_from_grams(gram, self.criterion, t), tau.reshape(count, t, n)

    def evaluate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and total violations (P,) of z (P, dim), in this process."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        _, qj, qdj, qddj = self.signals(z)
        violations = self.kinematic_violation(qj, qdj, qddj, axis=2)
        q, qd, qdd = (np.ascontiguousarray(x.transpose(0, 2, 1)) for x in (qj, qdj, qddj))
        values = np.empty(z.shape[0])
        for start in range(0, z.shape[0], self._batch):
            part = slice(start, start + self._batch)
            values[part], extra = self._evaluate_batch(q[part], qd[part], qdd[part])
            violations[part] += extra
        return values, violations

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Swarm objective: values and total violations (P,) for z (P, dim)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        if self._pool is None or z.shape[0] < 2:
            values, violations = self.evaluate(z)
        else:  # one chunk per process: the first here, the others in the workers
            chunks = [c for c in np.array_split(z, self.jobs) if len(c)]
            self._pool.submit(_evaluate_in_worker, chunks[1:])
            parts = [self.evaluate(chunks[0]), *self._pool.collect()]
            values = np.concatenate([p[0] for p in parts])
            violations = np.concatenate([p[1] for p in parts])
        self.evaluations += z.shape[0]
        return values, violations

    def collision_distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distances (m) of the collision pairs at the configurations q (T, n),
        (T, pairs): split over the worker processes inside :meth:`parallel` (the same
        numbers as ``collision.distances(q)``, one configuration at a time)."""
        if self.collision is None:
            raise ValueError("the excitation problem has no collision checker")
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if self._pool is None or q.shape[0] < 2:
            return self.collision.distances(q)
        chunks = [c for c in np.array_split(q, self.jobs) if len(c)]
        self._pool.submit(_distances_in_worker, chunks[1:])
        return np.concatenate([self.collision.distances(chunks[0]), *self._pool.collect()])

    @contextmanager
    def parallel(self, jobs: int = 1) -> Iterator[ExcitationProblem]:
        """Evaluate in ``jobs`` processes inside the ``with`` block (1: in this one): this
        process and ``jobs - 1`` workers, each a chunk of every batch; every process's
        OpenBLAS at one thread meanwhile (restored after), so they do not oversubscribe
        the cores."""
        if isinstance(jobs, bool) or int(jobs) != jobs or jobs < 1:
            raise ValueError(f"jobs must be an integer >= 1, got {jobs}")
        if jobs == 1 or self._pool is not None:
            yield self
            return
        global _WORKER_PROBLEM
        workers = int(jobs) - 1
        with single_blas_thread():
            if fork_available():
                _WORKER_PROBLEM = self  # inherited by the forked workers
                pool = WorkerGroup(workers, _set_worker_problem, (None,))
            else:  # the problem travels to each worker by pickle
                pool = WorkerGroup(workers, _set_worker_problem, (self,))
            self._pool, self.jobs = pool, int(jobs)
            try:
                yield self
            finally:
                self._pool, self.jobs = None, 1
                _WORKER_PROBLEM = None
                pool.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_pool"], state["jobs"], state["data"] = None, 1, None
        state["_w_buffer"] = state["_wb_buffer"] = state["_rows_buffer"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.data = self.model.createData()

    def initial_swarm(self, particles: int, rng: np.random.Generator) -> np.ndarray:
        """Random points of the box, each shrunk to a random 50-100 % of its largest scale
        meeting the position, velocity and acceleration limits."""
        z = rng.uniform(self.lower, self.upper, size=(particles, self.dim))
        scale = np.minimum(self.kinematic_scale(z), 1.0)
        return z * (scale * rng.uniform(0.5, 1.0, size=particles))[:, None]


def _extra_column(name: str) -> tuple[int, str]:
    """(joint index from 0, kind) of a friction or rotor-inertia column name (``fv_3``)."""
    kind, _, joint = name.partition("_")
    return int(joint) - 1, kind


_BATCH_VALUES = 2_000_000  # regressor values held at once per process (16 MB)
_WORKER_PROBLEM: ExcitationProblem | None = None


def _set_worker_problem(problem: ExcitationProblem | None) -> None:
    """Worker start: one BLAS thread (the workers share the cores), the problem unless
    inherited by fork."""
    global _WORKER_PROBLEM
    limit_blas_threads(1)
    if problem is not None:
        _WORKER_PROBLEM = problem


def _evaluate_in_worker(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _WORKER_PROBLEM.evaluate(z)


def _distances_in_worker(q: np.ndarray) -> np.ndarray:
    return _WORKER_PROBLEM.collision.distances(q)
