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
