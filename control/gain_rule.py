"""Controller gains from the model's inertia and the sample rate.

With a good model the Slotine-Li loop is ``M sdot + (C + K_D) s = Y theta~`` and
``e_dot = -Lambda e + s``. Sampled with zero-order hold at period T, a velocity
mode with rate a (an eigenvalue of ``M^-1 K_D``) becomes ``s_k+1 = (1 - a T) s_k``:
stable while ``a T < 2`` and without ringing (a real pole >= 0) while ``a T <= 1``.

The rule, over poses of the run (the desired trajectory):

1. per joint, ``K_D,j = rho min_q M_jj(q) / T`` (rho = 0.5, rotor inertia included
   in M): alone, each joint's velocity pole is at 1 - rho or closer to 1;
2. the coupled loop: while the largest ``eig(M(q)^-1 K_D) T`` over the poses exceeds
   rho, the joints that carry that fastest mode are lowered (by their share of it),
   the others keep their gain;
3. Lambda, where none is given: the position loop a factor ``separation`` (2)
   slower than the slowest velocity mode the joint takes part in,
   ``Lambda_j = min(omega_j / separation, lambda_max)``, with omega_j the smallest
   eigenvalue a_k of ``M(q)^-1 K_D`` over the poses among the modes k whose
   participation factor ``|V_jk (V^-1)_kj|`` (normalised over k) in joint j is
   at least 5 %. (A per-joint ratio ``K_D,j / M_jj`` is not enough: on an arm the
   slow modes are coupled, and a wrist error pushes the shoulder through them.)

So every sampled velocity pole is real and in [1 - rho, 1) = [0.5, 1): gain margin
2 / rho = 4 (K_D may grow, or the true inertia shrink, by 4x before instability),
and each joint's position loop is slower than the velocity modes that move it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from control.regressor import torque_regressor

DEFAULT_LOOP_GAIN = 0.5  # rho: largest eig(M^-1 K_D) T allowed
DEFAULT_SEPARATION = 2.0  # velocity loop / position loop bandwidth ratio
DEFAULT_LAMBDA_MAX = 50.0  # 1/s
PARTICIPATION = 0.05  # share of a mode in a joint's motion that counts


@dataclass(frozen=True)
class GainChoice:
    """Gains from :func:`gains_from_inertia` and the numbers behind them."""

    kd: np.ndarray  # N m s/rad
    lam: np.ndarray  # 1/s
    inertia_min: np.ndarray  # kg m^2, smallest M_jj over the poses
    inertia_max: np.ndarray  # kg m^2, largest M_jj over the poses
    loop_gain: float  # largest eig(M^-1 K_D) T over the poses (<= rho)
    kd_joint: np.ndarray  # N m s/rad, rho min M_jj / T before the coupled-loop step
    velocity_rate: np.ndarray  # 1/s, omega_j: slowest velocity mode joint j takes part in
    lambda_given: bool

    @property
    def gain_margin(self) -> float:
        """Factor by which K_D (or 1 / inertia) may grow before the sampled loop is unstable."""
        return 2.0 / self.loop_gain


def mass_matrices(model: pin.Model, poses: np.ndarray) -> np.ndarray:
    """Joint-space inertia M(q) (n, n) at each pose (rows of ``poses``), rotor inertia included."""
    data = model.createData()
    out = []
    for q in np.atleast_2d(poses):
        m = pin.crba(model, data, np.asarray(q, dtype=float))
        out.append(np.triu(m) + np.triu(m, 1).T)
    return np.array(out)


def mass_matrices_from_parameters(model: pin.Model, theta: np.ndarray, armature: np.ndarray,
                                  poses: np.ndarray) -> np.ndarray:
    """M(q) (n, n) at each pose predicted by the standard parameters ``theta`` (10 n, any
    vector with the estimate's base projection: M depends on the base parameters alone)
    and the rotor inertia ``armature`` (kg m^2, n): column j is the joint torque regressor
    at (q, 0, e_j) minus its gravity part, times theta. No inertia is built from theta, so
    a projection with zero or negative masses (no centre of mass) works too."""
    data = model.createData()
    theta = np.asarray(theta, dtype=float)
    zero = np.zeros(model.nv)
    unit = np.eye(model.nv)
    out = []
    for q in np.atleast_2d(poses):
        q = np.asarray(q, dtype=float)
        gravity = torque_regressor(model, data, q, zero, zero) @ theta
        columns = [torque_regressor(model, data, q, zero, unit[j]) @ theta
                   - gravity for j in range(model.nv)]
        m = np.array(columns).T + np.diag(np.asarray(armature, dtype=float))
        out.append(0.5 * (m + m.T))
    return np.array(out)


DEFAULT_CONFIDENCE = 3.0  # standard deviations an inertia direction must clear zero by


def mass_sensitivities(model: pin.Model, units: list[tuple[np.ndarray, np.ndarray]],
                       poses: np.ndarray) -> np.ndarray:
    """dM/dp (poses, k, n, n) of k parameters, each given as its unit contribution
    (standard parameters 10 n, rotor inertia n): M(q) is linear in both
    (:func:`mass_matrices_from_parameters`)."""
    if not units:
        return np.zeros((len(np.atleast_2d(poses)), 0, model.nv, model.nv))
    return np.stack([mass_matrices_from_parameters(model, theta, armature, poses)
                     for theta, armature in units], axis=1)


@dataclass(frozen=True)
class ResolvedMasses:
    """Inertia matrices with the directions the data do not determine taken elsewhere."""

    masses: np.ndarray  # (poses, n, n), kg m^2
    replaced: int  # eigen-directions (over all poses) taken from the prior
    directions: int  # eigen-directions in all


def resolve_masses(estimate: np.ndarray, sensitivities: np.ndarray, std: np.ndarray,
                   prior: np.ndarray, confidence: float = DEFAULT_CONFIDENCE) -> ResolvedMasses:
    """An identified M(q) (poses, n, n) in which each eigen-direction v whose value
    ``v^T M v`` is below ``confidence`` standard deviations (from the parameters' ``std``
    through ``sensitivities`` (poses, k, n, n), taken as independent) is not determined by
    the data: there the larger of the estimate and the ``prior`` (e.g. the URDF's M) is
    used. A least-squares (ridge) estimate shrinks such directions towards zero, and the
    gain rule, which keeps the fastest mode of ``M^-1 K_D`` stable, would then lower K_D
    a hundredfold on the joints of one undetermined direction."""
    estimate = np.asarray(estimate, dtype=float)
    prior = np.asarray(prior, dtype=float)
    std = np.asarray(std, dtype=float)
    if not (np.isfinite(confidence) and confidence > 0):
        raise ValueError(f"confidence must be > 0 standard deviations, got {confidence}")
    out = estimate.copy()
    replaced = 0
    for i, m in enumerate(estimate):
        values, vectors = np.linalg.eigh(0.5 * (m + m.T))
        along = np.einsum("kab,aj,bj->kj", sensitivities[i], vectors, vectors)  # (k, n)
        sigma = np.sqrt(np.sum((along * std[:, None]) ** 2, axis=0))
        undetermined = values < confidence * sigma
        if not np.any(undetermined):
            continue
        from_prior = np.einsum("ab,aj,bj->j", prior[i], vectors, vectors)
        values = np.where(undetermined, np.maximum(values, from_prior), values)
        replaced += int(np.sum(undetermined))
        out[i] = (vectors * values) @ vectors.T
    return ResolvedMasses(out, replaced, estimate.shape[0] * estimate.shape[1])


def largest_loop_gain(masses: np.ndarray, kd: np.ndarray, control_dt: float) -> float:
    """max over poses of the largest eig(M^-1 K_D) T (real: K_D^1/2 M^-1 K_D^1/2 is symmetric)."""
    root = np.sqrt(kd)
    worst = 0.0
    for m in masses:
        sym = root[:, None] * np.linalg.inv(m) * root[None, :]
        worst = max(worst, float(np.linalg.eigvalsh(0.5 * (sym + sym.T))[-1]))
    return worst * control_dt


def check_sampled_loop(masses: np.ndarray, kd: np.ndarray, control_dt: float,
                       joint_names: list[str] | None = None) -> float:
    """The largest ``eig(M^-1 K_D) T`` over the poses; ValueError when it reaches 2 (the
    sampled velocity loop is unstable for this inertia), naming the joint that carries
    most of the fastest mode."""
    kd = np.asarray(kd, dtype=float)
    root = np.sqrt(kd)
    worst, mode = -1.0, np.zeros(len(kd))
    for m in np.asarray(masses, dtype=float):
        values, vectors = np.linalg.eigh(root[:, None] * np.linalg.inv(m) * root[None, :])
        if values[-1] > worst:
            worst, mode = float(values[-1]), vectors[:, -1]
    loop = worst * control_dt
    if loop >= 2.0:
        j = int(np.argmax(mode**2))
        name = joint_names[j] if joint_names is not None else f"joint {j + 1}"
        raise ValueError(
            f"K_D makes the sampled velocity loop unstable: eig(M^-1 K_D) T reaches "
            f"{loop:.3g} (stable below 2) on the mode carried most by {name} (K_D "
            f"{kd[j]:.4g} N m s/rad at {1.0 / control_dt:g} Hz); lower K_D or raise the rate")
    return loop


def lower_coupled(
    masses: np.ndarray, kd: np.ndarray, control_dt: float, limit: float,
    max_iterations: int = 500,
) -> np.ndarray:
    """K_D lowered until the largest eig(M^-1 K_D) T over the poses is <= limit.

    At the worst pose, each joint is lowered by its share x_j^2 of the fastest mode x
    (of K_D^1/2 M^-1 K_D^1/2), the joint carrying most of it by the whole excess.
    """
    inverses = np.linalg.inv(masses)
    out = np.array(kd, dtype=float)
    for _ in range(max_iterations):
        root = np.sqrt(out)
        best, mode = -1.0, np.zeros(len(out))
        for inv in inverses:
            values, vectors = np.linalg.eigh(root[:, None] * inv * root[None, :])
            if values[-1] > best:
                best, mode = float(values[-1]), vectors[:, -1]
        ratio = best * control_dt / limit
        if ratio <= 1.0:
            break
        share = mode**2 / max(float(np.max(mode**2)), 1e-300)
        out = out * (1.01 * ratio) ** (-share)
    return out


def slowest_modes(masses: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """Per joint, the smallest rate (1/s) among the modes of M^-1 K_D it takes part in."""
    out = np.full(len(kd), np.inf)
    root = np.sqrt(kd)
    for m in masses:
        # M^-1 K_D = K_D^-1/2 (K_D^1/2 M^-1 K_D^1/2) K_D^1/2: real modes from the symmetric one
        values, vectors = np.linalg.eigh(root[:, None] * np.linalg.inv(m) * root[None, :])
        right = vectors / root[:, None]  # eigenvectors of M^-1 K_D (columns)
        left = vectors.T * root[None, :]  # rows of the inverse of ``right``
        share = np.abs(right * left.T)
        share /= share.sum(axis=1, keepdims=True)
        for j in range(len(kd)):
            out[j] = min(out[j], float(values[share[j] >= PARTICIPATION].min()))
    return out


def gains_from_inertia(model: pin.Model, poses: np.ndarray, control_dt: float,
                       **options: Any) -> GainChoice:
    """K_D (and Lambda unless given) per joint from ``model``'s inertia at ``poses``.

    ``control_dt`` (s) the controller period; ``options`` those of
    :func:`gains_from_masses` (``lam``, ``loop_gain`` rho in (0, 1], ``separation``,
    ``lambda_max``); see the module docstring for the rule. ValueError on a bad setting
    or a singular M.
    """
    return gains_from_masses(mass_matrices(model, poses), control_dt, **options)


def gains_from_masses(
    masses: np.ndarray,
    control_dt: float,
    lam: np.ndarray | float | None = None,
    loop_gain: float = DEFAULT_LOOP_GAIN,
    separation: float = DEFAULT_SEPARATION,
    lambda_max: float = DEFAULT_LAMBDA_MAX,
) -> GainChoice:
    """:func:`gains_from_inertia` from the inertia matrices M(q) (poses, n, n) themselves
    (e.g. :func:`mass_matrices_from_parameters`). ValueError when one is not positive
    definite (or not finite)."""
    if not (np.isfinite(control_dt) and control_dt > 0):
        raise ValueError(f"control period must be > 0 s, got {control_dt}")
    if not (0 < loop_gain <= 1):
        raise ValueError(f"loop gain rho must be in (0, 1], got {loop_gain}")
    if not separation >= 1:
        raise ValueError(f"loop separation must be >= 1, got {separation}")
    masses = np.asarray(masses, dtype=float)
    if masses.size == 0:
        raise ValueError("the gain rule needs at least one pose")
    n = masses.shape[1]
    diagonal = masses[:, np.arange(n), np.arange(n)]
    if not np.all(np.isfinite(masses)):
        raise ValueError("the model's inertia matrix is not finite at a pose")
    if not np.all(np.linalg.eigvalsh(masses)[:, 0] > 0):
        raise ValueError("the model's inertia matrix is not positive definite at a pose")
    inertia_min, inertia_max = diagonal.min(axis=0), diagonal.max(axis=0)
    kd_joint = loop_gain * inertia_min / control_dt
    kd = lower_coupled(masses, kd_joint, control_dt, loop_gain)
    rate = slowest_modes(masses, kd)
    if lam is None:
        lam_used = np.minimum(rate / separation, lambda_max)
    else:
        lam_used = np.broadcast_to(np.asarray(lam, dtype=float), (n,)).copy()
    return GainChoice(kd=kd, lam=lam_used, inertia_min=inertia_min, inertia_max=inertia_max,
                      loop_gain=largest_loop_gain(masses, kd, control_dt),
                      kd_joint=kd_joint, velocity_rate=rate, lambda_given=lam is not None)
