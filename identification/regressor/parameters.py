"""Standard inertial parameters in Pinocchio's order, and their names.

Per link (1-based joint index ``j``) the ten parameters are
``[m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``: mass (kg), first moment of
mass (kg m) and inertia about the joint frame origin (kg m^2), all in the joint
frame. Friction and rotor inertia per joint are ``fv_j`` (N m s/rad), ``fc_j``
(N m) and ``Ia_j`` (kg m^2).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LINK_FIELDS: tuple[str, ...] = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
N_LINK_PARAMETERS = len(LINK_FIELDS)


def standard_parameter_names(n_joints: int) -> list[str]:
    """Names ``m_1 ... Izz_n`` of the 10 n standard parameters."""
    return [f"{field}_{j}" for j in range(1, n_joints + 1) for field in LINK_FIELDS]


def friction_parameter_names(
    n_joints: int, viscous: bool = True, coulomb: bool = True, armature: bool = False
) -> list[str]:
    """Names of the per-joint extra columns, grouped by kind: ``fv_*``, ``fc_*``, ``Ia_*``."""
    names: list[str] = []
    for enabled, prefix in ((viscous, "fv"), (coulomb, "fc"), (armature, "Ia")):
        if enabled:
            names += [f"{prefix}_{j}" for j in range(1, n_joints + 1)]
    return names


def standard_parameters(model: pin.Model) -> np.ndarray:
    """The model's 10 n standard parameters (one revolute/prismatic joint per link)."""
    return np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )


def inertia_from_parameters(block: np.ndarray) -> pin.Inertia:
    """``pin.Inertia`` of a link's 10 parameters (about the joint frame origin; SI). A
    zero mass (a massless link: a URDF without ``<inertial>``) gives its rotational
    inertia alone, where ``FromDynamicParameters`` divides by the mass (nan)."""
    block = np.asarray(block, dtype=float)
    if block[0] != 0.0:
        return pin.Inertia.FromDynamicParameters(block)
    if np.any(block[1:4] != 0.0):
        raise ValueError(f"a massless link cannot have a first moment {block[1:4].tolist()} "
                         "kg m")
    ixx, ixy, iyy, ixz, iyz, izz = block[4:10]
    rotational = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return pin.Inertia(0.0, np.zeros(3), rotational)


def set_standard_parameters(model: pin.Model, theta: np.ndarray) -> pin.Model:
    """A copy of ``model`` whose link inertias are ``theta`` (10 n values)."""
    theta = np.asarray(theta, dtype=float)
    expected = N_LINK_PARAMETERS * (model.njoints - 1)
    if theta.shape != (expected,):
        raise ValueError(f"expected {expected} standard parameters, got shape {theta.shape}")
    out = model.copy()
    for j in range(1, model.njoints):
        block = theta[N_LINK_PARAMETERS * (j - 1) : N_LINK_PARAMETERS * j]
        out.inertias[j] = inertia_from_parameters(block)
    return out
