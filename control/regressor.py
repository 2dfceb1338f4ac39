"""Slotine-Li regressor on Pinocchio's C++ joint torque regressor (the fast path).

``Y(q, qd, qd_r, qdd_r) theta = M(q) qdd_r + C(q, qd) qd_r + g(q)`` with C the
Christoffel-consistent Coriolis matrix (``Mdot - 2 C`` skew-symmetric, the one
``pinocchio.computeCoriolisMatrix`` returns). Columns are the 10 n standard
parameters in Pinocchio's order ``[m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``
per link.

Construction (see docs/design/control.md): with Christoffel symbols, C(q, u) w
is symmetric in (u, w), so it is the polarisation of the quadratic form
c(u) = C(q, u) u that ``computeJointTorqueRegressor(q, u, a)`` (= regressor of
M a + c(u) + g) already evaluates:

    C(q, qd) qd_r = [c(qd + qd_r) - c(qd - qd_r)] / 4.

Scaling the two velocities folds M qdd_r and g into the same two calls:

    Y = 2 R(q, (qd + qd_r) / (2 sqrt 2), qdd_r) - R(q, (qd - qd_r) / 2, qdd_r),

since c is homogeneous of degree 2 (2 c(u) / 8 - c(w) / 4 is the quarter
difference above) and 2 - 1 = 1 keeps one copy of M qdd_r and of g.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

_PLUS_SCALE = 1.0 / (2.0 * math.sqrt(2.0))
_MINUS_SCALE = 0.5


def torque_regressor(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                     a: np.ndarray) -> np.ndarray:
    """``pinocchio.computeJointTorqueRegressor`` as an (nv, 10 njoints) array, also for a
    one-joint arm (Pinocchio returns its single row as a 1-D array)."""
    y = pin.computeJointTorqueRegressor(model, data, q, v, a)
    return y if y.ndim == 2 else y.reshape(model.nv, -1)


_torque_regressor = torque_regressor


def check_state_vectors(model: pin.Model, **vectors: np.ndarray) -> None:
    """Raise ValueError unless every named vector is a 1-D array of ``model.nv`` numbers."""
    n = model.nv
    for name, value in vectors.items():
        shape = getattr(value, "shape", None)
        if shape == (n,) and getattr(value, "dtype", None) == np.float64:
            continue  # the fast path: nothing to convert
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"Slotine-Li regressor: '{name}' is not a numeric vector") from exc
        if array.shape != (n,):
            raise ValueError(
                f"Slotine-Li regressor: '{name}' must have {n} values (one per joint of the "
                f"model), got shape {array.shape}"
            )


def slotine_li_regressor(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    qd: np.ndarray,
    qd_r: np.ndarray,
    qdd_r: np.ndarray,
) -> np.ndarray:
    """Y (nv x 10 nv) with ``Y @ theta = M qdd_r + C(q, qd) qd_r + g`` (N m per parameter unit).

    q in rad, qd and qd_r in rad/s, qdd_r in rad/s^2. Uses two calls of
    ``pinocchio.computeJointTorqueRegressor``; ``data`` is overwritten. Each vector
    must have ``model.nv`` values (ValueError otherwise).
    """
    check_state_vectors(model, q=q, qd=qd, qd_r=qd_r, qdd_r=qdd_r)
    plus = qd + qd_r
    plus *= _PLUS_SCALE
    minus = qd - qd_r
    minus *= _MINUS_SCALE
    return regressor_from_scaled_sums(model, data, q, plus, minus, qdd_r)


def regressor_from_scaled_sums(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    plus: np.ndarray,
    minus: np.ndarray,
    qdd_r: np.ndarray,
) -> np.ndarray:
    """Y from ``plus = (qd + qd_r) / (2 sqrt 2)`` and ``minus = (qd - qd_r) / 2``.

    For callers that already hold these sums: with s = qd - qd_r,
    ``minus = s / 2`` and ``plus = (qd - minus) / sqrt 2``.
    """
    first = _torque_regressor(model, data, q, plus, qdd_r)
    y = _torque_regressor(model, data, q, minus, qdd_r)  # a fresh array: reused as the output
    np.subtract(first, y, out=y)
    y += first  # 2 R(plus) - R(minus), without a scalar multiply
    return y
