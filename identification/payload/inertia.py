"""A payload's inertia at a frame, and the robot model or parameters carrying it.

A payload is a rigid body fixed to a frame ``FRAME`` of the model (a tool flange, a link):
mass ``m`` (kg), centre of mass ``c`` (m, in FRAME) and inertia ``I_c`` about it (kg m^2,
FRAME axes). Its ten parameters at FRAME are Pinocchio's ``[m, m c, I_O]`` with ``I_O``
the inertia about FRAME's origin (``Ixx, Ixy, Iyy, Ixz, Iyz, Izz``). Fixed to FRAME, the
payload adds to the parameters of FRAME's parent joint's link: with FRAME at ``(R, p)``
in the joint frame,

    m' = m,   h' = R h + m p,
    I' = R I_O R^T + 2 (p . R h) 1 - (R h p^T + p (R h)^T) + m (|p|^2 1 - p p^T),

linear in the ten parameters (``frame_transform``'s 10 x 10 matrix).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.errors import InputError
from identification.physical.log_cholesky import (
    is_physically_consistent,
    pseudo_inertia,
    rotational_inertia,
)

N_PAYLOAD = 10
BOUNDARY_RTOL = 1e-9  # pseudo-inertia eigenvalues down to -1e-9 x the largest: on the boundary


def inertia_vector(matrix: np.ndarray) -> np.ndarray:
    """``[Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` of a symmetric 3 x 3 inertia (Pinocchio's order)."""
    i = 0.5 * (np.asarray(matrix, dtype=float) + np.asarray(matrix, dtype=float).T)
    return np.array([i[0, 0], i[0, 1], i[1, 1], i[0, 2], i[1, 2], i[2, 2]])


def point_mass_inertia(mass: float, com: np.ndarray) -> np.ndarray:
    """The 3 x 3 inertia about the origin of a point mass ``mass`` (kg) at ``com`` (m)."""
    c = np.asarray(com, dtype=float)
    return float(mass) * (float(c @ c) * np.eye(3) - np.outer(c, c))


@dataclass(frozen=True)
class PayloadInertia:
    """Mass (kg), centre of mass (m, in FRAME) and inertia about it (kg m^2, FRAME axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray  # 3 x 3, about the centre of mass

    @classmethod
    def point_mass(cls, mass: float, com) -> PayloadInertia:
        """A point mass (no inertia about its centre)."""
        return cls(float(mass), np.asarray(com, dtype=float).copy(), np.zeros((3, 3)))

    @classmethod
    def from_parameters(cls, theta10: np.ndarray) -> PayloadInertia:
        """From the ten parameters at FRAME (``[m, m c, I_O]``); the mass must be > 0."""
        theta10 = np.asarray(theta10, dtype=float)
        mass = float(theta10[0])
        if not (np.isfinite(mass) and mass > 0):
            raise InputError(f"payload: the mass must be positive, got {mass:g} kg", value=mass)
        com = theta10[1:4] / mass
        about_com = rotational_inertia(theta10) - point_mass_inertia(mass, com)
        return cls(mass, com, 0.5 * (about_com + about_com.T))

    def parameters(self) -> np.ndarray:
        """The ten parameters at FRAME, ``[m, m c, I_O]`` (inertia about FRAME's origin)."""
        about_origin = np.asarray(self.inertia, dtype=float) + point_mass_inertia(
            self.mass, self.com)
        return np.concatenate([[self.mass], self.mass * np.asarray(self.com, dtype=float),
                               inertia_vector(about_origin)])

    def consistent(self) -> tuple[bool, str]:
        """Whether some mass density gives this payload: mass > 0 and a positive
        semi-definite pseudo-inertia (to ``BOUNDARY_RTOL`` of its largest eigenvalue: a
        point mass, a rod or a plate lie on the boundary and are bodies too)."""
        if not (np.isfinite(self.mass) and self.mass > 0):
            return False, f"mass not positive (m = {self.mass:.6g} kg)"
        values = np.linalg.eigvalsh(pseudo_inertia(self.parameters()))
        if values[0] >= -BOUNDARY_RTOL * values[-1]:
            return True, "consistent"
        return is_physically_consistent(self.parameters())

    def to_dict(self) -> dict[str, object]:
        """JSON-able ``mass`` (kg), ``com`` (m), ``inertia`` (kg m^2, 3 x 3 about the CoM)."""
        return {"mass": float(self.mass), "com": [float(v) for v in self.com],
                "inertia": [[float(v) for v in row] for row in np.asarray(self.inertia)]}


def payload_frame(model: pin.Model, frame: str) -> tuple[int, pin.SE3]:
    """The parent joint (index) of ``frame`` and the frame's placement in that joint's frame;
    one-line InputError for an unknown frame or one fixed to the world."""
    if not model.existFrame(frame):
        names = [f.name for f in model.frames if f.name != "universe"]
        raise InputError(f"payload: the model has no frame '{frame}' (its last frames: "
                         f"{', '.join(names[-4:])})", value=frame)
    placed = model.frames[model.getFrameId(frame)]
    if placed.parentJoint == 0:
        raise InputError(f"payload: frame '{frame}' is fixed to the world: a payload there "
                         "moves with no joint", value=frame)
    return int(placed.parentJoint), placed.placement


def frame_transform(placement: pin.SE3) -> np.ndarray:
    """T (10 x 10): the parameters at a frame placed at ``placement`` (R, p) in a joint
    frame -> the same body's parameters at the joint frame (module docstring)."""
    rotation, p = np.asarray(placement.rotation), np.asarray(placement.translation)
    out = np.empty((N_PAYLOAD, N_PAYLOAD))
    for k in range(N_PAYLOAD):
        e = np.zeros(N_PAYLOAD)
        e[k] = 1.0
        m, h = e[0], rotation @ e[1:4]
        about = (rotation @ rotational_inertia(e) @ rotation.T + 2.0 * float(p @ h) * np.eye(3)
                 - (np.outer(h, p) + np.outer(p, h)) + m * (float(p @ p) * np.eye(3)
                                                            - np.outer(p, p)))
        out[:, k] = np.concatenate([[m], h + m * p, inertia_vector(about)])
    return out


def loaded_parameters(model: pin.Model, frame: str, payload: PayloadInertia,
                      theta: np.ndarray) -> np.ndarray:
    """A full parameter vector (10 n standard parameters first, as ``params.json``'s
    ``standard_estimate``) with ``payload`` added to the link of ``frame``'s joint."""
    joint, placement = payload_frame(model, frame)
    out = np.array(theta, dtype=float)
    block = slice(N_PAYLOAD * (joint - 1), N_PAYLOAD * joint)
    out[block] += frame_transform(placement) @ payload.parameters()
    return out


def attach_payload(model: pin.Model, frame: str, payload: PayloadInertia) -> pin.Model:
    """A copy of ``model`` carrying ``payload`` fixed to ``frame`` (its parent joint's body
    gains the payload's inertia, as a URDF's fixed child link would give it)."""
    joint, placement = payload_frame(model, frame)
    ok, reason = payload.consistent()
    if not ok:
        raise InputError(f"payload: not a physical body ({reason})", value=payload.mass)
    out = model.copy()
    body = pin.Inertia(float(payload.mass), np.asarray(payload.com, dtype=float),
                       np.asarray(payload.inertia, dtype=float))
    out.inertias[joint] = out.inertias[joint] + placement.act(body)
    return out
