"""sample writes a provenance sidecar ``<out>.json`` beside the file it samples, and
point-to-point records its inputs (review finding I)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.results.sample import SampleResult, sidecar_path
from hubo_arm.stages.point_to_point import run_point_to_point
from hubo_arm.stages.sample import run_sample
from identification.io.provenance import file_sha256
from identification.trajectories.fourier import FourierTrajectory
from tests.conftest import run_cli


@pytest.fixture(scope="module")
def trajectory_file(hubo, tmp_path_factory):
    rng = np.random.default_rng(0)
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    trajectory = FourierTrajectory(q0, 0.05 * rng.standard_normal((3, hubo.nv)),
                                   0.05 * rng.standard_normal((3, hubo.nv)), 2 * np.pi / 4.0)
    path = tmp_path_factory.mktemp("sample") / "traj.json"
    path.write_text(json.dumps(trajectory.to_dict() | {"robot": "hubo_arm",
                                                       "joint_names": hubo.joint_names}))
    return path


def test_csv_sidecar_records_inputs_settings_and_the_file(hubo, trajectory_file, tmp_path):
    columns = tmp_path / "map.json"
    columns.write_text(json.dumps({"t": "time", "q_{joint}": "A{number}*0.5"}))
    out = tmp_path / "play.csv"
    result = run_sample(hubo, trajectory_file, out, rate=50.0, periods=2,
                        columns=str(columns))
    record = json.loads(sidecar_path(out).read_text())
    assert sidecar_path(out).name == "play.csv.json"
    assert record["data_sha256"] == file_sha256(out)
    assert {(e["path"], e["sha256"]) for e in record["inputs"]} == {
        (str(trajectory_file), file_sha256(trajectory_file)),
        (str(hubo.urdf_path), file_sha256(hubo.urdf_path)),
        (str(columns), file_sha256(columns))}
    assert record["settings"]["rate"] == 50.0 and record["settings"]["periods"] == 2
    assert record["settings"]["format"] == "csv"
    assert record["settings"]["columns"]["q_{joint}"] == "A{number}*0.5"
    assert record["robot"] == "hubo_arm" and record["joint_names"] == hubo.joint_names
    assert record["trajectory_kind"] == "fourier" and "numpy" in record["software"]
    assert record["rows"] == 2 * 4 * 50 + 1 == result.rows
    assert SampleResult.from_json(record) == result  # the record reads back as written


def test_joint_trajectory_sidecar_and_cli(trajectory_file, tmp_path):
    out = tmp_path / "jt.json"
    done = run_cli("sample", "--trajectory", str(trajectory_file), "--format",
                   "joint-trajectory", "--rate", "20", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    record = json.loads((tmp_path / "jt.json.json").read_text())
    assert record["data_sha256"] == file_sha256(out)
    assert record["settings"]["format"] == "joint-trajectory"
    assert json.loads(done.stdout)["sidecar"] == str(tmp_path / "jt.json.json")


def test_both_files_or_neither(hubo, trajectory_file, tmp_path):
    out = tmp_path / "play.csv"
    sidecar_path(out).mkdir()  # the sidecar cannot be written
    with pytest.raises(ValueError, match="play.csv.json"):
        run_sample(hubo, trajectory_file, out, rate=20.0)
    assert not out.exists()


def test_point_to_point_records_its_urdf_and_obstacles(hubo, tmp_path):
    obstacles = tmp_path / "far.json"
    obstacles.write_text(json.dumps({"obstacles": [
        {"type": "sphere", "radius": 0.1, "position": [5.0, 5.0, 5.0]}]}))
    out = tmp_path / "p2p.json"
    run_point_to_point(hubo, out, points=1, rest=0.2, obstacles=str(obstacles))
    record = json.loads(out.read_text())
    assert {(e["path"], e["sha256"]) for e in record["inputs"]} == {
        (str(hubo.urdf_path), file_sha256(hubo.urdf_path)),
        (str(obstacles), file_sha256(obstacles))}


def test_a_suffix_of_the_other_format_names_the_format(hubo, trajectory_file, tmp_path):
    with pytest.raises(ValueError, match=r"x\.yaml: a \.yaml file is written with format "
                       r"'joint-trajectory' \(--format joint-trajectory\)"):
        run_sample(hubo, trajectory_file, tmp_path / "x.yaml", rate=20.0)
    with pytest.raises(ValueError, match=r"format 'joint-trajectory' writes \.json or"):
        run_sample(hubo, trajectory_file, tmp_path / "x.csv", rate=20.0,
                   format="joint-trajectory")
    assert not list(tmp_path.iterdir())
