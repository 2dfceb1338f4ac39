"""A trajectory sampled as the robot's controller plays it: CSV rows or a JointTrajectory.

``sample_trajectory`` evaluates any trajectory (``period``, ``evaluate``) at
``t_k = k / rate`` for ``K`` periods, ``0 <= t_k <= K period``; row 0 is t = 0, the
rest pose the robot must hold before it starts. With a model it adds the nominal
torques (``pinocchio.rnea``, N m), a feed-forward or a check of the torque limits.

``write_samples_csv`` writes ``t, q_<j>, dq_<j>, ddq_<j>, tau_<j>``;
``joint_trajectory`` builds a dict shaped like ROS ``trajectory_msgs/JointTrajectory``
(``joint_names``, ``points`` with ``positions``, ``velocities``, ``accelerations``,
``effort`` and ``time_from_start`` ``{sec, nanosec}``), which is JSON and so YAML.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from identification.io.atomic import atomic_write_json
from identification.logs.measurement import write_columns

FORMATS = ("csv", "joint-trajectory")


@dataclass
class TrajectorySamples:
    """Samples at the controller's rate: t (s), q (rad), dq (rad/s), ddq (rad/s^2),
    tau (N m, nominal model; None without a model)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray | None
    joint_names: list[str]
    rate: float

    def columns(self) -> dict[str, np.ndarray]:
        """``t``, ``q_*``, ``dq_*``, ``ddq_*``, ``tau_*`` as named columns."""
        out: dict[str, np.ndarray] = {"t": self.t}
        for prefix, values in (("q", self.q), ("dq", self.dq), ("ddq", self.ddq),
                               ("tau", self.tau)):
            if values is not None:
                out.update({f"{prefix}_{n}": values[:, j] for j, n in enumerate(self.joint_names)})
        return out


def sample_trajectory(
    trajectory,
    rate: float,
    joint_names: list[str],
    periods: int = 1,
    model: pin.Model | None = None,
) -> TrajectorySamples:
    """``periods`` periods of ``trajectory`` at ``rate`` Hz from t = 0 (see the module)."""
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"controller rate must be positive (Hz), got {rate}")
    if int(periods) != periods or periods < 1:
        raise ValueError(f"number of periods must be a whole number >= 1, got {periods}")
    if len(joint_names) != trajectory.n_joints:
        raise ValueError(f"{len(joint_names)} joint names for a trajectory of "
                         f"{trajectory.n_joints} joints")
    duration = periods * trajectory.period
    n = int(math.floor(duration * rate + 1e-9)) + 1
    t = np.arange(n) / float(rate)
    q, dq, ddq = trajectory.evaluate(t)
    tau = None
    if model is not None:
        if model.nv != trajectory.n_joints:
            raise ValueError(f"trajectory has {trajectory.n_joints} joints, the model {model.nv}")
        data = model.createData()
        tau = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(n)])
    return TrajectorySamples(t, q, dq, ddq, tau, list(joint_names), float(rate))


def write_samples_csv(path: str | os.PathLike, samples: TrajectorySamples) -> Path:
    """Write the samples as CSV (or NPZ, by suffix), atomically."""
    return write_columns(path, samples.columns())


def time_from_start(t: float) -> dict[str, int]:
    """``{sec, nanosec}`` of ``t`` seconds (rounded to the nanosecond)."""
    total = int(round(t * 1e9))
    return {"sec": total // 1_000_000_000, "nanosec": total % 1_000_000_000}


def joint_trajectory(samples: TrajectorySamples) -> dict[str, Any]:
    """A ``trajectory_msgs/JointTrajectory``-shaped dict of the samples."""
    points = []
    for k in range(samples.t.shape[0]):
        point = {"positions": samples.q[k].tolist(), "velocities": samples.dq[k].tolist(),
                 "accelerations": samples.ddq[k].tolist(),
                 "effort": [] if samples.tau is None else samples.tau[k].tolist(),
                 "time_from_start": time_from_start(float(samples.t[k]))}
        points.append(point)
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(samples.joint_names), "points": points}


def write_joint_trajectory(path: str | os.PathLike, samples: TrajectorySamples) -> Path:
    """Write ``joint_trajectory(samples)`` as JSON, atomically."""
    return atomic_write_json(path, joint_trajectory(samples))
