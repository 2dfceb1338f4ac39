"""The validate stage's result (``report.json``): torque errors of identified parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file


@dataclass(frozen=True, kw_only=True)
class TorqueMetrics(Record):
    """Torque error of one joint (or all): RMS and max (N m), RMS over the measured torque's
    RMS and max over its largest magnitude (None when the measured torque is zero), and the
    samples counted (the "moving" metrics only)."""

    rms_error: float
    max_error: float
    normalised_rms: float | None
    relative_error: float | None
    n_samples: int | None = json_field(omit_none=True, default=None)


@dataclass(frozen=True, kw_only=True)
class MetricsTable(Record):
    """Per joint (None: no sample counted) and over all joints."""

    joints: dict[str, TorqueMetrics | None]
    overall: TorqueMetrics | None


@dataclass(frozen=True, kw_only=True)
class ValidateResult(Record):
    """``report.json`` (docs/reference/file-formats.md): the metrics over all samples, over
    the samples where each joint moves (``moving``), per file, and against the low-passed
    torque when derivatives were estimated; ``path`` the report (None: not written)."""

    robot: str
    joint_names: tuple[str, ...]
    params: str
    data: str | tuple[str, ...]
    method: str | None
    friction_model: str
    coulomb_speed: float
    n_samples: int
    derivatives: str
    derivative_sources: dict[str, str]
    cutoff: float | None
    joints: dict[str, TorqueMetrics]
    overall: TorqueMetrics
    moving_speed: float
    moving: MetricsTable
    files: tuple[Json, ...]
    import_summary: Json = json_field(key="import")
    inputs: tuple[Json, ...]
    against_filtered_torque: MetricsTable | None = json_field(omit_none=True, default=None)
    plots: tuple[str, ...]
    path: Path | None = not_in_file()

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` shows."""
        return {"report": None if self.path is None else str(self.path),
                "overall": self.overall.to_json(), "plots": list(self.plots)}
