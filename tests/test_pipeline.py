"""The pipeline end to end (``--quick``): every artefact, and the report's numbers
parsed back and compared with the stage files they come from."""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from hubo_arm.cli import main
from hubo_arm.pipeline import LAYOUT, run_pipeline
from hubo_arm.report import CLASS_LABELS, POOR_NORMALISED_RMS
from hubo_arm.viewer import unpack_commands
from tests.conftest import named_robot

REL = 1e-5  # the report prints 6 significant digits


@pytest.fixture(scope="module")
def run(tmp_path_factory, hubo):
    """One quick pipeline run shared by the tests of this module."""
    out = tmp_path_factory.mktemp("pipeline")
    messages: list[str] = []
    manifest = run_pipeline(hubo, out, quick=True, seed=0, progress=messages.append)
    return out, manifest, messages


def load(out: Path, key: str) -> dict:
    return json.loads((out / LAYOUT[key]).read_text())


def md_tables(text: str) -> dict[str, list[list[str]]]:
    """Markdown tables by their ``<!-- table: id -->`` marker: rows of cells (header first)."""
    tables: dict[str, list[list[str]]] = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        match = re.fullmatch(r"<!-- table: (\S+) -->", line)
        if not match:
            continue
        rows = []
        for row in lines[i + 1 :]:
            if not row.startswith("|"):
                break
            if re.fullmatch(r"\|(---\|)+", row):
                continue
            cells = re.split(r"(?<!\\)\|", row.strip()[1:-1])
            rows.append([c.strip().replace("\\|", "|") for c in cells])
        tables[match.group(1)] = rows
    return tables


class _HtmlTables(HTMLParser):
    """Tables by id and image sources of an HTML page."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.images: list[str] = []
        self._table: str | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "table":
            self._table = attrs.get("id", f"anonymous-{len(self.tables)}")
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._table is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(attrs.get("src", ""))

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._table is not None:
            self.tables[self._table][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def number(cell: str) -> float | None:
    return None if cell == "-" else float(cell)


def close(cell: str, value) -> bool:
    if value is None:
        return cell == "-"
    return bool(np.isclose(float(cell), float(value), rtol=REL, atol=0.0))


# ----------------------------------------------------------------------------- artefacts


def test_every_stage_ran_and_wrote_its_files(run):
    out, manifest, messages = run
    stages = manifest["stages"]
    for name, entry in stages.items():
        if name == "export":
            assert entry["status"] == "done" or entry["status"].startswith("skipped")
        else:
            assert entry["status"] == "done", (name, entry["status"])
    assert json.loads((out / LAYOUT["manifest"]).read_text())["stages"].keys() == stages.keys()
    expected = [k for k in LAYOUT if k != "export" or stages["export"]["status"] == "done"]
    missing = [LAYOUT[k] for k in expected if not (out / LAYOUT[k]).exists()]
    assert missing == []
    assert any("pipeline [1/" in m for m in messages)  # progress is reported


def test_trajectory_files_are_loadable_and_within_limits(run, hubo):
    from identification.trajectories.fourier import load_trajectory

    out, _, _ = run
    for key in ("trajectory", "validation_trajectory", "table3"):
        trajectory, data = load_trajectory(out / LAYOUT[key])
        assert data["joint_names"] == hubo.joint_names
        assert data["margins"]["feasible"] in (True, False)
        if key != "table3":
            t = np.linspace(0, trajectory.period, 400)
            q = trajectory.evaluate(t)[0]
            assert np.all(q >= hubo.q_exc_lower - 1e-9) and np.all(q <= hubo.q_exc_upper + 1e-9)
    ours = load(out, "trajectory")
    test = load(out, "validation_trajectory")
    assert ours["a"] != test["a"]  # the test trajectory is another one


def test_data_files_have_the_contract_columns(run, hubo):
    out, _, _ = run
    for key in ("excitation_data", "validation_data"):
        with open(out / LAYOUT[key], newline="") as handle:
            reader = csv.reader(handle)
            header = next(reader)
            rows = [list(map(float, r)) for r in reader]
        for prefix in ("q_", "tau_"):
            assert [f"{prefix}{j}" for j in hubo.joint_names] == [
                h for h in header if h.startswith(prefix)]
        assert header[0] == "t" and len(rows) > 10
        assert np.all(np.isfinite(np.array(rows)))


def test_params_and_validation_reports_are_consistent(run, hubo):
    out, _, _ = run
    params = load(out, "params")
    assert params["joint_names"] == hubo.joint_names
    assert len(params["base_parameters"]) == len(params["base_indices"])
    for key in ("fit_report", "validation_report"):
        report = load(out, key)
        assert set(report["joints"]) == set(hubo.joint_names)
        assert report["overall"]["rms_error"] >= 0


def test_control_runs_and_pngs(run, hubo):
    out, _, _ = run
    for init in ("identified", "zero"):
        folder = out / LAYOUT[f"control_{init}"]
        with np.load(folder / "control.npz") as npz:
            for key in ("t", "q", "q_d", "qd", "tau", "theta_hat", "s"):
                assert key in npz.files
            assert npz["q"].shape == (npz["t"].size, hubo.nv)
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["settings"]["init"] == init
    pngs = sorted(out.rglob("*.png"))
    assert len(pngs) >= 10
    for png in pngs:
        image = mpimg.imread(png)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
        assert np.ptp(image[..., :3]) > 0.2  # not a blank figure


def test_view_pages_animate_the_excitation_and_the_control_run(run, hubo):
    out, _, _ = run
    for key in ("view_excitation", "view_control"):
        commands = unpack_commands((out / LAYOUT[key]).read_text())
        objects = {c["path"] for c in commands if c["type"] == "set_object"}
        for geometry in hubo.visual_model.geometryObjects:
            assert f"/meshcat/pinocchio/visuals/{geometry.name}" in objects
        animation = [c for c in commands if c["type"] == "set_animation"]
        assert len(animation) == 1 and len(animation[0]["animations"]) == hubo.visual_model.ngeoms


# ----------------------------------------------------------------------------- the report


def test_report_condition_numbers_come_from_the_trajectory_files(run):
    out, _, _ = run
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["condition-numbers"]
    by_file = {row[1].strip("`"): row for row in rows[1:]}
    header = rows[0]
    value_col = header.index("value (optimisation grid)")
    for key in ("trajectory", "table3", "validation_trajectory"):
        row = by_file[LAYOUT[key]]
        assert close(row[value_col], load(out, key)["criterion_value"]), key
    # Table III's value is also the one the excite stage computed beside ours.
    table3 = load(out, "trajectory")["paper_table3"]["criteria"]["cond"]
    assert close(by_file[LAYOUT["table3"]][value_col], table3)


def test_report_base_parameters_come_from_params_json(run):
    out, _, _ = run
    params = load(out, "params")
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["base-parameters"]
    header, body = rows[0], rows[1:]
    assert len(body) == len(params["base_parameters"])
    col = {name: header.index(name) for name in
           ("name", "class", "expression", "value", "std", "relative std (%)", "true value")}
    for row, entry in zip(body, params["base_parameters"], strict=True):
        assert row[col["name"]] == entry["name"]
        assert row[col["expression"]] == entry["expression"]
        assert row[col["class"]] == CLASS_LABELS[params["classification"][entry["name"]]]
        for key, field in (("value", "value"), ("std", "std"),
                           ("relative std (%)", "relative_std_percent"),
                           ("true value", "true_value")):
            assert close(row[col[key]], entry[field]), (entry["name"], key)
        # one rule: the report flags what params.json lists
        poor = entry["name"] in params["poorly_identified"]
        assert row[header.index("flag")] == ("poorly identified" if poor else "")
    groups = md_tables((out / LAYOUT["report_md"]).read_text())["classification"]
    for label, count, columns in groups[1:]:
        key = next(k for k, v in CLASS_LABELS.items() if v == label)
        names = [n for n, c in params["classification"].items() if c == key]
        assert int(count) == len(names)
        assert (columns.split(", ") if columns else []) == [
            n for n in params["column_names"] if n in names]


def test_report_validation_errors_come_from_the_validation_reports(run):
    out, _, _ = run
    tables = md_tables((out / LAYOUT["report_md"]).read_text())
    for anchor, key in (("validation-fit", "fit_report"),
                        ("validation-validation", "validation_report")):
        report = load(out, key)
        rows = tables[anchor]
        assert rows[0] == ["joint", "RMS error (N m)", "normalised RMS", "max error (N m)",
                           "variance explained", "flag"]
        for joint, rms, nrms, peak, explained, flag in rows[1:]:
            metrics = report["overall"] if joint == "all" else report["joints"][joint]
            assert close(rms, metrics["rms_error"])
            assert close(peak, metrics["max_error"])
            assert close(nrms, metrics["normalised_rms"])
            assert close(explained, metrics["variance_explained"])
            assert flag == ("poor fit" if metrics["normalised_rms"] > POOR_NORMALISED_RMS
                            else "")
        assert len(rows) == len(report["joints"]) + 2


def test_report_control_metrics_come_from_the_control_summaries(run, hubo):
    out, _, _ = run
    tables = md_tables((out / LAYOUT["report_md"]).read_text())
    summaries = {init: json.loads((out / LAYOUT[f"control_{init}"] / "summary.json")
                                  .read_text()) for init in ("identified", "zero")}
    rows = tables["control-peak_torque"]
    assert rows[0][1:] == ["identified start", "zero start"]
    assert [r[0] for r in rows[1:]] == hubo.joint_names
    for joint, ident, zero in rows[1:]:
        assert close(ident, summaries["identified"]["peak_torque"][joint])
        assert close(zero, summaries["zero"]["peak_torque"][joint])
    scalars = {r[0]: r for r in tables["control"][1:]}
    for label, field in (("model torque error at start", "initial"),
                         ("model torque error at end", "final")):
        assert close(scalars[label][2], summaries["identified"]["parameter_error"][field])
        assert close(scalars[label][3], summaries["zero"]["parameter_error"][field])


def test_report_html_matches_markdown_and_embeds_its_images(run):
    out, _, _ = run
    md = (out / LAYOUT["report_md"]).read_text()
    page = (out / LAYOUT["report_html"]).read_text()
    parser = _HtmlTables()
    parser.feed(page)
    for anchor, rows in md_tables(md).items():
        assert [[c.strip("`") for c in r] for r in parser.tables[anchor]] == [
            [c.strip("`") for c in r] for r in rows], anchor
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md)
    assert linked and len(parser.images) == len(linked)
    assert all(src.startswith("data:image/png;base64,") for src in parser.images)
    assert not re.search(r"(src|href)=\"https?:", page)  # nothing fetched from the network
    for rel in linked:
        assert (out / rel).is_file()


def test_a_stage_reruns_alone_on_the_files_of_the_one_before(run, tmp_path):
    out, _, _ = run
    again = tmp_path / "report.json"
    code = main(["validate", "--params", str(out / LAYOUT["params"]), "--data",
                 str(out / LAYOUT["validation_data"]), "--out", str(again), "--quiet",
                 "--plots", str(tmp_path / "plots")])
    assert code == 0
    first, second = load(out, "validation_report"), json.loads(again.read_text())
    assert first["overall"] == second["overall"]
    # every field as the pipeline wrote it, but where this run put its plots
    assert {k: v for k, v in first.items() if k != "plots"} == \
        {k: v for k, v in second.items() if k != "plots"}


def test_the_pipeline_runs_the_stages_own_defaults(hubo):
    """One set of defaults: each step's settings are its stage's defaults (a stage run alone
    with no options gives what the step gives); --quick only shrinks the work, --ideal is
    the stages' ideal()."""
    from hubo_arm.pipeline import PipelineSettings
    from hubo_arm.stages.control import ControlSettings
    from hubo_arm.stages.excite import ExciteSettings
    from hubo_arm.stages.identify import IdentifySettings
    from hubo_arm.stages.measure import MeasureSettings

    default = PipelineSettings.for_run(profile=hubo.profile)
    assert default.excite == ExciteSettings() and default.control == ControlSettings()
    assert default.identify == IdentifySettings()
    # the hand is named in pipeline.json; alone, the stage takes the same from the profile
    assert default.measure == MeasureSettings(hand_mass=0.25)
    assert MeasureSettings().hand(hubo) == 0.25
    quick = PipelineSettings.for_run(quick=True, profile=hubo.profile)
    assert quick.identify == default.identify
    assert dataclasses.replace(quick.excite, harmonics=5, period=10.0, particles=50,
                               iterations=ExciteSettings().iterations,
                               target_cond=None) == default.excite
    # the quick swarm stops well below identify's bound (a smoke run, not a failed fit)
    assert quick.excite.target_cond < quick.identify.max_cond
    assert dataclasses.replace(quick.measure, rate=100.0) == default.measure
    ideal = PipelineSettings.for_run(ideal=True, profile=hubo.profile)
    assert ideal.measure == MeasureSettings.ideal() and ideal.identify == IdentifySettings.ideal()
    assert ideal.excite == ExciteSettings.ideal()


def test_the_excitation_criterion_covers_identifys_columns(run, hubo):
    """What the excitation optimises is what identify fits: the pipeline's traj.json names
    the columns its criterion covered, and they are params.json's (rigid body, friction,
    offset, rotor inertia); its base columns are identify's too. Whatever identify is
    set to, the pipeline's excitation follows (the ideal run: the rigid body's alone)."""
    from hubo_arm.pipeline import PipelineSettings, excitation_for
    from hubo_arm.stages.identify import IdentifySettings

    out, _, _ = run
    traj, params = load(out, "trajectory"), load(out, "params")
    assert traj["column_names"] == params["column_names"]
    assert {"fv_1", "fc_1", "f0_1", "Ia_1"} <= set(traj["column_names"])
    assert set(traj["base_parameter_names"]) == {p["name"] for p in params["base_parameters"]}
    default = PipelineSettings.for_run(profile=hubo.profile)
    for identify in (IdentifySettings(friction_model="viscous", armature=False),
                     IdentifySettings.ideal(), IdentifySettings(friction=True)):
        excite = excitation_for(default.excite, identify)
        names = excite.columns().names(hubo.nv)
        assert names == identify_columns(identify).names(hubo.nv)


def identify_columns(identify):
    """identify's columns as its stage builds them (hubo_arm.stages.identify)."""
    from identification.regressor.observation import ColumnSet

    return ColumnSet(friction_model=identify.resolved_friction_model(),
                     armature=bool(identify.armature))


def test_quick_samples_scale_with_the_base_parameters(hubo):
    """--quick is a smoke run, not a failure: it measures at least QUICK_SAMPLES_PER_BASE
    samples per base parameter over its period (a larger model, a faster rate), never
    fewer than at its smallest rate; the counts come from the base parameters identify
    fits (checked against an SVD of identify's observation matrix on random samples)."""
    from hubo_arm.pipeline import (
        QUICK_RATE,
        QUICK_SAMPLES_PER_BASE,
        PipelineSettings,
        identified_base_count,
    )
    from identification.regressor.observation import observation_matrix

    for robot in (hubo, named_robot("panda")):
        default = PipelineSettings.for_run(profile=robot.profile)
        n_base = identified_base_count(robot, default.identify)
        rng = np.random.default_rng(0)
        data = robot.model.createData()
        rows = [observation_matrix(robot.model, data, rng.uniform(robot.q_lower, robot.q_upper),
                                   rng.normal(size=robot.nv), rng.normal(size=robot.nv),
                                   identify_columns(default.identify)) for _ in range(60)]
        assert np.linalg.matrix_rank(np.vstack(rows)) == n_base
        quick = PipelineSettings.for_run(quick=True, profile=robot.profile, n_base=n_base)
        samples = quick.measure.rate * quick.excite.period * quick.measure.periods
        assert samples >= QUICK_SAMPLES_PER_BASE * n_base
        assert quick.measure.rate >= QUICK_RATE
        few = PipelineSettings.for_run(quick=True, profile=robot.profile, n_base=2)
        assert few.measure.rate == QUICK_RATE


def test_identify_alone_with_no_options_reproduces_the_pipeline_params(run, tmp_path):
    out, _, _ = run
    alone = tmp_path / "p.json"
    code = main(["identify", "--data", str(out / LAYOUT["excitation_data"]), "--out",
                 str(alone), "--quiet"])
    assert code == 0
    # every field equal, provenance too: the same data file, the same SHA-256
    assert json.loads(alone.read_text()) == load(out, "params")


def test_excite_and_measure_alone_reproduce_the_pipeline_files(run, tmp_path):
    """With the quick run's search size and the pipeline's seed, excite alone writes the
    pipeline's traj.json; measure alone on it, at the quick run's rate, its data file."""
    out, manifest, _ = run
    quick = manifest["settings"]["excite"]
    code = main(["excite", "--harmonics", str(quick["harmonics"]), "--period",
                 str(quick["period"]), "--particles", str(quick["particles"]), "--iterations",
                 str(quick["iterations"]), "--target-cond", str(quick["target_cond"]),
                 "--seed", str(manifest["seed"]), "--quiet", "--out",
                 str(tmp_path / "traj.json")])
    assert code == 0
    assert json.loads((tmp_path / "traj.json").read_text()) == load(out, "trajectory")
    data = tmp_path / "excitation.csv"
    code = main(["measure", "--trajectory", str(out / LAYOUT["trajectory"]), "--rate",
                 str(manifest["settings"]["measure"]["rate"]), "--out", str(data), "--quiet"])
    assert code == 0
    assert data.read_bytes() == (out / LAYOUT["excitation_data"]).read_bytes()
    truth = json.loads((tmp_path / "excitation.csv.truth.json").read_text())
    assert truth == json.loads((out / (LAYOUT["excitation_data"] + ".truth.json")).read_text())


def test_pipeline_cli_rejects_bad_input_in_one_line(tmp_path, capsys):
    code = main(["pipeline", "--robot", "no_such_robot", "--out", str(tmp_path / "x"),
                 "--quick"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("hubo-arm: error: unknown robot 'no_such_robot'")
    assert not (tmp_path / "x").exists()
    (tmp_path / "file").write_text("")
    for args, message in ((["--out", str(tmp_path / "file")], "exists and is not a folder"),
                          (["--out", str(tmp_path / "y"), "--seed", "-1"],
                           "seed must be a non-negative integer, got -1")):
        try:
            code = main(["pipeline", "--quick", *args])
        except SystemExit as exc:  # a usage error (--seed -1): argparse exits with 2
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and message in err, err
    with pytest.raises(SystemExit) as exit_info:
        main(["pipeline", "--help"])
    assert exit_info.value.code == 0
    help_text = capsys.readouterr().out
    assert "--quick" in help_text and "default: hubo_arm_run" in help_text


def test_report_key_results_come_from_their_files(run):
    out, _, _ = run
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["key-results"]
    assert rows[0] == ["quantity", "value", "unit", "from"]
    by_label = {r[0]: r for r in rows[1:]}
    sources = {
        "condition number, our excitation trajectory":
            load(out, "trajectory")["criterion_value"],
        "condition number, the paper's Table III trajectory on our model":
            load(out, "table3")["criterion_value"],
        "torque error RMS on the test trajectory":
            load(out, "validation_report")["overall"]["rms_error"],
        "torque error max on the test trajectory":
            load(out, "validation_report")["overall"]["max_error"],
    }
    for label, value in sources.items():
        assert close(by_label[label][1], value), label
    assert int(by_label["base parameters (of the standard columns)"][1]) == len(
        load(out, "params")["base_parameters"])
    for init in ("identified", "zero"):
        summary = json.loads((out / LAYOUT[f"control_{init}"] / "summary.json").read_text())
        row = by_label[f"control, {init} start: model torque error at the end"]
        assert close(row[1], summary["parameter_error"]["final"])
        assert row[3] == f"`{LAYOUT[f'control_{init}']}/summary.json`"


def test_report_leaves_out_the_files_of_a_stage_that_did_not_finish(run, tmp_path):
    import shutil

    from hubo_arm.report import write_report

    out, _, _ = run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    manifest = load(copy, "manifest")
    manifest["stages"]["control_zero"]["status"] = "failed: simulated failure"
    (copy / LAYOUT["manifest"]).write_text(json.dumps(manifest))
    md_path, _ = write_report(copy)
    text = md_path.read_text()
    tables = md_tables(text)
    assert tables["control"][0] == ["metric", "unit", "identified start"]
    assert "control/zero/" not in text  # its left-over files are not reported
    assert ["control_zero", "failed: simulated failure"] == tables["stages"][
        [r[0] for r in tables["stages"]].index("control_zero")][:2]


def test_exported_urdf_holds_the_reported_physical_estimate(run, hubo):
    import pinocchio as pin

    out, manifest, _ = run
    if manifest["stages"]["export"]["status"] != "done":
        pytest.skip(manifest["stages"]["export"]["status"])
    physical = load(out, "physical_params")
    model = pin.buildModelFromUrdf(str(out / LAYOUT["export"]))
    masses = [model.inertias[model.getJointId(j)].mass for j in hubo.joint_names]
    assert masses == pytest.approx([link["mass"] for link in physical["links"]], rel=1e-9)
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["export"]
    assert [r[0] for r in rows[1:]] == hubo.joint_names
    nominal = [hubo.model.inertias[hubo.model.getJointId(j)].mass for j in hubo.joint_names]
    for row, mass, mass_nominal in zip(rows[1:], masses, nominal, strict=True):
        assert close(row[1], mass_nominal)
        assert close(row[2], mass)


def test_report_plausibility_table_comes_from_the_physical_estimate(run, hubo):
    """One row per link (its mass against the URDF's, its centre of mass against its
    extent, its flags) and the total, from physical.json's plausibility record."""
    out, manifest, _ = run
    if manifest["stages"]["identify_physical"]["status"] != "done":
        pytest.skip(manifest["stages"]["identify_physical"]["status"])
    physical = load(out, "physical_params")
    check = physical["plausibility"]
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["plausibility"]
    assert len(rows) == 1 + hubo.nv + 1  # header, the links, the total
    nominal = [hubo.model.inertias[hubo.model.getJointId(j)].mass for j in hubo.joint_names]
    masses = physical["standard_estimate"][0:10 * hubo.nv:10]
    for k, row in enumerate(rows[1:-1]):
        assert row[0] == f"{k + 1} ({hubo.joint_names[k]})"
        assert close(row[1], nominal[k]) and close(row[2], masses[k])
        assert close(row[3], masses[k] / nominal[k])
        assert close(row[4], check["links"][k]["com_outside"])
        assert (row[6] == "-") == (not check["links"][k]["flags"])
    assert rows[-1][0] == "total moving mass"
    assert close(rows[-1][1], sum(nominal)) and close(rows[-1][2], sum(masses))


def test_report_warns_about_files_whose_inputs_changed(run, tmp_path):
    import shutil

    from hubo_arm.report import write_report
    from identification.io.provenance import inputs_record

    out, _, _ = run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    params_path = copy / LAYOUT["params"]
    params = json.loads(params_path.read_text())
    params["inputs"] = inputs_record([copy / LAYOUT["excitation_data"]])
    params_path.write_text(json.dumps(params))
    assert "stale-files" not in md_tables(write_report(copy)[0].read_text())
    data = copy / LAYOUT["excitation_data"]
    data.write_text(data.read_text() + "\n")  # the data changed after identification
    tables = md_tables(write_report(copy)[0].read_text())
    assert tables["stale-files"][1:] == [[f"`{LAYOUT['params']}`",
                                          f"`{copy / LAYOUT['excitation_data']}`"]]


def test_report_names_the_software_and_warns_when_stage_files_mix_versions(run, tmp_path):
    import shutil

    from hubo_arm.report import write_report
    from hubo_arm.software import software_versions

    out, _, _ = run
    text = (out / LAYOUT["report_md"]).read_text()
    assert "Written by " + ", ".join(f"{k} {v}" for k, v in software_versions().items()) in text
    assert "software" not in md_tables(text)
    sidecar = json.loads((out / (LAYOUT["export"] + ".dynamics.json")).read_text())
    assert sidecar["source"]["software"] == software_versions()
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    params_path = copy / LAYOUT["params"]
    params = json.loads(params_path.read_text())
    params["software"] = {**params["software"], "numpy": "0.0.1"}  # re-run elsewhere
    params_path.write_text(json.dumps(params))
    rows = md_tables(write_report(copy)[0].read_text())["software"][1:]
    assert len(rows) == 2
    assert [r[1] for r in rows if "numpy 0.0.1" in r[0]] == [f"`{LAYOUT['params']}`"]


def test_control_alone_reproduces_the_pipeline_control_summary(run, tmp_path):
    out, _, _ = run
    pipeline = json.loads((out / LAYOUT["control_identified"] / "summary.json").read_text())
    assert pipeline["settings"]["plant"]["kind"] == "measured"  # the robot measure simulated
    # the identified start is the physically consistent estimate (its step ran)
    start = out / LAYOUT["physical_params"]
    assert pipeline["settings"]["initial_parameters"].endswith(str(LAYOUT["physical_params"]))
    code = main(["control", "--params", str(start), "--duration",
                 str(pipeline["settings"]["duration"]), "--out", str(tmp_path / "c"),
                 "--no-plots", "--quiet"])
    assert code == 0
    alone = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert alone["settings"]["plant"] == pipeline["settings"]["plant"]
    skip = {"files", "plots", "inputs", "settings"}
    assert {k: v for k, v in alone.items() if k not in skip} == \
        {k: v for k, v in pipeline.items() if k not in skip}
    paths = {"params_path"}
    assert {k: v for k, v in alone["settings"].items() if k not in paths} == \
        {k: v for k, v in pipeline["settings"].items() if k not in paths}
    # and on the bare URDF (no friction: the identified friction is not compensated, it
    # would be negative damping there; the preset gains, capped for the URDF's inertia:
    # the rule's, from a model with rotor inertia, would not suit it) it is another run
    code = main(["control", "--params", str(out / LAYOUT["params"]), "--duration",
                 str(pipeline["settings"]["duration"]), "--out", str(tmp_path / "n"),
                 "--no-plots", "--quiet", "--plant", "nominal", "--no-joint-terms",
                 "--gains", "preset"])
    nominal = json.loads((tmp_path / "n" / "summary.json").read_text())
    assert code == 0 and nominal["settings"]["plant"]["kind"] == "nominal"
    assert nominal["tracking_rms_last_s"] != pipeline["tracking_rms_last_s"]


def test_report_key_results_show_saturation_and_limit_violations(run):
    out, _, _ = run
    rows = md_tables((out / LAYOUT["report_md"]).read_text())["key-results"]
    by_label = {r[0]: r for r in rows[1:]}
    for init in ("identified", "zero"):
        summary = json.loads((out / LAYOUT[f"control_{init}"] / "summary.json").read_text())
        sat = by_label[f"control, {init} start: torque saturation"]
        assert int(sat[1]) == summary["saturation_total"]
        lim = by_label[f"control, {init} start: joint limit violations"]
        assert int(lim[1]) == summary["limit_violations"]["total"]
        warned = f"WARNING: control, {init} start: joint limits violated" in by_label
        assert warned == (summary["limit_violations"]["total"] > 0)
        warned = f"WARNING: control, {init} start: the torque saturates" in by_label
        assert warned == (summary["saturation_total"] > 0)


def test_a_run_that_dies_midway_leaves_no_report_and_says_so(tmp_path, monkeypatch):
    """Killed (here: an identify that fails) while re-running into a finished folder: the old
    report is gone and pipeline.json says the run failed, so nothing claims the mixed folder
    is one run; the report rebuilt from it warns."""
    from hubo_arm import pipeline
    from hubo_arm.report import write_report

    out = tmp_path / "run"
    out.mkdir()
    (out / LAYOUT["report_md"]).write_text("# an earlier run's report\n")
    (out / LAYOUT["manifest"]).write_text(json.dumps({"status": "done", "stages": {}}))

    def broken(self):
        raise RuntimeError("killed")

    monkeypatch.setattr(pipeline._Run, "identify", broken)
    with pytest.raises(RuntimeError, match="killed"):
        run_pipeline("hubo_arm", out, quick=True, seed=1)
    assert not (out / LAYOUT["report_md"]).exists()
    manifest = load(out, "manifest")
    assert manifest["status"] == "failed: killed" and manifest["seed"] == 1
    # the settings recorded are those the stages ran with: the run's seed, not their default
    assert {manifest["settings"][k]["seed"] for k in ("excite", "measure", "identify",
                                                      "control")} == {1}
    assert load(out, "trajectory")["seed"] == 1
    text = write_report(out)[0].read_text()
    assert "this run did not finish" in text and "failed: killed" in text


def test_sigterm_marks_the_run_interrupted_and_leaves_no_temporaries(tmp_path):
    """A pipeline stopped by SIGTERM while it works: exit code non-zero, pipeline.json
    says 'interrupted (SIGTERM)', no temporary file (``.<name>.<pid>.*``) and no lock
    is left in the run folder."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hubo_arm", "pipeline", "--quick", "--out",
                             str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        manifest = out / "pipeline.json"
        while time.monotonic() < deadline and proc.poll() is None:
            if manifest.is_file() and (out / "excite").is_dir():
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the pipeline ended before it could be interrupted"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0
    status = json.loads(manifest.read_text())["status"]
    assert status.startswith("interrupted") and "SIGTERM" in status, (status, err)
    pid = str(proc.pid)
    left = [p for p in out.rglob("*") if f".{pid}." in p.name or p.name == ".hubo-arm.lock"]
    assert not left, left


def test_cli_exits_1_naming_the_optional_stages_that_failed(tmp_path, monkeypatch, capsys):
    import hubo_arm.pipeline as pipeline_module

    def fake(robot, out, **_kwargs):
        stages = {"identify": {"seconds": 1.0, "status": "done"},
                  "control_zero": {"seconds": 0.5, "status": "failed: simulation diverged"},
                  "control_comparison": {"seconds": 0.0, "status": "skipped: no control"}}
        return {"stages": stages, "seconds": 1.5,
                "report": {"markdown": f"{out}/report.md", "html": f"{out}/report.html"}}

    monkeypatch.setattr(pipeline_module, "run_pipeline", fake)
    assert main(["pipeline", "--out", str(tmp_path), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hubo-arm: error: pipeline: 1 stage(s) failed")
    assert "control_zero (simulation diverged)" in err[0] and "report.md" in err[0]
    monkeypatch.setattr(pipeline_module, "run_pipeline", lambda robot, out, **kw: {
        "stages": {"identify": {"seconds": 1.0, "status": "done"}}, "seconds": 1.0,
        "report": {"markdown": "r.md", "html": "r.html"}})
    assert main(["pipeline", "--out", str(tmp_path), "--quiet"]) == 0


def test_report_says_which_links_prior_came_from_boxes(run, tmp_path):
    import shutil

    from hubo_arm.report import write_report

    out, manifest, _ = run
    if manifest["stages"]["identify_physical"]["status"] != "done":
        pytest.skip(manifest["stages"]["identify_physical"]["status"])
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    path = copy / LAYOUT["physical_params"]
    physical = json.loads(path.read_text())
    physical["estimator"]["prior_from_geometry"] = {
        "links": [5], "density": 1234.5, "shapeless_mass": None,
        "boxes": [{"link": 5, "lower": [0, 0, 0], "upper": [0.1, 0.1, 0.1],
                   "source": "collision shapes", "mass": 1.2345}]}
    physical["plausibility"]["links"][4]["mass_ratio"] = None  # a prior without mass
    path.write_text(json.dumps(physical))
    md_path, _ = write_report(copy)
    text = md_path.read_text()
    assert "The URDF gives no mass for link(s) 5" in text and "1234.5 kg/m^3" in text
    rows = md_tables(text)["plausibility"]
    assert len(rows) == 1 + 6 + 1 and rows[5][0].startswith("5 (")


def test_without_a_truth_the_plant_has_the_identified_joint_terms(run, tmp_path, capsys):
    import shutil

    from hubo_arm.params_file import read_params

    out, _, _ = run
    shutil.copy(out / LAYOUT["excitation_data"], tmp_path / "log.csv")  # a real log: no truth
    assert main(["identify", "--data", str(tmp_path / "log.csv"), "--method", "physical",
                 "--out", str(tmp_path / "params.json"), "--quiet"]) == 0
    params = read_params(tmp_path / "params.json")
    k = params.column_names.index("Ia_1")
    identified_ia = np.maximum(params.standard_estimate[k:k + 6], 0.0)
    assert np.all(identified_ia[4:] > 1e-3)  # the wrists' rotor inertia is large
    capsys.readouterr()
    code = main(["control", "--params", str(tmp_path / "params.json"), "--duration", "0.3",
                 "--out", str(tmp_path / "c"), "--no-plots", "--quiet"])
    assert code == 0
    plant = json.loads((tmp_path / "c" / "summary.json").read_text())["settings"]["plant"]
    assert plant["kind"] == "urdf with identified joint terms" and plant["armature"]
    assert plant["friction"] and "params.json" in plant["description"]
    # the bare URDF lacks that rotor inertia: the model's gains would make its sampled loop
    # unstable (eig(M^-1 K_D) T far above 2), said before simulating
    code = main(["control", "--params", str(tmp_path / "params.json"), "--duration", "0.3",
                 "--plant", "nominal", "--out", str(tmp_path / "n"), "--no-plots", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "the bare URDF" in err and "--plant measured" in err and "unstable" in err
    assert not (tmp_path / "n").exists()


def test_gains_too_high_for_the_measured_robot_warn_and_the_run_shows_it(run, tmp_path,
                                                                          capsys):
    """A model ten times heavier than the robot: its K_D makes the sampled loop unstable
    on the measured robot; that is the experiment's result (warned), not a setting error."""
    out, _, _ = run
    params = json.loads((out / LAYOUT["params"]).read_text())
    params["standard_estimate"] = [10.0 * v for v in params["standard_estimate"]]
    for entry in params["base_parameters"]:  # still one consistent estimate
        entry["value"] *= 10.0
    heavy = out / "identify" / "heavy_params.json"  # beside the run's data: its truth found
    heavy.write_text(json.dumps(params))
    capsys.readouterr()
    try:
        code = main(["control", "--params", str(heavy), "--duration", "0.2", "--out",
                     str(tmp_path / "h"), "--no-plots", "--quiet"])
    finally:
        heavy.unlink()
    err = capsys.readouterr().err
    assert code == 0, err
    assert "on the measured robot" in err and "expect chattering" in err
    summary = json.loads((tmp_path / "h" / "summary.json").read_text())
    assert summary["settings"]["plant"]["kind"] == "measured"

