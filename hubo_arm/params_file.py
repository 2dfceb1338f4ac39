"""The identified parameters file (``params.json``, written by ``hubo-arm identify``).

One reader for every stage that uses it (validate, control, export): it checks that
the keys agree with each other, so a truncated or edited file is refused with one line
naming the file and the key instead of giving a silently wrong result.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, load_robot
from identification.io.json_file import read_json_object
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet

CONSISTENCY_RTOL = 1e-6  # relative, base values against the projection of the standard estimate
REQUIRED_KEYS = (
    "joint_names",
    "column_names",
    "base_indices",
    "base_parameters",
    "standard_estimate",
)


@dataclass(frozen=True)
class ParamsFile:
    """A checked ``params.json``: base parameters and a full parameter vector (SI)."""

    path: str
    robot: str | None  # what load_robot needs: a robot name or a URDF path
    joint_names: list[str]
    method: str
    column_names: list[str]  # m_1 .. Izz_n, then fv_*, fc_*, Ia_* when identified
    base_indices: np.ndarray  # into column_names
    base_names: list[str]
    base_values: np.ndarray
    base_std: np.ndarray | None
    standard_estimate: np.ndarray  # over column_names; its base projection is base_values
    raw: dict[str, Any] = field(repr=False)

    @property
    def columns(self) -> ColumnSet:
        """Which friction and armature columns the estimate has."""
        names = set(self.column_names)
        from identification.regressor.friction import model_from_terms

        try:
            model = model_from_terms("fv_1" in names, "fc_1" in names, "f0_1" in names)
            speed = self.raw.get("coulomb_speed") or 0.0
            if isinstance(speed, bool) or not isinstance(speed, (int, float)):
                raise TypeError(f"'coulomb_speed' is {speed!r}, not a number (rad/s)")
            speed = float(speed)
            return ColumnSet(armature="Ia_1" in names, friction_model=model, coulomb_speed=speed)
        except (TypeError, ValueError) as exc:
            raise HuboArmError(f"{self.path}: friction columns or 'coulomb_speed' are not "
                               f"valid ({exc})") from exc

    @property
    def n_standard(self) -> int:
        """Number of rigid-body (10 n) columns."""
        return 10 * len(self.joint_names)

    @property
    def lock_pose(self) -> dict[str, float] | None:
        """Where identify held the joints ``--joints`` locked, as the log held them (rad or
        m; ``import.locked_joints``), None when none was taken from a log."""
        record = (self.raw.get("import") or {}).get("locked_joints")
        if not isinstance(record, dict):
            return None
        pose = {str(joint): float(entry["position"]) for joint, entry in record.items()
                if isinstance(entry, dict) and str(entry.get("from", "")).startswith("the log")
                and isinstance(entry.get("position"), (int, float))}
        return pose or None

    def loaded_robot(self, robot: Robot | str | os.PathLike | None = None) -> Robot:
        """The robot the parameters belong to, not yet checked: the given one, or loaded
        (the given name or path, else the file's ``robot``) with the file's joints, those
        locked where identify locked them (``lock_pose``)."""
        if isinstance(robot, Robot):
            return robot
        name = self.robot if robot is None else os.fspath(robot)
        if not name:
            raise HuboArmError(f"{self.path}: no 'robot' key; give the robot (--robot)")
        try:
            return load_robot(str(name), joints=self.joint_names, lock_pose=self.lock_pose)
        except HuboArmError as exc:
            raise HuboArmError(f"{self.path}: its joints do not fit robot '{name}': {exc}") \
                from exc

    def load_robot(self, robot: Robot | str | None = None) -> Robot:
        """The robot the parameters belong to (the given one, checked, or the file's)."""
        robot = self.loaded_robot(robot)
        self.check_robot(robot)
        return robot

    def check_robot(self, robot: Robot) -> None:
        """Raise unless the file's joints and columns fit ``robot``."""
        if self.joint_names != robot.joint_names:
            raise HuboArmError(
                f"{self.path}: parameters are for joints {', '.join(self.joint_names)}; "
                f"robot {robot.name} has {', '.join(robot.joint_names)}"
            )
        if self.column_names != self.columns.names(robot.nv):
            raise HuboArmError(
                f"{self.path}: 'column_names' are not m_1 .. Izz_{robot.nv} followed by the "
                "friction/armature columns of this robot"
            )
        self.check_consistency(robot)

    def check_consistency(self, robot: Robot, rtol: float = CONSISTENCY_RTOL) -> None:
        """Raise unless ``base_values`` are the base projection of ``standard_estimate``.

        The base parameters are recomputed for ``robot`` (its position limits and the
        file's ``seed``, as ``identify`` does); an edited value is named with its entry.
        """
        seed = self.raw.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise HuboArmError(f"{self.path}: 'seed' must be a whole number >= 0, got {seed!r}")
        base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, self.columns,
                                       seed=seed)
        if not np.array_equal(base.base_indices, self.base_indices):
            raise HuboArmError(
                f"{self.path}: 'base_indices' are not the base parameters of robot "
                f"{robot.name} ({len(self.base_indices)} in the file, {base.n_base} for the robot)"
            )
        projection = base.projection
        projected = projection @ self.standard_estimate
        scale = np.abs(projection) @ np.abs(self.standard_estimate) + np.abs(self.base_values)
        bad = np.flatnonzero(np.abs(projected - self.base_values) > rtol * scale + 1e-12)
        if bad.size:
            k = int(bad[0])
            raise HuboArmError(
                f"{self.path}: 'base_parameters' entry {k + 1} ('{self.base_names[k]}') is "
                f"{self.base_values[k]:.9g}, but the base projection of 'standard_estimate' "
                f"gives {projected[k]:.9g}: the file was edited or mixes two estimates"
            )


def _numbers(values: Any, where: str, key: str, names: list[str] | None = None) -> np.ndarray:
    if not isinstance(values, list):
        raise HuboArmError(f"{where}: '{key}' must be a list of numbers")
    out = np.empty(len(values))
    for i, value in enumerate(values):
        label = names[i] if names is not None and i < len(names) else str(i)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise HuboArmError(f"{where}: '{key}' value of '{label}' is not a number ({value!r})")
        try:
            number = float(value)
        except OverflowError:  # a JSON integer beyond the float range
            number = math.inf
        if not math.isfinite(number):
            raise HuboArmError(f"{where}: '{key}' value of '{label}' is not finite")
        out[i] = number
    return out


def read_params(path: str | os.PathLike) -> ParamsFile:
    """Read and check ``params.json``."""
    where = str(path)
    raw = read_json_object(path, "parameters file")
    for key in REQUIRED_KEYS:
        if key not in raw:
            raise HuboArmError(f"{where}: missing key '{key}'")
    joints, columns = raw["joint_names"], raw["column_names"]
    for key, names in (("joint_names", joints), ("column_names", columns)):
        if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            raise HuboArmError(f"{where}: '{key}' must be a non-empty list of names")
    theta = _numbers(raw["standard_estimate"], where, "standard_estimate", columns)
    if len(theta) != len(columns):
        raise HuboArmError(
            f"{where}: 'standard_estimate' has {len(theta)} values for {len(columns)} columns"
        )
    indices = raw["base_indices"]
    if not (isinstance(indices, list)
            and all(isinstance(i, int) and not isinstance(i, bool) for i in indices)):
        raise HuboArmError(f"{where}: 'base_indices' must be a list of integers")
    if any(i < 0 or i >= len(columns) for i in indices) or len(set(indices)) < len(indices):
        raise HuboArmError(f"{where}: 'base_indices' must be distinct, in 0..{len(columns) - 1}")
    base = np.asarray(indices, dtype=int)
    entries = raw["base_parameters"]
    if not isinstance(entries, list) or len(entries) != len(base):
        raise HuboArmError(
            f"{where}: 'base_parameters' must have one entry per base index ({len(base)})"
        )
    names, values, stds = [], [], []
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict) or "name" not in entry or "value" not in entry:
            raise HuboArmError(f"{where}: 'base_parameters' entry {k + 1} needs 'name' and 'value'")
        if entry["name"] != columns[base[k]]:
            raise HuboArmError(
                f"{where}: 'base_parameters' entry {k + 1} is '{entry['name']}', "
                f"but base index {base[k]} is column '{columns[base[k]]}'"
            )
        names.append(entry["name"])
        values.append(entry["value"])
        stds.append(entry.get("std"))
    base_values = _numbers(values, where, "base_parameters", names)
    base_std = None
    if all(s is not None for s in stds):
        base_std = _numbers(stds, where, "base_parameters std", names)
    robot = raw.get("robot")
    return ParamsFile(
        path=where,
        robot=str(robot) if robot else None,
        joint_names=list(joints),
        method=str(raw.get("method", "")),
        column_names=list(columns),
        base_indices=base,
        base_names=names,
        base_values=base_values,
        base_std=base_std,
        standard_estimate=theta,
        raw=raw,
    )
