"""Observation matrix W (paper eq. 17, 20): the joint torque regressor stacked over samples.

Rows are sample-major: rows ``k*n .. k*n+n-1`` are the n joint torques of sample k.
Columns are the 10 n standard parameters (Pinocchio's order, see ``parameters``),
optionally followed by per-joint viscous friction ``fv_j`` (N m s/rad, column qd_j),
Coulomb friction ``fc_j`` (N m, column sign(qd_j)) and rotor inertia ``Ia_j``
(kg m^2, column qdd_j). Torques are in N m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.parameters import friction_parameter_names, standard_parameter_names


@dataclass(frozen=True)
class ColumnSet:
    """Which columns the observation matrix has."""

    friction: bool = False  # fv_j and fc_j
    armature: bool = False  # Ia_j

    def names(self, n_joints: int) -> list[str]:
        """Column names: ``m_1 ... Izz_n`` then ``fv_*``, ``fc_*``, ``Ia_*`` as selected."""
        return standard_parameter_names(n_joints) + friction_parameter_names(
            n_joints, viscous=self.friction, coulomb=self.friction, armature=self.armature
        )


def _as_samples(model: pin.Model, *arrays: np.ndarray) -> list[np.ndarray]:
    """q, dq, ddq as (n_samples, nv) float arrays; ValueError on a wrong shape or non-finite."""
    out = []
    for name, array in zip(("q", "dq", "ddq"), arrays, strict=True):
        a = np.atleast_2d(np.asarray(array, dtype=float))
        if a.ndim != 2 or a.shape[1] != model.nv:
            raise ValueError(
                f"observation matrix: {name} must have {model.nv} joint values per sample, "
                f"got shape {a.shape}"
            )
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            k, j = (int(v) for v in bad[0])
            raise ValueError(
                f"observation matrix: non-finite {name} ({a[k, j]}) at sample {k + 1}, "
                f"joint {j + 1}"
            )
        out.append(a)
    if len({a.shape[0] for a in out}) != 1:
        raise ValueError("observation matrix: q, dq and ddq must have the same number of samples")
    return out


def rigid_body_regressor(
    model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
) -> np.ndarray:
    """Stacked joint torque regressor, shape (n_samples * nv, 10 nv)."""
    q, dq, ddq = _as_samples(model, q, dq, ddq)
    nv = model.nv
    blocks = np.empty((q.shape[0], nv, 10 * nv))
    for k in range(q.shape[0]):
        blocks[k] = pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
    return blocks.reshape(q.shape[0] * nv, 10 * nv)


def extra_columns(dq: np.ndarray, ddq: np.ndarray, columns: ColumnSet) -> np.ndarray:
    """The friction and armature columns, shape (n_samples * nv, n_extra)."""
    dq = np.atleast_2d(dq)
    ddq = np.atleast_2d(ddq)
    n_samples, nv = dq.shape
    parts = []
    eye = np.eye(nv)
    if columns.friction:
        parts.append(dq[:, :, None] * eye)  # viscous: tau_j += fv_j qd_j
        parts.append(np.sign(dq)[:, :, None] * eye)  # Coulomb: tau_j += fc_j sign(qd_j)
    if columns.armature:
        parts.append(ddq[:, :, None] * eye)  # rotor inertia: tau_j += Ia_j qdd_j
    if not parts:
        return np.zeros((n_samples * nv, 0))
    return np.concatenate(parts, axis=2).reshape(n_samples * nv, -1)


def observation_matrix(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    columns: ColumnSet = ColumnSet(),
) -> np.ndarray:
    """W such that the stacked torques equal ``W @ theta`` (theta over ``columns.names``)."""
    w = rigid_body_regressor(model, data, q, dq, ddq)
    if not (columns.friction or columns.armature):
        return w
    return np.hstack([w, extra_columns(dq, ddq, columns)])


def stack_torques(tau: np.ndarray) -> np.ndarray:
    """Torques (n_samples, nv) as the sample-major vector matching W's rows."""
    return np.asarray(tau, dtype=float).reshape(-1)
