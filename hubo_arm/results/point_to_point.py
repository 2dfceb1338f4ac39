"""The point-to-point stage's result: the validation motion's file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file


@dataclass(frozen=True, kw_only=True)
class PointToPointResult(Record):
    """The point-to-point trajectory file: rest poses (rad), move durations and rests (s),
    the settings, the limits and the dense-grid verification; ``path`` the file."""

    kind: str
    poses: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...]
    rest: float
    period: float
    rest_intervals: tuple[tuple[float, ...], ...]
    joint_names: tuple[str, ...]
    robot: str
    settings: Json
    limits: Json
    verification: Json
    units: Json
    # the clearances kept (as excite records them: min_distance, obstacles); None: none
    collision: Json = json_field(omit_none=True, default=None)
    # violations allowed by --allow-limit-violation (None: none)
    limit_violations: Json = json_field(omit_none=True, default=None)
    # why this motion (the pipeline's validation motion when random draws failed; None: the
    # point-to-point stage's own)
    generator: str | None = json_field(omit_none=True, default=None)
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    # the files it was planned from: the URDF and the obstacles file, with their SHA-256
    # (None in files written before)
    inputs: tuple[Json, ...] | None = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()

    @property
    def points(self) -> int:
        """The number of random poses (the first and last pose are the start)."""
        return int(self.settings["points"])

    @property
    def feasible(self) -> bool:
        """Every limit held on the dense verification grid."""
        return bool(self.verification["feasible"])

    def summary(self) -> dict[str, Any]:
        """What ``hubo-arm point-to-point --json`` shows."""
        return {"trajectory": None if self.path is None else str(self.path),
                "points": self.points, "period": self.period,
                "feasible": self.feasible,
                "worst": self.verification["worst"],
                **({"generator": self.generator} if self.generator else {})}


def motion_fields(limits: Any, margins: Json, collision: Any,
                  obstacles_file: str | None) -> dict[str, Any]:
    """The fields every point-to-point file has beside its motion and settings: the limits
    (``ExcitationLimits``, with their units), the dense-grid verification ``margins``, the
    motion's units and the clearances kept (``collision``, a ``CollisionChecker``; None when
    none were)."""
    return {
        "limits": {**limits.to_dict(), "units": {"q": "rad", "v_max": "rad/s",
                                                 "a_max": "rad/s^2", "tau_max": "N m"}},
        "verification": margins,
        "units": {"poses": "rad", "durations": "s", "rest": "s", "period": "s"},
        "collision": None if collision is None else {
            "min_distance": collision.min_distance, "units": "m",
            "obstacles": [o.to_dict() for o in collision.obstacles],
            "obstacles_file": obstacles_file, "excluded": collision.excluded},
    }
