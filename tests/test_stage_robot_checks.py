"""validate, payload, export (and control) use the robot given and record it (``robot``, its URDF's
SHA-256 in ``inputs``), checked against the URDF params.json was identified with: another
URDF file is a one-line warning naming both, a URDF whose kinematics no longer fit the
base parameters a refusal that says the URDF differs, another joint set an error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.cli import main
from hubo_arm.errors import HuboArmError
from hubo_arm.stages.export import run_export
from hubo_arm.stages.validate import run_validate
from identification.io.provenance import file_sha256, inputs_record
from identification.logs.measurement import simulate_log, write_columns
from identification.regressor.observation import ColumnSet
from tests.test_export import _params_file, identified
from tests.test_identify import fourier_trajectory


@pytest.fixture(scope="module")
def case(hubo, tmp_path_factory):
    """A physical estimate's params.json recording the URDF (as identify does), two other
    URDFs (the same kinematics with a comment; the elbow 2 cm longer) and a log."""
    folder = tmp_path_factory.mktemp("robot_checks")
    found = identified(hubo, ColumnSet(friction=True), seed=2)
    params = folder / "params.json"
    _params_file(params, found, found["est"].theta, "physical")
    raw = json.loads(params.read_text())
    raw["inputs"] = inputs_record([hubo.urdf_path])
    params.write_text(json.dumps(raw))
    text = hubo.urdf_path.read_text()
    (folder / "comment.urdf").write_text(text.replace("</robot>", "<!-- edited --></robot>"))
    elbow = 'xyz="0.021993590404 -0.018 -0.157504553055"'
    assert text.count(elbow) == 1
    (folder / "longer.urdf").write_text(text.replace(
        elbow, 'xyz="0.021993590404 -0.018 -0.177504553055"'))
    columns = simulate_log(hubo.model, fourier_trajectory(hubo, seed=4), hubo.joint_names,
                           rate=100.0, torque_noise=0.02, rng=np.random.default_rng(4))
    write_columns(folder / "log.csv", columns)
    return folder


def test_validate_records_the_urdf_used_and_warns_when_it_differs(hubo, case):
    warned: list[str] = []
    other = case / "comment.urdf"
    result = run_validate(str(other), case / "params.json", case / "log.csv",
                          out_path=case / "r.json", warn=warned.append)
    assert len(warned) == 1 and "\n" not in warned[0]
    assert str(other.resolve()) in warned[0] and str(hubo.urdf_path) in warned[0]
    assert file_sha256(other)[:12] in warned[0]
    assert file_sha256(hubo.urdf_path)[:12] in warned[0]
    assert result.robot == str(other.resolve())
    report = json.loads((case / "r.json").read_text())
    assert report["robot"] == str(other.resolve())
    assert {"path": str(other.resolve()), "sha256": file_sha256(other)} in report["inputs"]
    # the identified URDF itself: no warning, and recorded
    warned.clear()
    same = run_validate(None, case / "params.json", case / "log.csv", warn=warned.append)
    assert warned == [] and same.robot == "hubo_arm"
    assert file_sha256(hubo.urdf_path) in [e["sha256"] for e in same.inputs]
    # the same kinematics score the same
    assert same.overall.rms_error == pytest.approx(result.overall.rms_error, rel=1e-12)


def test_a_urdf_whose_kinematics_do_not_fit_is_refused_saying_so(case, capsys):
    for run in (lambda: run_export(str(case / "longer.urdf"), case / "params.json",
                                   case / "x.urdf", warn=lambda _m: None),
                lambda: run_validate(str(case / "longer.urdf"), case / "params.json",
                                     case / "log.csv", warn=lambda _m: None)):
        with pytest.raises(HuboArmError, match="differs from the one identified") as info:
            run()
        assert "edited or mixes" not in str(info.value)
    code = main(["export", "--params", str(case / "params.json"), "--robot",
                 str(case / "longer.urdf"), "--out", str(case / "x.urdf")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and "differs from the one identified" in err[-1]
    assert err[-1].startswith("hubo-arm: error: ") and not (case / "x.urdf").exists()


def test_export_with_another_urdf_file_warns_and_records_it(case):
    warned: list[str] = []
    result = run_export(str(case / "comment.urdf"), case / "params.json", case / "c.urdf",
                        warn=warned.append)
    assert any("is not the URDF" in w and "comment.urdf" in w for w in warned)
    assert result.robot == str((case / "comment.urdf").resolve())


def test_another_joint_set_stays_an_error(case):
    with pytest.raises(HuboArmError, match="joints do not fit robot 'ur5'"):
        run_validate("ur5", case / "params.json", case / "log.csv", warn=lambda _m: None)


def test_sample_uses_the_robot_the_trajectory_file_names(tmp_path):
    """No --robot: the trajectory file's robot and joints (a UR5 file is not read as the
    six-joint HUBO arm's)."""
    from hubo_arm.robot import load_robot
    from identification.trajectories.fourier import (
        FourierTrajectory,
        coefficients_from_free,
        rest_basis,
    )

    ur5 = load_robot("ur5")
    rng = np.random.default_rng(5)
    a, b = coefficients_from_free(0.05 * rng.standard_normal(ur5.nv * 8), rest_basis(5),
                                  ur5.nv)
    motion = FourierTrajectory(0.5 * (ur5.q_exc_lower + ur5.q_exc_upper), a, b,
                               2 * np.pi / 4.0)
    path = tmp_path / "traj.json"
    path.write_text(json.dumps({**motion.to_dict(), "robot": "ur5",
                                "joint_names": ur5.joint_names}))
    out = tmp_path / "s.csv"
    assert main(["sample", "--trajectory", str(path), "--out", str(out), "--rate", "50",
                 "--allow-limit-violation", "--quiet"]) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert f"q_{ur5.joint_names[0]}" in header and len(
        [h for h in header if h.startswith("q_")]) == ur5.nv


def test_control_checks_the_urdf_as_validate_and_export_do(case, capsys):
    from hubo_arm.stages.control import run_control

    with pytest.raises(HuboArmError, match="differs from the one identified") as info:
        run_control(str(case / "longer.urdf"), case / "params.json", duration=0.05,
                    plots=False, out_dir=case / "control_longer")
    assert "edited or mixes" not in str(info.value)
    capsys.readouterr()
    run_control(str(case / "comment.urdf"), case / "params.json", duration=0.05, plots=False,
                out_dir=case / "control_comment")
    warned = [line for line in capsys.readouterr().err.splitlines() if "is not the URDF" in line]
    assert len(warned) == 1 and "comment.urdf" in warned[0]
