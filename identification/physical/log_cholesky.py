"""Pseudo-inertia, physical consistency and the log-Cholesky parametrisation of one link.

A link's ten standard parameters ``theta10 = [m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``
(kg, kg m, kg m^2; inertia about the joint frame origin, see ``parameters``) are
physically consistent -- some mass density with positive mass produces them -- exactly
when the 4x4 pseudo-inertia (Wensing, Kim and Slotine 2017)

    J = [[Sigma, h], [h^T, m]],   Sigma = 0.5 tr(I) 1 - I,   h = m c,

is positive definite. Every positive-definite J is ``U U^T`` for one upper-triangular
U with positive diagonal; writing (Rucker and Wensing 2022)

    U = exp(alpha) [[exp(d1), s12, s13, t1],
                    [0,       exp(d2), s23, t2],
                    [0,       0,       exp(d3), t3],
                    [0,       0,       0,       1]]

gives the log-Cholesky parameters ``eta = [alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3]``
(Pinocchio's order): any real eta is a consistent inertia, and every consistent
inertia has exactly one eta. The forward map and its Jacobian are Pinocchio's
``LogCholeskyParameters``; the inverse map is written here. (The physical estimate
itself is solved in the standard parameters, ``physical_problem``; these maps serve to
build and perturb consistent links.)
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from identification.errors import InputError

N_LINK = 10


def _as_link_vector(theta10: np.ndarray) -> np.ndarray:
    theta10 = np.asarray(theta10, dtype=float)
    if theta10.shape != (N_LINK,):
        raise InputError(f"expected 10 link parameters, got shape {theta10.shape}")
    return theta10


def rotational_inertia(theta10: np.ndarray) -> np.ndarray:
    """The 3x3 inertia about the joint frame origin (kg m^2) of ``theta10``."""
    _, _, _, _, ixx, ixy, iyy, ixz, iyz, izz = _as_link_vector(theta10)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def pseudo_inertia(theta10: np.ndarray) -> np.ndarray:
    """The 4x4 pseudo-inertia ``[[Sigma, h], [h^T, m]]`` of ``theta10`` (SI)."""
    theta10 = _as_link_vector(theta10)
    inertia = rotational_inertia(theta10)
    j = np.empty((4, 4))
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = theta10[1:4]
    j[3, :3] = theta10[1:4]
    j[3, 3] = theta10[0]
    return j


def dynamic_parameters_from_pseudo_inertia(j: np.ndarray) -> np.ndarray:
    """The ten standard parameters of a 4x4 pseudo-inertia (inverse of ``pseudo_inertia``)."""
    j = np.asarray(j, dtype=float)
    sigma = 0.5 * (j[:3, :3] + j[:3, :3].T)
    inertia = np.trace(sigma) * np.eye(3) - sigma
    h = 0.5 * (j[:3, 3] + j[3, :3])
    return np.array(
        [
            j[3, 3], h[0], h[1], h[2],
            inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2],
            inertia[2, 2],
        ]
    )


def inertia_about_com(theta10: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), CoM (m, joint frame) and 3x3 inertia about the CoM (kg m^2).

    Requires a non-zero mass.
    """
    theta10 = _as_link_vector(theta10)
    mass = float(theta10[0])
    if mass == 0.0 or not np.isfinite(mass):
        raise InputError(f"mass is {mass}: the centre of mass is undefined")
    com = theta10[1:4] / mass
    inertia_c = rotational_inertia(theta10) - mass * (com @ com * np.eye(3) - np.outer(com, com))
    return mass, com, 0.5 * (inertia_c + inertia_c.T)


def is_physically_consistent(theta10: np.ndarray) -> tuple[bool, str]:
    """Whether ``theta10`` is a physically consistent inertia, and if not, why (one line).

    The conditions, checked in this order and named in the reason: finite values;
    mass > 0; inertia about the CoM positive definite; strict triangle inequalities
    of its principal moments; positive-definite pseudo-inertia (equivalent to the
    previous ones, reported with its smallest eigenvalue).
    """
    theta10 = _as_link_vector(theta10)
    if not np.all(np.isfinite(theta10)):
        return False, "non-finite parameter value"
    mass = float(theta10[0])
    if mass <= 0.0:
        return False, f"mass not positive (m = {mass:.6g} kg)"
    min_eig = float(np.linalg.eigvalsh(pseudo_inertia(theta10))[0])
    _, _, inertia_c = inertia_about_com(theta10)
    moments = np.linalg.eigvalsh(inertia_c)
    if moments[0] <= 0.0:
        return False, (
            f"inertia about the CoM not positive definite (principal moments "
            f"{', '.join(f'{v:.3g}' for v in moments)} kg m^2; "
            f"pseudo-inertia min eigenvalue {min_eig:.3g})"
        )
    if moments[0] + moments[1] <= moments[2]:
        return False, (
            f"triangle inequality violated (principal moments {moments[0]:.3g} + "
            f"{moments[1]:.3g} <= {moments[2]:.3g} kg m^2; "
            f"pseudo-inertia min eigenvalue {min_eig:.3g})"
        )
    if min_eig <= 0.0:
        return False, f"pseudo-inertia not positive definite (min eigenvalue {min_eig:.3g})"
    return True, "consistent"


def inconsistent_links(theta: np.ndarray, n_joints: int) -> list[tuple[int, str]]:
    """``(link, reason)`` for every physically inconsistent link (1-based) of a full vector.

    ``theta`` holds at least the 10 n standard parameters first (extra columns ignored).
    """
    theta = np.asarray(theta, dtype=float)
    if theta.ndim != 1 or theta.size < N_LINK * n_joints:
        raise InputError(
            f"expected at least {N_LINK * n_joints} parameters for {n_joints} links, "
            f"got shape {theta.shape}"
        )
    out = []
    for link in range(1, n_joints + 1):
        ok, reason = is_physically_consistent(theta[N_LINK * (link - 1) : N_LINK * link])
        if not ok:
            out.append((link, reason))
    return out


def to_dynamic_parameters(eta: np.ndarray) -> np.ndarray:
    """Forward map: log-Cholesky parameters -> the ten standard parameters."""
    eta = np.asarray(eta, dtype=float)
    if eta.shape != (N_LINK,):
        raise InputError(f"expected 10 log-Cholesky parameters, got shape {eta.shape}")
    return np.array(pin.LogCholeskyParameters(eta).toDynamicParameters())


def jacobian(eta: np.ndarray) -> np.ndarray:
    """d theta10 / d eta (10 x 10) at ``eta``."""
    eta = np.asarray(eta, dtype=float)
    if eta.shape != (N_LINK,):
        raise InputError(f"expected 10 log-Cholesky parameters, got shape {eta.shape}")
    return np.array(pin.LogCholeskyParameters(eta).calculateJacobian())


def upper_cholesky(j: np.ndarray) -> np.ndarray:
    """Upper-triangular U with positive diagonal and ``U U^T = j`` (j positive definite).

    Flipping rows and columns turns it into an ordinary Cholesky factorisation:
    with the exchange matrix P, ``P j P = L L^T`` and ``U = P L P``.
    """
    lower = np.linalg.cholesky(np.asarray(j, dtype=float)[::-1, ::-1])
    return lower[::-1, ::-1]


def from_dynamic_parameters(theta10: np.ndarray) -> np.ndarray:
    """Inverse map: the log-Cholesky parameters of a physically consistent ``theta10``.

    Raises ``InputError`` naming the violated condition if ``theta10`` is not consistent.
    """
    ok, reason = is_physically_consistent(theta10)
    if not ok:
        raise InputError(f"no log-Cholesky parameters: {reason}")
    try:
        u = upper_cholesky(pseudo_inertia(theta10))
    except np.linalg.LinAlgError as exc:  # numerically semi-definite
        raise InputError(
            "no log-Cholesky parameters: pseudo-inertia not positive definite"
        ) from exc
    alpha = np.log(u[3, 3])
    v = u / u[3, 3]
    return np.array(
        [
            alpha,
            np.log(v[0, 0]), np.log(v[1, 1]), np.log(v[2, 2]),
            v[0, 1], v[1, 2], v[0, 2],
            v[0, 3], v[1, 3], v[2, 3],
        ]
    )


def nearest_consistent(theta10: np.ndarray, relative_floor: float = 1e-6) -> np.ndarray:
    """A consistent inertia close to ``theta10``: pseudo-inertia eigenvalues raised to a floor.

    The floor is ``relative_floor`` times the largest eigenvalue magnitude (or an
    absolute 1e-12 if all are zero); a consistent input is returned unchanged.
    """
    theta10 = _as_link_vector(theta10)
    if is_physically_consistent(theta10)[0]:
        try:
            upper_cholesky(pseudo_inertia(theta10))
            return theta10.copy()
        except np.linalg.LinAlgError:
            pass
    values, vectors = np.linalg.eigh(pseudo_inertia(theta10))
    floor = max(relative_floor * float(np.max(np.abs(values))), 1e-12)
    clipped = (vectors * np.maximum(values, floor)) @ vectors.T
    return dynamic_parameters_from_pseudo_inertia(0.5 * (clipped + clipped.T))


def _relative_eigenvalues(theta10: np.ndarray, theta10_ref: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``J_ref^-1 J`` (real: both symmetric, ``J_ref`` positive definite)."""
    j = pseudo_inertia(theta10)
    j_ref = pseudo_inertia(theta10_ref)
    return np.linalg.eigvals(np.linalg.solve(j_ref, j)).real


def log_det_divergence(theta10: np.ndarray, theta10_ref: np.ndarray) -> float:
    """``D(J || J_ref) = tr(J_ref^-1 J) - log det(J_ref^-1 J) - 4`` of two consistent
    inertias (dimensionless; inf if ``theta10`` is not)."""
    values = _relative_eigenvalues(theta10, theta10_ref)
    if np.any(values <= 0):
        return float("inf")
    return float(np.sum(values - 1.0 - np.log(values)))


def symmetric_divergence(theta10: np.ndarray, theta10_ref: np.ndarray) -> float:
    """``S(J, J_ref) = [D(J || J_ref) + D(J_ref || J)] / 2 = [tr(J_ref^-1 J) + tr(J^-1 J_ref)]
    / 2 - 4``, the physical estimate's prior (dimensionless; inf if ``theta10`` is not
    consistent). A link scaled by s and one scaled by 1/s are equally far:
    ``S(s J, J) = 2 (s + 1/s - 2)``; to second order it equals ``D``."""
    values = _relative_eigenvalues(theta10, theta10_ref)
    if np.any(values <= 0):
        return float("inf")
    return float(0.5 * np.sum(values + 1.0 / values - 2.0))
