"""The Slotine-Li adaptive controller (paper eq. 30-36, 46-47).

    qd_r  = qd_d  - Lambda (q - q_d)          reference velocity (rad/s)
    qdd_r = qdd_d - Lambda (qd - qd_d)        reference acceleration (rad/s^2)
    s     = qd - qd_r                         sliding variable (rad/s)
    tau   = Y(q, qd, qd_r, qdd_r) theta_hat - K_D s          (N m)
    theta_hat_dot = -P Y^T s

The parameters are adapted either in the 10 n standard coordinates or in
base-parameter coordinates (the columns ``base_indices`` of Y). Options: torque
saturation at the effort limits (counted), a dead zone on |s| (no adaptation
while ``||s|| <= dead_zone``) and projection of theta_hat onto box bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from control.regressor import regressor_from_scaled_sums, slotine_li_regressor

_INV_SQRT2 = 1.0 / math.sqrt(2.0)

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
    values when ``base_indices`` is given. ``tau_max`` (N m): symmetric limits.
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
    ) -> None:
        self.model = model
        self.data = model.createData()
        n = model.nv
        self.n = n
        self.kd = _diagonal_or_matrix(kd, n, "K_D")
        self.lam = _diagonal_or_matrix(lam, n, "Lambda")
        self.base_indices = None if base_indices is None else np.asarray(base_indices, dtype=int)
        n_theta = 10 * n if self.base_indices is None else len(self.base_indices)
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
        self.steps = 0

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
        """theta_hat as 10 n standard values (base values at base_indices, zeros elsewhere)."""
        theta = self.theta_hat if theta is None else theta
        if self.base_indices is None:
            return np.array(theta, dtype=float)
        full = np.zeros(10 * self.n)
        full[self.base_indices] = theta
        return full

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
        tau = y @ theta
        tau -= _apply(self.kd, s)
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

        Same law as :meth:`law`, written with fewer array operations.
        """
        lam = self.lam
        ev = qd - qd_d
        s = ev + (lam * (q - q_d) if lam.ndim == 1 else lam @ (q - q_d))
        qdd_r = qdd_d - (lam * ev if lam.ndim == 1 else lam @ ev)
        if self.regressor is slotine_li_regressor:  # same Y, fewer array operations
            minus = self._half * s  # (qd - qd_r) / 2
            plus = qd - minus
            plus *= self._inv_sqrt2  # (qd + qd_r) / (2 sqrt 2)
            y = regressor_from_scaled_sums(self.model, self.data, q, plus, minus, qdd_r)
        else:
            y = self.regressor(self.model, self.data, q, qd, qd - s, qdd_r)
        if self.base_indices is not None:
            y = y[:, self.base_indices]
        tau = y @ self.theta_hat
        tau -= self.kd * s if self.kd.ndim == 1 else self.kd @ s
        if self.adapt and (self.dead_zone == 0.0 or np.sqrt(s @ s) > self.dead_zone):
            if dt != self._gain_dt:
                self._gain_dt, self._gain_times_dt = dt, self.gamma * dt
            grad = y.T @ s
            if self.gamma.ndim == 1:
                grad *= self._gain_times_dt
            else:
                grad = self._gain_times_dt @ grad
            self.theta_hat -= grad
            if self.theta_lower is not None or self.theta_upper is not None:
                self.theta_hat = self.project(self.theta_hat)
        self.steps += 1
        if self.tau_max is not None:
            tau = self.saturate(tau)
        return tau, s
