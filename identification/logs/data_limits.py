"""Data against the robot's limits: catch wrong units (degrees, N mm) before they are fitted.

A measured position, velocity or torque far beyond what the robot's URDF allows is
almost always a unit or a column mistake (positions in degrees, torques x 1000) that
identification would otherwise fit without complaint. ``limit_warnings`` names the
column and the first line where the data leave the limits by more than a margin.
"""

from __future__ import annotations

import numpy as np

from identification.logs.data import ExperimentData

DEFAULT_MARGIN = 0.1  # relative: 10 % of the limit (of the position range for positions)
VELOCITY_WINDOW = 0.05  # s, the half width of the difference that estimates speeds from q


def _first_beyond(values: np.ndarray, low: float, high: float) -> int | None:
    bad = np.flatnonzero((values < low) | (values > high))
    return int(bad[0]) if bad.size else None


def estimated_speeds(t: np.ndarray, q: np.ndarray, window: float = VELOCITY_WINDOW) -> np.ndarray:
    """Speeds (per s) from positions ``q`` (n,) or (n, k) by central differences over about
    ``2 window`` s.

    The wide window keeps sensor noise small next to a real limit violation.
    """
    n = len(t)
    if n < 2:
        return np.zeros_like(q)
    step = float(np.median(np.diff(t)))
    half = max(1, int(round(window / step))) if step > 0 else 1
    half = min(half, max(1, (n - 1) // 2))
    ahead = np.minimum(np.arange(n) + half, n - 1)
    behind = np.maximum(np.arange(n) - half, 0)
    span = t[ahead] - t[behind]
    return (q[ahead] - q[behind]) / (span if q.ndim == 1 else span[:, None])


def limit_warnings(
    data: ExperimentData,
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    v_max: np.ndarray,
    tau_max: np.ndarray,
    margin: float = DEFAULT_MARGIN,
    units: list[dict[str, str]] | None = None,
) -> list[str]:
    """One warning per column whose values leave the limits by more than ``margin``.

    Positions against ``[q_lower, q_upper]`` widened by ``margin`` of the range on each
    side; speeds (the ``dq_`` columns, else estimated from ``q``) and torques against
    ``(1 + margin)`` times ``v_max`` and ``tau_max``. Each warning names the file, the
    column, the first line and the limit, and suggests a unit mistake.
    """
    if not margin >= 0:
        raise ValueError(f"limit margin must be >= 0, got {margin}")
    n = data.n_joints
    units = units or [{"position": "rad", "velocity": "rad/s", "effort": "N m"}] * n
    lower = np.asarray(q_lower, dtype=float).reshape(n)
    upper = np.asarray(q_upper, dtype=float).reshape(n)
    speed = np.abs(np.asarray(v_max, dtype=float).reshape(n))
    effort = np.abs(np.asarray(tau_max, dtype=float).reshape(n))
    span = upper - lower
    measured_speed = data.dq is not None
    out = []
    for j, name in enumerate(data.joint_names):
        unit = units[j]
        # one joint at a time: temporaries of one column, not of the whole log
        speed_j = data.dq[:, j] if measured_speed else estimated_speeds(data.t, data.q[:, j])
        checks = [
            (f"q_{name}", data.q[:, j], lower[j] - margin * span[j], upper[j] + margin * span[j],
             f"position limits [{lower[j]:.6g}, {upper[j]:.6g}] {unit['position']}"),
            (f"dq_{name}" if measured_speed else f"speed of q_{name}", speed_j,
             -(1 + margin) * speed[j], (1 + margin) * speed[j],
             f"velocity limit {speed[j]:.6g} {unit['velocity']}"),
            (f"tau_{name}", data.tau[:, j], -(1 + margin) * effort[j], (1 + margin) * effort[j],
             f"effort limit {effort[j]:.6g} {unit['effort']}"),
        ]
        for column, values, low, high, limit in checks:
            if not (np.isfinite(low) and np.isfinite(high)):
                continue
            k = _first_beyond(values, low, high)
            if k is None:
                continue
            peak = float(np.max(np.abs(values)))
            out.append(
                f"{data.source}: column {column} is {values[k]:.6g} at {data.where(k)}, beyond "
                f"the URDF's {limit} by more than {100 * margin:g} % (peak {peak:.6g}); "
                "are the units right (rad, rad/s, N m)?"
            )
    return out
