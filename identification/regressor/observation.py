"""Observation matrix W (paper eq. 17, 20): the joint torque regressor stacked over samples.

Rows are sample-major: rows ``k*n .. k*n+n-1`` are the n joint torques of sample k.
Columns are the 10 n standard parameters (Pinocchio's order, see ``parameters``),
optionally followed by per-joint viscous friction ``fv_j`` (N m s/rad, column qd_j),
Coulomb friction ``fc_j`` (N m, column ``tanh(qd_j / v_s)``, or sign(qd_j) when the
Coulomb speed ``v_s`` is 0), a constant friction offset ``f0_j`` (N m, column 1) and
rotor inertia ``Ia_j`` (kg m^2, column qdd_j), see ``identification.regressor.friction``.
Torques are in N m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.regressor.friction import (
    check_coulomb_speed,
    check_friction_model,
    friction_terms,
    smooth_sign,
)
from identification.regressor.parameters import friction_parameter_names, standard_parameter_names


@dataclass(frozen=True)
class ColumnSet:
    """Which columns the observation matrix has.

    ``friction_model`` (one of ``identification.regressor.friction.FRICTION_MODELS``) chooses
    the friction columns; when it is None, ``friction=True`` means the historical
    viscous + Coulomb pair. ``coulomb_speed`` (rad/s) is the ``v_s`` of the Coulomb
    column ``tanh(qd / v_s)``; 0 gives the hard sign.
    """

    friction: bool = False  # fv_j and fc_j (when friction_model is None)
    armature: bool = False  # Ia_j
    friction_model: str | None = None
    coulomb_speed: float = 0.0

    def __post_init__(self) -> None:
        if self.friction_model is not None:
            check_friction_model(self.friction_model)
        object.__setattr__(self, "coulomb_speed", check_coulomb_speed(self.coulomb_speed))

    @property
    def model(self) -> str:
        """The friction model's name (``none`` ... ``viscous-coulomb-offset``)."""
        if self.friction_model is not None:
            return self.friction_model
        return "viscous-coulomb" if self.friction else "none"

    @property
    def viscous(self) -> bool:
        """True if there are ``fv_j`` columns."""
        return friction_terms(self.model)[0]

    @property
    def coulomb(self) -> bool:
        """True if there are ``fc_j`` columns."""
        return friction_terms(self.model)[1]

    @property
    def offset(self) -> bool:
        """True if there are ``f0_j`` columns."""
        return friction_terms(self.model)[2]

    @property
    def has_extra(self) -> bool:
        """True if there is any column beyond the 10 n standard parameters."""
        return self.viscous or self.coulomb or self.offset or self.armature

    def names(self, n_joints: int) -> list[str]:
        """Column names: ``m_1 ... Izz_n`` then ``fv_*``, ``fc_*``, ``f0_*``, ``Ia_*``."""
        names = standard_parameter_names(n_joints) + friction_parameter_names(
            n_joints, viscous=self.viscous, coulomb=self.coulomb, armature=False
        )
        if self.offset:
            names += [f"f0_{j}" for j in range(1, n_joints + 1)]
        if self.armature:
            names += [f"Ia_{j}" for j in range(1, n_joints + 1)]
        return names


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
    if columns.viscous:
        parts.append(dq[:, :, None] * eye)  # viscous: tau_j += fv_j qd_j
    if columns.coulomb:  # Coulomb: tau_j += fc_j tanh(qd_j / v_s) (or sign)
        parts.append(smooth_sign(dq, columns.coulomb_speed)[:, :, None] * eye)
    if columns.offset:
        parts.append(np.broadcast_to(eye, (n_samples, nv, nv)))  # offset: tau_j += f0_j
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
    if not columns.has_extra:
        return w
    return np.hstack([w, extra_columns(dq, ddq, columns)])


def stack_torques(tau: np.ndarray) -> np.ndarray:
    """Torques (n_samples, nv) as the sample-major vector matching W's rows."""
    return np.asarray(tau, dtype=float).reshape(-1)
