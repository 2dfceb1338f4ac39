"""The recursive Newton-Euler Slotine-Li regressor (paper section IV.B), in numpy.

Spatial vectors in Pinocchio's order: motion ``(linear, angular)``, force
``(force, moment)``, each expressed in its link frame at the joint origin.
Pinocchio is used for the joint placements only (``forwardKinematics`` ->
``data.liMi`` and the joint axes ``data.joints[i].S``); the dynamics are ours.

Forward pass, joint i with parent i-1 and axis S_i (the polarised, i.e. symmetric
in (qd, qd_r), form of the paper's eq. 50; the paper carries it doubled):

    v_i = X_i v_{i-1} + S_i qd_i                       (velocity of qd)
    w_i = X_i w_{i-1} + S_i qd_r,i                     (velocity of qd_r)
    a_i = X_i a_{i-1} + S_i qdd_r,i + (v_i x S_i qd_r,i + w_i x S_i qd_i) / 2
    a_0 = -gravity

Link force, linear in the standard parameters (eq. 53-57):

    f_i = I_i a_i + (v_i x* I_i w_i + w_i x* I_i v_i) / 2 = Yb_i theta_i.

Joint axes carried outwards (the paper's mu and gamma, eq. 59-61):
Z_i = [X_i Z_{i-1}, S_i] holds the axes of joints 1..i in frame i, and the block
of Y for joint j <= i and link i is ``Z_i[:, j]^T Yb_i`` (eq. 58).
``Y @ theta`` and ``Y^T s`` also have O(n) recursions without forming Y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from control.regressor import check_state_vectors

N_LINK = 10


def _skew(x: np.ndarray) -> np.ndarray:
    """Cross-product matrices of a batch of 3-vectors (..., 3) -> (..., 3, 3)."""
    out = np.zeros(x.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -x[..., 2], x[..., 1]
    out[..., 1, 0], out[..., 1, 2] = x[..., 2], -x[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -x[..., 1], x[..., 0]
    return out


def inertia_regressor(x: np.ndarray) -> np.ndarray:
    """(..., 6, 10) matrix G with ``G @ theta = I x`` (spatial inertia times motion x)."""
    xl, xa = x[..., :3], x[..., 3:]
    out = np.zeros(x.shape[:-1] + (6, N_LINK))
    out[..., 0:3, 0] = xl
    out[..., 0:3, 1:4] = _skew(xa)  # xa x h
    out[..., 3:6, 1:4] = -_skew(xl)  # h x xl
    ax, ay, az = xa[..., 0], xa[..., 1], xa[..., 2]
    # columns Ixx, Ixy, Iyy, Ixz, Iyz, Izz
    out[..., 3, 4], out[..., 3, 5], out[..., 3, 7] = ax, ay, az
    out[..., 4, 5], out[..., 4, 6], out[..., 4, 8] = ax, ay, az
    out[..., 5, 7], out[..., 5, 8], out[..., 5, 9] = ax, ay, az
    return out


def force_cross_regressor(v: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``v x* (G theta)`` as a regressor: v (..., 6), G (..., 6, 10) -> (..., 6, 10)."""
    nu, om = _skew(v[..., :3]), _skew(v[..., 3:])
    gl, ga = g[..., :3, :], g[..., 3:, :]
    return np.concatenate([om @ gl, nu @ gl + om @ ga], axis=-2)


def slotine_li_body_regressor(v: np.ndarray, w: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(..., 6, 10) with ``Yb theta = I a + (v x* I w + w x* I v) / 2``."""
    return inertia_regressor(a) + 0.5 * (
        force_cross_regressor(v, inertia_regressor(w))
        + force_cross_regressor(w, inertia_regressor(v))
    )


@dataclass
class ChainRecursion:
    """Forward-pass quantities of one state: transforms, axes, link regressors."""

    transforms: np.ndarray  # (n, 6, 6): X_i, motion from parent frame to frame i
    axes: np.ndarray  # (n, 6): S_i in frame i
    body_regressors: np.ndarray  # (n, 6, 10): Yb_i

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.axes.shape[0]


def motion_transforms(rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
    """(n, 6, 6) X with ``v_child = X v_parent`` for placements parent_M_child = (R, p)."""
    rt = np.swapaxes(rotations, -1, -2)
    x = np.zeros(rotations.shape[:-2] + (6, 6))
    x[..., :3, :3] = rt
    x[..., :3, 3:] = -rt @ _skew(translations)
    x[..., 3:, 3:] = rt
    return x


def _check_serial(model: pin.Model) -> None:
    n = model.njoints - 1
    if model.nv != n or any(model.parents[j] != j - 1 for j in range(1, model.njoints)):
        raise ValueError("the recursive regressor needs a serial chain of 1-DOF joints")


def motion_cross_matrix(v: np.ndarray) -> np.ndarray:
    """(..., 6, 6) matrices of ``v x`` on motion vectors (linear, angular)."""
    out = np.zeros(v.shape[:-1] + (6, 6))
    out[..., :3, :3] = out[..., 3:, 3:] = _skew(v[..., 3:])
    out[..., :3, 3:] = _skew(v[..., :3])
    return out


def forward_pass(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    qd: np.ndarray,
    qd_r: np.ndarray,
    qdd_r: np.ndarray,
) -> ChainRecursion:
    """The forward recursion (velocities v, w and acceleration a of every link)."""
    _check_serial(model)
    n = model.nv
    pin.forwardKinematics(model, data, q)  # placements liMi only
    placements = [data.liMi[i] for i in range(1, n + 1)]
    transforms = motion_transforms(
        np.array([m.rotation for m in placements]), np.array([m.translation for m in placements])
    )
    axes = np.array([np.asarray(data.joints[i].S).reshape(6) for i in range(1, n + 1)])
    axis_cross = motion_cross_matrix(axes)
    vel = np.zeros((n, 6))
    vel_r = np.zeros((n, 6))
    acc = np.zeros((n, 6))
    v = np.zeros(6)
    w = np.zeros(6)
    a = -np.asarray(model.gravity.vector)
    for i in range(n):
        x, s = transforms[i], axes[i]
        v = x @ v + s * qd[i]
        w = x @ w + s * qd_r[i]
        # (v x S qd_r,i + w x S qd_i) / 2 = -(S x)(qd_r,i v + qd_i w) / 2
        a = x @ a + s * qdd_r[i] - 0.5 * (axis_cross[i] @ (qd_r[i] * v + qd[i] * w))
        vel[i], vel_r[i], acc[i] = v, w, a
    return ChainRecursion(transforms, axes, slotine_li_body_regressor(vel, vel_r, acc))


def regressor_from_recursion(rec: ChainRecursion) -> np.ndarray:
    """Y (n x 10 n) from the forward pass: block (j, i) = Z_i[:, j]^T Yb_i for j <= i."""
    n = rec.n
    y = np.zeros((n, N_LINK * n))
    z = np.zeros((6, 0))
    for i in range(n):
        z = np.column_stack([rec.transforms[i] @ z, rec.axes[i]])
        y[: i + 1, N_LINK * i : N_LINK * (i + 1)] = z.T @ rec.body_regressors[i]
    return y


def recursive_slotine_li_regressor(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    qd: np.ndarray,
    qd_r: np.ndarray,
    qdd_r: np.ndarray,
) -> np.ndarray:
    """Y (nv x 10 nv) with ``Y @ theta = M qdd_r + C(q, qd) qd_r + g``, by recursion.

    Same result as :func:`control.regressor.slotine_li_regressor`; rad, rad/s,
    rad/s^2. ``data`` is used for the joint placements only. Each vector must have
    ``model.nv`` values (ValueError otherwise).
    """
    check_state_vectors(model, q=q, qd=qd, qd_r=qd_r, qdd_r=qdd_r)
    q, qd, qd_r, qdd_r = (np.asarray(v, dtype=float) for v in (q, qd, qd_r, qdd_r))
    return regressor_from_recursion(forward_pass(model, data, q, qd, qd_r, qdd_r))


def recursive_torque(rec: ChainRecursion, theta: np.ndarray) -> np.ndarray:
    """``Y @ theta`` in O(n): link forces Yb_i theta_i summed towards the base (N m)."""
    forces = np.einsum("ijk,ik->ij", rec.body_regressors, theta.reshape(rec.n, N_LINK))
    tau = np.empty(rec.n)
    f = np.zeros(6)
    for i in range(rec.n - 1, -1, -1):
        f = forces[i] + f
        tau[i] = rec.axes[i] @ f
        f = rec.transforms[i].T @ f  # to the parent frame
    return tau


def recursive_transpose_product(rec: ChainRecursion, s: np.ndarray) -> np.ndarray:
    """``Y^T @ s`` in O(n): sigma_i = X_i sigma_{i-1} + S_i s_i, block i = Yb_i^T sigma_i."""
    sigma = np.zeros((rec.n, 6))
    prev = np.zeros(6)
    for i in range(rec.n):
        prev = rec.transforms[i] @ prev + rec.axes[i] * s[i]
        sigma[i] = prev
    return np.einsum("ijk,ij->ik", rec.body_regressors, sigma).reshape(-1)
