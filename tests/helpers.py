"""Test helpers shared by several test files and the benchmarks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.robot import Robot
from identification.regressor.base_parameters import compute_base_parameters


def truth_params(robot: Robot, seed: int = 0) -> dict[str, Any]:
    """A ``params.json``-like dict of an exact identification: the true parameters
    projected on a base (base values at ``base_indices``, zeros elsewhere).

    Stands in for ``hubo-arm identify`` in tests and benchmarks.
    """
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, seed=seed)
    values = base.project(robot.parameters())
    names = base.column_names
    estimate = base.standard_from_base(values)
    return {
        "robot": robot.name,
        "joint_names": robot.joint_names,
        "method": "truth-projection",
        "friction": False,
        "armature": False,
        "column_names": names,
        "base_indices": base.base_indices.tolist(),
        "base_parameters": [
            {"name": names[i], "expression": names[i], "value": float(v), "std": 0.0,
             "relative_std_percent": 0.0, "true_value": float(v)}
            for i, v in zip(base.base_indices, values, strict=True)
        ],
        "standard_estimate": estimate.tolist(),
        "classification": {},
        "condition_number": None,
        "residual_rms": [0.0] * robot.nv,
        "n_samples": 0,
    }


KUKA_ARRAYS = (("q", "positions"), ("dq", "velocities"), ("ddq", "accelerations"),
               ("tau", "torques"))


def kuka_flat_columns(path: Path, joints: list[str]) -> dict[str, np.ndarray]:
    """A KUKA LWR4+ NPZ of N x 7 arrays (joint k in column k) as the toolkit's 1-D columns
    of ``joints`` (``t`` as stamped), written by hand: the oracle of the column maps."""
    every = [f"lwr_{k}_joint" for k in range(7)]
    with np.load(path) as archive:
        flat = {"t": archive["times"]}
        for prefix, key in KUKA_ARRAYS:
            flat.update({f"{prefix}_{j}": archive[key][:, every.index(j)] for j in joints})
    return flat
