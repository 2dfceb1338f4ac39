"""validate on an arm with a prismatic joint: its errors are in N, the revolute joints' in
N m, so nothing adds the two. Per joint each metric keeps its joint's unit; the pooled RMS
and max errors are given per unit (``overall_by_unit``), and ``overall`` pools only the
normalised RMS and the variance explained. An all-revolute arm's report is as before. The
oracle: the errors of the predictions file, pooled by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.cli import main
from hubo_arm.results.validate import ValidateResult
from hubo_arm.robot import load_robot
from hubo_arm.stages.validate import run_validate
from identification.logs.measurement import simulate_log, write_columns
from identification.trajectories.fourier import FourierTrajectory

JOINT = """  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{origin}" rpy="0 0 0"/><axis xyz="{axis}"/>
    <limit lower="-0.3" upper="0.3" velocity="2" effort="50"/>
  </joint>
  <link name="{child}">
    <inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
"""
NOISE = np.array([0.5, 0.05, 0.02])  # N on the slider, N m on the two revolute joints


def arm_text(first: str) -> str:
    """A three-joint arm: j1 (``first``: prismatic or revolute) along z, then two revolute
    joints about y and x."""
    joints = [("j1", first, "base", "l1", "0 0 0.1", "0 0 1", 1.5),
              ("j2", "revolute", "l1", "l2", "0 0 0.1", "0 1 0", 1.0),
              ("j3", "revolute", "l2", "l3", "0.2 0 0", "1 0 0", 0.5)]
    body = "".join(JOINT.format(name=n, kind=k, parent=p, child=c, origin=o, axis=a, mass=m)
                   for n, k, p, c, o, a, m in joints)
    return f'<?xml version="1.0"?>\n<robot name="slide">\n  <link name="base"/>\n{body}</robot>\n'


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    """The arm with a prismatic first joint and its all-revolute twin, each with a log of
    the same motion (torque noise only: the nominal model is the simulation's)."""
    folder = tmp_path_factory.mktemp("validate_units")
    out = {}
    for kind in ("prismatic", "revolute"):
        urdf = folder / f"{kind}.urdf"
        urdf.write_text(arm_text(kind))
        robot = load_robot(urdf)
        trajectory = FourierTrajectory(np.zeros(3), 0.3 * np.array([[1.0, -0.8, 0.6]]),
                                       0.2 * np.array([[0.5, 0.7, -0.9]]), 2 * np.pi / 4.0)
        columns = simulate_log(robot.model, trajectory, robot.joint_names, rate=100.0,
                               torque_noise=NOISE, velocity_noise=0.001,
                               rng=np.random.default_rng(5))
        out[kind] = (robot, write_columns(folder / f"{kind}.csv", columns))
    return folder, out


def _errors(path, joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    with np.load(path) as table:
        measured = np.column_stack([table[f"tau_{j}"] for j in joints])
        predicted = np.column_stack([table[f"pred_nominal_{j}"] for j in joints])
    return predicted - measured, measured


def test_pooled_errors_are_per_unit_on_a_prismatic_arm(arms, tmp_path):
    _, found = arms
    robot, log = found["prismatic"]
    said: list[str] = []
    result = run_validate(robot, "nominal", log, out_path=tmp_path / "report.json",
                          predictions_path=tmp_path / "pred.npz", progress=said.append)
    error, measured = _errors(tmp_path / "pred.npz", robot.joint_names)
    assert result.effort_units["joints"] == {"j1": "N", "j2": "N m", "j3": "N m"}
    assert "pooled" in result.effort_units["pooled"]
    # per joint: each in its own unit, the oracle's numbers (the slider's noise is in N)
    for j, name in enumerate(robot.joint_names):
        assert result.joints[name].rms_error == pytest.approx(
            np.sqrt(np.mean(error[:, j] ** 2)), rel=1e-9)
    assert result.joints["j1"].rms_error == pytest.approx(NOISE[0], rel=0.2)
    # pooled per unit: N over the slider alone, N m over the two revolute joints
    by_unit = result.model.overall_by_unit
    assert list(by_unit) == ["N", "N m"]
    for unit, cols in (("N", [0]), ("N m", [1, 2])):
        e, tau = error[:, cols], measured[:, cols]
        assert by_unit[unit].rms_error == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-9)
        assert by_unit[unit].max_error == pytest.approx(np.max(np.abs(e)), rel=1e-12)
        assert by_unit[unit].normalised_rms == pytest.approx(
            np.sqrt(np.sum(e ** 2) / np.sum(tau ** 2)), rel=1e-9)
        assert by_unit[unit].n_samples == e.size
    # the unit-free pooled entry: no RMS or max in a mixed unit, the normalised RMS kept
    overall = result.overall
    assert overall.rms_error is None and overall.max_error is None
    assert overall.normalised_rms == pytest.approx(
        np.sqrt(np.sum(error ** 2) / np.sum(measured ** 2)), rel=1e-9)
    assert overall.n_samples == error.size
    assert set(result.moving.overall_by_unit) == {"N", "N m"}
    assert result.moving.overall.rms_error is None
    # recorded and read back; the progress line gives each unit its own number
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["overall"]["rms_error"] is None and set(report["overall_by_unit"]) == {
        "N", "N m"}
    assert set(report["files"][0]["overall_by_unit"]) == {"N", "N m"}
    assert ValidateResult.read(tmp_path / "report.json") == result
    assert result.summary()["overall_by_unit"]["N"]["rms_error"] == by_unit["N"].rms_error
    line = next(m for m in said if m.startswith("validate: nominal:"))
    assert f"{by_unit['N'].rms_error:.4g} N," in line
    assert f"{by_unit['N m'].rms_error:.4g} N m" in line


def test_the_table_keeps_each_joints_unit(arms, tmp_path, capsys):
    folder, found = arms
    _, log = found["prismatic"]
    assert main(["validate", "--robot", str(folder / "prismatic.urdf"), "--params", "nominal",
                 "--data", str(log), "--plots", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0][15:19].strip() == "unit" and "(N m)" not in lines[0]
    rows = {(line[:14].strip(), line[15:19].strip()): line[19:].split() for line in lines[1:7]}
    assert list(rows) == [("j1", "N"), ("j2", "N m"), ("j3", "N m"), ("all", "N"),
                          ("all", "N m"), ("all", "-")]
    assert all(cell != "-" for cell in rows["all", "N"][:4])
    unit_free = rows["all", "-"]
    assert unit_free[0] == "-" and unit_free[2] == "-"  # no RMS or max across N and N m
    assert unit_free[1] != "-"  # the normalised RMS is pooled
    assert any("pooled per unit" in line for line in lines)


def test_an_all_revolute_arm_reports_as_before(arms, tmp_path, capsys):
    _, found = arms
    robot, log = found["revolute"]
    result = run_validate(robot, "nominal", log, out_path=tmp_path / "report.json",
                          predictions_path=tmp_path / "pred.npz")
    error, _ = _errors(tmp_path / "pred.npz", robot.joint_names)
    report = json.loads((tmp_path / "report.json").read_text())
    assert "effort_units" not in report and "overall_by_unit" not in report
    assert "overall_by_unit" not in report["moving"]
    assert "overall_by_unit" not in report["files"][0]
    assert report["overall"]["rms_error"] == pytest.approx(np.sqrt(np.mean(error ** 2)),
                                                           rel=1e-9)
    assert result.model.overall_by_unit is None and result.effort_units is None
    assert "overall_by_unit" not in result.summary()
    assert main(["validate", "--robot", str(robot.urdf_path), "--params", "nominal", "--data",
                 str(log), "--plots", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["joint", "RMS", "(N"] and "unit" not in out[0]
    assert [line.split()[0] for line in out[1:5]] == ["j1", "j2", "j3", "all"]
    assert float(out[4].split()[1]) == pytest.approx(report["overall"]["rms_error"],
                                                     rel=1e-3)


def test_the_run_report_gives_each_joint_its_unit_on_a_prismatic_arm(arms, tmp_path):
    """The pipeline report's validation table: the unit beside each joint, no "(N m)" in
    the header, the unit-free 'all' row and one pooled row per unit (report.json's)."""
    from dataclasses import replace

    from hubo_arm.layout import LAYOUT
    from hubo_arm.report import Report, RunFiles, Table, _validation

    _, found = arms
    robot, log = found["prismatic"]
    result = run_validate(robot, "nominal", log, out_path=tmp_path / "report.json")
    files = replace(RunFiles.read(tmp_path, dict(LAYOUT)), validation=result)
    report = Report(tmp_path)
    _validation(report, files)
    table = next(b for b in report.blocks if isinstance(b, Table)
                 and b.anchor == "validation-validation")
    assert not any("N m" in h for h in table.header)
    labels = [row[0] for row in table.rows]
    assert labels == ["j1 (N)", "j2 (N m)", "j3 (N m)", "all", "all in N", "all in N m"]
    by_label = dict(zip(labels, table.rows, strict=True))
    assert by_label["all"][1] == "-"  # no RMS in a mixed unit
    assert float(by_label["all in N"][1]) == pytest.approx(
        result.model.overall_by_unit["N"].rms_error, rel=1e-5)
