"""Predicted against measured joint torque: error metrics per joint (paper section V.C).

With ``e = tau_predicted - tau_measured`` over the samples of joint j:

- ``rms_error``: sqrt(mean(e^2)), N m;
- ``max_error``: max |e|, N m;
- ``normalised_rms``: rms_error / sqrt(mean(tau_measured^2)), dimensionless (the
  error's RMS as a fraction of the measured torque's RMS);
- ``relative_error``: max_error / max |tau_measured|, dimensionless (peak error
  as a fraction of the peak torque).

The ``overall`` entry applies the same definitions to all joints pooled.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _ratio(a: float, b: float) -> float | None:
    return float(a / b) if b > 0 else None


def _metrics(error: np.ndarray, measured: np.ndarray) -> dict[str, Any]:
    rms = float(np.sqrt(np.mean(error**2)))
    peak = float(np.max(np.abs(error)))
    return {
        "rms_error": rms,
        "max_error": peak,
        "normalised_rms": _ratio(rms, float(np.sqrt(np.mean(measured**2)))),
        "relative_error": _ratio(peak, float(np.max(np.abs(measured)))),
    }


def torque_metrics(
    predicted: np.ndarray, measured: np.ndarray, joint_names: list[str]
) -> dict[str, Any]:
    """Per-joint metrics (``joints``: name -> dict) and ``overall``; torques (n_samples, n)."""
    predicted = np.asarray(predicted, dtype=float)
    measured = np.asarray(measured, dtype=float)
    if predicted.shape != measured.shape or predicted.ndim != 2:
        raise ValueError(
            f"predicted {predicted.shape} and measured {measured.shape} torques differ in shape"
        )
    if predicted.shape[1] != len(joint_names):
        raise ValueError(f"{len(joint_names)} joint names for {predicted.shape[1]} torque columns")
    if predicted.shape[0] == 0:
        raise ValueError("no samples to compare")
    error = predicted - measured
    joints = {name: _metrics(error[:, j], measured[:, j]) for j, name in enumerate(joint_names)}
    return {"joints": joints, "overall": _metrics(error.reshape(-1), measured.reshape(-1))}
