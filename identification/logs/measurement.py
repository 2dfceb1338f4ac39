"""Simulated experiment: the true robot runs a trajectory, its sensors are noisy.

Joint torques come from the true model (``pinocchio.rnea``, inertia about the
joint frames) plus, when given, the true joint friction and rotor inertia of
``JointFriction``: ``tau_j += fv_j qd_j + fc_j sign(qd_j) + f0_j + Ia_j qdd_j``. Gaussian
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

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from identification.io.atomic import atomic_write
from identification.logs.data import ExperimentData, data_writer
from identification.regressor.friction import friction_torque
from identification.regressor.observation import ColumnSet

ROTOR_INERTIA = 5e-6  # kg m^2, motor side
VISCOUS_PER_RATIO = 0.01  # N m s/rad at the output per unit of gear ratio
COULOMB_PER_RATIO = 0.008  # N m at the output per unit of gear ratio


@dataclass(frozen=True)
class JointFriction:
    """Per-joint viscous (N m s/rad), Coulomb (N m) friction and rotor inertia (kg m^2),
    optionally a constant offset ``f0`` (N m) and a Coulomb speed (rad/s, 0: hard sign)."""

    viscous: np.ndarray
    coulomb: np.ndarray
    armature: np.ndarray
    offset: np.ndarray | None = None
    coulomb_speed: float = 0.0

    def torque(self, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """Friction and rotor torques (N m), same shape as ``dq``."""
        f0 = 0.0 if self.offset is None else self.offset
        return (friction_torque(dq, self.viscous, self.coulomb, f0, self.coulomb_speed)
                + self.armature * ddq)

    def column_values(self, columns: ColumnSet) -> np.ndarray:
        """Values of the extra observation-matrix columns (``fv_*``, ``fc_*``, ``f0_*``,
        ``Ia_*``)."""
        parts = []
        if columns.viscous:
            parts.append(self.viscous)
        if columns.coulomb:
            parts.append(self.coulomb)
        if columns.offset:
            parts.append(np.zeros_like(self.viscous) if self.offset is None else self.offset)
        if columns.armature:
            parts.append(self.armature)
        return np.concatenate(parts) if parts else np.zeros(0)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-able lists ``fv``, ``fc``, ``Ia`` (and ``f0``, ``coulomb_speed`` when set)."""
        out: dict = {"fv": self.viscous.tolist(), "fc": self.coulomb.tolist(),
                     "Ia": self.armature.tolist()}
        if self.offset is not None:
            out["f0"] = np.asarray(self.offset, dtype=float).tolist()
        if self.coulomb_speed:
            out["coulomb_speed"] = float(self.coulomb_speed)
        return out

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


def _clipped_states(trajectory, t: np.ndarray, duration: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States at ``t``; before 0 and after ``duration`` the robot rests at the end poses."""
    inside = np.clip(t, 0.0, duration)
    q, dq, ddq = trajectory.evaluate(inside)
    still = (t < 0.0) | (t > duration)
    dq[still] = 0.0
    ddq[still] = 0.0
    return q, dq, ddq


def log_times(duration: float, rate: float, jitter: float, idle_before: float,
              idle_after: float, rng: np.random.Generator) -> np.ndarray:
    """Time stamps (s, from 0) of a log at ``rate`` Hz whose steps are ``1/rate`` plus
    uniform noise in ``[-jitter, jitter]`` s, covering ``idle_before + duration +
    idle_after`` s."""
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"sampling rate must be positive, got {rate} Hz")
    step = 1.0 / rate
    if not (np.isfinite(jitter) and 0 <= jitter < step):
        raise ValueError(f"time-stamp jitter must be >= 0 and below the step {step:.6g} s, "
                         f"got {jitter}")
    for name, value in (("idle time before", idle_before), ("idle time after", idle_after)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} the motion must be >= 0 s, got {value}")
    total = idle_before + duration + idle_after
    n = int(round(total * rate)) + 1
    steps = step + (rng.uniform(-jitter, jitter, n - 1) if jitter > 0 else np.zeros(n - 1))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    return t[t <= total + 1e-9]


def simulate_log(
    model: pin.Model,
    trajectory,
    joint_names: list[str],
    rate: float = 100.0,
    periods: int = 1,
    torque_noise: float | Sequence[float] = 0.0,
    position_noise: float | Sequence[float] = 0.0,
    velocity_noise: float | Sequence[float] | None = None,
    friction: JointFriction | None = None,
    jitter: float = 0.0,
    idle_before: float = 0.0,
    idle_after: float = 0.0,
    drive_gains: Sequence[float] | None = None,
    rng: np.random.Generator | None = None,
    stamp_noise: float = 0.0,
) -> dict[str, np.ndarray]:
    """A log as a real robot records it, as columns ``t, q_*, [dq_*], tau_* | current_*``.

    The true robot ``model`` (plus ``friction``) runs ``periods`` periods of
    ``trajectory``, resting ``idle_before`` s before and ``idle_after`` s after. Time
    steps are ``1/rate`` with uniform jitter ``+-jitter`` s (the samples are taken at
    the stamped times). ``stamp_noise`` (s): the stamps are the sample times plus
    uniform noise in +-stamp_noise (a logger stamping on arrival; below half a step).
    Gaussian noise (std, scalar or per joint): ``torque_noise``
    (N m, on the joint torque, i.e. gain x current noise), ``position_noise`` (rad),
    ``velocity_noise`` (rad/s; when given, measured ``dq_`` columns are written).
    With ``drive_gains`` (N m per A) the torques are written as motor currents
    ``current_j = tau_j / gain_j`` (A) instead of ``tau_`` columns.
    """
    n = model.nv
    if len(joint_names) != n:
        raise ValueError(f"{len(joint_names)} joint names for a model with {n} joints")
    rng = rng if rng is not None else np.random.default_rng(0)
    if int(periods) != periods or periods < 1:
        raise ValueError(f"number of periods must be a whole number >= 1, got {periods}")
    duration = periods * trajectory.period
    t = log_times(duration, rate, jitter, idle_before, idle_after, rng)
    q, dq, ddq = _clipped_states(trajectory, t - idle_before, duration)
    if q.shape[1] != n:
        raise ValueError(f"trajectory has {q.shape[1]} joints, the model {n}")
    tau = inverse_dynamics(model, q, dq, ddq, friction)
    tau += _per_joint(torque_noise, n, "torque noise") * rng.standard_normal(tau.shape)
    q_measured = q + _per_joint(position_noise, n, "position noise") * rng.standard_normal(
        q.shape)
    if not (np.isfinite(stamp_noise) and 0 <= stamp_noise < 0.5 / rate):
        raise ValueError(f"time-stamp noise must be >= 0 and below half the step "
                         f"{0.5 / rate:.6g} s, got {stamp_noise}")
    stamped = t + rng.uniform(-stamp_noise, stamp_noise, t.shape) if stamp_noise else t
    columns: dict[str, np.ndarray] = {"t": stamped}
    columns.update({f"q_{name}": q_measured[:, j] for j, name in enumerate(joint_names)})
    if velocity_noise is not None:
        sigma_v = _per_joint(velocity_noise, n, "velocity noise")
        dq_measured = dq + sigma_v * rng.standard_normal(dq.shape)
        columns.update({f"dq_{name}": dq_measured[:, j] for j, name in enumerate(joint_names)})
    if drive_gains is None:
        columns.update({f"tau_{name}": tau[:, j] for j, name in enumerate(joint_names)})
    else:
        gains = np.asarray(drive_gains, dtype=float).reshape(-1)
        if gains.shape != (n,) or np.any(~np.isfinite(gains)) or np.any(gains <= 0):
            raise ValueError(f"drive gains must be {n} positive numbers (N m per A), "
                             f"got {list(np.atleast_1d(drive_gains))}")
        columns.update({f"current_{name}": tau[:, j] / gains[j]
                        for j, name in enumerate(joint_names)})
    return columns


def write_columns(path: str | os.PathLike, columns: dict[str, np.ndarray],
                  notes: Sequence[str] = ()) -> Path:
    """Write named 1-D columns atomically as CSV (``.csv``) or NPZ (``.npz``), with
    ``notes`` (``data.data_writer``)."""
    return atomic_write(path, data_writer(path, columns, notes))
