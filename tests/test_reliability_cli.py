"""Issue 11 regressions through the command line: no input overwritten, every file checked
against its robot, one line for every bad input. One test per item (the library-level
ones are in test_reliability.py)."""

from __future__ import annotations

import inspect
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from hubo_arm.cli import main
from hubo_arm.stages import control as control_stage
from hubo_arm.stages import identify as identify_stage
from hubo_arm.stages import measure as measure_stage
from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure
from identification.io.provenance import file_sha256, stale_inputs
from identification.logs.data import ExperimentData, read_data, write_data
from identification.trajectories.fourier import FourierTrajectory
from tests.test_fuzz import TWO_LINK, VALID_URDF


def _wired(module, name: str) -> bool:
    """True once a stage module uses the shared stage-output helper ``name``."""
    return name in inspect.getsource(module)


def trajectory_file(robot, path, scale: float = 0.1, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    a, b = scale * rng.standard_normal((2, 5, robot.nv))
    q0 = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    content = FourierTrajectory(q0, a, b, 2 * np.pi / 10.0).to_dict()
    path.write_text(json.dumps(content | {"joint_names": robot.joint_names}))


@pytest.fixture(scope="module")
def files(hubo, tmp_path_factory):
    folder = tmp_path_factory.mktemp("reliability")
    trajectory_file(hubo, folder / "traj.json")
    run_measure(hubo, folder / "traj.json", folder / "d.csv", ideal=True,
                rate=40.0, with_derivatives=True)
    trajectory_file(hubo, folder / "other.json", seed=2)
    run_measure(hubo, folder / "other.json", folder / "v.csv", ideal=True,
                rate=40.0, with_derivatives=True)
    run_identify(hubo, folder / "d.csv", folder / "p.json", method="ridge")
    return folder


def one_line_error(capsys, code: int) -> str:
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("hubo-arm: error: ") and err.count("\n") == 1, err
    return err


# ----------------------------------------------------------------------------- item 1


def test_item1_an_output_never_replaces_an_input(files, tmp_path, capsys):
    before = {name: file_sha256(files / name) for name in ("d.csv", "v.csv", "p.json")}
    err = one_line_error(capsys, main(["identify", "--data", str(files / "d.csv"),
                                       "--out", str(files / "d.csv")]))
    assert "would overwrite the input" in err
    link = tmp_path / "link.json"
    link.symlink_to(files / "d.csv")
    err = one_line_error(capsys, main(["identify", "--data", str(files / "d.csv"),
                                       "--out", str(link)]))
    assert "would overwrite the input" in err
    err = one_line_error(capsys, main(["identify", "--data", str(files / "d.csv"),
                                       "--out", str(tmp_path / "p.csv")]))
    assert "ending in .json" in err and not (tmp_path / "p.csv").exists()
    for out in ("v.csv", "p.json"):
        err = one_line_error(capsys, main(["validate", "--params", str(files / "p.json"),
                                           "--data", str(files / "v.csv"),
                                           "--out", str(files / out)]))
        assert "would overwrite the input" in err
    err = one_line_error(capsys, main(["export", "--params", str(files / "p.json"),
                                       "--out", str(files / "p.json")]))
    assert "would overwrite the input" in err
    assert before == {name: file_sha256(files / name) for name in before}


# ----------------------------------------------------------------------------- item 2


@pytest.mark.xfail(not _wired(control_stage, "OutputSet"), strict=True,
                   reason="the control stage (issue 13) does not write through OutputSet yet")
def test_item2_a_failed_control_run_leaves_no_file(files, tmp_path, capsys):
    out = tmp_path / "control"
    code = main(["control", "--params", str(files / "p.json"), "--duration", "0.2",
                 "--dead-zone", "nan", "--no-plots", "--out", str(out)])
    one_line_error(capsys, code)
    assert not out.exists() or list(out.iterdir()) == []


@pytest.mark.xfail(not _wired(measure_stage, "OutputSet"), strict=True,
                   reason="the measure stage (issue 10) does not write through OutputSet yet")
def test_item2_measure_writes_its_data_and_sidecar_or_neither(files, tmp_path, capsys):
    (tmp_path / "d.csv.truth.json").mkdir()  # the sidecar cannot be written
    code = main(["measure", "--trajectory", str(files / "traj.json"), "--rate", "20",
                 "--out", str(tmp_path / "d.csv")])
    one_line_error(capsys, code)
    assert not (tmp_path / "d.csv").exists()


# ----------------------------------------------------------------------------- item 3


@pytest.mark.xfail(not _wired(identify_stage, "inputs_record"), strict=True,
                   reason="the identify stage does not record its inputs yet")
def test_item3_stage_files_record_their_inputs(files, tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_bytes((files / "d.csv").read_bytes())
    assert main(["identify", "--data", str(data), "--method", "ridge", "--quiet",
                 "--out", str(tmp_path / "p.json")]) == 0
    record = json.loads((tmp_path / "p.json").read_text())["inputs"]
    assert {"path": str(data), "sha256": file_sha256(data)} in record
    assert stale_inputs(record) == []
    data.write_text(data.read_text().replace("\n0,", "\n0.0,", 1) + "\n")  # rewritten
    assert stale_inputs(record) == [str(data)]


# ----------------------------------------------------------------------------- item 4


def test_item4_a_write_removes_orphaned_temporaries_of_its_target(files, tmp_path, capsys):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    orphan = tmp_path / f".p.{int(dead.stdout)}.x1y2z3.json"  # a killed identify left it
    live = tmp_path / f".p.{os.getpid()}.a1b2c3.json"  # a running one: kept
    orphan.write_text("{")
    live.write_text("{")
    assert main(["identify", "--data", str(files / "d.csv"), "--method", "ridge", "--quiet",
                 "--out", str(tmp_path / "p.json")]) == 0
    assert not orphan.exists() and live.exists()
    assert json.loads((tmp_path / "p.json").read_text())["method"] == "ridge"


# ----------------------------------------------------------------------------- item 5


def test_item5_measure_refuses_a_trajectory_beyond_the_limits(hubo, files, tmp_path, capsys):
    content = json.loads((files / "traj.json").read_text())
    content |= {"feasible": True, "margins": {}}  # stale fields are not believed
    content["a"] = (20 * np.array(content["a"])).tolist()
    content["b"] = (20 * np.array(content["b"])).tolist()
    (tmp_path / "big.json").write_text(json.dumps(content))
    args = ["measure", "--trajectory", str(tmp_path / "big.json"), "--rate", "20"]
    err = one_line_error(capsys, main([*args, "--out", str(tmp_path / "d.csv")]))
    assert "big.json: the trajectory leaves the robot's limits: joint" in err
    assert "--allow-limit-violation" in err and not (tmp_path / "d.csv").exists()
    assert main([*args, "--allow-limit-violation", "--quiet",
                 "--out", str(tmp_path / "d.csv")]) == 0
    assert "warning: " in capsys.readouterr().err and (tmp_path / "d.csv").exists()
    content = json.loads((files / "traj.json").read_text()) | {"period": 5.0}
    (tmp_path / "period.json").write_text(json.dumps(content))
    err = one_line_error(capsys, main(["measure", "--trajectory", str(tmp_path / "period.json"),
                                       "--out", str(tmp_path / "e.csv")]))
    assert "'period' is 5.0 s but 'omega_f'" in err


# ----------------------------------------------------------------------------- item 6


def test_item6_validate_refuses_edited_base_values(files, tmp_path, capsys):
    content = json.loads((files / "p.json").read_text())
    for entry in content["base_parameters"]:
        entry["value"] *= 100
    (tmp_path / "x100.json").write_text(json.dumps(content))
    err = one_line_error(capsys, main(["validate", "--params", str(tmp_path / "x100.json"),
                                       "--data", str(files / "v.csv")]))
    assert "x100.json: 'base_parameters' entry 1" in err and "base projection" in err
    err = one_line_error(capsys, main(["control", "--params", str(tmp_path / "x100.json"),
                                       "--coordinates", "base", "--duration", "0.1",
                                       "--no-plots", "--out", str(tmp_path / "run")]))
    assert "base projection" in err


# ----------------------------------------------------------------------------- item 7


def test_item7_urdf_content_through_info(tmp_path, capfd):
    prismatic = TWO_LINK.format(**(VALID_URDF | {"type1": "prismatic", "axis": "1 0 0"}))
    (tmp_path / "slide.urdf").write_text(prismatic)
    assert main(["info", "--robot", str(tmp_path / "slide.urdf"), "--json"]) == 0

    def no_nan(token: str) -> float:
        raise AssertionError(f"bare {token} in the JSON output")

    info = json.loads(capfd.readouterr().out, parse_constant=no_nan)
    slide = info["joints"][0]
    assert slide["type"] == "prismatic" and slide["axis"] == [1.0, 0.0, 0.0]
    assert slide["units"] == {"position": "m", "velocity": "m/s", "effort": "N"}
    assert isinstance(info["dh"], list) and all(math.isfinite(row["d"]) for row in info["dh"])
    assert main(["info", "--robot", str(tmp_path / "slide.urdf")]) == 0
    assert "-1.500 .. 1.500 m" in capfd.readouterr().out
    bad = {"mimic.urdf": ({"mimic": '<mimic joint="j2"/>'}, "joint 'j1' mimics joint 'j2'"),
           "nan.urdf": ({"mass": "nan"}, "link 'l1': mass is not finite"),
           "limit.urdf": ({"lower": "abc"}, "joint 'j1': lower position limit is not a number")}
    for name, (fields, expected) in bad.items():
        (tmp_path / name).write_text(TWO_LINK.format(**(VALID_URDF | fields)))
        code = main(["info", "--robot", str(tmp_path / name)])
        err = capfd.readouterr().err  # file-descriptor level: Pinocchio's C++ output too
        assert code == 2 and err.count("\n") == 1 and expected in err, err
    (tmp_path / "neg.urdf").write_text(TWO_LINK.format(**(VALID_URDF | {"ixx": "-0.01"})))
    assert main(["info", "--robot", str(tmp_path / "neg.urdf")]) == 0
    assert "link 'l1': nominal inertial is not physically consistent" in capfd.readouterr().err


# ----------------------------------------------------------------------------- item 8


def test_item8_identify_warns_about_data_in_wrong_units(hubo, files, tmp_path, capsys):
    data = read_data(files / "d.csv", hubo.joint_names)
    write_data(tmp_path / "deg.csv", ExperimentData(data.t, np.degrees(data.q), data.tau,
                                                    hubo.joint_names, np.degrees(data.dq),
                                                    np.degrees(data.ddq)))
    code = main(["identify", "--data", str(tmp_path / "deg.csv"), "--method", "ridge",
                 "--max-cond", "1e12", "--quiet", "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    # identify resamples each log onto a uniform grid, so it names the time in the file
    assert code == 0 and "deg.csv: column q_LSP is" in err and "at t = 0 s" in err, err
    assert "are the units right" in err


# ----------------------------------------------------------------------------- item 12, 13


def test_item12_malformed_truth_sidecar_warns_and_identify_goes_on(files, tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_bytes((files / "d.csv").read_bytes())
    truth = json.loads((files / "d.csv.truth.json").read_text()) | {"friction": [1, 2]}
    (tmp_path / "d.csv.truth.json").write_text(json.dumps(truth))
    code = main(["identify", "--data", str(data), "--friction", "--method", "ridge",
                 "--quiet", "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert code == 0 and "d.csv.truth.json: 'friction'" in err and "ignored" in err
    assert (tmp_path / "p.json").is_file()


def test_item13_separator_is_named(files, tmp_path, capsys):
    """read_data names a ';' separator; identify's log import reads such a file as it is
    (the delimiter is detected from the header), to the same parameters as the ',' file."""
    text = (files / "d.csv").read_text().replace(",", ";")
    (tmp_path / "semi.csv").write_text(text)
    with pytest.raises(ValueError, match="separated by ';'"):
        read_data(tmp_path / "semi.csv", ["LSP", "LSR", "LSY", "LEP", "LWY", "LWP"])
    for name in ("semi.csv", "d.csv"):
        source = tmp_path / name if name == "semi.csv" else files / name
        assert main(["identify", "--data", str(source), "--quiet",
                     "--out", str(tmp_path / f"{name}.json")]) == 0
    capsys.readouterr()
    semi, comma = (json.loads((tmp_path / f"{n}.json").read_text())["standard_estimate"]
                   for n in ("semi.csv", "d.csv"))
    assert semi == pytest.approx(comma, rel=1e-12, abs=1e-12)



@pytest.mark.parametrize("stage", ["measure", "excite", "identify", "control", "pipeline"])
def test_item13_a_negative_seed_names_the_option(stage, tmp_path, capsys):
    try:
        code = main([stage, "--seed", "-1", "--out", str(tmp_path / "x")])
    except SystemExit as exc:  # a usage error: argparse exits
        code = exc.code
    err = one_line_error(capsys, code)
    assert "--seed: seed must be a non-negative integer, got -1" in err


def test_item13_validate_uses_its_own_cutoff_and_names_it(hubo, files, tmp_path, capsys):
    """validate estimates the states at its own --cutoff, whatever the parameters were
    identified with: a params.json cut-off beyond the log's Nyquist frequency changes
    nothing; validate's own one is refused in one line naming it."""
    run_measure(hubo, files / "traj.json", tmp_path / "d.csv", ideal=True, with_derivatives=False,
                rate=40.0)  # positions only
    assert main(["identify", "--data", str(tmp_path / "d.csv"), "--method", "ridge",
                 "--quiet", "--out", str(tmp_path / "p.json")]) == 0
    params = json.loads((tmp_path / "p.json").read_text())
    params["cutoff"] = 1e4  # beyond the data's Nyquist frequency: not validate's business
    (tmp_path / "edited.json").write_text(json.dumps(params))
    for name in ("p.json", "edited.json"):
        assert main(["validate", "--params", str(tmp_path / name), "--data",
                     str(tmp_path / "d.csv"), "--quiet", "--out",
                     str(tmp_path / f"r_{name}")]) == 0
    first, second = (json.loads((tmp_path / f"r_{n}").read_text())
                     for n in ("p.json", "edited.json"))
    assert first["overall"] == second["overall"] and first["states"]["cutoff_hz"] == 5.0
    capsys.readouterr()
    err = one_line_error(capsys, main(["validate", "--params", str(tmp_path / "p.json"),
                                       "--data", str(tmp_path / "d.csv"), "--cutoff", "30",
                                       "--quiet"]))
    assert "Nyquist frequency 20 Hz" in err and "cut-off 30 Hz" in err and "--cutoff" in err
