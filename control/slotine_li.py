"""The Slotine-Li adaptive controller (paper eq. 30-36, 46-47).

    qd_r  = qd_d  - Lambda (q - q_d)          reference velocity (rad/s)
    qdd_r = qdd_d - Lambda (qd - qd_d)        reference acceleration (rad/s^2)
    s     = qd - qd_r                         sliding variable (rad/s)
    tau   = Y(q, qd, qd_r, qdd_r) theta_hat - K_D s          (N m)
    theta_hat_dot = -P Y^T s

The parameters are adapted either in the 10 n standard coordinates or in
base-parameter coordinates (the columns ``base_indices`` of Y), optionally
followed by per-joint friction and rotor-inertia terms (control/joint_terms.py,
kept >= 0 by projection). ``adaptation="composite"`` adds the torque prediction
error of the filtered dynamics to the update and makes P a bounded least-squares
gain (control/composite.py). Options: torque saturation at the effort limits
(counted), a dead zone on |s| (no tracking-error adaptation while
``||s|| <= dead_zone``) and projection of theta_hat onto box bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from control.composite import (
    DEFAULT_FILTER_BANDWIDTH,
    DEFAULT_FORGETTING,
    DEFAULT_PREDICTION_WEIGHT,
    CompositePredictor,
)
from control.joint_terms import (
    DEFAULT_COULOMB_VELOCITY,
    check_terms,
    control_values,
    lower_bounds,
)
from control.regressor import slotine_li_regressor, torque_regressor

_torque_regressor = torque_regressor

_INV_SQRT2 = 1.0 / math.sqrt(2.0)
ADAPTATIONS = ("gradient", "composite")

Regressor = Callable[
    [pin.Model, pin.Data, np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray
]


def _diagonal_or_matrix(value: np.ndarray | float, size: int, name: str) -> np.ndarray:
    """A gain given as scalar, diagonal (size,) or matrix (size, size); returned as given shape."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape not in ((size,), (size, size)):
        raise ValueError(f"{name}: expected a scalar, {size} values or a {size}x{size} matrix, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite gain")
    if np.any((np.diag(arr) if arr.ndim == 2 else arr) < 0):
        raise ValueError(f"{name}: negative gain")
    return arr


def _apply(gain: np.ndarray, x: np.ndarray) -> np.ndarray:
    return gain * x if gain.ndim == 1 else gain @ x


class SlotineLiController:
    """Slotine-Li adaptive controller on a Pinocchio model (its inertias are not used).

    ``kd`` (N m s/rad) and ``lam`` (1/s): scalar, per-joint diagonal or matrix.
    ``gamma``: the adaptation gain P (scalar, diagonal or matrix over the adapted
    coordinates). ``theta0``: initial estimate, 10 n standard values, or the base
    values when ``base_indices`` is given, then n values per joint term
    (``joint_terms`` from fv, fc, f0, Ia). ``tau_max`` (N m): symmetric limits.
    ``adaptation``: "gradient" (theta_hat_dot = -P Y^T s, P fixed) or "composite"
    (``prediction_weight`` R, ``filter_bandwidth`` rad/s, ``forgetting`` 1/s; P
    starts at ``gamma``). ``coulomb_velocity`` v_s (rad/s) of tanh(qd / v_s).
    """

    def __init__(
        self,
        model: pin.Model,
        kd: np.ndarray | float,
        lam: np.ndarray | float,
        gamma: np.ndarray | float,
        theta0: np.ndarray,
        base_indices: np.ndarray | None = None,
        tau_max: np.ndarray | None = None,
        adapt: bool = True,
        dead_zone: float = 0.0,
        theta_lower: np.ndarray | None = None,
        theta_upper: np.ndarray | None = None,
        regressor: Regressor = slotine_li_regressor,
        joint_terms: Sequence[str] = (),
        coulomb_velocity: float = DEFAULT_COULOMB_VELOCITY,
        adaptation: str = "gradient",
        prediction_weight: np.ndarray | float = DEFAULT_PREDICTION_WEIGHT,
        filter_bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
        forgetting: float = DEFAULT_FORGETTING,
    ) -> None:
        self.model = model
        self.data = model.createData()
        n = model.nv
        self.n = n
        self.kd = _diagonal_or_matrix(kd, n, "K_D")
        self.lam = _diagonal_or_matrix(lam, n, "Lambda")
        self.base_indices = None if base_indices is None else np.asarray(base_indices, dtype=int)
        n_rigid = 10 * n if self.base_indices is None else len(self.base_indices)
        self.joint_terms = check_terms(joint_terms)
        if not (math.isfinite(coulomb_velocity) and coulomb_velocity > 0):
            raise ValueError(f"Coulomb smoothing velocity must be > 0 rad/s, got "
                             f"{coulomb_velocity}")
        self.coulomb_velocity = float(coulomb_velocity)
        self.n_rigid = n_rigid
        n_theta = n_rigid + len(self.joint_terms) * n
        if adaptation not in ADAPTATIONS:
            raise ValueError(f"unknown adaptation '{adaptation}' (gradient or composite)")
        self.adaptation = adaptation
        if self.base_indices is not None and (
            self.base_indices.min(initial=0) < 0 or self.base_indices.max(initial=0) >= 10 * n
        ):
            raise ValueError(f"base_indices must lie in [0, {10 * n}) (the standard columns)")
        self.gamma = _diagonal_or_matrix(gamma, n_theta, "P (adaptation gain)")
        self._gain_dt, self._gain_times_dt = 0.0, self.gamma * 0.0
        theta0 = np.asarray(theta0, dtype=float)
        if theta0.shape != (n_theta,):
            raise ValueError(f"initial parameters: expected {n_theta} values, got shape "
                             f"{theta0.shape}")
        if not np.all(np.isfinite(theta0)):
            raise ValueError("initial parameters: non-finite value")
        self.theta_hat = theta0.copy()
        self.tau_max = None if tau_max is None else np.abs(np.asarray(tau_max, dtype=float))
        self.adapt = bool(adapt)
        if dead_zone < 0:
            raise ValueError(f"dead zone must be >= 0 rad/s, got {dead_zone}")
        self.dead_zone = float(dead_zone)
        self.theta_lower = self._bound(theta_lower, n_theta, "lower")
        if self.joint_terms and any(t != "f0" for t in self.joint_terms):
            floor = lower_bounds(self.joint_terms, n_rigid, n)
            self.theta_lower = floor if self.theta_lower is None else np.maximum(
                self.theta_lower, floor)
            self.theta_hat = np.maximum(self.theta_hat, floor)
        self.theta_upper = self._bound(theta_upper, n_theta, "upper")
        if self.theta_lower is not None and self.theta_upper is not None and np.any(
            self.theta_lower > self.theta_upper
        ):
            j = int(np.argmax(self.theta_lower > self.theta_upper))
            raise ValueError(f"parameter bounds: lower > upper at parameter {j}")
        self.regressor = regressor
        self.saturation_count = np.zeros(n, dtype=int)  # controller samples saturated, per joint
        self._half = np.full(n, 0.5)  # vector factors: cheaper than scalars in numpy
        self._inv_sqrt2 = np.full(n, _INV_SQRT2)
        # scratch arrays of step(): its temporaries are written in place, never returned
        self._e, self._ev, self._tmp = np.empty(n), np.empty(n), np.empty(n)
        self._qdd_r, self._plus, self._minus = np.empty(n), np.empty(n), np.empty(n)
        self._err2, self._lam_err2 = np.empty(2 * n), np.empty(2 * n)  # step_stacked
        self._err2_v, self._lam_err2_q, self._lam_err2_v = (
            self._err2[n:], self._lam_err2[:n], self._lam_err2[n:])
        self._lam2_of: np.ndarray | None = None  # the Lambda that _lam2 = [Lambda, Lambda] is of
        self._lam2 = np.empty(2 * n)
        self._over = np.empty(n, dtype=bool)
        self._none_over = bytes(n)  # self._over.tobytes() when no joint saturates
        self._grad = np.empty(n_theta)
        # Y[:, base_indices] in the F order numpy's fancy indexing gives (same products)
        self._y_base_t = (None if self.base_indices is None
                          else np.empty((len(self.base_indices), n)))
        self._rows = np.arange(n)
        self._y_ext = np.zeros((n, n_theta)) if self.joint_terms else None
        self.composite: CompositePredictor | None = None
        if adaptation == "composite":
            p0 = self.gamma if self.gamma.ndim == 2 else np.diag(self.gamma)
            self.composite = CompositePredictor(
                model, self.base_indices, self.joint_terms, self.coulomb_velocity, p0,
                weight=prediction_weight, bandwidth=filter_bandwidth, forgetting=forgetting)
        self.steps = 0

    def _extend(self, y: np.ndarray, qd: np.ndarray, qdd_r: np.ndarray) -> np.ndarray:
        """Y with the joint-term columns appended (a scratch array, overwritten each call)."""
        out, n, rows = self._y_ext, self.n, self._rows
        out[:, :self.n_rigid] = y
        for k, term in enumerate(self.joint_terms):
            out[rows, self.n_rigid + k * n + rows] = control_values(
                term, qd, qdd_r, self.coulomb_velocity)
        return out

    @property
    def gain(self) -> np.ndarray:
        """The adaptation gain P in use: fixed (gradient) or the least-squares P (composite)."""
        return self.gamma if self.composite is None else self.composite.p

    @staticmethod
    def _bound(value: np.ndarray | float | None, size: int, which: str) -> np.ndarray | None:
        if value is None:
            return None
        arr = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
        if np.any(np.isnan(arr)):
            raise ValueError(f"parameter {which} bound: NaN")
        return arr

    @property
    def n_theta(self) -> int:
        """Number of adapted parameters."""
        return len(self.theta_hat)

    def standard_estimate(self, theta: np.ndarray | None = None) -> np.ndarray:
        """theta_hat as 10 n standard values (base values at base_indices, zeros elsewhere);
        the joint terms are left out (see :meth:`joint_estimate`)."""
        theta = (self.theta_hat if theta is None else theta)[:self.n_rigid]
        if self.base_indices is None:
            return np.array(theta, dtype=float)
        full = np.zeros(10 * self.n)
        full[self.base_indices] = theta
        return full

    def joint_estimate(self, theta: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The joint-term part of theta_hat: {term: n values}."""
        theta = self.theta_hat if theta is None else theta
        n = self.n
        return {term: np.array(theta[self.n_rigid + k * n: self.n_rigid + (k + 1) * n])
                for k, term in enumerate(self.joint_terms)}

    def law(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        theta: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tau before saturation, theta_hat_dot, s) at one state; no internal state changes."""
        theta = self.theta_hat if theta is None else theta
        e = q - q_d
        qd_r = qd_d - _apply(self.lam, e)
        qdd_r = qdd_d - _apply(self.lam, qd - qd_d)
        s = qd - qd_r
        y = self.regressor(self.model, self.data, q, qd, qd_r, qdd_r)
        if self.base_indices is not None:
            y = y[:, self.base_indices]
        if self.joint_terms:
            y = self._extend(y, qd, qdd_r).copy()
        tau = y @ theta
        tau -= _apply(self.kd, s)
        if self.composite is not None and self.adapt:
            raise ValueError("composite adaptation needs a sampled controller (use step)")
        if self.adapt and (self.dead_zone == 0.0 or np.sqrt(s @ s) > self.dead_zone):
            theta_dot = -_apply(self.gamma, y.T @ s)
        else:
            theta_dot = np.zeros_like(theta)
        return tau, theta_dot, s

    def saturate(self, tau: np.ndarray, count: bool = True) -> np.ndarray:
        """tau clipped to +-tau_max; with ``count`` the saturated joints are tallied."""
        if self.tau_max is None:
            return tau
        over = np.abs(tau) > self.tau_max
        if not np.count_nonzero(over):  # cheaper than over.any() on small arrays
            return tau
        if count:
            self.saturation_count += over
        return np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)

    def project(self, theta: np.ndarray) -> np.ndarray:
        """theta clipped to the parameter bounds, if any."""
        if self.theta_lower is not None or self.theta_upper is not None:
            theta = np.clip(theta, self.theta_lower, self.theta_upper)
        return theta

    def step(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_d: np.ndarray,
        qd_d: np.ndarray,
        qdd_d: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sampled control step: (saturated tau, s); theta_hat advances by Euler over dt (s).

        Same law as :meth:`law`, written with fewer array operations: temporaries go
        to preallocated scratch arrays (the returned tau and s are fresh arrays).
        """
        mul, sub = np.multiply, np.subtract
        lam = self.lam
        ev = sub(qd, qd_d, out=self._ev)
        if lam.ndim == 1:
            s = ev + mul(lam, sub(q, q_d, out=self._e), out=self._e)
            qdd_r = sub(qdd_d, mul(lam, ev, out=self._tmp), out=self._qdd_r)
        else:
            s = ev + lam @ (q - q_d)
            qdd_r = qdd_d - lam @ ev
        return self._torque_and_adapt(q, qd, s, qdd_r, dt)

    def step_stacked(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        qdd_d: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` with the state stacked, for a simulation loop: ``x = [q, qd]``
        and ``x_d = [q_d, qd_d]`` ((2 n,), rad and rad/s), ``q`` and ``qd`` the two
        halves of ``x``. Same result bit for bit; with a diagonal Lambda the two errors
        take one subtraction and their two Lambda products one multiplication. (A
        Lambda replaced by a new array is picked up; one changed in place is not.)
        """
        n, lam = self.n, self.lam
        if lam.ndim != 1:
            return self.step(q, qd, x_d[:n], x_d[n:], qdd_d, dt)
        if self._lam2_of is not lam:
            self._lam2_of, self._lam2 = lam, np.concatenate([lam, lam])
        np.multiply(self._lam2, np.subtract(x, x_d, out=self._err2),
                    out=self._lam_err2)  # [Lambda e, Lambda (qd - qd_d)]
        s = self._err2_v + self._lam_err2_q  # qd - qd_d + Lambda e
        qdd_r = np.subtract(qdd_d, self._lam_err2_v, out=self._qdd_r)
        return self._torque_and_adapt(q, qd, s, qdd_r, dt)

    def _torque_and_adapt(
        self, q: np.ndarray, qd: np.ndarray, s: np.ndarray, qdd_r: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The part of :meth:`step` after s and qdd_r: tau, the update of theta_hat, saturation."""
        mul, sub = np.multiply, np.subtract
        if self.regressor is slotine_li_regressor:  # same Y, fewer array operations
            minus = mul(self._half, s, out=self._minus)  # (qd - qd_r) / 2
            plus = sub(qd, minus, out=self._plus)
            mul(plus, self._inv_sqrt2, out=plus)  # (qd + qd_r) / (2 sqrt 2)
            # regressor_from_scaled_sums, inlined: Y = 2 R(plus) - R(minus)
            first = _torque_regressor(self.model, self.data, q, plus, qdd_r)
            y = _torque_regressor(self.model, self.data, q, minus, qdd_r)
            sub(first, y, out=y)
            y += first
        else:
            y = self.regressor(self.model, self.data, q, qd, qd - s, qdd_r)
        if self.base_indices is not None:
            y = np.take(y.T, self.base_indices, axis=0, out=self._y_base_t).T
        if self._y_ext is not None:
            y = self._extend(y, qd, qdd_r)
        theta_hat = self.theta_hat
        tau = np.dot(y, theta_hat)
        kd = self.kd
        sub(tau, mul(kd, s, out=self._tmp) if kd.ndim == 1 else kd @ s, out=tau)
        if self.composite is not None:
            if self.adapt:
                self._composite_step(q, qd, s, y, dt)
        elif self.adapt and (self.dead_zone == 0.0 or np.sqrt(s @ s) > self.dead_zone):
            if dt != self._gain_dt:
                self._gain_dt, self._gain_times_dt = dt, self.gamma * dt
            grad = np.dot(s, y, out=self._grad)  # Y^T s
            if self.gamma.ndim == 1:
                mul(grad, self._gain_times_dt, out=grad)
            else:
                grad = self._gain_times_dt @ grad
            sub(theta_hat, grad, out=theta_hat)
            if self.theta_lower is not None or self.theta_upper is not None:
                self.theta_hat = self.project(theta_hat)
        self.steps += 1
        tau_max = self.tau_max
        if tau_max is not None:
            over = np.greater(np.abs(tau, out=self._tmp), tau_max, out=self._over)
            if over.tobytes() != self._none_over:  # cheaper than over.any() on small arrays
                self.saturation_count += over
                np.maximum(tau, -tau_max, out=tau)
                np.minimum(tau, tau_max, out=tau)
        if self.composite is not None:
            self.composite.tau_prev = tau.copy()  # applied until the next sample
        return tau, s

    def _composite_step(
        self, q: np.ndarray, qd: np.ndarray, s: np.ndarray, y: np.ndarray, dt: float
    ) -> None:
        """theta_hat <- theta_hat - dt P (Y^T s + W^T R e), P the least-squares gain."""
        composite = self.composite
        prediction = composite.update(q, qd, self.theta_hat, dt)
        if self.dead_zone == 0.0 or np.sqrt(s @ s) > self.dead_zone:
            grad = s @ y
            if prediction is not None:
                grad += prediction
        elif prediction is not None:
            grad = prediction
        else:
            return
        self.theta_hat = self.project(self.theta_hat - dt * (composite.p @ grad))
