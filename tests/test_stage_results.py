"""The stages' typed results: each round-trips through the file it writes, a malformed file
is refused in one line naming it, and no function of hubo_arm/stages/ is long."""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import pytest

from hubo_arm.results.control import ControlResult
from hubo_arm.results.excite import ExciteResult
from hubo_arm.results.identify import IdentifyResult
from hubo_arm.results.measure import MeasureResult
from hubo_arm.results.point_to_point import PointToPointResult
from hubo_arm.results.validate import ValidateResult
from identification.errors import DataError

ROOT = Path(__file__).resolve().parents[1]
MAX_STAGE_FUNCTION_LINES = 60


@pytest.fixture(scope="module")
def results(hubo, tmp_path_factory):
    """Every stage that writes a JSON record, run small, with its result and file."""
    from hubo_arm.stages.control import run_control
    from hubo_arm.stages.excite import run_excite
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.measure import run_measure
    from hubo_arm.stages.point_to_point import run_point_to_point
    from hubo_arm.stages.validate import run_validate

    out = tmp_path_factory.mktemp("results")
    excite = run_excite(hubo, out / "traj.json", harmonics=3, period=4.0, particles=4,
                        iterations=1, restarts=1, plot=False, jobs=1, seed=2)
    measure = run_measure(hubo, out / "traj.json", out / "data.csv", rate=50.0,
                          torque_noise=0.05, position_noise=1e-4, friction=True, seed=2)
    identify = run_identify(hubo, out / "data.csv", out / "params.json", seed=2,
                            warn=lambda _m: None)
    validate = run_validate(hubo, out / "params.json", out / "data.csv",
                            out_path=out / "report.json")
    control = run_control(hubo, out / "params.json", duration=0.2, plots=False,
                          out_dir=out / "control")
    motion = run_point_to_point(hubo, out / "p2p.json", points=2, seed=2)
    return [(ExciteResult, excite, out / "traj.json"),
            (MeasureResult, measure, out / "data.csv.truth.json"),
            (IdentifyResult, identify, out / "params.json"),
            (ValidateResult, validate, out / "report.json"),
            (ControlResult, control, out / "control" / "summary.json"),
            (PointToPointResult, motion, out / "p2p.json")]


def test_each_result_round_trips_through_its_file(results):
    for cls, result, path in results:
        assert isinstance(result, cls)
        assert dataclasses.is_dataclass(result)
        with pytest.raises(dataclasses.FrozenInstanceError):
            result.robot = "x"  # frozen
        document = json.loads(path.read_text())
        assert result.to_json() == document, cls.__name__  # the file is written from it
        again = cls.read(path)
        assert again == result, cls.__name__  # the timings aside (not in the file)
        assert again.to_json() == document
        json.dumps(result.summary())  # what pipeline.json records is plain JSON


def test_results_hold_the_paths_they_wrote(results):
    by_type = {cls: (result, path) for cls, result, path in results}
    result, path = by_type[MeasureResult]
    assert result.truth == path and result.data == path.with_name("data.csv")
    for cls in (ExciteResult, IdentifyResult, ValidateResult, ControlResult):
        result, path = by_type[cls]
        assert result.path == path, cls.__name__
    identify, _ = by_type[IdentifyResult]
    assert identify.seconds > 0 and identify.n_base == len(identify.base_parameters)
    assert identify.summary()["params"] == str(by_type[IdentifyResult][1])


def test_a_malformed_file_is_refused_naming_the_file_and_the_field(results, tmp_path):
    _, result, path = results[2]  # params.json
    document = json.loads(path.read_text())
    broken = tmp_path / "params.json"
    for change, expected in ((lambda d: d.pop("base_indices"), "missing key 'base_indices'"),
                             (lambda d: d.update(n_samples="many"),
                              "'n_samples' must be an integer, got 'many'"),
                             (lambda d: d["base_parameters"][0].update(value=None),
                              "'value' must be a number, got None")):
        doc = json.loads(json.dumps(document))
        change(doc)
        broken.write_text(json.dumps(doc))
        with pytest.raises(DataError, match=expected) as info:
            IdentifyResult.read(broken)
        assert str(broken) in str(info.value) and "\n" not in str(info.value)


def long_functions(source: str, limit: int = MAX_STAGE_FUNCTION_LINES) -> list[tuple[str, int]]:
    """(name, lines) of every function in ``source`` longer than ``limit`` lines."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            lines = node.end_lineno - first + 1
            if lines > limit:
                out.append((node.name, lines))
    return out


def test_no_stage_function_is_longer_than_sixty_lines():
    found = {}
    for path in sorted((ROOT / "hubo_arm" / "stages").glob("*.py")):
        for name, lines in long_functions(path.read_text(encoding="utf-8")):
            found[f"{path.name}:{name}"] = lines
    assert found == {}


def test_the_length_check_sees_a_long_function():
    body = "\n".join(f"    x{k} = {k}" for k in range(MAX_STAGE_FUNCTION_LINES))
    assert long_functions(f"def too_long():\n{body}\n") == [
        ("too_long", MAX_STAGE_FUNCTION_LINES + 1)]
    assert long_functions("def short():\n    return 1\n") == []


def test_one_log_settings_checked_once_shared_by_identify_and_validate():
    from typing import get_args

    from hubo_arm.errors import HuboArmError
    from hubo_arm.settings import with_changes
    from hubo_arm.stages.identify import IdentifySettings
    from hubo_arm.stages.log_reading import LogSettings, Stamps, TorqueSource, VelocitySource
    from hubo_arm.stages.validate import ValidateSettings
    from identification.errors import InputError
    from identification.logs.log_import import STAMP_MODES, TORQUE_SOURCES
    from identification.logs.velocity_source import VELOCITY_SOURCES

    assert (get_args(Stamps), get_args(TorqueSource), get_args(VelocitySource)) == (
        STAMP_MODES, TORQUE_SOURCES, VELOCITY_SOURCES)
    for bad, message in (({"stamps": "wall"}, "unknown time-stamp mode 'wall'"),
                         ({"rate": -1.0}, "resampling rate must be a positive"),
                         ({"gap_factor": 1.0}, "gap factor must be"),
                         ({"velocity_source": "tacho"}, "unknown velocity source 'tacho'")):
        with pytest.raises(InputError, match=message):
            LogSettings(**bad)
        with pytest.raises(InputError, match=message):  # through either stage's changes
            with_changes(ValidateSettings, None, bad)
    identify = with_changes(IdentifySettings, None, {"rate": 50.0, "stamps": "clock"})
    validate = with_changes(ValidateSettings, None, {"rate": 50.0, "stamps": "clock"})
    assert identify.log == validate.log == LogSettings(rate=50.0, stamps="clock")
    with pytest.raises(HuboArmError, match="unknown ValidateSettings setting 'rat'"):
        with_changes(ValidateSettings, None, {"rat": 50.0})
    # the validate stage takes its log helpers from their own module, not from identify
    source = (ROOT / "hubo_arm" / "stages" / "validate.py").read_text(encoding="utf-8")
    imported = {node.module for node in ast.walk(ast.parse(source))
                if isinstance(node, ast.ImportFrom)}
    assert "hubo_arm.stages.identify" not in imported
    assert "hubo_arm.stages.log_reading" in imported


def test_identify_settings_refuse_what_does_not_apply(tmp_path, capsys):
    from hubo_arm.cli import main
    from hubo_arm.stages.identify import IdentifySettings
    from identification.errors import InputError

    with pytest.raises(InputError, match="option 'epsilon' does not apply to method 'ols'"):
        IdentifySettings(method="ols", method_options={"epsilon": 1.0})
    with pytest.raises(InputError, match="option 'rtol' does not apply to method 'physical'"):
        IdentifySettings(method="physical", method_options={"rtol": 0.1})
    with pytest.raises(InputError, match="contradicts friction model 'none'"):
        IdentifySettings(friction=True, friction_model="none")
    # the command line says the same in one line, before reading any data
    code = main(["identify", "--data", str(tmp_path / "none.csv"), "--method", "ols",
                 "--epsilon", "1", "--out", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "option 'epsilon' does not apply to method 'ols'" in err


def test_each_stage_file_names_the_software_that_wrote_it(results):
    import importlib.metadata

    import numpy
    import scipy

    expected = {"hubo-arm": importlib.metadata.version("hubo-arm"),
                "pinocchio": importlib.metadata.version("pin"),
                "numpy": numpy.__version__, "scipy": scipy.__version__}
    for cls, _result, path in results:
        software = json.loads(path.read_text())["software"]
        assert {k: software[k] for k in expected} == expected, cls.__name__
        assert software["python"].count(".") == 2


def test_a_stage_file_written_before_the_software_record_still_reads(results, tmp_path):
    cls, _result, path = next(r for r in results if r[0] is IdentifyResult)
    document = json.loads(path.read_text())
    del document["software"]
    older = tmp_path / "params.json"
    older.write_text(json.dumps(document))
    assert cls.read(older).software is None
