"""Joint friction models for identification: which columns, their values, the smooth sign.

Per joint j the friction torque (N m) of the model ``viscous-coulomb-offset`` is::

    tau_f,j = fv_j qd_j + fc_j s(qd_j) + f0_j

with ``s(v) = tanh(v / v_s)`` (``v_s`` > 0, rad/s, the Coulomb speed) or the hard
``sign(v)`` (``v_s = 0``). ``fv`` is viscous friction (N m s/rad), ``fc`` Coulomb
friction (N m), ``f0`` a constant offset (N m): the usual bias of torques derived
from motor currents (current-sensor offset, cable forces, a gravity compensation
spring) and the asymmetric part of the friction. The smooth sign keeps velocity
noise at rest from flipping the prediction by ``2 fc`` from sample to sample; its
default speed is a few times the noise of the velocity estimate
(``default_coulomb_speed``).

``speed_mask`` drops, joint by joint, the equations of samples where the joint moves
slower than a minimum speed: the common treatment of stiction, which no
velocity-driven model describes.
"""

from __future__ import annotations

import math

import numpy as np

from identification.errors import InputError

FRICTION_MODELS = ("none", "viscous", "coulomb", "viscous-coulomb", "viscous-coulomb-offset")
# Which terms each model has: (viscous fv, Coulomb fc, offset f0).
_TERMS = {
    "none": (False, False, False),
    "viscous": (True, False, False),
    "coulomb": (False, True, False),
    "viscous-coulomb": (True, True, False),
    "viscous-coulomb-offset": (True, True, True),
}
# The Coulomb speed is this many standard deviations of the velocity noise (see the
# real-data benchmark, docs/benchmarks/real-data.md) ...
COULOMB_SPEED_NOISE_FACTOR = 3.0
# ... and never below this (rad/s), so noise-free data still get a finite slope.
MIN_COULOMB_SPEED = 1e-3
# The default minimum speed is this many standard deviations of the velocity noise ...
MIN_SPEED_NOISE_FACTOR = 5.0
# ... and at least this (rad/s).
MIN_SPEED_FLOOR = 0.01
# A torque burst: the torque above the cut-off beyond this many robust standard
# deviations (see ``torque_bursts``; measured in docs/benchmarks/real-data.md).
BURST_FACTOR = 10.0
ROUND_OFF = 1e-6  # a robust sigma below this fraction of the largest residual is round-off


def check_friction_model(name: str) -> str:
    """``name`` if it is a known friction model; a one-line ValueError otherwise."""
    if name not in _TERMS:
        raise InputError(f"unknown friction model '{name}' "
                         f"(choose from {', '.join(FRICTION_MODELS)})", value=name)
    return name


def friction_terms(name: str) -> tuple[bool, bool, bool]:
    """(viscous, Coulomb, offset) terms of friction model ``name``."""
    return _TERMS[check_friction_model(name)]


def model_from_terms(viscous: bool, coulomb: bool, offset: bool) -> str:
    """The friction model name with exactly these terms (ValueError if there is none)."""
    for name, terms in _TERMS.items():
        if terms == (bool(viscous), bool(coulomb), bool(offset)):
            return name
    raise InputError("an offset term needs viscous and Coulomb friction too "
                     f"(models: {', '.join(FRICTION_MODELS)})")


def check_coulomb_speed(v_s: float) -> float:
    """``v_s`` (rad/s) if finite and >= 0; one-line ValueError otherwise."""
    try:
        value = float(v_s)
    except (TypeError, ValueError) as exc:
        raise InputError(f"Coulomb speed must be a number (rad/s), got {v_s!r}", value=v_s) from exc
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"Coulomb speed must be finite and >= 0 rad/s, got {v_s}", value=v_s)
    return value


def smooth_sign(dq: np.ndarray, coulomb_speed: float = 0.0) -> np.ndarray:
    """``tanh(dq / v_s)``, or ``sign(dq)`` when ``v_s`` is 0 (dq in rad/s)."""
    dq = np.asarray(dq, dtype=float)
    if coulomb_speed <= 0:
        return np.sign(dq)
    return np.tanh(dq / coulomb_speed)


def friction_torque(
    dq: np.ndarray,
    fv: np.ndarray | float = 0.0,
    fc: np.ndarray | float = 0.0,
    f0: np.ndarray | float = 0.0,
    coulomb_speed: float = 0.0,
) -> np.ndarray:
    """``fv dq + fc s(dq) + f0`` (N m), same shape as ``dq`` (n_samples, n) or (n,)."""
    dq = np.asarray(dq, dtype=float)
    return np.asarray(fv) * dq + np.asarray(fc) * smooth_sign(dq, coulomb_speed) + np.asarray(f0)


def default_coulomb_speed(velocity_noise: np.ndarray | float) -> float:
    """Default Coulomb speed (rad/s): ``COULOMB_SPEED_NOISE_FACTOR`` times the largest
    per-joint standard deviation of the velocity noise, at least ``MIN_COULOMB_SPEED``."""
    noise = np.asarray(velocity_noise, dtype=float).reshape(-1)
    noise = noise[np.isfinite(noise)]
    top = float(noise.max()) if noise.size else 0.0
    return max(COULOMB_SPEED_NOISE_FACTOR * top, MIN_COULOMB_SPEED)


def check_min_speed(min_speed: float | None) -> float:
    """The minimum speed (rad/s; None means 0) if finite and >= 0."""
    if min_speed is None:
        return 0.0
    try:
        value = float(min_speed)
    except (TypeError, ValueError) as exc:
        raise InputError(f"minimum speed must be a number (rad/s), got {min_speed!r}",
                         value=min_speed) from exc
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"minimum speed must be finite and >= 0 rad/s, got {min_speed}",
                         value=min_speed)
    return value


def default_min_speed(velocity_noise: np.ndarray | float) -> float:
    """Default minimum speed (rad/s): ``MIN_SPEED_NOISE_FACTOR`` times the largest
    per-joint velocity noise, at least ``MIN_SPEED_FLOOR``."""
    noise = np.asarray(velocity_noise, dtype=float).reshape(-1)
    noise = noise[np.isfinite(noise)]
    top = float(noise.max()) if noise.size else 0.0
    return max(MIN_SPEED_NOISE_FACTOR * top, MIN_SPEED_FLOOR)


def speed_mask(dq: np.ndarray, min_speed: float, widen: int = 0,
               also_drop: np.ndarray | None = None) -> np.ndarray:
    """Boolean (n_samples, n): True where ``|dq_j| >= min_speed`` (the equations kept).

    With ``min_speed`` > 0 the two samples on either side of a velocity reversal
    (``dq_j`` changes sign between them) count as slow too, however fast they are
    sampled: a fast reversal can pass ``+-min_speed`` between two samples, and its
    Coulomb step is what the mask is for.

    ``widen`` (samples): also drop that many samples on each side of every slow
    sample of the joint. With filtered data each row mixes the raw rows within the
    filter's impulse response, so the rows next to a rest or a reversal carry
    its friction error (stiction, the breakaway, the step's timing) too.
    ``also_drop`` (n_samples, n, bool): more samples to drop (and widen), e.g.
    ``torque_bursts``.
    """
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    threshold = check_min_speed(min_speed)
    keep = np.abs(dq) >= threshold
    if threshold > 0 and dq.shape[0] > 1:
        reversal = np.signbit(dq[1:]) != np.signbit(dq[:-1])
        keep[1:] &= ~reversal
        keep[:-1] &= ~reversal
    if also_drop is not None:
        keep &= ~np.asarray(also_drop, dtype=bool).reshape(keep.shape)
    width = int(widen)
    if width > 0 and not keep.all():
        slow = (~keep).astype(float)
        kernel = np.ones(2 * width + 1)
        spread = np.column_stack([np.convolve(slow[:, j], kernel, mode="same")
                                  for j in range(slow.shape[1])])
        keep = spread < 0.5
    return keep


def torque_bursts(residual: np.ndarray, factor: float = BURST_FACTOR) -> np.ndarray:
    """Boolean (n_samples, n): True where the torque's part above the filter cut-off,
    ``residual`` = raw minus low-passed torque (N m), exceeds ``factor`` times its robust
    standard deviation (1.4826 x the median absolute deviation, per joint).

    White measurement noise never gets there; a step the states cannot show does (a
    Coulomb step at a reversal, a velocity jump at the start of a run, an impact): the
    low-passed torque rings around it for a filter length, where no band-limited model
    can follow, so those rows are left out like the slow ones."""
    r = np.atleast_2d(np.asarray(residual, dtype=float))
    sigma = 1.4826 * np.median(np.abs(r - np.median(r, axis=0)), axis=0)
    # noise-free data: a residual at round-off is no burst
    sigma = np.maximum(sigma, ROUND_OFF * np.max(np.abs(r), axis=0, initial=0.0))
    return np.abs(r) > factor * np.where(sigma > 0, sigma, np.inf)


def masked_system(
    w: np.ndarray, tau: np.ndarray, keep: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the sample-major system ``(W, tau)`` where ``keep`` (n_samples, n) is True.

    The dropped equations are replaced by zero rows (W and tau both 0), so the
    system keeps n rows per sample, which the per-joint estimators rely on; a zero
    row does not change any least-squares solution.
    """
    flat = np.asarray(keep, dtype=bool).reshape(-1)
    if flat.shape[0] != w.shape[0]:
        raise ValueError(f"mask has {flat.shape[0]} entries for {w.shape[0]} equations")
    w = np.where(flat[:, None], w, 0.0)
    tau = np.where(flat, np.asarray(tau, dtype=float).reshape(-1), 0.0)
    return w, tau


#END
