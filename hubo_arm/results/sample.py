"""The sample stage's result: the trajectory file as the robot's controller plays it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hubo_arm.results.record import Record


@dataclass(frozen=True, kw_only=True)
class SampleResult(Record):
    """The file written (``out``: CSV or a JointTrajectory-shaped JSON), its rows at
    ``rate`` Hz over ``duration`` s, and the rest pose (rad) the robot starts from. The
    file holds samples, not this record: ``to_json`` is what ``--json`` prints."""

    out: str
    rows: int
    rate: float
    duration: float
    format: str
    rest_pose: tuple[float, ...]

    def summary(self) -> dict[str, Any]:
        """What ``hubo-arm sample --json`` shows."""
        return self.to_json()
