"""The validate stage's result (``report.json``): the validation metrics of one or more
models on the same samples (definitions: ``identification.estimation.validation``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from hubo_arm.results.record import Json, Record, json_field, not_in_file

# the fields of a model's entry that a one-model report.json holds at its top level
MODEL_FIELDS = ("params", "method", "friction_model", "coulomb_speed", "nominal", "joints",
                "overall", "overall_by_unit", "moving", "files", "against_filtered_torque",
                "state_range")
ONE_MODEL_ORDER = ("robot", "joint_names", "effort_units", "model", "params", "method",
                   "friction_model", "coulomb_speed", "nominal", "data", "n_samples", "samples",
                   "states", "joints", "overall", "overall_by_unit", "moving_speed", "moving",
                   "files", "against_filtered_torque", "state_range", "import", "inputs",
                   "software", "plots", "predictions")


@dataclass(frozen=True, kw_only=True)
class TorqueMetrics(Record):
    """Torque error of one joint (or all pooled): RMS and max (N m; N for a prismatic
    joint; pooled over joints in both units: None, see ``overall_by_unit``), RMS over the
    measured torque's RMS (None when it is zero), the fraction of the measured torque's
    variance explained (None when it is constant) and the samples counted."""

    rms_error: float | None
    normalised_rms: float | None
    max_error: float | None
    variance_explained: float | None
    n_samples: int


@dataclass(frozen=True, kw_only=True)
class MetricsTable(Record):
    """Per joint (None: no sample counted) and over all joints (on an arm with joints in
    N m and in N, also pooled per unit: ``overall_by_unit``)."""

    joints: dict[str, TorqueMetrics | None]
    overall: TorqueMetrics | None
    overall_by_unit: dict[str, TorqueMetrics | None] | None = json_field(omit_none=True,
                                                                         default=None)


@dataclass(frozen=True, kw_only=True)
class ModelScore(Record):
    """One model's metrics: over every scored sample (``joints``, ``overall``), over the
    samples where each joint moves (``moving``), per log file, and against the measured
    torque through validate's low-pass (``against_filtered_torque``, when states were
    estimated)."""

    name: str
    params: str  # the parameters file, or "nominal"
    method: str | None
    friction_model: str
    coulomb_speed: float
    joints: dict[str, TorqueMetrics]
    overall: TorqueMetrics
    moving: MetricsTable
    files: tuple[Json, ...]
    against_filtered_torque: MetricsTable | None = json_field(omit_none=True, default=None)
    # nominal: what of the URDF (its <dynamics>, an export's sidecar) the model holds
    nominal: str | None = json_field(omit_none=True, default=None)
    # joints in N m and in N: the pooled entry of each unit's joints ("N m", "N")
    overall_by_unit: dict[str, TorqueMetrics | None] | None = json_field(omit_none=True,
                                                                         default=None)
    # the rows outside the states the model was identified on (its params file's
    # state_range; identification/estimation/state_range.py); None: none recorded
    state_range: Json = json_field(omit_none=True, default=None)


@dataclass(frozen=True, kw_only=True)
class ValidateResult(Record):
    """``report.json`` (docs/reference/file-formats.md): the samples scored (``samples``),
    the states they were predicted on (``states``) and each model's metrics (``models``;
    with one model its fields are the file's top level, as before several could be
    compared); ``effort_units`` (only on an arm with both revolute and prismatic joints):
    each joint's unit and the rule of the pooled entries; ``path`` the report (None: not
    written)."""

    robot: str
    joint_names: tuple[str, ...]
    data: str | tuple[str, ...]
    n_samples: int
    samples: Json
    states: Json
    moving_speed: float
    models: tuple[ModelScore, ...]
    import_summary: Json = json_field(key="import")
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    plots: tuple[str, ...]
    predictions: str | None = json_field(omit_none=True, default=None)
    # joints in N m and in N: each joint's unit and how the pooled entries treat them
    effort_units: Json = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()

    def to_json(self) -> dict[str, Any]:
        out = super().to_json()
        if len(self.models) != 1:
            return out
        model = out.pop("models")[0]
        merged = {**out, **{("model" if k == "name" else k): v for k, v in model.items()}}
        return {key: merged[key] for key in ONE_MODEL_ORDER if key in merged}

    @classmethod
    def from_json(cls, doc: Any, where: str = "record", **extra: Any) -> Self:
        if isinstance(doc, dict) and "models" not in doc:  # one model, at the top level
            model = {key: doc[key] for key in MODEL_FIELDS if key in doc}
            model["name"] = doc.get("model", "model")
            doc = {k: v for k, v in doc.items() if k not in MODEL_FIELDS and k != "model"}
            doc["models"] = [model]
        return super().from_json(doc, where, **extra)

    @property
    def model(self) -> ModelScore:
        """The first (with one ``--params``, the only) model."""
        return self.models[0]

    @property
    def joints(self) -> dict[str, TorqueMetrics]:
        return self.model.joints

    @property
    def overall(self) -> TorqueMetrics:
        return self.model.overall

    @property
    def moving(self) -> MetricsTable:
        return self.model.moving

    @property
    def files(self) -> tuple[Json, ...]:
        return self.model.files

    @property
    def against_filtered_torque(self) -> MetricsTable | None:
        return self.model.against_filtered_torque

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` shows."""
        return {"report": None if self.path is None else str(self.path),
                "n_samples": self.n_samples,
                "overall": {m.name: m.overall.to_json() for m in self.models}
                if len(self.models) > 1 else self.overall.to_json(),
                "plots": list(self.plots)} | ({} if self.model.overall_by_unit is None else {
                    "overall_by_unit": {m.name: m.to_json()["overall_by_unit"]
                                        for m in self.models} if len(self.models) > 1
                    else self.model.to_json()["overall_by_unit"]})
