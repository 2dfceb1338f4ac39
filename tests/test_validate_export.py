"""validate of an exported URDF (``--params nominal``) scores what export wrote: the
URDF's inertials, ``<dynamics damping friction>``, ``<dynamics armature>`` and the sidecar
beside it (offsets, Coulomb speed, rotor inertia). The oracle: validate of the params file
the export came from (the export reload reproduces its torques to 1e-12)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.stages.export import run_export
from hubo_arm.stages.validate import run_validate
from identification.io.provenance import file_sha256
from identification.logs.measurement import simulate_log, write_columns
from identification.regressor.observation import ColumnSet
from tests.test_export import _params_file, identified
from tests.test_identify import fourier_trajectory

COLUMNS = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=0.03, armature=True)


@pytest.fixture(scope="module")
def exported(hubo, tmp_path_factory):
    """A physical estimate with offsets, a smooth Coulomb sign and rotor inertia, its
    params.json, its export (URDF + sidecar) and a log."""
    folder = tmp_path_factory.mktemp("validate_export")
    case = identified(hubo, COLUMNS, seed=7)
    params = folder / "params.json"
    _params_file(params, case, case["est"].theta, "physical")
    raw = json.loads(params.read_text())
    raw.update(coulomb_speed=COLUMNS.coulomb_speed, friction_model=COLUMNS.model)
    params.write_text(json.dumps(raw))
    run_export(None, params, folder / "id.urdf", warn=lambda _m: None)
    columns = simulate_log(hubo.model, fourier_trajectory(hubo, seed=3), hubo.joint_names,
                           rate=100.0, torque_noise=0.02, velocity_noise=0.01,
                           rng=np.random.default_rng(3))
    write_columns(folder / "log.csv", columns)
    return folder


def test_validate_of_the_export_equals_validate_of_its_params(exported):
    folder = exported
    said: list[str] = []
    estimate = run_validate(None, folder / "params.json", folder / "log.csv")
    urdf = run_validate(str(folder / "id.urdf"), "nominal", folder / "log.csv",
                        out_path=folder / "report.json", progress=said.append)
    for joint, metrics in estimate.joints.items():
        assert urdf.joints[joint].rms_error == pytest.approx(metrics.rms_error, rel=1e-9)
        assert urdf.joints[joint].max_error == pytest.approx(metrics.max_error, rel=1e-9)
    assert urdf.overall.rms_error == pytest.approx(estimate.overall.rms_error, rel=1e-9)
    # said in one line and recorded: what the nominal model holds, the sidecar an input
    line = [m for m in said if "nominal model of id.urdf" in m]
    assert len(line) == 1 and "sidecar id.urdf.dynamics.json" in line[0]
    report = json.loads((folder / "report.json").read_text())
    assert "damping" in report["nominal"] and "sidecar" in report["nominal"]
    assert report["friction_model"] == "viscous-coulomb-offset"
    assert report["coulomb_speed"] == COLUMNS.coulomb_speed
    side = folder / "id.urdf.dynamics.json"
    assert {"path": str(side), "sha256": file_sha256(side)} in report["inputs"]
    assert report["robot"] == str((folder / "id.urdf").resolve())


def test_the_urdf_alone_misses_the_sidecar(exported, tmp_path):
    """Without its sidecar the export's URDF still scores its damping and friction (hard
    sign), and no longer equals the estimate: the sidecar is what makes them equal."""
    folder = exported
    (tmp_path / "id.urdf").write_bytes((folder / "id.urdf").read_bytes())
    estimate = run_validate(None, folder / "params.json", folder / "log.csv")
    alone = run_validate(str(tmp_path / "id.urdf"), "nominal", folder / "log.csv",
                         out_path=tmp_path / "r.json")
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["friction_model"] == "viscous-coulomb" and report["coulomb_speed"] == 0.0
    assert "sidecar" not in report["nominal"]
    assert abs(alone.overall.rms_error - estimate.overall.rms_error) > \
        1e-4 * estimate.overall.rms_error


def test_a_sidecar_whose_armature_disagrees_with_its_urdf_is_refused(exported, hubo, tmp_path,
                                                                     capsys):
    """validate reads the pair with the export's own reader: a sidecar whose rotor inertia
    differs from its URDF's ``<dynamics armature>`` (the pair edited apart) is refused by
    both, naming the URDF and the joint; on the command line, one line and exit 2."""
    from hubo_arm.cli import main
    from identification.errors import DataError
    from identification.urdf.export import load_identified_dynamics

    folder = exported
    urdf, side = tmp_path / "id.urdf", tmp_path / "id.urdf.dynamics.json"
    urdf.write_bytes((folder / "id.urdf").read_bytes())
    record = json.loads((folder / "id.urdf.dynamics.json").read_text())
    # the matching pair reads (validate equals its params' score: the test above)
    side.write_text(json.dumps(record))
    run_validate(str(urdf), "nominal", folder / "log.csv")
    joint = hubo.joint_names[2]
    assert record["armature"][2] > 0
    record["armature"][2] *= 1.5
    side.write_text(json.dumps(record))
    expected = rf"id\.urdf: joint {joint}: <dynamics armature> .* differs from the sidecar's"
    for read in (lambda: run_validate(str(urdf), "nominal", folder / "log.csv"),
                 lambda: load_identified_dynamics(urdf)):
        with pytest.raises(DataError, match=expected) as caught:
            read()
        assert caught.value.joint == joint and caught.value.file == str(urdf)
    capsys.readouterr()
    code = main(["validate", "--robot", str(urdf), "--params", "nominal", "--data",
                 str(folder / "log.csv")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("hubo-arm: error: ")
    assert f"joint {joint}" in err and str(urdf) in err
    # a sidecar for other joints than the robot's is refused by the same reader
    record["armature"][2] /= 1.5
    record["joint_names"] = record["joint_names"][::-1]
    side.write_text(json.dumps(record))
    with pytest.raises(DataError, match="the sidecar's joints .* differ from the"):
        run_validate(str(urdf), "nominal", folder / "log.csv")
