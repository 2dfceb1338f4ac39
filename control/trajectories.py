"""Desired joint trajectories: any callable ``t -> (q, qd, qdd)`` (rad, rad/s, rad/s^2).

A trajectory takes a scalar time or an array of times (s) and returns three
arrays of shape (n,) or (len(t), n). :class:`Sinusoid` is the paper's eq. 62
form ``q_d0 + amplitude sin(omega t)`` per joint; :func:`fit_sinusoid_to_limits`
shrinks it into position and velocity limits (and, given a model, torque limits
checked with its inverse dynamics) and says what it changed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

Trajectory = Callable[[np.ndarray | float], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Sinusoid:
    """``q = offset + amplitude sin(omega t + phase)`` per joint (rad, rad/s)."""

    offset: np.ndarray
    amplitude: np.ndarray
    omega: float | np.ndarray
    phase: np.ndarray | float = 0.0

    def __call__(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at time(s) t (s)."""
        t_arr = np.asarray(t, dtype=float)
        arg = np.multiply.outer(t_arr, np.ones_like(self.offset)) * self.omega + self.phase
        sin, cos = np.sin(arg), np.cos(arg)
        w = np.asarray(self.omega, dtype=float)
        q = self.offset + self.amplitude * sin
        qd = self.amplitude * w * cos
        qdd = -self.amplitude * w * w * sin
        return q, qd, qdd


@dataclass(frozen=True)
class LimitFit:
    """What :func:`fit_sinusoid_to_limits` changed, per joint."""

    trajectory: Sinusoid
    requested_offset: np.ndarray
    requested_amplitude: np.ndarray
    clipped_joints: list[int] = field(default_factory=list)
    torque_peak: np.ndarray | None = None  # peak |tau| / tau_max per joint (model given)

    def report(self, joint_names: list[str]) -> list[dict]:
        """One dict per clipped joint: name, requested and used offset/amplitude (rad)."""
        return [
            {
                "joint": joint_names[j],
                "requested_offset": float(self.requested_offset[j]),
                "requested_amplitude": float(self.requested_amplitude[j]),
                "offset": float(self.trajectory.offset[j]),
                "amplitude": float(self.trajectory.amplitude[j]),
            }
            for j in self.clipped_joints
        ]


def fit_sinusoid_to_limits(
    offset: np.ndarray,
    amplitude: np.ndarray,
    omega: float,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray | None = None,
    margin: float = 0.05,
    model: pin.Model | None = None,
    tau_max: np.ndarray | None = None,
    torque_fraction: float = 0.8,
) -> LimitFit:
    """Move the offset inside and shrink the amplitude so the sinusoid keeps within limits.

    ``margin`` (rad) is kept from each position limit; with ``v_max`` (rad/s) the
    amplitude is also at most ``v_max / omega``. With ``model`` and ``tau_max`` (N m)
    the torque of the model's inverse dynamics along one period must stay within
    ``torque_fraction`` of the limits: amplitudes shrink, and where gravity alone is
    too large the offset moves towards a pose of low gravity torque. Joints changed
    are listed; ValueError if no fit is found.
    """
    offset = np.asarray(offset, dtype=float)
    amplitude = np.abs(np.asarray(amplitude, dtype=float))
    lo = np.asarray(q_lower, dtype=float) + margin
    hi = np.asarray(q_upper, dtype=float) - margin
    if np.any(lo >= hi):
        j = int(np.argmax(lo >= hi))
        raise ValueError(f"joint {j}: position range too small for a margin of {margin} rad")
    new_offset = np.clip(offset, lo, hi)
    new_amp = np.minimum(amplitude, np.minimum(new_offset - lo, hi - new_offset))
    if v_max is not None and omega > 0:
        new_amp = np.minimum(new_amp, np.asarray(v_max, dtype=float) / omega)
    peak = None
    if model is not None and tau_max is not None:
        new_offset, new_amp, peak = _fit_torque(model, np.asarray(tau_max, dtype=float),
                                                torque_fraction, new_offset, new_amp,
                                                float(omega), lo, hi)
    changed = np.flatnonzero(
        ~np.isclose(new_offset, offset, atol=1e-12) | ~np.isclose(new_amp, amplitude, atol=1e-12)
    )
    return LimitFit(
        trajectory=Sinusoid(new_offset, new_amp, float(omega)),
        requested_offset=offset,
        requested_amplitude=amplitude,
        clipped_joints=[int(j) for j in changed],
        torque_peak=peak,
    )


def torque_peak(
    model: pin.Model, tau_max: np.ndarray, offset: np.ndarray, amplitude: np.ndarray,
    omega: float, samples: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """Peak |tau| / tau_max per joint over one period of the sinusoid, and the same for
    gravity alone (inverse dynamics of ``model``, rotor inertia included)."""
    data = model.createData()
    period = 2.0 * np.pi / omega if omega > 0 else 1.0
    q, qd, qdd = Sinusoid(offset, amplitude, omega)(np.linspace(0.0, period, samples,
                                                                 endpoint=False))
    tau = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    grav = np.array([pin.computeGeneralizedGravity(model, data, a) for a in q])
    return np.abs(tau).max(axis=0) / tau_max, np.abs(grav).max(axis=0) / tau_max


def _low_gravity_pose(
    model: pin.Model, tau_max: np.ndarray, lo: np.ndarray, hi: np.ndarray, start: np.ndarray
) -> np.ndarray:
    """Among 256 seeded random poses in [lo, hi] and ``start``, the one whose largest
    |g(q)| / tau_max is smallest."""
    data = model.createData()
    rng = np.random.default_rng(0)
    candidates = np.vstack([start, rng.uniform(lo, hi, (256, len(lo)))])
    worst = [np.max(np.abs(pin.computeGeneralizedGravity(model, data, q)) / tau_max)
             for q in candidates]
    return candidates[int(np.argmin(worst))]


def _fit_torque(
    model: pin.Model, tau_max: np.ndarray, fraction: float, offset: np.ndarray,
    amplitude: np.ndarray, omega: float, lo: np.ndarray, hi: np.ndarray,
    max_iterations: int = 60,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset and amplitude whose model torque stays within ``fraction`` of tau_max."""
    if not (0 < fraction <= 1):
        raise ValueError(f"torque fraction must be in (0, 1], got {fraction}")
    target = None
    for _ in range(max_iterations):
        peak, grav = torque_peak(model, tau_max, offset, amplitude, omega)
        if peak.max() <= fraction:
            return offset, amplitude, peak
        if grav.max() > fraction:  # gravity alone too large: move towards a light pose
            if target is None:
                target = _low_gravity_pose(model, tau_max, lo, hi, offset)
            offset = offset + 0.25 * (target - offset)
            amplitude = np.minimum(amplitude, np.minimum(offset - lo, hi - offset))
        else:
            amplitude = 0.8 * amplitude
    j = int(np.argmax(peak))
    raise ValueError(f"joint {j}: no sinusoid inside the limits keeps its torque under "
                     f"{fraction:g} of {tau_max[j]:g} N m (peak {peak[j] * tau_max[j]:.3g} N m)")


def sample(trajectory: Trajectory, times: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """(q, qd, qdd), each (len(times), n), from a vectorised or a scalar-only trajectory."""
    times = np.asarray(times, dtype=float)
    try:
        out = trajectory(times)
        arrays = tuple(np.asarray(x, dtype=float) for x in out)
        if len(arrays) == 3 and all(a.shape == (len(times), n) for a in arrays):
            return arrays
    except (TypeError, ValueError):
        pass
    rows = []
    for t in times:
        values = trajectory(float(t))
        if len(values) != 3 or any(np.size(x) != n for x in values):
            raise ValueError(f"trajectory must return (q, qd, qdd) with {n} values each")
        rows.append(tuple(np.asarray(x, dtype=float).reshape(n) for x in values))
    return tuple(np.array([r[k] for r in rows]).reshape(len(times), n) for k in range(3))
