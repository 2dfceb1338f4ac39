"""The excite stage's result (``traj.json``, ``table3.json``) and the pipeline's random test
trajectory (``validation_traj.json``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file


@dataclass(frozen=True, kw_only=True)
class FourierRecord(Record):
    """A robot's finite Fourier trajectory (paper eq. 18): offsets ``q0`` (rad), ``a``,
    ``b`` (N lists of n coefficients, rad/s), ``omega_f`` (rad/s), ``period`` (s)."""

    robot: str
    joint_names: tuple[str, ...]
    harmonics: int
    omega_f: float
    period: float
    q0: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[tuple[float, ...], ...]

    def trajectory(self) -> Any:
        """The trajectory as an ``identification.trajectories.fourier.FourierTrajectory``."""
        from identification.trajectories.fourier import FourierTrajectory

        return FourierTrajectory.from_dict(self.to_json())

    @property
    def feasible(self) -> bool | None:
        """Every limit held on the dense check grid (the margins' verdict)."""
        return (getattr(self, "margins", None) or {}).get("feasible")

    @property
    def closest_approach(self) -> dict[str, Any] | None:
        """The dense grid's closest approach of two bodies (``distance`` m, ``pair``,
        ``time`` s), None without the distance constraint."""
        return ((getattr(self, "margins", None) or {}).get("collision") or {}).get("closest")


@dataclass(frozen=True, kw_only=True)
class ExciteResult(FourierRecord):
    """``traj.json``: the trajectory, its criterion, margins and how it was made (every field
    in docs/reference/file-formats.md); ``path`` and ``plot_path`` the files written, the
    timings (s) those of the run (not in the file: the same seed writes the same bytes)."""

    criterion: str
    criterion_value: float | None
    criterion_samples: int
    criterion_value_identification_rate: float | None
    condition_number: float | None
    max_cond: float | None
    identification_rate: float
    target: float | None
    margins: Json
    history: tuple[float | None, ...]
    rest_to_rest: bool
    preset: str | None
    seed: int
    particles: int | None
    restarts: int | None
    scale_to_limits: bool | None
    limits: Json
    accel_limit: float
    base_parameter_names: tuple[str, ...]
    # every column the criterion covers (identify's params.json names them alike)
    column_names: tuple[str, ...] | None = json_field(omit_none=True, default=None)
    evaluations: int
    iterations: int
    stop_reason: str
    target_reached: bool | None
    evaluations_to_target: int | None = json_field(default=None)
    # feasible first (optimised runs; None: a preset): the pose the motion is centred on and
    # shrinks towards (rad), the shrunk candidates' evaluations, the dense check's shrink
    rest_pose: tuple[float, ...] | None = json_field(omit_none=True, default=None)
    shrink_evaluations: int | None = json_field(omit_none=True, default=None)
    dense_shrink: float | None = json_field(omit_none=True, default=None)
    paper_table3: Json
    collision: Json
    plot: str | None
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    # the robot's limits or clearances left, allowed by --allow-limit-violation (None: none)
    limit_violations: Json = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()
    jobs: int | None = not_in_file(compare=False)  # processes that evaluated the swarm
    wall_time: float | None = not_in_file(compare=False)  # s, the swarm's
    time_to_target: float | None = not_in_file(compare=False)  # s
    total_time: float | None = not_in_file(compare=False)  # s, the whole stage

    @property
    def plot_path(self) -> Path | None:
        """The PNG written beside the file (None: none)."""
        return None if self.path is None or self.plot is None else self.path.with_name(self.plot)

    @property
    def paper_table3_cond(self) -> float | None:
        """The condition number of the paper's Table III trajectory on the same model."""
        return (self.paper_table3 or {}).get("criteria", {}).get("cond")

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm excite --json`` show."""
        return {
            "out": None if self.path is None else str(self.path),
            "plot": None if self.plot_path is None else str(self.plot_path),
            "robot": self.robot, "criterion": self.criterion,
            "criterion_value": self.criterion_value, "condition_number": self.condition_number,
            "feasible": self.feasible, "worst_margin": self.margins.get("worst"),
            "closest_approach": self.closest_approach, "jobs": self.jobs,
            "paper_table3_cond": self.paper_table3_cond, "total_time": self.total_time,
            "evaluations": self.evaluations, "iterations": self.iterations,
            "stop_reason": self.stop_reason, "target_reached": self.target_reached,
            "evaluations_to_target": self.evaluations_to_target,
            "wall_time": self.wall_time, "time_to_target": self.time_to_target,
        }


@dataclass(frozen=True, kw_only=True)
class TestTrajectoryResult(FourierRecord):
    """``validation_traj.json``: the pipeline's random test trajectory (not optimised), its
    condition number and dense-grid margins, and the seed it was drawn with."""

    __test__ = False  # not a pytest test class

    criterion: str
    criterion_value: float | None
    margins: Json
    history: tuple[float | None, ...]
    generator: str
    seed: int
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` shows."""
        return {"trajectory": None if self.path is None else str(self.path),
                "criterion_value": self.criterion_value, "generator": self.generator}
