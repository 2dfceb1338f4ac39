"""The joint-space inertia M(q) that a base estimate predicts, and whether it can be simulated.

A least-squares estimate fits torques, not bodies: where a log holds torque that rises with
acceleration less than any rigid body's would (joint elasticity, sensor dynamics, a filter
lag) or does not excite a direction at all, its M(q) can have a negative eigenvalue. It then
still predicts the log's torques, but forward dynamics (``M^-1``), a simulator or a
controller's inertia cannot use it. ``check_joint_inertia`` measures that at given poses.

M(q) depends on the base parameters alone: column j of M is the torque regressor at
(q, 0, e_j) minus its gravity part, times the parameters, plus the rotor inertia ``Ia_j`` on
the diagonal. The least eigenvalue's standard deviation follows from the base parameters'
(taken as independent) through that linear map; a least eigenvalue more than
``DETERMINED_SIGMAS`` of them below zero is what the data say, not a direction they miss.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from identification.regressor.base_parameters import BaseParameters
from identification.regressor.parameters import N_LINK_PARAMETERS as N_LINK

DETERMINED_SIGMAS = 3.0  # a negative least eigenvalue this many std below zero is the data's
MAX_POSES = 64  # poses checked (spread evenly over the samples given)


def inertia_maps(model: pin.Model, poses: np.ndarray, column_names: list[str]) -> np.ndarray:
    """The linear maps from a parameter vector (the columns ``column_names``: the links'
    10 n, then friction and rotor inertia ``Ia_j``) to M(q) (kg m^2), one per pose:
    (poses, n, n, columns)."""
    data = model.createData()
    n = model.nv
    zero, unit = np.zeros(n), np.eye(n)
    armature = {int(name[3:]) - 1: k for k, name in enumerate(column_names)
                if name.startswith("Ia_")}
    out = np.zeros((len(poses), n, n, len(column_names)))
    for p, q in enumerate(np.asarray(poses, dtype=float)):
        gravity = np.asarray(pin.computeJointTorqueRegressor(model, data, q, zero, zero))
        gravity = gravity.reshape(n, -1).copy()
        for j in range(n):
            y = np.asarray(pin.computeJointTorqueRegressor(model, data, q, zero, unit[j]))
            out[p, :, j, : N_LINK * n] = y.reshape(n, -1) - gravity
        for j, k in armature.items():
            out[p, j, j, k] = 1.0
    return out


@dataclass(frozen=True)
class InertiaCheck:
    """M(q) of an estimate at the poses checked (SI)."""

    poses: int  # poses checked
    not_positive_definite: int  # poses where M(q) has an eigenvalue <= 0
    least_eigenvalue: float  # kg m^2, over all poses
    least_eigenvalue_std: float | None  # kg m^2 (None without the parameters' std)
    joint: str  # the joint with the largest share of that eigenvector
    determined: bool  # least eigenvalue below -DETERMINED_SIGMAS std: the data's, not a gap

    @property
    def simulable(self) -> bool:
        """True if M(q) is positive definite at every pose checked."""
        return self.not_positive_definite == 0

    def to_dict(self) -> dict:
        return asdict(self)

    def describe(self, method: str) -> str:
        """One line for a user: where M(q) is not positive definite, and what it means."""
        std = ("" if self.least_eigenvalue_std is None
               else f" +- {self.least_eigenvalue_std:.2g}")
        why = ("the data ask for it (torque that rises with acceleration less than any rigid "
               "body's: model error such as elasticity, sensor dynamics or a lag)"
               if self.determined else "the data do not determine that direction")
        return (f"the {method} estimate's joint-space inertia M(q) is not positive definite "
                f"at {self.not_positive_definite} of the log's {self.poses} poses checked "
                f"(least eigenvalue {self.least_eigenvalue:.3g}{std} kg m^2, mostly "
                f"'{self.joint}'): {why}; it predicts torques of motions like the log's but "
                "cannot be simulated (--method physical can)")


def spread_poses(samples: np.ndarray, count: int = MAX_POSES) -> np.ndarray:
    """At most ``count`` rows of ``samples`` (rad), evenly spread over them."""
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    if len(samples) <= count:
        return samples
    return samples[np.linspace(0, len(samples) - 1, count).round().astype(int)]


def check_joint_inertia(model: pin.Model, base: BaseParameters, base_values: np.ndarray,
                        poses: np.ndarray, base_std: np.ndarray | None = None,
                        joint_names: list[str] | None = None) -> InertiaCheck:
    """M(q) of the base estimate ``base_values`` at ``poses`` (rad): how many are not
    positive definite, the least eigenvalue over them with its standard deviation (from
    ``base_std``, independent) and the joint it concerns most."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.size == 0:
        raise ValueError("no poses to check the joint-space inertia at")
    names = joint_names or [str(name) for name in list(model.names)[1:]]
    maps = inertia_maps(model, poses, base.column_names)[..., base.base_indices]
    masses = maps @ np.asarray(base_values, dtype=float)
    masses = 0.5 * (masses + np.swapaxes(masses, 1, 2))
    values, vectors = np.linalg.eigh(masses)
    scale = max(float(np.max(np.abs(np.diagonal(masses, axis1=1, axis2=2)))), 1e-300)
    bad = int(np.sum(values[:, 0] <= 1e-12 * scale))
    worst = int(np.argmin(values[:, 0]))
    least, vector = float(values[worst, 0]), vectors[worst, :, 0]
    std = None
    if base_std is not None:
        # d(v^T M v) / d(base parameter k), v held (first order)
        slopes = np.einsum("i,ijk,j->k", vector, maps[worst], vector)
        std = float(np.sqrt(np.sum((slopes * np.asarray(base_std, dtype=float)) ** 2)))
    determined = bool(least < 0 and std is not None and least < -DETERMINED_SIGMAS * std)
    return InertiaCheck(len(poses), bad, least, std, names[int(np.argmax(np.abs(vector)))],
                        determined)
