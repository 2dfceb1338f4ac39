"""Simulated experiment: the true robot runs a trajectory, its sensors are noisy.

Joint torques come from the true model (``pinocchio.rnea``, inertia about the
joint frames) plus, when given, the true joint friction and rotor inertia of
``JointFriction``: ``tau_j += fv_j qd_j + fc_j sign(qd_j) + Ia_j qdd_j``. Gaussian
noise (seeded) is added to the torques (N m) and to the positions (rad); the
velocities and accelerations are exact (only written on request).

``harmonic_drive_friction`` gives plausible values for motor + harmonic-drive
joints from the gear ratio N (output side):

- rotor inertia ``Ia = N^2 J_rotor`` with ``J_rotor = 5e-6 kg m^2`` (a ~100 W
  motor rotor plus the wave generator), i.e. 0.05 kg m^2 at 100:1, 0.105 at 145:1;
- viscous ``fv = 0.01 N`` N m s/rad (1.0 at 100:1, 1.45 at 145:1);
- Coulomb ``fc = 0.008 N`` N m (0.8 at 100:1, 1.16 at 145:1).

These are engineering guesses of the right order, not measurements of HUBO.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.data import ExperimentData
from identification.regressor import ColumnSet

ROTOR_INERTIA = 5e-6  # kg m^2, motor side
VISCOUS_PER_RATIO = 0.01  # N m s/rad at the output per unit of gear ratio
COULOMB_PER_RATIO = 0.008  # N m at the output per unit of gear ratio


@dataclass(frozen=True)
class JointFriction:
    """Per-joint viscous (N m s/rad), Coulomb (N m) friction and rotor inertia (kg m^2)."""

    viscous: np.ndarray
    coulomb: np.ndarray
    armature: np.ndarray

    def torque(self, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Friction and rotor torques (N m), same shape as ``dq``."""
        return self.viscous * dq + self.coulomb * np.sign(dq) + self.armature * ddq

    def column_values(self, columns: ColumnSet) -> np.ndarray:
        """Values of the extra observation-matrix columns (``fv_*``, ``fc_*``, ``Ia_*``)."""
        parts = []
        if columns.friction:
            parts += [self.viscous, self.coulomb]
        if columns.armature:
            parts.append(self.armature)
        return np.concatenate(parts) if parts else np.zeros(0)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-able lists ``fv``, ``fc``, ``Ia``."""
        return {"fv": self.viscous.tolist(), "fc": self.coulomb.tolist(),
                "Ia": self.armature.tolist()}

    @classmethod
    def zero(cls, n_joints: int) -> JointFriction:
        """No friction, no rotor inertia."""
        z = np.zeros(n_joints)
        return cls(z, z.copy(), z.copy())


def harmonic_drive_friction(
    gear_ratios: Sequence[float],
    rotor_inertia: float | Sequence[float] = ROTOR_INERTIA,
    viscous_per_ratio: float = VISCOUS_PER_RATIO,
    coulomb_per_ratio: float = COULOMB_PER_RATIO,
    armature: bool = True,
    friction: bool = True,
) -> JointFriction:
    """Plausible friction and reflected rotor inertia of harmonic-drive joints (see module)."""
    ratio = np.asarray(gear_ratios, dtype=float)
    if ratio.ndim != 1 or np.any(~np.isfinite(ratio)) or np.any(ratio <= 0):
        raise ValueError(f"gear ratios must be positive numbers, got {gear_ratios}")
    rotor = np.broadcast_to(np.asarray(rotor_inertia, dtype=float), ratio.shape)
    zero = np.zeros_like(ratio)
    return JointFriction(
        viscous=viscous_per_ratio * ratio if friction else zero,
        coulomb=coulomb_per_ratio * ratio if friction else zero.copy(),
        armature=ratio**2 * rotor if armature else zero.copy(),
    )


def inverse_dynamics(
    model: pin.Model,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    friction: JointFriction | None = None,
) -> np.ndarray:
    """Joint torques (n_samples, nv) in N m: rnea of ``model`` plus ``friction``."""
    data = model.createData()
    tau = np.empty_like(np.asarray(q, dtype=float))
    for k in range(tau.shape[0]):
        tau[k] = pin.rnea(model, data, q[k], dq[k], ddq[k])
    if friction is not None:
        tau += friction.torque(dq, ddq)
    return tau


def _per_joint(value: float | Sequence[float], n: int, name: str) -> np.ndarray:
    out = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if np.any(~np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value}")
    return out


def sample_times(period: float, rate: float, periods: int = 1) -> np.ndarray:
    """``periods`` whole periods (s) sampled at ``rate`` Hz, end point excluded."""
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"sampling rate must be positive, got {rate} Hz")
    if int(periods) != periods or periods < 1:
        raise ValueError(f"number of periods must be a whole number >= 1, got {periods}")
    n = int(round(periods * period * rate))
    if n < 2:
        raise ValueError(f"{rate} Hz over {periods} period(s) of {period:.6g} s gives {n} samples")
    return np.arange(n) / rate


def simulate_measurement(
    model: pin.Model,
    trajectory,
    joint_names: list[str],
    rate: float = 100.0,
    periods: int = 1,
    torque_noise: float | Sequence[float] = 0.0,
    position_noise: float | Sequence[float] = 0.0,
    friction: JointFriction | None = None,
    with_derivatives: bool = False,
    rng: np.random.Generator | None = None,
) -> ExperimentData:
    """The true robot ``model`` running ``trajectory`` (any object with ``.period`` and
    ``.evaluate(t) -> (q, qd, qdd)``) sampled at ``rate`` Hz, with Gaussian torque
    noise (N m, std, scalar or per joint) and position noise (rad)."""
    n = model.nv
    if len(joint_names) != n:
        raise ValueError(f"{len(joint_names)} joint names for a model with {n} joints")
    rng = rng if rng is not None else np.random.default_rng(0)
    sigma_tau = _per_joint(torque_noise, n, "torque noise")
    sigma_q = _per_joint(position_noise, n, "position noise")
    t = sample_times(trajectory.period, rate, periods)
    q, dq, ddq = trajectory.evaluate(t)
    if q.shape[1] != n:
        raise ValueError(f"trajectory has {q.shape[1]} joints, the model {n}")
    tau = inverse_dynamics(model, q, dq, ddq, friction)
    tau_measured = tau + sigma_tau * rng.standard_normal(tau.shape)
    q_measured = q + sigma_q * rng.standard_normal(q.shape)
    return ExperimentData(
        t=t,
        q=q_measured,
        tau=tau_measured,
        joint_names=list(joint_names),
        dq=dq if with_derivatives else None,
        ddq=ddq if with_derivatives else None,
        source="simulation",
    )
