"""The sample stage's result: the trajectory file as the robot's controller plays it, and its
provenance sidecar ``<out>.json``."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file

SIDECAR_SUFFIX = ".json"


def sidecar_path(out_path: str | os.PathLike) -> Path:
    """The provenance sidecar of a sampled file: ``traj.csv`` -> ``traj.csv.json``."""
    path = Path(out_path)
    return path.with_name(path.name + SIDECAR_SUFFIX)


@dataclass(frozen=True, kw_only=True)
class SampleResult(Record):
    """The file written (``out``: CSV, NPZ or a JointTrajectory-shaped JSON), its rows at
    ``rate`` Hz over ``duration`` s, and the rest pose (rad) the robot starts from. The
    sidecar ``<out>.json`` holds this record: the inputs (trajectory file and URDF with
    their SHA-256), the settings (rate Hz, periods, format, column map, acceleration limit
    rad/s^2), the robot, the software, the violations allowed by
    ``--allow-limit-violation`` and the SHA-256 of the file it belongs to (``data_sha256``);
    ``to_json`` is also what ``--json`` prints."""

    out: str
    rows: int
    rate: float
    duration: float
    format: str
    rest_pose: tuple[float, ...]
    robot: str | None = json_field(omit_none=True, default=None)
    joint_names: tuple[str, ...] | None = json_field(omit_none=True, default=None)
    trajectory: str | None = json_field(omit_none=True, default=None)
    trajectory_kind: str | None = json_field(omit_none=True, default=None)
    inputs: tuple[Json, ...] | None = json_field(omit_none=True, default=None)
    settings: Json = json_field(omit_none=True, default=None)
    limit_violations: tuple[Json, ...] | None = json_field(omit_none=True, default=None)
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    data_sha256: str | None = json_field(omit_none=True, default=None)
    sidecar: Path | None = not_in_file(compare=False)

    def summary(self) -> dict[str, Any]:
        """What ``hubo-arm sample --json`` shows."""
        return {**self.to_json(), "sidecar": None if self.sidecar is None else str(self.sidecar)}
