"""The whole method on one robot (paper Fig. 1): excite, measure, identify, validate, control.

``run_pipeline`` calls the stage functions of ``hubo_arm.stages`` in order; every stage
writes its files under ``out_dir`` with the stable names of ``LAYOUT`` (so each stage
can be re-run alone on the files of the one before), then the viewer pages and the
report (``report.md``, ``report.html``). ``pipeline.json`` records the settings, the
wall time and the summary of every stage.
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, load_robot
from identification.atomic import atomic_write_json

# Stage files, relative to the output folder.
LAYOUT: dict[str, str] = {
    "trajectory": "excite/traj.json",
    "table3": "excite/table3.json",
    "validation_trajectory": "excite/validation_traj.json",
    "excite_plots": "excite",
    "excitation_data": "measure/excitation.csv",
    "validation_data": "measure/validation.csv",
    "params": "identify/params.json",
    "physical_params": "identify/physical.json",
    "fit_report": "validate/fit/report.json",
    "fit_plots": "validate/fit",
    "validation_report": "validate/report.json",
    "validation_plots": "validate",
    "control_identified": "control/identified",
    "control_zero": "control/zero",
    "control_comparison_plot": "control/torque_comparison.png",
    "control_tracking_comparison_plot": "control/tracking_error_comparison.png",
    "export": "export/identified.urdf",
    "view_excitation": "view/excitation.html",
    "view_control": "view/control.html",
    "manifest": "pipeline.json",
    "report_md": "report.md",
    "report_html": "report.html",
}


@dataclass(frozen=True)
class Settings:
    """The options of every stage for one pipeline run (default or ``quick``)."""

    harmonics: int = 5
    period: float = 10.0  # s, the paper's 0.1 Hz fundamental
    particles: int = 50  # the paper's swarm size
    iterations: int | None = 100  # swarm iterations (the swarm also stops on stagnation)
    # The paper stops its swarm once cond < 130; on our model random starts are already
    # below that, so the pipeline lets the swarm run its iterations (None: no target).
    target_cond: float | None = None
    rate: float = 100.0  # Hz, sampling of the simulated measurement
    periods: int = 1
    # Realistic sensors by default: joint torque noise, encoder noise, and velocities and
    # accelerations estimated from the positions (filter + differences) as on the real
    # robot. ``noise_free`` gives the paper's setting: exact torques and derivatives.
    torque_noise: float = 0.05  # N m (1 sigma), about 0.2 % of the 25-35 N m shoulder range
    position_noise: float = 1e-4  # rad (1 sigma), encoder and gear backlash noise
    with_derivatives: bool = False  # estimate qd, qdd from q as on a real robot
    # The true robot carries a hand the URDF lacks (the data sheet: the CAD fingers are
    # placeholders, a 0.2-0.3 kg hand is plausible): a point mass at the palm centre. The
    # excitation is planned on the nominal (URDF) model; measurement and control run on the
    # true one, so identification has something to find that the CAD model gets wrong.
    hand_mass: float = 0.25  # kg
    method: str = "ridge"  # the paper's estimator (eq. 26)
    control_duration: float = 20.0  # s of adaptive control per start (Lambda = 0.1: 10 s decay)
    validation_draws: int = 200  # random draws allowed to find a feasible test trajectory

    @classmethod
    def for_run(cls, quick: bool, noise_free: bool = False) -> Settings:
        """Default settings, or the small ``quick`` run used by the tests (seconds).

        ``noise_free``: exact torques and derivatives, the paper's simulation setting.
        """
        sensors: dict[str, Any] = {}
        if noise_free:
            sensors = {"torque_noise": 0.0, "position_noise": 0.0, "with_derivatives": True,
                       "hand_mass": 0.0}
        if not quick:
            return cls(**sensors)
        return cls(harmonics=3, period=4.0, particles=8, iterations=4, rate=50.0,
                   control_duration=0.5, **sensors)


def stage_path(out_dir: str | os.PathLike, key: str) -> Path:
    """The file or folder of ``key`` (see ``LAYOUT``) under ``out_dir``."""
    return Path(out_dir) / LAYOUT[key]


def _stage_function(module: str, name: str) -> Callable[..., Any] | None:
    """``hubo_arm.stages.<module>.<name>`` or None when that stage is not installed."""
    import importlib

    try:
        mod = importlib.import_module(f"hubo_arm.stages.{module}")
    except ModuleNotFoundError as exc:
        if exc.name == f"hubo_arm.stages.{module}":
            return None
        raise
    return getattr(mod, name, None)


def _require(module: str, name: str) -> Callable[..., Any]:
    func = _stage_function(module, name)
    if func is None:
        raise HuboArmError(f"stage '{module}' is not available (hubo_arm.stages.{module}.{name})")
    return func


# ----------------------------------------------------------------------------- stages


def _excite(robot: Robot, out: Path, s: Settings, seed: int, say) -> dict[str, Any]:
    run_excite = _require("excite", "run_excite")
    summary = run_excite(
        robot, stage_path(out, "trajectory"), harmonics=s.harmonics, period=s.period,
        particles=s.particles, iterations=s.iterations, target_cond=s.target_cond,
        criterion="cond", seed=seed, progress=say,
    )
    return dict(summary or {})


def _table3(robot: Robot, out: Path, s: Settings, seed: int, say) -> dict[str, Any]:
    """The paper's Table III trajectory evaluated on our model (HUBO only)."""
    if robot.name != "hubo_arm":
        return {"skipped": f"Table III is for the HUBO arm, not {robot.name}"}
    run_excite = _require("excite", "run_excite")
    summary = run_excite(robot, stage_path(out, "table3"), criterion="cond", seed=seed,
                         preset="paper-table3", progress=say)
    return dict(summary or {})


def random_test_trajectory(robot: Robot, s: Settings, seed: int):
    """A Fourier trajectory drawn at random within the excitation limits (the paper's test
    trajectory is "arbitrary within the constraints"): random coefficients, shrunk to a
    random 50-100 % of the largest scale meeting the position, velocity and acceleration
    limits, redrawn until the torque limits hold too. Returns (trajectory, margins, cond)."""
    from identification.excitation import (
        DEFAULT_ACCEL_LIMIT,
        ExcitationLimits,
        ExcitationProblem,
        verify_trajectory,
    )

    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper, robot.v_max,
                                    robot.tau_max, DEFAULT_ACCEL_LIMIT, robot.joint_names)
    problem = ExcitationProblem(robot.model, limits, harmonics=s.harmonics, period=s.period)
    rng = np.random.default_rng(seed)
    for _ in range(s.validation_draws):
        z = problem.initial_swarm(1, rng)
        values, violations = problem(z)
        if violations[0] > 0:
            continue
        trajectory = problem.trajectory(z[0])
        margins = verify_trajectory(robot.model, trajectory, limits, 10 * s.rate)
        if margins["feasible"]:
            return trajectory, margins, float(values[0])
    raise HuboArmError(
        f"no random test trajectory within the limits of {robot.name} in "
        f"{s.validation_draws} draws (seed {seed})"
    )


def _validation_trajectory(robot: Robot, out: Path, s: Settings, seed: int, say):
    from hubo_arm.cli.common import to_jsonable

    trajectory, margins, cond = random_test_trajectory(robot, s, seed)
    path = stage_path(out, "validation_trajectory")
    atomic_write_json(path, to_jsonable({
        "robot": robot.name,
        "joint_names": robot.joint_names,
        **trajectory.to_dict(),
        "criterion": "cond",
        "criterion_value": cond,
        "margins": margins,
        "history": [],
        "generator": "random within the excitation limits (not optimised)",
        "seed": seed,
    }))
    say(f"validation trajectory: random, condition number {cond:.4g}, wrote {path}")
    return {"trajectory": str(path), "criterion_value": cond}


def _measure(robot: Robot, out: Path, s: Settings, seed: int, say, which: str):
    run_measure = _require("measure", "run_measure")
    trajectory = stage_path(out, "trajectory" if which == "excitation" else
                            "validation_trajectory")
    data = stage_path(out, f"{which}_data")
    return run_measure(robot, trajectory, data, rate=s.rate, periods=s.periods,
                       torque_noise=s.torque_noise, position_noise=s.position_noise,
                       with_derivatives=s.with_derivatives, hand_mass=s.hand_mass,
                       seed=seed, progress=say)


def _identify(robot: Robot, out: Path, s: Settings, seed: int, say):
    run_identify = _require("identify", "run_identify")
    return run_identify(robot, stage_path(out, "excitation_data"), stage_path(out, "params"),
                        method=s.method, seed=seed, progress=say)


def _identify_physical(robot: Robot, out: Path, s: Settings, seed: int, say):
    """A physically consistent estimate (positive masses, valid inertias) for the export."""
    run_identify = _require("identify", "run_identify")
    return run_identify(robot, stage_path(out, "excitation_data"),
                        stage_path(out, "physical_params"), method="physical", seed=seed,
                        progress=say)


def _validate(robot: Robot, out: Path, which: str, say):
    run_validate = _require("validate", "run_validate")
    data_key, report_key, plots_key = (
        ("excitation_data", "fit_report", "fit_plots") if which == "fit" else
        ("validation_data", "validation_report", "validation_plots"))
    report = run_validate(robot, stage_path(out, "params"), stage_path(out, data_key),
                          out_path=stage_path(out, report_key),
                          plot_dir=stage_path(out, plots_key), progress=say)
    return {"report": str(stage_path(out, report_key)), "overall": report["overall"],
            "plots": report.get("plots", [])}


def _control(robot: Robot, out: Path, s: Settings, seed: int, say, init: str):
    run_control = _require("control", "run_control")
    folder = stage_path(out, f"control_{init}")
    params = stage_path(out, "params") if init == "identified" else None
    hand = (s.hand_mass, 0.0) if s.hand_mass else None  # the true plant holds the hand
    summary = run_control(robot, params_path=params, init=init, duration=s.control_duration,
                          payload=hand, seed=seed, out_dir=folder, progress=say)
    return dict(summary or {})


def _control_comparison(robot: Robot, out: Path, say) -> dict[str, Any]:
    """Torque (paper Fig. 11-12) and tracking error of the two starts, overlaid per joint."""
    from hubo_arm.plots.control import plot_error_comparison, plot_torque_comparison

    runs = {}
    for init in ("identified", "zero"):
        path = stage_path(out, f"control_{init}") / "control.npz"
        with np.load(path) as npz:
            runs[f"{init} start"] = {k: np.array(npz[k]) for k in ("t", "q", "q_d", "tau")}
    torque = stage_path(out, "control_comparison_plot")
    tracking = stage_path(out, "control_tracking_comparison_plot")
    plot_torque_comparison(runs, torque, robot.joint_names, tau_max=np.asarray(robot.tau_max))
    plot_error_comparison(runs, tracking, robot.joint_names)
    say(f"control: wrote {torque} and {tracking}")
    return {"plots": [str(torque), str(tracking)]}


def _export(robot: Robot, out: Path, say):
    """The URDF with the physically consistent estimate (the base estimate of ``params``
    has zeros for the unidentifiable parameters, which no URDF can hold)."""
    run_export = _require("export", "run_export")
    summary = run_export(robot, stage_path(out, "physical_params"), stage_path(out, "export"),
                         progress=say)
    return dict(summary or {})


def _views(robot: Robot, out: Path, say) -> dict[str, Any]:
    from hubo_arm import viewer

    written = {}
    t, q = viewer.trajectory_samples(stage_path(out, "trajectory"), robot)
    path = viewer.export_html(robot, t, q, stage_path(out, "view_excitation"),
                              title=f"{robot.name}: excitation trajectory")
    written["excitation"] = str(path)
    control = stage_path(out, "control_identified") / "control.npz"
    if control.is_file():
        t, q = viewer.run_samples(control, robot)
        path = viewer.export_html(robot, t, q, stage_path(out, "view_control"),
                                  title=f"{robot.name}: adaptive control (identified start)")
        written["control"] = str(path)
    say(f"view: wrote {', '.join(written.values())}")
    return written


# ----------------------------------------------------------------------------- driver


def _machine() -> dict[str, Any]:
    return {"python": platform.python_version(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count()}


def run_pipeline(
    robot_name: str | os.PathLike | Robot = "hubo_arm",
    out_dir: str | os.PathLike = "hubo_arm_run",
    quick: bool = False,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    noise_free: bool = False,
) -> dict[str, Any]:
    """Run every stage into ``out_dir`` and write the report; returns the manifest.

    The manifest (also ``pipeline.json``) holds the settings, per-stage wall time (s),
    status (``done``, ``skipped: <why>``) and summary, and the paths of the report.
    Stages that are required by later ones raise; ``control`` and ``export`` are
    skipped with the reason when their module is missing.
    """
    say = progress or (lambda _msg: None)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise HuboArmError(f"seed must be a non-negative integer, got {seed}")
    robot = robot_name if isinstance(robot_name, Robot) else load_robot(robot_name)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HuboArmError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    settings = Settings.for_run(quick, noise_free=noise_free)
    started = time.perf_counter()
    manifest: dict[str, Any] = {
        "robot": robot.name,
        "joint_names": robot.joint_names,
        "seed": int(seed),
        "quick": bool(quick),
        "settings": asdict(settings),
        "layout": LAYOUT,
        "machine": _machine(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "stages": {},
    }

    plan: list[tuple[str, Callable[[], Any], bool]] = [
        ("excite", lambda: _excite(robot, out, settings, seed, say), True),
        ("table3", lambda: _table3(robot, out, settings, seed, say), False),
        ("validation_trajectory",
         lambda: _validation_trajectory(robot, out, settings, seed + 1, say), True),
        ("measure_excitation",
         lambda: _measure(robot, out, settings, seed, say, "excitation"), True),
        ("measure_validation",
         lambda: _measure(robot, out, settings, seed + 1, say, "validation"), True),
        ("identify", lambda: _identify(robot, out, settings, seed, say), True),
        ("identify_physical", lambda: _identify_physical(robot, out, settings, seed, say),
         False),
        ("validate_fit", lambda: _validate(robot, out, "fit", say), True),
        ("validate", lambda: _validate(robot, out, "validation", say), True),
        ("control_identified",
         lambda: _control(robot, out, settings, seed, say, "identified"), False),
        ("control_zero", lambda: _control(robot, out, settings, seed, say, "zero"), False),
        ("control_comparison", lambda: _control_comparison(robot, out, say), False),
        ("export", lambda: _export(robot, out, say), False),
        ("view", lambda: _views(robot, out, say), False),
    ]
    optional_modules = {"table3": "excite", "control_identified": "control",
                        "control_zero": "control", "export": "export"}
    for index, (name, call, required) in enumerate(plan, start=1):
        module = optional_modules.get(name)
        if module is not None and _stage_function(module, f"run_{module}") is None:
            manifest["stages"][name] = {"status": f"skipped: hubo_arm.stages.{module} "
                                        "is not available", "seconds": 0.0}
            say(f"pipeline [{index}/{len(plan)}] {name}: skipped (no hubo_arm.stages.{module})")
            continue
        needs = {"control_comparison": ("control_identified", "control_zero"),
                 "export": ("identify_physical",)}.get(name, ())
        missing = [k for k in needs if manifest["stages"].get(k, {}).get("status") != "done"]
        if missing:
            manifest["stages"][name] = {"status": f"skipped: {missing[0]} did not run",
                                        "seconds": 0.0}
            say(f"pipeline [{index}/{len(plan)}] {name}: skipped ({missing[0]} did not run)")
            continue
        say(f"pipeline [{index}/{len(plan)}] {name}")
        tic = time.perf_counter()
        try:
            summary = call()
        except Exception as exc:
            if required or not isinstance(exc, (ValueError, OSError, KeyError)):
                raise
            summary = None
            status = f"failed: {str(exc).strip().splitlines()[0] if str(exc).strip() else exc}"
            say(f"pipeline: {name} {status}")
        else:
            status = "done"
            if isinstance(summary, dict) and isinstance(summary.get("skipped"), str):
                status = f"skipped: {summary['skipped']}"
        manifest["stages"][name] = {"status": status, "seconds": time.perf_counter() - tic,
                                    "summary": summary}
    manifest["seconds"] = time.perf_counter() - started
    manifest["report"] = {"markdown": str(stage_path(out, "report_md")),
                          "html": str(stage_path(out, "report_html"))}
    from hubo_arm.cli.common import to_jsonable

    atomic_write_json(stage_path(out, "manifest"), _finite(to_jsonable(manifest)))
    from hubo_arm.report import write_report

    tic = time.perf_counter()
    write_report(out)
    say(f"pipeline: report in {stage_path(out, 'report_md')} and "
        f"{stage_path(out, 'report_html')} ({time.perf_counter() - tic:.1f} s)")
    say(f"pipeline: done in {manifest['seconds']:.1f} s")
    return manifest


def _finite(obj: Any) -> Any:
    """Non-finite floats to None (JSON has no inf or NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj
