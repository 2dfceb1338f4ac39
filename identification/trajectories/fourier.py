"""Finite Fourier series joint trajectories (paper eq. 18) that start and end at rest.

Per joint j, with fundamental pulsation ``omega_f`` (rad/s) and N harmonics::

    q_j(t)   = q0_j + sum_k  a_kj / (k w) sin(k w t) - b_kj / (k w) cos(k w t)
    qd_j(t)  =        sum_k  a_kj cos(k w t) + b_kj sin(k w t)
    qdd_j(t) =        sum_k -a_kj k w sin(k w t) + b_kj k w cos(k w t)

``a`` and ``b`` are (N, n) in rad/s, ``q0`` in rad. At t = 0 (and at the period,
by periodicity) ``qd = sum_k a_k`` and ``qdd = w sum_k k b_k``; the linear map
``rest_basis`` spans exactly the coefficients for which both vanish, so a
trajectory built from it starts and ends at rest by construction.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from identification.errors import DataError, LimitError
from identification.io.json_file import numbers, read_json_object

PERIOD_RTOL = 1e-9  # a 'period' key must equal 2 pi / omega_f to this relative tolerance
LIMIT_CHECK_RATE = 1000.0  # Hz, the dense grid on which a trajectory is checked when read
MAX_CHECK_SAMPLES = 2_000_000  # grid points at most (a 2000 s period at 1 kHz)
LIMIT_TOLERANCE = 1e-6  # relative to the limit (or the position range): rounding, not motion


def _finite_array(value: Any, name: str, where: str) -> np.ndarray:
    array = numbers(value, name, where)  # no booleans or text where numbers belong
    if not np.all(np.isfinite(array)):
        raise DataError(f"{where}: '{name}' has non-finite values", file=where)
    return array


@dataclass(frozen=True, eq=False)
class FourierTrajectory:
    """Eq. 18: offsets ``q0`` (n,) rad; ``a``, ``b`` (N, n) rad/s; ``omega_f`` rad/s."""

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega_f: float

    def __post_init__(self) -> None:
        where = "Fourier trajectory"
        q0 = np.atleast_1d(_finite_array(self.q0, "q0", where))
        a = np.atleast_2d(_finite_array(self.a, "a", where))
        b = np.atleast_2d(_finite_array(self.b, "b", where))
        if q0.ndim != 1:
            raise DataError(f"{where}: 'q0' must be one value per joint, got shape {q0.shape}",
                            file=where)
        n = q0.shape[0]
        for name, coef in (("a", a), ("b", b)):
            if coef.ndim != 2 or coef.shape[1] != n or coef.shape[0] < 1:
                raise DataError(
                    f"{where}: '{name}' must have shape (harmonics >= 1, {n} joints), "
                    f"got {coef.shape}", file=where
                )
        if a.shape != b.shape:
            raise DataError(f"{where}: 'a' {a.shape} and 'b' {b.shape} differ in shape", file=where)
        omega = float(self.omega_f)
        if not (math.isfinite(omega) and omega > 0 and math.isfinite(omega * a.shape[0])):
            raise DataError(f"{where}: omega_f must be positive and finite, got {self.omega_f}",
                            file=where)
        object.__setattr__(self, "q0", q0)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "omega_f", omega)

    @property
    def harmonics(self) -> int:
        """Number of harmonics N."""
        return self.a.shape[0]

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self.q0.shape[0]

    @property
    def period(self) -> float:
        """Period 2 pi / omega_f (s)."""
        return 2.0 * math.pi / self.omega_f

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (rad), velocities (rad/s), accelerations (rad/s^2), each (len(t), n)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.arange(1, self.harmonics + 1, dtype=float)
        kw = k * self.omega_f
        phase = np.outer(t, kw)  # (T, N)
        s, c = np.sin(phase), np.cos(phase)
        q = self.q0 + (s / kw) @ self.a - (c / kw) @ self.b
        qd = c @ self.a + s @ self.b
        qdd = -(s * kw) @ self.a + (c * kw) @ self.b
        return q, qd, qdd

    def zero_mean_positions(self, t: np.ndarray) -> np.ndarray:
        """``q - q0`` at times ``t`` (rad), shape (len(t), n)."""
        q, _, _ = self.evaluate(t)
        return q - self.q0

    def to_dict(self) -> dict[str, Any]:
        """The eq. 18 fields as JSON-able values: ``harmonics``, ``omega_f``, ``period``,
        ``q0``, ``a``, ``b``."""
        return {
            "harmonics": self.harmonics,
            "omega_f": self.omega_f,
            "period": self.period,
            "q0": self.q0.tolist(),
            "a": self.a.tolist(),
            "b": self.b.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "trajectory") -> FourierTrajectory:
        """Build from ``to_dict`` output; ``where`` (e.g. a file name) prefixes error messages."""
        if not isinstance(data, dict):
            raise DataError(f"{where}: expected a JSON object", file=where)
        for key in ("omega_f", "q0", "a", "b"):
            if key not in data:
                raise DataError(f"{where}: missing key '{key}'", file=where)
        q0 = _finite_array(data["q0"], "q0", where)
        a = _finite_array(data["a"], "a", where)
        b = _finite_array(data["b"], "b", where)
        omega = _finite_array(data["omega_f"], "omega_f", where)
        if omega.ndim != 0 or float(omega) <= 0:
            raise DataError(f"{where}: 'omega_f' must be one positive number (rad/s)", file=where)
        if q0.ndim != 1 or q0.size == 0:
            raise DataError(f"{where}: 'q0' must be a list of one value per joint", file=where)
        for key, coef in (("a", a), ("b", b)):
            if coef.ndim != 2 or coef.shape[0] < 1 or coef.shape[1] < 1:
                raise DataError(
                    f"{where}: '{key}' must be a list of harmonics, each a list of one value "
                    f"per joint, got shape {coef.shape}", file=where
                )
        if a.shape != b.shape:
            raise DataError(f"{where}: 'a' {a.shape} and 'b' {b.shape} differ in shape", file=where)
        if q0.size != a.shape[1]:
            raise DataError(
                f"{where}: 'q0' has {q0.size} values but 'a' and 'b' have {a.shape[1]} joints "
                "per harmonic", file=where
            )
        if "harmonics" in data and (isinstance(data["harmonics"], bool)
                                    or data["harmonics"] != a.shape[0]):
            raise DataError(
                f"{where}: 'harmonics' is {data['harmonics']} but 'a' has {a.shape[0]} rows",
                file=where
            )
        if "period" in data:
            period = _finite_array(data["period"], "period", where)
            expected = 2.0 * math.pi / float(omega)
            if period.ndim != 0 or abs(float(period) - expected) > PERIOD_RTOL * expected:
                raise DataError(
                    f"{where}: 'period' is {data['period']!r} s but 'omega_f' = "
                    f"{float(omega):.9g} rad/s gives 2 pi / omega_f = {expected:.9g} s", file=where
                )
        return cls(q0, a, b, float(omega))


def load_trajectory(path: str | os.PathLike) -> tuple[FourierTrajectory, dict[str, Any]]:
    """Read a ``traj.json``: the trajectory and the whole file as a dict."""
    where = str(path)
    data = read_json_object(path, "trajectory file")
    trajectory = FourierTrajectory.from_dict(data, where)
    names = data.get("joint_names")
    if names is not None and (not isinstance(names, list) or len(names) != trajectory.n_joints
                              or not all(isinstance(name, str) for name in names)):
        raise DataError(
            f"{where}: 'joint_names' must list {trajectory.n_joints} names (one per joint of 'q0')",
            file=where
        )
    return trajectory, data


def rest_basis(harmonics: int) -> np.ndarray:
    """Orthonormal basis (2N, 2N - 2) of per-joint coefficients ``[a_1..a_N, b_1..b_N]``
    with ``sum_k a_k = 0`` and ``sum_k k b_k = 0`` (qd = qdd = 0 at t = 0 and t = T)."""
    if harmonics < 2:
        raise ValueError(
            f"harmonics must be >= 2 for a trajectory at rest at both ends, got {harmonics}"
        )
    k = np.arange(1, harmonics + 1, dtype=float)
    constraints = np.zeros((2, 2 * harmonics))
    constraints[0, :harmonics] = 1.0
    constraints[1, harmonics:] = k
    _, _, vt = np.linalg.svd(constraints)
    return vt[2:].T.copy()


def coefficients_from_free(
    free: np.ndarray, basis: np.ndarray, n_joints: int
) -> tuple[np.ndarray, np.ndarray]:
    """Free coordinates (n (2N-2),), joint-major, to ``a``, ``b`` (N, n), at rest at both ends."""
    two_n = basis.shape[0]
    harmonics = two_n // 2
    z = np.asarray(free, dtype=float).reshape(n_joints, basis.shape[1])
    coef = z @ basis.T  # (n, 2N)
    return coef[:, :harmonics].T.copy(), coef[:, harmonics:].T.copy()


def free_from_coefficients(a: np.ndarray, b: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """The free coordinates of ``a``, ``b`` (their projection on the rest subspace)."""
    coef = np.hstack([np.asarray(a, float).T, np.asarray(b, float).T])  # (n, 2N)
    return (coef @ basis).reshape(-1)


def centred_offsets(
    trajectory: FourierTrajectory, q_lower: np.ndarray, q_upper: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Offsets q0 (rad) putting the middle of the motion's range (on times ``t``) at the
    middle of the limits."""
    p = trajectory.zero_mean_positions(t)
    middle_of_motion = 0.5 * (p.max(axis=0) + p.min(axis=0))
    return 0.5 * (np.asarray(q_lower) + np.asarray(q_upper)) - middle_of_motion


@dataclass(frozen=True)
class LimitViolation:
    """Where a motion leaves a limit: the joint (or the pair of bodies), the quantity
    (``position``, ``speed``, ``acceleration``, ``effort``, ``clearance``), the value and the
    limit in the joint's units, the time (s) and the sentence that says so."""

    joint: str
    quantity: str
    value: float
    limit: float
    time: float
    text: str

    def __str__(self) -> str:
        return self.text


def find_limit_violations(
    trajectory: Any,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    joint_names: list[str],
    tau_max: np.ndarray | None = None,
    torques: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
    rate: float = LIMIT_CHECK_RATE,
    units: list[dict[str, str]] | None = None,
    a_max: np.ndarray | None = None,
) -> list[LimitViolation]:
    """Where one period of ``trajectory`` (any with ``period``, ``n_joints``, ``evaluate``),
    on a grid at ``rate`` Hz, leaves the limits.

    Positions against ``q_lower`` / ``q_upper``, speeds against ``v_max``, accelerations
    against ``a_max`` (when given) and, when ``torques(q, qd, qdd)`` (N m, one row per
    sample, e.g. inverse dynamics) and ``tau_max`` are given, efforts against ``tau_max``.
    One entry per joint and limit, at its worst sample; empty when the motion fits. Any
    stored ``margins`` or ``feasible`` field of a file is ignored: this is recomputed.
    """
    n = trajectory.n_joints
    names = list(joint_names)
    if len(names) != n:
        raise ValueError(f"trajectory has {n} joints, {len(names)} joint names given")
    units = units or [{"position": "rad", "velocity": "rad/s", "effort": "N m"}] * n
    lower = np.asarray(q_lower, dtype=float).reshape(n)
    upper = np.asarray(q_upper, dtype=float).reshape(n)
    speed = np.asarray(v_max, dtype=float).reshape(n)
    count = trajectory.period * rate
    if not count <= MAX_CHECK_SAMPLES:
        raise LimitError(
            f"trajectory period {trajectory.period:.6g} s is too long to check at {rate:g} Hz "
            f"(more than {MAX_CHECK_SAMPLES:.0e} samples); is omega_f in rad/s?",
            value=float(trajectory.period), limit=MAX_CHECK_SAMPLES / rate)
    t = np.linspace(0.0, trajectory.period, int(math.ceil(count)) + 1)
    with np.errstate(all="ignore"):
        q, qd, qdd = trajectory.evaluate(t)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))):
        return [LimitViolation(names[0], "position", math.inf, math.inf, 0.0,
                               "the motion is not finite (coefficients beyond the float range)")]
    span = np.maximum(upper - lower, 1e-12)
    out = []

    def found(j: int, quantity: str, value: float, limit: float, k: int, text: str) -> None:
        out.append(LimitViolation(names[j], quantity, float(value), float(limit),
                                  float(t[k]), text))

    for j, name in enumerate(names):
        unit = units[j]
        low_k, high_k = int(np.argmin(q[:, j])), int(np.argmax(q[:, j]))
        if q[low_k, j] < lower[j] - LIMIT_TOLERANCE * span[j]:
            found(j, "position", q[low_k, j], lower[j], low_k,
                  f"joint {name}: position {q[low_k, j]:.6g} {unit['position']} at "
                  f"t = {t[low_k]:.4g} s is below its lower limit {lower[j]:.6g}")
        if q[high_k, j] > upper[j] + LIMIT_TOLERANCE * span[j]:
            found(j, "position", q[high_k, j], upper[j], high_k,
                  f"joint {name}: position {q[high_k, j]:.6g} {unit['position']} at "
                  f"t = {t[high_k]:.4g} s is above its upper limit {upper[j]:.6g}")
        k = int(np.argmax(np.abs(qd[:, j])))
        if abs(qd[k, j]) > speed[j] * (1 + LIMIT_TOLERANCE):
            found(j, "speed", abs(qd[k, j]), speed[j], k,
                  f"joint {name}: speed {abs(qd[k, j]):.6g} {unit['velocity']} at "
                  f"t = {t[k]:.4g} s is above its velocity limit {speed[j]:.6g}")
    if a_max is not None:
        accel = np.asarray(a_max, dtype=float).reshape(n)
        for j, name in enumerate(names):
            k = int(np.argmax(np.abs(qdd[:, j])))
            if abs(qdd[k, j]) > accel[j] * (1 + LIMIT_TOLERANCE):
                unit = units[j]["velocity"] + "^2" if "/" not in units[j]["velocity"] else \
                    units[j]["velocity"] + "^2"
                found(j, "acceleration", abs(qdd[k, j]), accel[j], k,
                      f"joint {name}: acceleration {abs(qdd[k, j]):.6g} {unit} at "
                      f"t = {t[k]:.4g} s is above its acceleration limit {accel[j]:.6g}")
    if torques is not None and tau_max is not None:
        effort = np.asarray(tau_max, dtype=float).reshape(n)
        tau = np.asarray(torques(q, qd, qdd), dtype=float)
        for j, name in enumerate(names):
            k = int(np.argmax(np.abs(tau[:, j])))
            if not abs(tau[k, j]) <= effort[j] * (1 + LIMIT_TOLERANCE):
                found(j, "effort", abs(tau[k, j]), effort[j], k,
                      f"joint {name}: effort {abs(tau[k, j]):.6g} {units[j]['effort']} at "
                      f"t = {t[k]:.4g} s is above its effort limit {effort[j]:.6g}")
    return out


def limit_violations(
    trajectory: Any,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    joint_names: list[str],
    tau_max: np.ndarray | None = None,
    torques: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
    rate: float = LIMIT_CHECK_RATE,
    units: list[dict[str, str]] | None = None,
    a_max: np.ndarray | None = None,
) -> list[str]:
    """``find_limit_violations`` as sentences, one per joint and limit."""
    return [v.text for v in find_limit_violations(trajectory, q_lower, q_upper, v_max,
                                                  joint_names, tau_max, torques, rate, units,
                                                  a_max)]


def raise_or_warn(found: list[LimitViolation], where: str, allow: bool = False,
                  warn: Callable[[str], None] | None = None) -> list[LimitViolation]:
    """The check of a list of violations: LimitError naming ``where`` and the first one
    (its joint, value, limit and time as fields), or, with ``allow``, each one passed to
    ``warn``; returns them."""
    if found and not allow:
        first = found[0]
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise LimitError(f"{where}: the trajectory leaves the robot's limits: {first.text}{more}; "
                         "fix the file or accept it with --allow-limit-violation", file=where,
                         joint=first.joint, value=first.value, limit=first.limit,
                         time=first.time)
    for violation in found:
        (warn or (lambda _m: None))(f"{where}: {violation.text} (allowed by "
                                    "--allow-limit-violation)")
    return found


def check_trajectory_limits(
    trajectory: Any,
    where: str,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    joint_names: list[str],
    tau_max: np.ndarray | None = None,
    torques: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
    allow: bool = False,
    warn: Callable[[str], None] | None = None,
    units: list[dict[str, str]] | None = None,
    a_max: np.ndarray | None = None,
) -> list[str]:
    """``find_limit_violations`` as a check (``raise_or_warn``); returns the sentences."""
    found = find_limit_violations(trajectory, q_lower, q_upper, v_max, joint_names, tau_max,
                                  torques, units=units, a_max=a_max)
    return [v.text for v in raise_or_warn(found, where, allow, warn)]
