"""The identify stage's result (``params.json``, ``physical.json``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file


@dataclass(frozen=True, kw_only=True)
class BaseParameter(Record):
    """One base parameter: its leading column ``name``, the combination of standard
    parameters it stands for, the estimate and its standard deviation (SI units of the
    column), the relative std (%, None when the value is 0) and the true value when the
    data were simulated."""

    name: str
    expression: str
    value: float
    std: float
    relative_std_percent: float | None
    true_value: float | None


@dataclass(frozen=True, kw_only=True)
class SettingChoice(Record):
    """One setting chosen by cross-validation (or given): ``setting`` (``coulomb_speed``
    rad/s, ``cutoff`` Hz, ``friction_model``), the value used, how it was decided
    (``cross-validated``, ``given``, or why it was not searched), the candidates tried and
    per candidate its cross-validated score (the best over the other settings; the
    pooled normalised RMS of the left-out blocks, dimensionless)."""

    setting: str
    chosen: float | str | None
    source: str
    candidates: tuple[float | str, ...]
    scores: tuple[float | None, ...]


@dataclass(frozen=True, kw_only=True)
class SettingsSelection(Record):
    """``settings_selection`` of params.json: the blocked cross-validation identify ran
    (``identification.streaming.cross_validation``): the metric, the blocks and folds,
    the estimator the folds used, one ``SettingChoice`` per setting and the score of every
    combination tried (``grid``: cutoff, friction_model, coulomb_speed, score and, with several
    cut-offs, own_states_score: on the cut-off's own states)."""

    metric: str
    blocks: str
    folds: int
    method: str
    choices: tuple[SettingChoice, ...]
    grid: tuple[Json, ...]

    def choice(self, setting: str) -> SettingChoice | None:
        """The entry of ``setting`` (None if absent)."""
        return next((c for c in self.choices if c.setting == setting), None)


@dataclass(frozen=True, kw_only=True)
class IdentifyResult(Record):
    """``params.json`` (every field in docs/reference/file-formats.md); ``path`` the file,
    ``seconds`` the stage's wall time."""

    robot: str
    joint_names: tuple[str, ...]
    method: str
    friction: bool
    friction_model: str
    coulomb_speed: float
    coulomb_speed_source: str
    min_speed: float
    min_speed_source: str
    velocity_noise: tuple[float, ...]
    equations_kept_fraction: float
    # what each friction mask dropped (slow, bursts, widened) and the level kept
    friction_masks: Json = json_field(omit_none=True, default=None)
    armature: bool
    column_names: tuple[str, ...]
    base_indices: tuple[int, ...]
    base_parameters: tuple[BaseParameter, ...]
    poorly_identified: tuple[str, ...]
    standard_estimate: tuple[float, ...]
    classification: dict[str, str]
    condition_number: float | None
    max_condition_number: float | None
    residual_rms: tuple[float | None, ...]
    n_samples: int
    data: str | tuple[str, ...]
    files: tuple[Json, ...]
    derivatives: str
    derivative_sources: dict[str, str]
    cutoff: float | None
    decimate: int
    import_summary: Json = json_field(key="import")
    estimator: Json
    seed: int
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    links: Json = json_field(omit_none=True, default=None)  # physical only
    plausibility: Json = json_field(omit_none=True, default=None)  # physical only
    # M(q) at the log's poses (identification/regressor/joint_inertia.py)
    joint_inertia: Json = json_field(omit_none=True, default=None)
    true_base_error_max: float | None = json_field(omit_none=True, default=None)
    settings_selection: SettingsSelection | None = json_field(omit_none=True, default=None)
    # per joint the positions and velocities fitted (identification/estimation/state_range.py)
    state_range: Json = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()
    seconds: float | None = not_in_file(compare=False)

    @property
    def n_base(self) -> int:
        """The number of base parameters."""
        return len(self.base_parameters)

    @property
    def base_values(self) -> tuple[float, ...]:
        """The base parameter estimates, in ``base_parameters`` order."""
        return tuple(p.value for p in self.base_parameters)

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm identify --json`` show."""
        extras = {"svd": ("rank", "dropped", "truncated_condition_number"),
                  "physical": ("prior_weight", "prior_weight_automatic", "weight_rule",
                               "heldout_from", "solver_status", "fit_excess")}
        return {
            "params": None if self.path is None else str(self.path),
            "method": self.method, "friction_model": self.friction_model,
            "coulomb_speed": self.coulomb_speed, "min_speed": self.min_speed,
            "n_base": self.n_base, "n_samples": self.n_samples,
            "files": [{"file": f["file"], "rows": f["rows"]} for f in self.files],
            "condition_number": self.condition_number,
            "residual_rms": list(self.residual_rms),
            "poorly_identified": list(self.poorly_identified), "seconds": self.seconds,
            **{k: self.estimator.get(k) for k in extras.get(self.method, ())},
            **({"true_base_error_max": self.true_base_error_max}
               if self.true_base_error_max is not None else {}),
            **({"total_mass": self.plausibility["total_mass"],
                "plausibility_flags": list(self.plausibility["flags"])}
               if self.plausibility is not None else {}),
        }
