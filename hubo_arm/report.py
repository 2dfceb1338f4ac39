"""The run report of a pipeline folder: ``report.md`` and a self-contained ``report.html``.

Every number is read from the stage files: ``pipeline.json``, and ``traj.json``,
``params.json``, the validation reports and the control summaries through their result
types (``hubo_arm.results``), whose fields the report uses; nothing is typed twice. The
report is built once as a list of blocks (headings, paragraphs, tables, images) and
rendered to Markdown (images linked) and HTML (PNG images embedded as base64, no external
resource).
"""

from __future__ import annotations

import base64
import html
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hubo_arm.errors import HuboArmError
from hubo_arm.layout import FILE_STEP, LAYOUT
from hubo_arm.results.control import ControlResult
from hubo_arm.results.excite import ExciteResult, TestTrajectoryResult
from hubo_arm.results.identify import IdentifyResult
from hubo_arm.results.point_to_point import PointToPointResult
from hubo_arm.results.validate import TorqueMetrics, ValidateResult
from identification.estimation.estimators import POORLY_IDENTIFIED_PERCENT, poorly_identified
from identification.io.atomic import atomic_write_text
from identification.io.json_file import read_json_object
from identification.trajectories.point_to_point import KIND as POINT_TO_POINT

CLASS_LABELS = {
    "identifiable": "fully identifiable",
    "combination": "identifiable in linear combinations",
    "unidentifiable": "completely unidentifiable",
}

# Captions of the figures the stages write, by file name (others get their file name).
CAPTIONS = {
    "traj.png": "Optimised excitation trajectory within its limits (paper Fig. 3) and the "
                "particle swarm convergence",
    "table3.png": "The paper's Table III trajectory on our model",
    "torque.png": "Measured and estimated torque",
    "torque_error.png": "Torque estimation error",
    "tracking.png": "Adaptive control: actual and desired joint trajectory (paper Fig. 9)",
    "tracking_error.png": "Adaptive control: tracking error (paper Fig. 10)",
    "torque_comparison.png": "Joint torque, identified start against zero start "
                             "(paper Fig. 11-12)",
    "tracking_error_comparison.png": "Tracking error, identified start against zero start",
    "torques.png": "Adaptive control: joint torque (paper Fig. 11 or 12)",
    "parameters.png": "Adaptive control: parameter estimates over time",
}


def fmt(value: Any) -> str:
    """A number as the report prints it (6 significant digits; '-' for none)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.6g}"
    return str(value)


# ----------------------------------------------------------------------------- blocks


@dataclass
class Heading:
    text: str
    level: int = 2


@dataclass
class Para:
    text: str


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    anchor: str = ""  # an id for tests and links: the HTML table id, a Markdown comment


@dataclass
class Image:
    path: Path  # absolute
    caption: str


@dataclass
class Report:
    root: Path
    blocks: list[Any] = field(default_factory=list)

    def add(self, block: Any) -> None:
        self.blocks.append(block)


def _rel(root: Path, path: Path) -> str:
    return os.path.relpath(path, root).replace(os.sep, "/")


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(report: Report) -> str:
    """The report as Markdown (images as relative links)."""
    out: list[str] = []
    for block in report.blocks:
        if isinstance(block, Heading):
            out.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Para):
            out.append(block.text + "\n")
        elif isinstance(block, Table):
            if block.anchor:
                out.append(f"<!-- table: {block.anchor} -->")
            out.append("| " + " | ".join(_md_cell(h) for h in block.header) + " |")
            out.append("|" + "|".join("---" for _ in block.header) + "|")
            for row in block.rows:
                out.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
            out.append("")
        elif isinstance(block, Image):
            out.append(f"![{block.caption}]({_rel(report.root, block.path)})\n")
            out.append(f"*{block.caption}*\n")
    return "\n".join(out).rstrip() + "\n"


def _inline_md(text: str) -> str:
    """Escape for HTML, keeping `code` spans and [text](link) links of the paragraphs."""
    import re

    escaped = html.escape(text)
    escaped = re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)
    escaped = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", escaped)
    return re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', escaped)


STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1250px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: left; vertical-align: top; }
th { background: #f0f3f6; }
td { font-variant-numeric: tabular-nums; white-space: nowrap; }
td.wrap { white-space: normal; min-width: 14em; }
.scroll { overflow-x: auto; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-style: italic; color: #555; }
code { background: #f3f3f3; padding: 0 3px; }
"""


def _html_cell(text: str) -> str:
    """A table cell; long text may wrap, numbers and short text stay on one line."""
    wrap = ' class="wrap"' if len(text) > 30 else ""
    return f"<td{wrap}>{_inline_md(text)}</td>"


def render_html(report: Report, title: str) -> str:
    """The report as one HTML page with the PNG images embedded (base64)."""
    out = ["<!DOCTYPE html>", "<html>", "<head>", '<meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{STYLE}</style>", "</head>",
           "<body>"]
    for block in report.blocks:
        if isinstance(block, Heading):
            out.append(f"<h{block.level}>{html.escape(block.text)}</h{block.level}>")
        elif isinstance(block, Para):
            out.append(f"<p>{_inline_md(block.text)}</p>")
        elif isinstance(block, Table):
            ident = f' id="{html.escape(block.anchor)}"' if block.anchor else ""
            out.append(f'<div class="scroll"><table{ident}>')
            out.append("<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in block.header)
                       + "</tr>")
            for row in block.rows:
                out.append("<tr>" + "".join(_html_cell(c) for c in row) + "</tr>")
            out.append("</table></div>")
        elif isinstance(block, Image):
            payload = base64.b64encode(block.path.read_bytes()).decode("ascii")
            out.append(f'<figure><img alt="{html.escape(block.caption)}" '
                       f'src="data:image/png;base64,{payload}">'
                       f"<figcaption>{html.escape(block.caption)}</figcaption></figure>")
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- reading


def read_json(path: Path) -> dict[str, Any] | None:
    """The JSON object in ``path``, or None if the file is absent; one-line DataError naming
    the file if it is broken."""
    return read_json_object(path) if path.is_file() else None


def _images(report: Report, folder: Path, captions: dict[str, str] | None = None) -> None:
    if not folder.is_dir():
        return
    order = {name: i for i, name in enumerate(CAPTIONS)}
    for png in sorted(folder.glob("*.png"), key=lambda p: (order.get(p.name, len(order)), p.name)):
        caption = (captions or {}).get(png.name) or CAPTIONS.get(
            png.name, png.stem.replace("_", " "))
        report.add(Image(png, f"{caption} ({_rel(report.root, png)})"))


# ----------------------------------------------------------------------------- sections


# What the report flags (stated in the report beside each table); a poorly identified base
# parameter: identification.estimation.estimators.poorly_identified, params.json's rule.
POOR_NORMALISED_RMS = 0.2  # a joint whose torque error RMS is above 20 % of its torque RMS

SETTING_UNITS = {"period": "s", "target_cond": "", "rate": "Hz", "torque_noise": "N m",
                 "position_noise": "rad", "duration": "s", "hand_mass": "kg",
                 "accel_limit": "rad/s^2", "cutoff": "Hz", "sim_rate": "Hz",
                 "convergence_tol": "rad", "dead_zone": "rad/s"}


def flat_settings(manifest: dict[str, Any]) -> dict[str, Any]:
    """The manifest's settings, one level: ``{"measure": {"rate": 100}}`` -> ``measure.rate``."""
    out: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        else:
            out[prefix] = value

    settings = manifest.get("settings", {})
    walk("", settings if isinstance(settings, dict) else {})
    return out


def _overview(report: Report, manifest: dict[str, Any]) -> None:
    machine = manifest.get("machine", {})
    measure = manifest.get("settings", {}).get("measure", {})
    settings = measure if isinstance(measure, dict) else {}
    if settings.get("torque_noise") or settings.get("position_noise"):
        sensors = (
            f"Simulated measurements with sensor noise (torque {fmt(settings.get('torque_noise'))}"
            f" N m, position {fmt(settings.get('position_noise'))} rad, 1 sigma) and "
            + ("exact" if settings.get("with_derivatives") else "estimated")
            + " velocities and accelerations"
        )
    else:
        sensors = "Noise-free simulated measurements, as in the paper's section V"
    if settings.get("hand_mass"):
        sensors += (
            f"; the true robot carries a {fmt(settings.get('hand_mass'))} kg hand at the palm "
            "centre that the URDF (the nominal model the excitation is planned on) lacks"
        )
    joints = [name for key, name in (("friction", "viscous and Coulomb friction"),
                                     ("friction_offset", "a constant friction offset of "
                                      f"{fmt(settings.get('friction_offset'))} N m"),
                                     ("armature", "the motors' reflected rotor inertia"))
              if settings.get(key)]
    if joints:
        sensors += "; its joints have " + ", ".join(joints) + ", which the URDF lacks too"
    report.add(Para(
        f"Robot **{manifest.get('robot')}** ({len(manifest.get('joint_names', []))} joints: "
        f"{', '.join(manifest.get('joint_names', []))}), seed {manifest.get('seed')}, "
        f"{'quick' if manifest.get('quick') else 'default'} run started "
        f"{manifest.get('started')}, {fmt(manifest.get('seconds'))} s in all on "
        f"{machine.get('cpus')} CPUs ({machine.get('platform')}). {sensors}; the file "
        "paths are relative to this folder."
    ))


@dataclass
class RunFiles:
    """The stage files of a run folder, read through their result types (None: absent, or
    its step did not finish in this run: see ``current_layout``)."""

    root: Path
    layout: dict[str, str]
    trajectory: ExciteResult | None
    table3: ExciteResult | None
    test_trajectory: TestTrajectoryResult | PointToPointResult | None
    params: IdentifyResult | None
    physical: IdentifyResult | None
    fit: ValidateResult | None
    validation: ValidateResult | None
    control: dict[str, ControlResult]  # by start: identified, zero

    @classmethod
    def read(cls, root: Path, layout: dict[str, str]) -> RunFiles:
        def path(key: str) -> Path:
            return root / layout[key]

        control = {init: ControlResult.read_if_present(path(f"control_{init}") / "summary.json")
                   for init in ("identified", "zero")}
        return cls(
            root, layout,
            trajectory=ExciteResult.read_if_present(path("trajectory")),
            table3=ExciteResult.read_if_present(path("table3")),
            test_trajectory=_validation_motion(path("validation_trajectory")),
            params=IdentifyResult.read_if_present(path("params")),
            physical=IdentifyResult.read_if_present(path("physical_params")),
            fit=ValidateResult.read_if_present(path("fit_report")),
            validation=ValidateResult.read_if_present(path("validation_report")),
            control={k: v for k, v in control.items() if v is not None},
        )


def _key_results(report: Report, files: RunFiles) -> None:
    """One table of the headline numbers, each with the file it comes from."""
    rows: list[list[str]] = []
    layout = files.layout

    def add(label: str, value: Any, unit: str, key: str) -> None:
        if value is not None:
            rows.append([label, fmt(value), unit, f"`{layout[key]}`"])

    if files.trajectory is not None:
        add("condition number, our excitation trajectory", files.trajectory.criterion_value,
            "", "trajectory")
    if files.table3 is not None:
        add("condition number, the paper's Table III trajectory on our model",
            files.table3.criterion_value, "", "table3")
    if files.params is not None:
        add("base parameters (of the standard columns)", files.params.n_base,
            f"of {len(files.params.column_names)}", "params")
    if files.validation is not None:
        overall = files.validation.overall
        add("torque error RMS on the test trajectory", overall.rms_error, "N m",
            "validation_report")
        add("torque error max on the test trajectory", overall.max_error, "N m",
            "validation_report")
        outside = (files.validation.model.state_range or {}).get("share_outside")
        if outside is not None:  # a score there measures extrapolation
            add("test trajectory rows outside the identified states", 100 * outside, "%",
                "validation_report")
    for init, summary in files.control.items():
        source = f"`{layout[f'control_{init}']}/summary.json`"
        rows.append([f"control, {init} start: convergence time", "not within the run"
                     if summary.convergence_time is None else fmt(summary.convergence_time),
                     "s", source])
        if summary.parameter_error.final is not None:
            rows.append([f"control, {init} start: model torque error at the end",
                         fmt(summary.parameter_error.final), "N m", source])
        rows += _control_limit_rows(summary, init, source)
    if rows:
        report.add(Heading("Key results"))
        report.add(Table(["quantity", "value", "unit", "from"], rows, anchor="key-results"))


def _control_limit_rows(summary: ControlResult, init: str, source: str) -> list[list[str]]:
    """Key-result rows of one control run: torque saturation and joint-limit violations,
    each followed by a warning row when it is not zero."""
    saturated = summary.saturation_total
    rows = [[f"control, {init} start: torque saturation", fmt(saturated),
             "controller steps x joints", source]]
    if saturated:
        joints = {k: v for k, v in summary.saturation_count.items() if v}
        rows.append([f"WARNING: control, {init} start: the torque saturates",
                     ", ".join(f"{k} {v}" for k, v in joints.items()), "steps", source])
    limits = summary.limit_violations
    if limits is not None:
        rows.append([f"control, {init} start: joint limit violations", fmt(limits.total),
                     "joint-steps", source])
        if limits.total:
            rows.append([f"WARNING: control, {init} start: joint limits violated",
                         limits.message + (" (run stopped there)" if limits.stopped else ""),
                         "", source])
    return rows


def _run_details(report: Report, manifest: dict[str, Any], layout: dict[str, str]) -> None:
    report.add(Heading("Run details"))
    report.add(Para(
        "Every stage can be re-run alone on the files of the one before with its "
        "`hubo-arm <stage>` subcommand."
    ))
    versions = _software_versions(report.root, layout)
    if len(versions) == 1:
        report.add(Para(f"Written by {next(iter(versions))}."))
    rows = []
    for name, entry in manifest.get("stages", {}).items():
        seconds = entry.get("seconds")
        rows.append([name, entry.get("status", "-"),
                     "-" if seconds is None else f"{seconds:.2f}"])
    report.add(Table(["stage", "status", "wall time (s)"], rows, anchor="stages"))
    settings = flat_settings(manifest)
    report.add(Table(["setting", "value", "unit"],
                     [[k, fmt(v), SETTING_UNITS.get(k.rsplit(".", 1)[-1], "")]
                      for k, v in settings.items()], anchor="settings"))
    report.add(Table(["file", "path"], [[k, f"`{v}`"] for k, v in layout.items()
                                        if (report.root / v).exists()], anchor="files"))


def _validation_motion(path: Path) -> TestTrajectoryResult | PointToPointResult | None:
    """The pipeline's validation motion: a random test trajectory or, when no random draw
    was feasible, a point-to-point motion (None: no file)."""
    if not path.is_file():
        return None
    if read_json_object(path, "validation trajectory").get("kind") == POINT_TO_POINT:
        return PointToPointResult.read(path)
    return TestTrajectoryResult.read(path)


def _trajectory_row(label: str, key: str, layout: dict[str, str],
                    record: ExciteResult | TestTrajectoryResult | PointToPointResult
                    ) -> list[str]:
    if isinstance(record, PointToPointResult):
        return [label.replace("(random)", "(point-to-point)"), f"`{layout[key]}`", "-", "-",
                "-", fmt(bool(record.verification.get("feasible")))]
    return [label, f"`{layout[key]}`", record.criterion, fmt(record.criterion_value),
            fmt(getattr(record, "criterion_value_identification_rate", None)),
            fmt(record.feasible)]


def _distance_table(report: Report, collision: dict[str, Any]) -> None:
    """The distance constraint of traj.json (its ``collision`` record) as a table."""
    closest = collision.get("closest") or {}
    excluded = ", ".join(" / ".join(e.get("pair", [])) for e in collision.get("excluded", [])
                         if e.get("reason", "").startswith("in contact"))
    obstacles = ", ".join(o.get("name", "?") for o in collision.get("obstacles", []))
    pair = " / ".join(closest.get("pair", [])) or "-"
    report.add(Table(["distance constraint", "value"], [
        ["minimum distance (m)", fmt(collision.get("min_distance"))],
        ["pairs checked", fmt(len(collision.get("pairs", [])))],
        ["obstacles", obstacles or "none"],
        ["closest approach (m)", fmt(closest.get("distance"))],
        ["closest pair, time (s)", f"{pair}, {fmt(closest.get('time'))}"],
        ["excluded (in contact at the neutral pose)", excluded or "none"],
    ], anchor="distance-constraint"))


def _excitation(report: Report, files: RunFiles) -> None:
    traj, layout = files.trajectory, files.layout
    if traj is None:
        return
    report.add(Heading("Exciting trajectory"))
    rows = [_trajectory_row("ours (PSO)", "trajectory", layout, traj)]
    if files.table3 is not None:
        rows.append(_trajectory_row("paper Table III", "table3", layout, files.table3))
    if files.test_trajectory is not None:
        rows.append(_trajectory_row("test trajectory (random)", "validation_trajectory", layout,
                                    files.test_trajectory))
    report.add(Para(
        f"Fourier series of {traj.harmonics} harmonics, fundamental "
        f"{fmt(traj.omega_f)} rad/s. Condition number of the base-parameter "
        "regressor on our model (the paper stops its swarm below 130); "
        "'feasible' means every position, velocity, acceleration and torque limit holds "
        "on the dense check grid."
    ))
    report.add(Table(["trajectory", "file", "criterion", "value (optimisation grid)",
                      "value (identification rate)", "feasible"], rows,
                     anchor="condition-numbers"))
    if isinstance(traj.collision, dict):
        _distance_table(report, traj.collision)
    _images(report, files.root / layout["excite_plots"])


def _parameters(report: Report, files: RunFiles) -> None:
    params, layout = files.params, files.layout
    if params is None:
        return
    report.add(Heading("Identified base parameters"))
    report.add(Para(
        f"Method `{params.method}` on {params.n_samples} samples "
        f"(`{layout['params']}`): {params.n_base} base parameters out of "
        f"{len(params.column_names)} columns, condition number of the base "
        f"regressor {fmt(params.condition_number)}. The class is the paper's "
        "(section III.E): a fully identifiable column, or the independent column of a linear "
        "combination; the expression is the combination of standard parameters the value "
        "stands for (SI units: kg, kg m, kg m^2)."
    ))
    rows, poor = [], []
    for i, entry in enumerate(params.base_parameters, start=1):
        error = None if entry.true_value is None else entry.value - entry.true_value
        relative = entry.relative_std_percent
        flag = ""
        if poorly_identified(relative):
            flag = "poorly identified"
            poor.append(entry.name)
        rows.append([str(i), entry.name,
                     CLASS_LABELS.get(params.classification.get(entry.name, ""), "-"),
                     entry.expression, fmt(entry.value), fmt(entry.std), fmt(relative),
                     fmt(entry.true_value), fmt(error), flag])
    report.add(Para(
        f"Flagged 'poorly identified' (as in `{files.layout['params']}`): a relative standard "
        f"deviation above {POORLY_IDENTIFIED_PERCENT:g} % (or none), the value within two "
        f"standard deviations of zero: {len(poor)} of {params.n_base} base parameters"
        + (f" ({', '.join(poor)}). Their values are small against their uncertainty: the "
           "data barely see them, and a model built on them should not rely on them."
           if poor else ".")
    ))
    report.add(Table(["#", "name", "class", "expression", "value", "std",
                      "relative std (%)", "true value", "error", "flag"], rows,
                     anchor="base-parameters"))
    inertia = params.joint_inertia
    if isinstance(inertia, dict) and inertia.get("poses"):
        bad = inertia.get("not_positive_definite") or 0
        report.add(Para(
            f"Joint-space inertia M(q) of this estimate at {inertia['poses']} poses of the "
            f"log: least eigenvalue {fmt(inertia.get('least_eigenvalue'))} kg m^2"
            + (f", not positive definite at {bad} of them (mostly joint "
               f"`{inertia.get('joint')}`; "
               + ("the data ask for it: model error no rigid body has" if inertia.get(
                   "determined") else "a direction the data do not determine")
               + "): it predicts torques, but cannot be simulated." if bad else
               ": positive definite at every one, so the model can be simulated.")))
    groups: dict[str, list[str]] = {key: [] for key in CLASS_LABELS}
    for name in params.column_names:
        groups.setdefault(params.classification.get(name, "unknown"), []).append(name)
    report.add(Table(["class", "count", "columns"],
                     [[CLASS_LABELS.get(k, k), str(len(v)), ", ".join(v)]
                      for k, v in groups.items()], anchor="classification"))


def _poor_fit(metrics: TorqueMetrics) -> str:
    value = metrics.normalised_rms
    return "poor fit" if value is not None and value > POOR_NORMALISED_RMS else ""


VALIDATION_HEADER = ["RMS error (N m)", "normalised RMS", "max error (N m)",
                     "variance explained", "flag"]


def _metric_cells(m: TorqueMetrics) -> list[str]:
    return [fmt(m.rms_error), fmt(m.normalised_rms), fmt(m.max_error),
            fmt(m.variance_explained), _poor_fit(m)]


def _validation(report: Report, files: RunFiles) -> None:
    layout = files.layout
    present = [(key, label, result, layout[path], layout[plots])
               for key, label, result, path, plots in (
                   ("fit", "excitation data (the fit)", files.fit, "fit_report", "fit_plots"),
                   ("validation", "test trajectory (new data)", files.validation,
                    "validation_report", "validation_plots"))
               if result is not None]
    if not present:
        return
    report.add(Heading("Torque estimation and validation"))
    report.add(Para(
        "Predicted (identified parameters) against measured joint torque, on every logged "
        "row (stale repeats of the row before dropped) with validate's own state estimate, "
        "the same for every model: RMS error and maximum error in N m, normalised RMS "
        "(error RMS / measured torque RMS) and the fraction of the measured torque's "
        "variance explained (1 - error energy / the energy of the torque about its mean); "
        "'all' pools the joints. The paper reports errors below 5e-7 N m on noise-free "
        "simulated data."
    ))
    report.add(Para(
        f"Flagged 'poor fit': a normalised RMS above {POOR_NORMALISED_RMS:g} (the error is "
        "more than a fifth of the joint's torque). On a light wrist joint this can be "
        "sensor noise against a small torque rather than a wrong model: compare the RMS "
        "error with the torque noise."
    ))
    for key, label, result, path, folder in present:
        report.add(Heading(f"On the {label}", level=3))
        data = result.data if isinstance(result.data, str) else result.data[0]
        states = result.states
        how = (f"estimated at {fmt(states.get('cutoff_hz'))} Hz"
               if states.get("derivatives") == "estimated"
               else f"{states.get('derivatives')} (as logged)")
        report.add(Para(f"`{path}`: {result.n_samples} samples of "
                        f"`{_rel(files.root, Path(data)) if data else '-'}`, states {how}."))
        ranges = [(m.name, m.state_range) for m in result.models
                  if m.state_range and "share_outside" in m.state_range]
        if ranges:
            report.add(Para(
                "Rows where some joint is outside the positions and velocities the model was "
                "identified on (there its prediction is an extrapolation): " + ", ".join(
                    f"{100 * r['share_outside']:.1f} %" + ("" if len(ranges) == 1 else f" ({name})")
                    for name, r in ranges) + "."))
        if len(result.models) > 1:
            rows = [[m.name, *_metric_cells(m.overall)] for m in result.models]
            report.add(Table(["model (all joints)", *VALIDATION_HEADER], rows,
                             anchor=f"validation-{key}-models"))
        units = (result.effort_units or {}).get("joints")  # an arm with N and N m joints
        if units:
            report.add(Para("Joints in N m and in N: each joint's RMS and max error is in its "
                            "own unit (beside its name); 'all' pools the normalised RMS and "
                            "the variance explained, and the RMS and max error per unit."))
        for model in result.models:
            rows = [[f"{name} ({units[name]})" if units else name, *_metric_cells(m)]
                    for name, m in model.joints.items()]
            rows.append(["all", *_metric_cells(model.overall)])
            rows += [[f"all in {unit}", *_metric_cells(m)]
                     for unit, m in (model.overall_by_unit or {}).items() if m is not None]
            suffix = "" if len(result.models) == 1 else f"-{model.name}"
            title = "joint" if len(result.models) == 1 else f"joint ({model.name})"
            header = [h.replace(" (N m)", "") for h in VALIDATION_HEADER] if units \
                else VALIDATION_HEADER
            report.add(Table([title, *header], rows, anchor=f"validation-{key}{suffix}"))
        figures = ("Fig. 4", "Fig. 5") if key == "fit" else ("Fig. 6", "Fig. 7")
        _images(report, files.root / folder, {
            "torque.png": f"Measured and estimated torque (paper {figures[0]})",
            "torque_error.png": f"Torque estimation error (paper {figures[1]})"})


# Per-joint metrics of a control summary: field -> (label, unit).
CONTROL_JOINT_METRICS = {
    "tracking_rms_first_s": ("tracking error RMS, first 1 s", "rad"),
    "tracking_rms_last_s": ("tracking error RMS, last 1 s", "rad"),
    "tracking_max_last_s": ("tracking error max, last 1 s", "rad"),
    "peak_torque": ("peak |torque|", "N m"),
    "rms_torque": ("torque RMS", "N m"),
    "saturation_count": ("torque saturation", "steps"),
    "limit_violations.position": ("states outside the position range", "steps"),
    "limit_violations.velocity": ("states over the speed limit", "steps"),
}
CONTROL_SCALARS = {
    "convergence_time": ("convergence time (tracking error norm below tolerance)", "s"),
    "convergence_tolerance": ("convergence tolerance", "rad"),
    "saturation_total": ("torque saturation, all joints", "steps"),
    "parameter_error.initial": ("model torque error at start", "N m"),
    "parameter_error.final": ("model torque error at end", "N m"),
    "limit_violations.total": ("joint limit violations, all joints", "joint-steps"),
    "limit_violations.message": ("first joint limit violation", ""),
    "settings.duration": ("duration", "s"),
    "settings.adaptation": ("adaptation law", ""),
    "settings.gains": ("gains", ""),
    "settings.loop_gain": ("largest eig(M^-1 K_D) T (stable below 2)", ""),
    "settings.plant.description": ("plant", ""),
    "settings.kd_capped": ("K_D capped for loop stability", ""),
}


def field_at(record: Any, dotted: str) -> Any:
    """The field of a result at a dotted path (``settings.plant.description``), None when
    a part is absent."""
    value = record
    for part in dotted.split("."):
        value = getattr(value, part, None)
        if value is None:
            return None
    return value


def _control_paragraph(first: ControlResult) -> str:
    settings = first.settings
    how = [f"{settings.adaptation} adaptation",
           "gains from the model's inertia at the control rate" if settings.gains == "rule"
           else "the preset gains"]
    return ("The adaptive controller tracks the desired trajectory (the paper's eq. 62 on "
            "HUBO), once starting from the identified parameters and once from zero parameters "
            f"(paper section V.D), with {' and '.join(how)}; plant: "
            f"{settings.plant.description}. Numbers from `control/<start>/summary.json`; "
            f"model torque error: {first.parameter_error.metric}.")


def _control(report: Report, files: RunFiles) -> None:
    summaries, layout = files.control, files.layout
    if not summaries:
        return
    starts = list(summaries)
    report.add(Heading("Recursive adaptive control"))
    report.add(Para(_control_paragraph(summaries[starts[0]])))
    rows = []
    for key, (label, unit) in CONTROL_SCALARS.items():
        values = [field_at(summaries[k], key) for k in starts]
        if key == "convergence_time":
            cells = ["not within the run" if v is None else fmt(v) for v in values]
        elif all(v is None for v in values):
            continue
        else:
            cells = [fmt(v) for v in values]
        rows.append([label, unit, *cells])
    report.add(Table(["metric", "unit", *[f"{k} start" for k in starts]], rows,
                     anchor="control"))
    for key, (label, unit) in CONTROL_JOINT_METRICS.items():
        per_start = [field_at(summaries[k], key) for k in starts]
        if not all(isinstance(v, dict) for v in per_start):
            continue
        rows = [[j, *[fmt(v.get(j)) for v in per_start]] for j in per_start[0]]
        report.add(Table([f"joint: {label} ({unit})", *[f"{k} start" for k in starts]], rows,
                         anchor=f"control-{key}"))
    for key in ("control_comparison_plot", "control_tracking_comparison_plot"):
        png = files.root / layout[key]
        if png.is_file():
            report.add(Image(png, f"{CAPTIONS.get(png.name, png.stem)} ({layout[key]})"))
    for init in starts:
        report.add(Heading(f"{init.capitalize()} start", level=3))
        _images(report, files.root / layout[f"control_{init}"])


def _export(report: Report, files: RunFiles, manifest: dict[str, Any]) -> None:
    layout, physical = files.layout, files.physical
    if not (files.root / layout["export"]).is_file() or physical is None:
        return
    summary = (manifest.get("stages", {}).get("export") or {}).get("summary") or {}
    report.add(Heading("Exported model"))
    report.add(Para(
        f"`{layout['export']}`: the robot's URDF with a physically consistent estimate "
        f"(`{layout['physical_params']}`, method `{physical.method}`: positive masses, "
        "valid inertias; the base estimate above sets the unidentifiable parameters to "
        "zero, which no URDF can hold). The data fix only the base parameters; the rest "
        "comes from a prior toward the robot's nominal (URDF) model. Reloaded in Pinocchio, "
        "the URDF's parameters differ from the estimate by "
        f"{fmt(summary.get('reload_relative_difference'))} (relative)."
    ))
    joints = list(physical.joint_names)
    nominal = _nominal_links(physical.robot, joints)
    rows = []
    for i, link in enumerate(physical.links or []):
        joint = joints[i] if i < len(joints) else str(link.get("link"))
        com = link.get("com") or []
        mass, com_nominal = nominal[i] if i < len(nominal) else (None, [])
        rows.append([joint, fmt(mass), fmt(link.get("mass")),
                     ", ".join(fmt(c) for c in com_nominal) or "-",
                     ", ".join(fmt(c) for c in com), fmt(link.get("consistent"))])
    if rows:
        report.add(Para("Nominal (the URDF) beside identified: a mass that grew is what "
                        "the URDF lacks, such as a hand at the wrist."))
        report.add(Table(["joint (link it moves)", "nominal mass (kg)", "mass (kg)",
                          "nominal CoM x, y, z (m)", "CoM x, y, z (m)",
                          "physically consistent"], rows, anchor="export"))


def _plausibility(report: Report, files: RunFiles) -> None:
    """Per link of the physical estimate: its mass against the prior's (the URDF's), its
    centre of mass against the link's extent, the flags; and the total moving mass."""
    physical, layout = files.physical, files.layout
    check = None if physical is None else physical.plausibility
    if not isinstance(check, dict) or not check.get("links"):
        return
    low, high = check.get("mass_ratio_range") or (None, None)
    report.add(Heading("Plausibility of the physical estimate"))
    report.add(Para(
        f"`{layout['physical_params']}` against the prior (the robot's URDF): a link whose "
        f"mass is outside {fmt(low)}x-{fmt(high)}x of the prior's, a centre of mass more than "
        f"{fmt(100 * (check.get('com_margin') or 0))} % of the link's extent (its diagonal) "
        f"outside it, or a total moving mass off by more than "
        f"{fmt(100 * (check.get('total_mass_tolerance') or 0))} % is flagged. A flag is a "
        "warning, not a refusal: physically consistent bodies that no robot of this shape "
        "has, in directions the data barely see. Identify on several runs (they predict "
        "each other when the weight of the prior is chosen) or give `--prior-weight`."))
    filled = (physical.estimator or {}).get("prior_from_geometry") if physical else None
    if isinstance(filled, dict) and filled.get("links"):
        from identification.physical.missing_prior import describe

        text = describe(filled)
        report.add(Para(f"{text[0].upper()}{text[1:]} (`estimator.prior_from_geometry`); "
                        "their masses are judged against it."))
    rows = []
    for link in check["links"]:
        extent = (f"{link.get('extent_source', '-')}, diagonal "
                  f"{fmt(_diagonal(link.get('extent_lower'), link.get('extent_upper')))} m")
        rows.append([f"{link.get('link')} ({link.get('joint')})", fmt(link.get("prior_mass")),
                     fmt(link.get("mass")), fmt(link.get("mass_ratio")),
                     fmt(link.get("com_outside")), extent,
                     "; ".join(flag.split(": ", 1)[-1] for flag in link.get("flags") or [])
                     or "-"])
    error = check.get("total_mass_error")
    rows.append(["total moving mass", fmt(check.get("prior_total_mass")),
                 fmt(check.get("total_mass")), "-",
                 "-", "-", f"{fmt(None if error is None else 100 * error)} % from the prior"
                 + (" (flagged)" if any(f.startswith("total") for f in check["flags"]) else "")])
    report.add(Table(["link (joint)", "prior mass (kg)", "mass (kg)", "mass / prior",
                      "CoM outside its extent (m)", "extent (joint frame)", "flags"], rows,
                     anchor="plausibility"))


def _diagonal(lower: Any, upper: Any) -> float | None:
    """Length of a box's diagonal (m), None when the corners are not given."""
    try:
        return float(math.dist(lower, upper))
    except (TypeError, ValueError):
        return None


def _nominal_links(robot_name: Any, joints: list[str]) -> list[tuple[float, list[float]]]:
    """Mass (kg) and CoM (m, joint frame) of each moving link in the robot's URDF, or []."""
    if not isinstance(robot_name, str) or not joints:
        return []
    try:
        from hubo_arm.robot import load_robot

        model = load_robot(robot_name, joints=list(joints)).model
    except (ValueError, OSError):
        return []
    return [(float(model.inertias[j].mass), [float(c) for c in model.inertias[j].lever])
            for j in range(1, model.njoints)]


def _provenance(report: Report, root: Path, layout: dict[str, str]) -> None:
    """A warning for every stage file whose recorded inputs changed since it was written."""
    from identification.io.provenance import stale_inputs

    rows = []
    for rel in layout.values():
        path = root / rel
        if path.suffix != ".json" or not path.is_file():
            continue
        data = read_json(path)
        if isinstance(data, dict):
            stale = stale_inputs(data.get("inputs"), base=root)
            if stale:
                rows.append([f"`{rel}`", ", ".join(f"`{s}`" for s in stale)])
    if rows:
        report.add(Heading("Warning: files that no longer belong together"))
        report.add(Para("These files record inputs that changed or vanished after they were "
                        "written (a stage was re-run, or its files edited): their numbers may "
                        "mix runs. Re-run the pipeline into a fresh folder."))
        report.add(Table(["file", "changed inputs"], rows, anchor="stale-files"))


def _software_versions(root: Path, layout: dict[str, str]) -> dict[str, list[str]]:
    """The stage files of the run by the versions that wrote them (their ``software``, as
    text), in layout order; files without the record are left out."""
    seen: dict[str, list[str]] = {}
    for rel in layout.values():
        data = read_json(root / rel) if rel.endswith(".json") and (root / rel).is_file() else None
        software = data.get("software") if isinstance(data, dict) else None
        if isinstance(software, dict):
            text = ", ".join(f"{k} {v}" for k, v in software.items())
            seen.setdefault(text, []).append(rel)
    return seen


def _mixed_software(report: Report, root: Path, layout: dict[str, str]) -> None:
    """A warning when the stage files were written by different versions (a stage re-run
    elsewhere: its numbers may differ in the last digits)."""
    seen = _software_versions(root, layout)
    if len(seen) > 1:
        report.add(Heading("Warning: stage files written by different software"))
        report.add(Table(["versions", "files"], [
            [versions, ", ".join(f"`{f}`" for f in files)] for versions, files in seen.items()],
            anchor="software"))


def _viewer(report: Report, root: Path, layout: dict[str, str]) -> None:
    pages = [(k, layout[k]) for k in ("view_excitation", "view_control")
             if (root / layout[k]).is_file()]
    if not pages:
        return
    report.add(Heading("3-D animations"))
    report.add(Para("Self-contained Meshcat pages (open in a browser, no server needed): "
                    + ", ".join(f"[{p}]({p})" for _, p in pages)
                    + ". Live viewer, from this folder: "
                      "`hubo-arm view --trajectory excite/traj.json` or "
                      "`hubo-arm view --run control/identified`."))


def current_layout(manifest: dict[str, Any]) -> dict[str, str]:
    """The run's layout with the files of stages that did not finish pointed at nothing."""
    layout = {**LAYOUT, **manifest.get("layout", {})}
    stages = manifest.get("stages", {})
    for key, stage in FILE_STEP.items():
        if stage in stages and stages[stage].get("status") != "done":
            layout[key] = f".not-run/{key}"  # never created: reads as absent
    return layout


SELECTION_PLOT = "settings_selection.png"  # beside report.md, drawn by write_report


def _settings_selection(report: Report, files: RunFiles) -> None:
    """The settings identify chose by cross-validation: per setting the candidates and
    their scores, and the figure of the scores."""
    params = files.params
    record = None if params is None else params.settings_selection
    if record is None:
        return
    report.add(Heading("Settings chosen by cross-validation"))
    report.add(Para(
        f"identify chose its settings on the identification log itself: {record.folds} folds "
        f"({record.blocks}), each fitted ({record.method}) on the other blocks and scored on "
        f"the left-out one by the {record.metric}."))
    rows = []
    for c in record.choices:
        tried = ", ".join(f"{v if isinstance(v, str) else fmt(v)}: {fmt(s)}"
                          for v, s in zip(c.candidates, c.scores, strict=True))
        rows.append([c.setting, fmt(c.chosen), c.source, tried or "-"])
    report.add(Table(["setting", "chosen", "how", "candidates: score"], rows,
                     anchor="settings-selection"))
    plot = report.root / SELECTION_PLOT
    if plot.is_file():
        report.add(Image(plot, f"Cross-validated score against the candidates ({SELECTION_PLOT})"))


def draw_selection_plot(root: Path, files: RunFiles) -> None:
    """Draw (or remove) the figure of the settings selection beside the report."""
    plot = root / SELECTION_PLOT
    record = None if files.params is None else files.params.settings_selection
    if record is None:
        plot.unlink(missing_ok=True)
        return
    from hubo_arm.plots import save_figure
    from hubo_arm.plots.identification import settings_selection_figure

    save_figure(settings_selection_figure(record.choices), plot)


def build_report(out_dir: str | os.PathLike) -> Report:
    """The report blocks of the pipeline folder ``out_dir`` (needs ``pipeline.json``)."""
    root = Path(out_dir).resolve()
    manifest = read_json(root / LAYOUT["manifest"])
    if manifest is None:
        raise HuboArmError(f"{root / LAYOUT['manifest']}: not found (run 'hubo-arm pipeline')")
    layout = current_layout(manifest)
    report = Report(root)
    report.add(Heading(f"hubo-arm run report: {manifest.get('robot')}", level=1))
    _overview(report, manifest)
    status = manifest.get("status", "done")
    if status != "done":
        report.add(Heading("Warning: this run did not finish"))
        report.add(Para(f"`pipeline.json` says the run is '{status}': the folder may hold files "
                        "of this run beside files of an earlier one. Re-run the pipeline."))
    _provenance(report, root, layout)
    _mixed_software(report, root, layout)
    files = RunFiles.read(root, layout)
    _key_results(report, files)
    _excitation(report, files)
    _parameters(report, files)
    _settings_selection(report, files)
    _validation(report, files)
    _control(report, files)
    _plausibility(report, files)
    _export(report, files, manifest)
    _viewer(report, root, layout)
    _run_details(report, manifest, layout)
    return report


def write_report(out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` into ``out_dir`` (and the settings
    selection's figure beside them); returns their paths."""
    root = Path(out_dir).resolve()
    manifest = read_json(root / LAYOUT["manifest"])
    if manifest is not None:
        draw_selection_plot(root, RunFiles.read(root, current_layout(manifest)))
    report = build_report(out_dir)
    title = report.blocks[0].text
    md = atomic_write_text(report.root / LAYOUT["report_md"], render_markdown(report))
    page = atomic_write_text(report.root / LAYOUT["report_html"], render_html(report, title))
    return md, page
