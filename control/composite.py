"""Composite adaptation (Slotine and Li): the torque prediction error of the
filtered dynamics, and the least-squares gain it drives.

The dynamics in momentum form avoid the acceleration:

    tau = d/dt (M qd) + h,   h = g - C^T qd = g + C qd - Mdot qd,

both linear in the parameters: ``M qd = Y_p theta``, ``h = Y_h theta``. Over one
control period T with the torque tau_k held (zero-order hold),

    (Y_p,k+1 - Y_p,k) / T + (Y_h,k + Y_h,k+1) / 2  ~=  tau_k

(the integral of h by the trapezoid rule). Both sides go through the same
first-order low-pass (bandwidth ``bandwidth`` rad/s, exact discretisation), so
the filtered regressor W and filtered torque tau_f obey ``W theta = tau_f`` for
the true parameters; ``e = W theta_hat - tau_f`` (N m) is the prediction error.
The update is

    theta_hat_dot = -P (Y^T s + W^T R e),   d/dt P^-1 = -lambda P^-1 + W^T R W,

with bounded-gain forgetting ``lambda = forgetting (1 - tr P / tr P0)`` (P never
exceeds its start P0). ``V = 1/2 s^T M s + 1/2 theta~^T P^-1 theta~`` then has
``Vdot = -s^T K_D s - 1/2 e^T R e - lambda/2 theta~^T P^-1 theta~ <= 0``.

``Mdot qd`` is a central difference of ``M(q) qd`` along qd (1e-5 rad step).
Joint terms (control/joint_terms.py): ``Ia`` enters M (``Y_p`` gains ``diag(qd)``),
``fv``, ``fc``, ``f0`` enter h with their torques ``qd``, ``tanh(qd / v_s)``, 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from control.joint_terms import smooth_sign
from control.regressor import torque_regressor

DEFAULT_PREDICTION_WEIGHT = 1e8  # R, 1/(N m)^2 per s (R P0 = 100 with the paper's P0 = 1e-6)
DEFAULT_FILTER_BANDWIDTH = 2.0  # rad/s (velocity noise enters W times this)
DEFAULT_FORGETTING = 0.5  # 1/s, largest forgetting rate
FD_STEP = 1e-5  # rad, the step of the Mdot qd difference


class CompositePredictor:
    """Filtered torque prediction and the least-squares gain P of composite adaptation.

    ``base_indices``: the adapted rigid-body columns (None: all 10 n); ``terms``:
    joint terms after them; ``p0`` the initial (and largest) gain, (p, p) matrix.
    ``weight`` R: scalar or per-joint (1/(N m)^2 per s).
    """

    def __init__(
        self,
        model: pin.Model,
        base_indices: np.ndarray | None,
        terms: Sequence[str],
        coulomb_velocity: float,
        p0: np.ndarray,
        weight: np.ndarray | float = DEFAULT_PREDICTION_WEIGHT,
        bandwidth: float = DEFAULT_FILTER_BANDWIDTH,
        forgetting: float = DEFAULT_FORGETTING,
    ) -> None:
        n = model.nv
        self.n = n
        self.model, self.data = model, model.createData()
        self.model0 = model.copy()
        self.model0.gravity = pin.Motion.Zero()
        self.data0 = self.model0.createData()
        self.base_indices = base_indices
        self.terms = tuple(terms)
        self.coulomb_velocity = float(coulomb_velocity)
        weight_arr = np.broadcast_to(np.asarray(weight, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(weight_arr)) or np.any(weight_arr <= 0):
            raise ValueError(f"prediction weight R must be > 0, got {weight}")
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"prediction filter bandwidth must be > 0 rad/s, got {bandwidth}")
        if not (math.isfinite(forgetting) and forgetting >= 0):
            raise ValueError(f"forgetting rate must be >= 0 1/s, got {forgetting}")
        self.weight, self.bandwidth = weight_arr, float(bandwidth)
        self.forgetting = float(forgetting)
        self.p0 = np.array(p0, dtype=float)
        self.p = self.p0.copy()
        self.p0_trace = float(np.trace(self.p0))
        self.n_rigid = 10 * n if base_indices is None else len(base_indices)
        self.n_theta = self.n_rigid + len(self.terms) * n
        if self.p0.shape != (self.n_theta, self.n_theta):
            raise ValueError(f"P0 must be {self.n_theta}x{self.n_theta}, got {self.p0.shape}")
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self.tau_prev: np.ndarray | None = None
        self.w_f: np.ndarray | None = None
        self.tau_f = np.zeros(n)
        self.error = np.zeros(n)  # last prediction error e (N m)
        self._zero = np.zeros(n)
        self._rows = np.arange(n)
        self._steps = 0

    def regressors(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Y_p, Y_h), each (n, p): ``M qd = Y_p theta``, ``g - C^T qd = Y_h theta``."""
        reg = torque_regressor
        m0, d0, zero = self.model0, self.data0, self._zero
        y_p = np.array(reg(m0, d0, q, zero, qd))
        y_h = np.array(reg(self.model, self.data, q, qd, zero))  # g + C qd
        speed = float(np.max(np.abs(qd)))
        if speed > 0.0:
            eps = FD_STEP / speed
            ahead = reg(m0, d0, pin.integrate(m0, q, eps * qd), zero, qd)
            behind = reg(m0, d0, pin.integrate(m0, q, -eps * qd), zero, qd)
            y_h -= (ahead - behind) / (2.0 * eps)  # - Mdot qd
        if self.base_indices is not None:
            y_p, y_h = y_p[:, self.base_indices], y_h[:, self.base_indices]
        if self.terms:
            n, rows = self.n, self._rows
            extra_p = np.zeros((n, len(self.terms) * n))
            extra_h = np.zeros_like(extra_p)
            for k, term in enumerate(self.terms):
                cols = k * n + rows
                if term == "Ia":
                    extra_p[rows, cols] = qd
                elif term == "fv":
                    extra_h[rows, cols] = qd
                elif term == "fc":
                    extra_h[rows, cols] = smooth_sign(qd, self.coulomb_velocity)
                else:  # f0
                    extra_h[rows, cols] = 1.0
            y_p, y_h = np.hstack([y_p, extra_p]), np.hstack([y_h, extra_h])
        return y_p, y_h

    def update(
        self, q: np.ndarray, qd: np.ndarray, theta: np.ndarray, dt: float
    ) -> np.ndarray | None:
        """Take the measurement of this sample; return ``W^T R e`` (None before two samples).

        Also advances the gain P by the new information (rank-n update) and the
        forgetting. ``self.tau_prev`` must hold the torque applied since the last sample.
        """
        y_p, y_h = self.regressors(q, qd)
        out = None
        if self._prev is not None and self.tau_prev is not None:
            y_p0, y_h0 = self._prev
            w = (y_p - y_p0) / dt
            w += 0.5 * (y_h + y_h0)
            a = math.exp(-self.bandwidth * dt)
            if self.w_f is None:
                self.w_f = (1.0 - a) * w
            else:
                self.w_f *= a
                self.w_f += (1.0 - a) * w
            self.tau_f *= a
            self.tau_f += (1.0 - a) * self.tau_prev
            self._gain_update(dt)
            self.error = self.w_f @ theta - self.tau_f
            out = self.w_f.T @ (self.weight * self.error)
        self._prev = (y_p, y_h)
        return out

    def _gain_update(self, dt: float) -> None:
        """P^-1 <- (1 - lambda dt) P^-1 + dt W^T R W, by the matrix inversion lemma."""
        lam = self.forgetting * max(0.0, 1.0 - float(np.trace(self.p)) / self.p0_trace)
        p = self.p / (1.0 - lam * dt) if lam > 0 else self.p
        w = self.w_f
        g = w @ p  # (n, p)
        s = g @ w.T
        s[np.diag_indices(self.n)] += 1.0 / (self.weight * dt)
        self.p = p - g.T @ np.linalg.solve(s, g)
        self._steps += 1
        if self._steps % 100 == 0:
            self.p = 0.5 * (self.p + self.p.T)
