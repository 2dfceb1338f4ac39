"""The truth sidecar of simulated data (``data.csv.truth.json``, written by ``measure``).

Optional: it only adds the errors against the true parameters to ``identify``'s output.
So a sidecar that is malformed never stops the main job: ``true_vector`` warns, naming
the file and the key, and goes on without it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from hubo_arm.robot import Robot
from identification.regressor.observation import ColumnSet

FRICTION_KEYS = {"fv": "viscous friction", "fc": "Coulomb friction", "f0": "friction offset",
                 "Ia": "rotor inertia"}


def _vector(value: Any, size: int, where: str, key: str) -> np.ndarray:
    """``size`` finite numbers; ValueError naming ``where`` and ``key`` otherwise."""
    if not isinstance(value, list) or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
    ):
        raise ValueError(f"{where}: '{key}' must be a list of numbers")
    try:
        array = np.asarray(value, dtype=float)
    except OverflowError as exc:
        raise ValueError(f"{where}: '{key}' has a number beyond the float range") from exc
    if array.shape != (size,):
        raise ValueError(f"{where}: '{key}' has {array.size} values, expected {size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{where}: '{key}' has non-finite values")
    return array


def parse_true_vector(
    truth: Any, robot: Robot, columns: ColumnSet, where: str
) -> np.ndarray | None:
    """The true values over the observation-matrix columns; None when the sidecar is for
    other joints; ValueError naming ``where`` and the key when it is malformed."""
    if not isinstance(truth, dict):
        raise ValueError(f"{where}: expected a JSON object")
    if truth.get("joint_names") != robot.joint_names:
        return None
    n = robot.nv
    parts = [_vector(truth.get("standard_parameters"), 10 * n, where, "standard_parameters")]
    friction = truth.get("friction") or {}
    if not isinstance(friction, dict):
        raise ValueError(f"{where}: 'friction' must be an object with 'fv', 'fc', 'Ia' lists")
    wanted = [key for enabled, key in ((columns.viscous, "fv"), (columns.coulomb, "fc"),
                                       (columns.offset, "f0"), (columns.armature, "Ia"))
              if enabled]
    for key in wanted:
        values = friction.get(key, [0.0] * n)
        parts.append(_vector(values, n, where, f"friction.{key}"))
    return np.concatenate(parts)


def true_vector(
    data_path: str | os.PathLike,
    robot: Robot,
    columns: ColumnSet,
    warn: Callable[[str], None],
    load: Callable[[str | os.PathLike], dict[str, Any] | None],
    sidecar: str | os.PathLike | None = None,
) -> np.ndarray | None:
    """The true parameters of ``data_path`` from its sidecar (``load`` reads it), or None.

    A sidecar that cannot be read or is malformed is reported through ``warn`` (naming
    the file) and ignored: identification goes on without the comparison.
    """
    where = str(sidecar) if sidecar is not None else f"truth sidecar of {data_path}"
    try:
        truth = load(data_path)
        if truth is None:
            return None
        return parse_true_vector(truth, robot, columns, where)
    except (ValueError, OSError, json.JSONDecodeError) as exc:
        message = str(exc) if str(exc).startswith(where) else f"{where}: {exc}"
        warn(f"{message}; ignored (identification goes on without the true parameters)")
        return None
