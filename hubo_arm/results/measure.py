"""The measure stage's result: the simulated robot and data, as its truth sidecar holds them."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from hubo_arm.results.record import Json, Record, json_field, not_in_file

TRUTH_SUFFIX = ".truth.json"


@dataclass(frozen=True, kw_only=True)
class MeasureResult(Record):
    """``<data file>.truth.json``: the true robot (standard parameters, hand kg, friction and
    rotor inertia per joint), the sensor noise (N m, rad), the real-log options, what was
    written (``n_samples``, ``duration`` s, ``with_derivatives``, ``torque_peak`` N m per
    joint) and the SHA-256 of the data file it belongs to; ``data`` and ``truth`` the files."""

    robot: str
    joint_names: tuple[str, ...]
    standard_names: tuple[str, ...]
    standard_parameters: tuple[float, ...]
    hand_mass: float
    friction: Json  # fv, fc, Ia, f0: one value per joint each
    friction_enabled: bool
    jitter: float
    idle: float
    stamp_noise: float
    velocity_noise: float | None
    drive_gains: tuple[float, ...] | None
    armature_enabled: bool
    torque_noise: float
    position_noise: float
    rate: float
    periods: int
    seed: int
    trajectory: str
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    n_samples: int
    duration: float
    with_derivatives: bool
    torque_peak: tuple[float, ...]
    data_sha256: str
    # the trajectory's limit violations allowed by --allow-limit-violation (None: none)
    limit_violations: tuple[Json, ...] | None = json_field(omit_none=True, default=None)
    data: Path | None = not_in_file()
    truth: Path | None = not_in_file()

    @classmethod
    def read(cls, path: str | os.PathLike, **extra: Any) -> Self:
        """The result of the truth sidecar ``path`` (``data.csv.truth.json``)."""
        path = Path(path)
        extra.setdefault("truth", path)
        if path.name.endswith(TRUTH_SUFFIX):
            extra.setdefault("data", path.with_name(path.name[:-len(TRUTH_SUFFIX)]))
        return super().read(path, **extra)

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm measure --json`` show."""
        simulated = self.friction_enabled or self.armature_enabled
        return {
            "data": None if self.data is None else str(self.data),
            "truth": None if self.truth is None else str(self.truth),
            "robot": self.robot, "joint_names": list(self.joint_names),
            "n_samples": self.n_samples, "duration": self.duration, "rate": self.rate,
            "periods": self.periods, "with_derivatives": self.with_derivatives,
            "torque_noise": self.torque_noise, "position_noise": self.position_noise,
            "hand_mass": self.hand_mass, "friction": self.friction if simulated else None,
            "torque_peak": list(self.torque_peak),
        }
