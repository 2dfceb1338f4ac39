"""Property-based tests of every input a careless or hurried user gives (issue 22).

Each case class of ``tests/fuzz_cases.py`` (the readers of data, trajectory, params and URDF
files; URDF limit typos; output paths through the CLI's path guard; the files meant for the
robot written by sample, point-to-point and excite; malformed logs as identify reads them;
drive gains; deep and huge JSON; oversized sizes; column-map typos) gets its bounded count of
generated inputs. The property: a valid result that passes the class's invariants (checked
against what the generator wrote, or an independent evaluation), or one ValueError with a
one-line message naming the file, column, line, joint or value; never another exception,
never a silently wrong result, never a hang (each case is bounded in time and memory).
Derandomized (the same cases on every run) and without an example database, so a run is
reproducible; ``scripts/fuzz_report.py`` runs the same generators with other seeds and
counts and writes the outcome table of ``docs/design/reliability.md``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from tests.fuzz_cases import CASE_CLASSES, Workspace, valid_params, write

FUZZ = settings(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                           HealthCheck.filter_too_much],
)


@pytest.fixture(scope="module")
def workspace():
    with tempfile.TemporaryDirectory(prefix="hubo-fuzz-") as name:
        yield Workspace(Path(name))


@pytest.mark.parametrize("case_class", CASE_CLASSES, ids=lambda c: c.name)
def test_case_class(workspace, case_class):
    @settings(FUZZ, max_examples=case_class.count)
    @given(case=case_class.strategy(workspace))
    def one(case):
        outcome = case_class.run(case, workspace)
        assert outcome.good, f"{outcome.kind}: {outcome.detail}"

    one()


def every_kind() -> list[tuple[str, object, dict]]:
    """One input of each kind the generators choose from (their draws favour the first
    ones): every log defect, URDF limit typo, size, output target, obstacle typo, JSON
    shape; so each rule is tried in CI whatever the derandomized draws are."""
    from tests import fuzz_cases as fc

    cases = [("log", fc.run_log, {"defect": d, "seed": 1, "row": 50, "joint": "j2",
                                  "glitch": 5.0}) for d in fc.LOG_DEFECTS]
    cases += [("limits", fc.run_urdf_limits, {"type": t, "kind": k, "lower": -1.0,
                                              "upper": 1.2, "velocity": 2.5, "effort": 20.0})
              for k in fc.LIMIT_KINDS for t in ("revolute", "prismatic")]
    cases += [("size", fc.run_size, {"kind": k, "huge": h, "exponent": 0.5})
              for k in fc.SIZE_KINDS for h in (False, True)]
    cases += [("path", fc.run_output_path, {"command": c, "target": t, "input": "trajectory"})
              for t in fc.TARGETS for c in ("sample", "excite", "control")]
    cases += [("obstacles", fc.run_obstacles,
               {"items": [{"type": "sphere", "position": [0.0, 0.0, 0.0], "radius": 0.2}],
                "typo": t}) for t in dict.fromkeys(fc.OBSTACLE_TYPOS)]
    cases += [("json", fc.run_json, {"reader": r, "kind": k, "depth": 100_000,
                                     "digits": 4000})
              for r in fc.JSON_READERS for k in fc.JSON_KINDS]
    return cases


@pytest.mark.parametrize("name, run, case", every_kind(),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_every_kind_of_input(workspace, name, run, case):
    outcome = run(case, workspace)
    assert outcome.good, f"{outcome.kind}: {outcome.detail} <- {case}"


def test_params_reader_accepts_the_consistent_file(workspace):
    from hubo_arm.params_file import read_params

    path = write(workspace.folder / "ok.json", json.dumps(valid_params(workspace.robot, seed=3)))
    read_params(path).check_robot(workspace.robot)


@pytest.mark.parametrize("argv", [
    ["sample", "--trajectory", "{traj}", "--out", "{traj}"],
    ["view", "--trajectory", "{traj}", "--html", "{traj}"],
    ["sample", "--trajectory", "{traj}", "--out", ""],
    ["measure", "--trajectory", "{traj}", "--out", "/dev/null"],
    ["identify", "--data", "{traj}.missing.csv", "--drive-gains", "-10,5", "--out", "p.json"],
])
def test_the_command_line_says_one_line_and_exits_2(workspace, argv):
    traj = write(workspace.folder / "cli-traj.json", json.dumps(
        {"harmonics": 1, "omega_f": 3.0, "q0": [0.0, 0.0], "a": [[0.1, 0.1]],
         "b": [[0.0, 0.0]]}))
    before = traj.read_bytes()
    line = [a.format(traj=traj) for a in argv] + ["--robot", str(workspace.urdf)]
    done = subprocess.run([sys.executable, "-m", "hubo_arm", *line], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hubo-arm: error: "), done.stderr
    assert "expected one argument" not in lines[0]  # -10,5 is a value, not an option
    assert traj.read_bytes() == before


# ------------------------------------------------------------------------ the judges can fail


def test_the_judges_see_a_file_for_the_robot_written_unchecked(workspace, monkeypatch):
    import hubo_arm.stages.sample as sample
    from tests.fuzz_cases import run_sample_case

    case = {"q0": [0.0, 0.0], "a": [[3.0, 0.5]], "b": [[0.0, 0.0]], "omega_f": 2.0,
            "allow": False, "format": "csv", "rate": 100.0, "accel": None}
    assert run_sample_case(case, workspace).kind == "clear error"
    monkeypatch.setattr(sample, "check_trajectory_for", lambda *args, **kwargs: [])
    assert run_sample_case(case, workspace).kind == "silently wrong"


def test_the_judges_see_an_output_onto_an_input(workspace, monkeypatch):
    import identification.io.provenance as provenance
    from tests.fuzz_cases import run_output_path

    case = {"command": "sample", "target": "an input, ./ spelling", "input": "trajectory"}
    assert run_output_path(case, workspace).kind == "clear error"
    monkeypatch.setattr(provenance, "check_outputs", lambda *args, **kwargs: None)
    assert run_output_path(case, workspace).kind == "silently wrong"


def test_the_judges_see_a_glitch_not_flagged(workspace, monkeypatch):
    import hubo_arm.stages.log_reading as log_reading
    from tests.fuzz_cases import run_log

    case = {"defect": "glitch", "seed": 3, "row": 100, "joint": "j2", "glitch": 7.0}
    assert run_log(case, workspace).kind == "accepted valid"
    monkeypatch.setattr(log_reading, "warn_position_jumps", lambda *args, **kwargs: [])
    assert run_log(case, workspace).kind == "silently wrong"


def test_the_judges_see_hangs_tracebacks_and_unclear_messages(monkeypatch):
    import time

    import tests.fuzz_cases as fuzz_cases

    monkeypatch.setattr(fuzz_cases, "TIME_LIMIT", 0.2)
    assert fuzz_cases.run_case(lambda: time.sleep(5)).kind == "hang"
    assert fuzz_cases.run_case(lambda: [][1]).kind == "traceback"
    assert fuzz_cases.run_case(lambda: np.empty(10**14)).kind == "traceback"

    def two_lines() -> None:
        raise ValueError("a\nb")

    assert fuzz_cases.run_case(two_lines).kind == "unclear error"
    assert fuzz_cases.run_case(lambda: float("x"), names=("traj.json",)).kind == "unclear error"
