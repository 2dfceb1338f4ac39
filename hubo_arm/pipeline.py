"""The whole method on one robot (paper Fig. 1): excite, measure, identify, validate, control.

``run_pipeline`` runs the steps of ``hubo_arm.layout.STEPS`` in order; every step writes its
files under ``out_dir`` with the stable names of ``LAYOUT`` (so each stage can be re-run
alone on the files of the one before), then the viewer pages and the report
(``report.md``, ``report.html``). ``pipeline.json`` records the settings, the wall time and
the summary of every step.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm import viewer
from hubo_arm.errors import HuboArmError
from hubo_arm.input_checks import check_trajectory_for, clearance_checker
from hubo_arm.layout import LAYOUT, STEPS, Step, stage_path
from hubo_arm.profile import RobotProfile
from hubo_arm.report import write_report
from hubo_arm.results.control import ControlResult
from hubo_arm.results.excite import ExciteResult, TestTrajectoryResult
from hubo_arm.results.export import ExportResult
from hubo_arm.results.identify import IdentifyResult
from hubo_arm.results.measure import MeasureResult
from hubo_arm.results.point_to_point import PointToPointResult, motion_fields
from hubo_arm.results.validate import ValidateResult
from hubo_arm.robot import Robot, resolve_robot
from hubo_arm.settings import settings_dict
from hubo_arm.signals import signal_name, stop_on_signals
from hubo_arm.software import software_versions
from hubo_arm.stages.control import ControlSettings, run_control
from hubo_arm.stages.excite import ExciteSettings, has_table3, run_excite
from hubo_arm.stages.export import run_export
from hubo_arm.stages.identify import IdentifySettings, run_identify
from hubo_arm.stages.measure import MeasureSettings, run_measure
from hubo_arm.stages.validate import run_validate
from identification.errors import LimitError, SolverError
from identification.excitation.check import verify_trajectory
from identification.excitation.collision import load_allowed_pairs, load_obstacles
from identification.excitation.problem import DEFAULT_ACCEL_LIMIT, ExcitationLimits
from identification.excitation.random_trajectory import DENSE_SHRINKS, random_test_trajectory
from identification.io.atomic import OutputSet, atomic_write_json
from identification.io.json_file import read_json_object
from identification.io.lock import FolderLock
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet
from identification.trajectories.point_to_point import (
    NEARBY_WIDTHS,
    feasible_start,
    nearby_point_to_point,
)


@dataclass(frozen=True)
class PipelineSettings:
    """The settings of every stage for one pipeline run, composed of the stages' own."""

    excite: ExciteSettings
    measure: MeasureSettings
    identify: IdentifySettings
    control: ControlSettings
    validation_draws: int = 200  # random draws allowed to find a feasible test trajectory

    @classmethod
    def for_run(cls, quick: bool = False, ideal: bool = False,
                profile: RobotProfile | None = None,
                n_base: int | None = None) -> PipelineSettings:
        """The stages' own defaults (a stage run alone with no options gives what its step
        gives), or the small ``quick`` run used by the tests (seconds).

        The defaults are the realistic robot (``MeasureSettings``: sensor noise, the
        profile's simulated hand, friction and rotor inertia; ``IdentifySettings``: the
        friction and rotor-inertia columns that find them), the swarm's budget
        (``ExciteSettings``) and 20 s of control from rest on the desired trajectory
        (``ControlSettings``). ``ideal`` gives the paper's setting: the stages' ``ideal()``
        (the URDF's own dynamics, exact torques and derivatives, rigid bodies only).
        ``profile``: the robot's, whose simulated hand the settings then name (kg).
        The quick swarm (8 particles, 3 harmonics over 4 s) stops at a condition number
        :data:`QUICK_COND_MARGIN` times below identify's ``max_cond``, or after
        :data:`QUICK_ITERATIONS`.
        ``n_base``: the base parameters identify fits; the quick run then samples at least
        :data:`QUICK_SAMPLES_PER_BASE` per base parameter (a faster rate over its short
        period), so a smoke run of a larger model is not a failed fit.
        """
        excite, control = ExciteSettings(), ControlSettings()
        if ideal:
            measure, identify = MeasureSettings.ideal(), IdentifySettings.ideal()
        else:
            hand = profile.simulated_hand_mass if profile is not None else None
            measure, identify = MeasureSettings(hand_mass=hand), IdentifySettings()
        excite = excitation_for(excite, identify)
        if quick:
            excite = dataclasses.replace(excite, harmonics=3, period=4.0, particles=8,
                                         iterations=QUICK_ITERATIONS,
                                         target_cond=identify.max_cond / QUICK_COND_MARGIN)
            measure = dataclasses.replace(measure, rate=quick_rate(n_base, excite.period))
            control = dataclasses.replace(control, duration=0.5)
        return cls(excite=excite, measure=measure, identify=identify, control=control)

    def seeded(self, seed: int) -> PipelineSettings:
        """These settings with every stage's ``seed`` the run's (the pipeline passes its
        seed to each stage, so ``pipeline.json`` records the seeds the stages ran with; the
        validation measurement draws with ``seed + 1``, docs/design/pipeline.md)."""
        return dataclasses.replace(self, **{name: dataclasses.replace(getattr(self, name),
                                                                      seed=int(seed))
                                            for name in ("excite", "measure", "identify",
                                                         "control")})


QUICK_RATE = 50.0  # Hz, the quick run's smallest measuring rate
# The quick run's small swarm stops once its trajectory is this many times better conditioned
# than identify accepts (the measured data's filter, noise and friction masks cost 1.2-7.5x:
# HUBO 177 -> 1336, UR5 5522 -> 7600, UR3 4599 -> 5646 on 2026-12-23), else after
# QUICK_ITERATIONS; the arms whose first swarm is already there stop at once.
QUICK_COND_MARGIN = 10.0
QUICK_ITERATIONS = 25
# samples (of n equations each) per base parameter the quick run measures at least; the full
# run has 1000 samples, 14-25 per base parameter on the arms of the zoo
QUICK_SAMPLES_PER_BASE = 5


def quick_rate(n_base: int | None, period: float) -> float:
    """The quick run's measuring rate (Hz): :data:`QUICK_RATE`, or faster so that one
    ``period`` (s) holds :data:`QUICK_SAMPLES_PER_BASE` samples per base parameter."""
    if n_base is None:
        return QUICK_RATE
    return float(max(QUICK_RATE, math.ceil(QUICK_SAMPLES_PER_BASE * n_base / period)))


def identified_base_count(robot: Robot, identify: IdentifySettings) -> int:
    """The number of base parameters identify fits on ``robot`` with ``identify``."""
    columns = ColumnSet(friction_model=identify.resolved_friction_model(),
                        armature=bool(identify.armature))
    return compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns,
                                   seed=identify.seed).n_base


def excitation_for(excite: ExciteSettings, identify: IdentifySettings) -> ExciteSettings:
    """``excite`` whose criterion covers the columns ``identify`` fits (its friction model
    and rotor inertia): the trajectory excites every column the fit meets."""
    return dataclasses.replace(excite, friction_model=identify.resolved_friction_model(),
                               armature=bool(identify.armature))


# ----------------------------------------------------------------------------- steps


@dataclass(frozen=True)
class Skipped:
    """A step that does not apply to this run (e.g. Table III on another robot), and why."""

    why: str

    def summary(self) -> dict[str, Any]:
        return {"skipped": self.why}


@dataclass(frozen=True)
class StepFiles:
    """The files a pipeline step wrote beyond the stages' own (figures, pages), by name."""

    files: dict[str, Any]

    def summary(self) -> dict[str, Any]:
        return dict(self.files)


# The validation motion when random draws fail: draws scaled down to this first, then a
# point-to-point motion through VALIDATION_POINTS poses (rests P2P_REST s, moves at P2P_SPEED
# of the velocity and acceleration limits: the point-to-point stage's defaults).
SCALED_DRAW_AMPLITUDE = 0.25
VALIDATION_POINTS = 8
P2P_REST = 1.0  # s
P2P_SPEED = 0.5

StepResult = (ExciteResult | TestTrajectoryResult | PointToPointResult | MeasureResult
              | IdentifyResult | ValidateResult | ControlResult | ExportResult | Skipped
              | StepFiles)


class _Run:
    """One pipeline run: the robot, the output folder, the settings, the seed."""

    def __init__(self, robot: Robot, out: Path, settings: PipelineSettings, seed: int,
                 say: Callable[[str], None]) -> None:
        self.robot, self.out, self.s, self.seed, self.say = robot, out, settings, seed, say
        self.physical_written = False  # by this run (a file of an earlier run does not count)

    def path(self, key: str) -> Path:
        return stage_path(self.out, key)

    def excite(self) -> ExciteResult:
        return run_excite(self.robot, self.path("trajectory"),
                          excitation_for(self.s.excite, self.s.identify), seed=self.seed,
                          progress=self.say)

    def table3(self) -> ExciteResult | Skipped:
        """The paper's Table III trajectory evaluated on our model (robots that have it)."""
        if not has_table3(self.robot):
            return Skipped(f"Table III is for the HUBO arm, not {self.robot.name}")
        return run_excite(self.robot, self.path("table3"), ExciteSettings(), criterion="cond",
                          seed=self.seed, preset="paper-table3", progress=self.say)

    def validation_trajectory(self) -> TestTrajectoryResult | PointToPointResult:
        """The validation motion, played on the robot too (clear of the body and obstacles,
        as the excitation), drawn with seed + 1: a random test trajectory within the
        excitation limits; when no draw is feasible, draws scaled down to
        :data:`SCALED_DRAW_AMPLITUDE`; when neither is, a point-to-point motion through
        feasible poses (``identification.trajectories.point_to_point``). The file records
        which (``generator``) and why."""
        robot, e, seed = self.robot, self.s.excite, self.seed + 1
        limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                        robot.v_max, robot.tau_max, DEFAULT_ACCEL_LIMIT,
                                        robot.joint_names)
        collision = self._validation_checker() if e.collision else None
        failed: list[str] = []
        for amplitude in (1.0, SCALED_DRAW_AMPLITUDE):
            try:
                trajectory, margins, cond = self._test_draw(limits, collision, seed, amplitude)
            except (LimitError, SolverError) as exc:
                failed.append(str(exc).splitlines()[0])
                self.say(f"validation trajectory: {failed[-1]}")
                continue
            break
        else:
            return self._point_to_point_validation(limits, seed, failed)
        generator = "random within the excitation limits (not optimised)"
        if failed:
            generator = (f"random within the excitation limits, scaled down to "
                         f"{SCALED_DRAW_AMPLITUDE:.0%} (not optimised; full-size draws: "
                         f"{failed[0]})")
        result = TestTrajectoryResult(
            robot=robot.name, joint_names=robot.joint_names, **trajectory.to_dict(),
            criterion="cond", criterion_value=cond, margins=margins, history=[],
            generator=generator, seed=seed, software=software_versions(),
            path=self.path("validation_trajectory"))
        with OutputSet() as out:
            out.json(result.path, result.to_json())
        closest = result.closest_approach
        clear = (f", closest approach {closest['distance']:.3f} m ({' / '.join(closest['pair'])})"
                 if closest else "")
        scaled = f" scaled down to {SCALED_DRAW_AMPLITUDE:.0%}" if failed else ""
        self.say(f"validation trajectory: random{scaled}, condition number {cond:.4g}{clear}, "
                 f"wrote {result.path}")
        return result

    def _validation_checker(self, grid_margin: float | None = None) -> Any:
        """The excitation's clearances (its minimum distance, obstacles and allowed pairs)."""
        robot, e = self.robot, self.s.excite
        allowed = [*(load_allowed_pairs(e.obstacles) if e.obstacles is not None else []),
                   *(tuple(pair) for pair in e.allow_pairs)]
        return robot.collision_checker(e.min_distance, load_obstacles(e.obstacles)
                                       if e.obstacles is not None else [],
                                       allowed_pairs=allowed, grid_margin=grid_margin)

    def _point_to_point_validation(self, limits: ExcitationLimits, seed: int,
                                   failed: list[str]) -> PointToPointResult:
        """The validation motion when no random draw is feasible: minimum-jerk moves through
        :data:`VALIDATION_POINTS` random poses about a feasible start, each held still within
        the torque limits and clear (``point_to_point.nearby_point_to_point``; the start: the
        excitation's rest pose, the middle of the limits, else the random pose with the most
        torque left, ``point_to_point.feasible_start``), checked as every file meant for the
        robot; SolverError naming every attempt when none is found."""
        robot, e = self.robot, self.s.excite
        checker = self._validation_checker(grid_margin=0.0) if e.collision else None
        if checker is not None and checker.n_pairs == 0:
            checker = None
        guard = checker or clearance_checker(robot)  # without the constraint: contact
        clear = None if guard is None else (lambda q: guard.shortfall(q) <= 0.0)
        rng = np.random.default_rng(seed)
        path = self.path("validation_trajectory")
        try:
            start = feasible_start(robot.model, limits, clear, rng,
                                   [self._excitation_rest_pose(),
                                    0.5 * (limits.q_lower + limits.q_upper)])
            motion, margins = self._checked_motion(limits, rng, start, clear, checker, guard,
                                                   path)
        except ValueError as exc:
            raise SolverError(f"{path}: no validation motion: {'; '.join(failed)}; "
                              f"point-to-point: {exc}") from exc
        generator = (f"point-to-point through {VALIDATION_POINTS} feasible poses about a "
                     f"feasible start (random draws failed: {'; '.join(failed)})")
        result = PointToPointResult(
            **motion.to_dict(), joint_names=robot.joint_names, robot=robot.name,
            settings={"points": VALIDATION_POINTS, "rest": P2P_REST, "speed": P2P_SPEED,
                      "seed": seed, "start": start.tolist(), "collision": checker is not None,
                      "min_distance": e.min_distance if checker is not None else None},
            **motion_fields(limits, margins, checker, e.obstacles),
            generator=generator, path=path)
        with OutputSet() as out:
            out.json(path, result.to_json())
        self.say(f"validation trajectory: point-to-point through {VALIDATION_POINTS} poses, "
                 f"{motion.period:.4g} s, wrote {path}")
        return result

    def _checked_motion(self, limits: ExcitationLimits, rng: np.random.Generator,
                        start: np.ndarray, clear: Callable[[np.ndarray], bool] | None,
                        checker: Any, guard: Any, path: Path) -> tuple[Any, dict[str, Any]]:
        """A point-to-point motion about ``start`` that passes the dense check and the
        robot check (poses in boxes shrinking towards the feasible start until one does);
        the last failure's ValueError when none does."""
        robot = self.robot
        error: ValueError | None = None
        for width in NEARBY_WIDTHS:
            try:
                motion = nearby_point_to_point(robot.model, limits, VALIDATION_POINTS, rng,
                                               start, widths=(width,), rest=P2P_REST,
                                               speed=P2P_SPEED, clear=clear)
                margins = verify_trajectory(robot.model, motion, limits,
                                            rate=10 * self.s.measure.rate,
                                            joint_names=robot.joint_names, collision=checker)
                check_trajectory_for(robot, motion, str(path), accel_limit=limits.a_max,
                                     collision=guard)
                return motion, margins
            except ValueError as exc:  # LimitError included
                error = exc
        assert error is not None
        raise error

    def _test_draw(self, limits: ExcitationLimits, collision: Any, seed: int,
                   amplitude: float = 1.0) -> tuple[Any, dict[str, Any], float]:
        """The random test draw (scaled by ``amplitude``, shrunk towards a rest pose until it
        meets every limit and clearance): about the excitation's rest pose when it has one
        that holds here, else about the draw's own (``feasibility.choose_rest_pose``)."""
        e = self.s.excite
        draw = functools.partial(random_test_trajectory, self.robot.model, limits, e.harmonics,
                                 e.period, seed, dense_rate=10 * self.s.measure.rate,
                                 draws=self.s.validation_draws, collision=collision,
                                 amplitude=amplitude,
                                 dense_shrinks=DENSE_SHRINKS if amplitude == 1.0
                                 else 2 * DENSE_SHRINKS)
        rest = self._excitation_rest_pose()
        if rest is not None:
            try:
                return draw(rest_pose=rest)
            except (LimitError, SolverError) as exc:
                self.say(f"validation trajectory: the excitation's rest pose does not hold "
                         f"({str(exc).splitlines()[0]}); drawing about another")
        return draw()

    def _excitation_rest_pose(self) -> np.ndarray | None:
        """The rest pose of the excitation written by this run (None: none recorded)."""
        try:
            rest = read_json_object(self.path("trajectory"), "trajectory").get("rest_pose")
        except (OSError, ValueError):
            return None
        if not (isinstance(rest, list) and len(rest) == self.robot.nv):
            return None
        return np.array(rest, dtype=float)

    def _measure(self, which: str, trajectory_key: str, seed: int) -> MeasureResult:
        return run_measure(self.robot, self.path(trajectory_key), self.path(f"{which}_data"),
                           self.s.measure, seed=seed, progress=self.say)

    def measure_excitation(self) -> MeasureResult:
        return self._measure("excitation", "trajectory", self.seed)

    def measure_validation(self) -> MeasureResult:
        return self._measure("validation", "validation_trajectory", self.seed + 1)

    def identify(self) -> IdentifyResult:
        return run_identify(self.robot, self.path("excitation_data"), self.path("params"),
                            self.s.identify, seed=self.seed, progress=self.say)

    def identify_physical(self) -> IdentifyResult:
        """A physically consistent estimate (positive masses, valid inertias) for the export
        and the controller's start."""
        summary = run_identify(self.robot, self.path("excitation_data"),
                               self.path("physical_params"), self.s.identify,
                               method="physical", seed=self.seed, progress=self.say)
        self.physical_written = True
        return summary

    def _validate(self, data_key: str, report_key: str, plots_key: str,
                  fit_data: bool = False) -> ValidateResult:
        return run_validate(self.robot, self.path("params"), self.path(data_key),
                            out_path=self.path(report_key), plot_dir=self.path(plots_key),
                            progress=self.say, fit_data=fit_data)

    def validate_fit(self) -> ValidateResult:
        return self._validate("excitation_data", "fit_report", "fit_plots", fit_data=True)

    def validate(self) -> ValidateResult:
        return self._validate("validation_data", "validation_report", "validation_plots")

    def control_params(self, init: str) -> Path:
        """The parameters file of a control start. The identified start: the physically
        consistent estimate when that step succeeded in this run, else the base estimate.
        Both predict the identification data alike, but in the directions the data barely
        see the base estimate (ridge) is shrunk towards zero and the physical one towards
        the URDF, so the physical start begins with the smaller model error (both starts'
        errors are in the run's report). The zero start keeps the base estimate's file,
        whose rigid-body values it does not use; both starts take their gains from the
        identified inertia."""
        if init == "identified" and self.physical_written:
            return self.path("physical_params")
        return self.path("params")

    def _control(self, init: str) -> ControlResult:
        # Run on the robot measure simulated (its truth sidecar: hand, friction, rotor
        # inertia, encoder noise), as 'hubo-arm control --params <file>' alone does.
        return run_control(self.robot, self.control_params(init), self.s.control, init=init,
                           truth_path=self.path("excitation_data"), seed=self.seed,
                           out_dir=self.path(f"control_{init}"), progress=self.say)

    def control_identified(self) -> ControlResult:
        return self._control("identified")

    def control_zero(self) -> ControlResult:
        return self._control("zero")

    def control_comparison(self) -> StepFiles:
        """Torque (paper Fig. 11-12) and tracking error of the two starts, overlaid per joint."""
        from hubo_arm.plots.control import plot_error_comparison, plot_torque_comparison

        runs = {}
        for init in ("identified", "zero"):
            with np.load(self.path(f"control_{init}") / "control.npz") as npz:
                runs[f"{init} start"] = {k: np.array(npz[k]) for k in ("t", "q", "q_d", "tau")}
        torque = self.path("control_comparison_plot")
        tracking = self.path("control_tracking_comparison_plot")
        plot_torque_comparison(runs, torque, self.robot.joint_names,
                               tau_max=np.asarray(self.robot.tau_max))
        plot_error_comparison(runs, tracking, self.robot.joint_names)
        self.say(f"control: wrote {torque} and {tracking}")
        return StepFiles({"plots": [str(torque), str(tracking)]})

    def export(self) -> ExportResult:
        """The URDF with the physically consistent estimate (the base estimate of ``params``
        has zeros for the unidentifiable parameters, which no URDF can hold)."""
        return run_export(self.robot, self.path("physical_params"), self.path("export"),
                          progress=self.say)

    def view(self) -> StepFiles:
        robot, written = self.robot, {}
        t, q = viewer.trajectory_samples(self.path("trajectory"), robot)
        path = viewer.export_html(robot, t, q, self.path("view_excitation"),
                                  title=viewer.motion_title(robot, self.path("trajectory")))
        written["excitation"] = str(path)
        control = self.path("control_identified") / "control.npz"
        if control.is_file():
            t, q = viewer.run_samples(control, robot)
            path = viewer.export_html(robot, t, q, self.path("view_control"),
                                      title=viewer.motion_title(robot, control))
            written["control"] = str(path)
        self.say(f"view: wrote {', '.join(written.values())}")
        return StepFiles(written)


# ----------------------------------------------------------------------------- driver


def _machine() -> dict[str, Any]:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count()}


def _run_step(run: _Run, step: Step, manifest: dict[str, Any], index: int) -> None:
    """Run one step (skipped when a step it needs did not finish) into the manifest."""
    say, total = run.say, len(STEPS)
    missing = [k for k in step.needs if manifest["stages"].get(k, {}).get("status") != "done"]
    if missing:
        manifest["stages"][step.name] = {"status": f"skipped: {missing[0]} did not run",
                                         "seconds": 0.0}
        say(f"pipeline [{index}/{total}] {step.name}: skipped ({missing[0]} did not run)")
        return
    say(f"pipeline [{index}/{total}] {step.name}")
    tic = time.perf_counter()
    summary = None
    try:
        result: StepResult = getattr(run, step.name)()
    except (ValueError, OSError, KeyError) as exc:
        if step.required:
            raise
        status = f"failed: {str(exc).strip().splitlines()[0] if str(exc).strip() else exc}"
        say(f"pipeline: {step.name} {status}")
    else:
        status = f"skipped: {result.why}" if isinstance(result, Skipped) else "done"
        summary = result.summary()
    manifest["stages"][step.name] = {"status": status, "seconds": time.perf_counter() - tic,
                                     "summary": summary}


def _output_folder(out_dir: str | os.PathLike) -> Path:
    """The run folder, made if missing (HuboArmError when it is a file)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HuboArmError(f"{out}: exists and is not a folder", file=str(out))
    out.mkdir(parents=True, exist_ok=True)
    return out


def _start_manifest(out: Path, robot: Robot, settings: PipelineSettings, seed: int,
                    quick: bool, ideal: bool) -> dict[str, Any]:
    """The manifest of a run that starts, written with status ``running`` (a run that dies
    midway must not leave the last run's manifest and report behind, as if they described
    the files now in the folder), the last run's report removed."""
    manifest: dict[str, Any] = {
        "robot": robot.name, "joint_names": robot.joint_names, "seed": int(seed),
        "quick": bool(quick), "ideal": bool(ideal), "settings": settings_dict(settings),
        "layout": LAYOUT, "machine": _machine(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "stages": {}, "status": "running",
    }
    atomic_write_json(stage_path(out, "manifest"), manifest)
    for key in ("report_md", "report_html"):
        stage_path(out, key).unlink(missing_ok=True)
    return manifest


def run_pipeline(
    robot_name: str | os.PathLike | Robot = "hubo_arm",
    out_dir: str | os.PathLike = "hubo_arm_run",
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    ideal: bool = False,
    settings: PipelineSettings | None = None,
) -> dict[str, Any]:
    """Run every step into ``out_dir`` and write the report; returns the manifest.

    The manifest (also ``pipeline.json``) holds the settings, per-step wall time (s),
    status (``done``, ``skipped: <why>``, ``failed: <why>``) and summary, and the paths of
    the report. A required step that fails stops the run; an optional one is recorded as
    failed and the steps that need it are skipped. ``settings`` default to
    ``PipelineSettings.for_run(quick, ideal, robot.profile)`` (``ideal``: the paper's
    setting, the CLI's ``--ideal``, formerly ``--noise-free``).
    """
    say = progress or (lambda _msg: None)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise HuboArmError(f"seed must be a non-negative integer, got {seed}", value=seed)
    robot = resolve_robot(robot_name)
    out = _output_folder(out_dir)
    if settings is None:
        settings = PipelineSettings.for_run(quick, ideal=ideal, profile=robot.profile)
        if quick:  # the quick run's samples scale with the base parameters identify fits
            settings = PipelineSettings.for_run(
                quick, ideal=ideal, profile=robot.profile,
                n_base=identified_base_count(robot, settings.identify))
    settings = settings.seeded(seed)
    # one writer per run folder (a second pipeline into it gets one line naming this PID);
    # SIGTERM, like Ctrl-C, ends the run as an exception: the manifest says "interrupted"
    with FolderLock(out), stop_on_signals():
        manifest = _run_steps(robot, out, settings, seed, quick, ideal, say)
        tic = time.perf_counter()
        write_report(out)
    say(f"pipeline: report in {stage_path(out, 'report_md')} and "
        f"{stage_path(out, 'report_html')} ({time.perf_counter() - tic:.1f} s)")
    say(f"pipeline: done in {manifest['seconds']:.1f} s")
    return manifest


def _run_steps(robot: Robot, out: Path, settings: PipelineSettings, seed: int, quick: bool,
               ideal: bool, say: Callable[[str], None]) -> dict[str, Any]:
    """Every step into ``out``, the manifest kept up to date (``running``, then ``done``,
    ``failed: <why>`` or ``interrupted (<signal>)``); returns it."""
    started = time.perf_counter()
    manifest = _start_manifest(out, robot, settings, seed, quick, ideal)
    run = _Run(robot, out, settings, int(seed), say)
    try:
        for index, step in enumerate(STEPS, start=1):
            _run_step(run, step, manifest, index)
    except BaseException as exc:
        text = str(exc).strip()
        if isinstance(exc, KeyboardInterrupt):
            manifest["status"] = f"interrupted ({signal_name(exc)})"
        else:
            manifest["status"] = f"failed: {text.splitlines()[0] if text else type(exc).__name__}"
        manifest["seconds"] = time.perf_counter() - started
        atomic_write_json(stage_path(out, "manifest"), manifest)
        raise
    manifest.update(status="done", seconds=time.perf_counter() - started,
                    report={"markdown": str(stage_path(out, "report_md")),
                            "html": str(stage_path(out, "report_html"))})
    atomic_write_json(stage_path(out, "manifest"), manifest)
    return manifest
