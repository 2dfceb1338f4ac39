"""params.json records the drive gains used, per joint name, and a gains file in ``inputs``
with its SHA-256 (a fit from currents can be reproduced and checked from its file)."""

from __future__ import annotations

import hashlib
import json

import pytest

from tests.conftest import run_cli
from tests.test_joint_lists import GAINS, current_log

FAST = ("--friction-model", "none", "--no-armature", "--method", "ols", "--max-cond", "inf",
        "--quiet")


@pytest.mark.parametrize("as_file", [True, False])
def test_params_record_the_gains_per_joint_and_their_file(hubo, tmp_path, as_file):
    log = tmp_path / "currents.csv"
    current_log(hubo, log)
    gains_file = tmp_path / "gains.json"
    gains_file.write_text(json.dumps(GAINS))
    value = str(gains_file) if as_file else ",".join(f"{GAINS[j]:g}" for j in hubo.joint_names)
    out = tmp_path / "params.json"
    result = run_cli("identify", "--data", str(log), "--drive-gains", value, "--out", str(out),
                     *FAST)
    assert result.returncode == 0, result.stderr
    params = json.loads(out.read_text())
    assert params["import"]["drive_gains"] == pytest.approx(GAINS)
    inputs = {entry["path"]: entry["sha256"] for entry in params["inputs"]}
    if as_file:
        assert inputs[str(gains_file)] == hashlib.sha256(gains_file.read_bytes()).hexdigest()
    else:
        assert str(gains_file) not in inputs and str(log) in inputs


def test_log_settings_name_their_files(tmp_path):
    from hubo_arm.stages.log_reading import LogSettings

    columns = tmp_path / "map.json"
    columns.write_text(json.dumps({"t": "time"}))
    assert LogSettings(drive_gains="1,2", columns=str(columns)).input_files() == [columns]
    assert LogSettings(drive_gains=str(tmp_path / "g.json")).input_files() == [
        tmp_path / "g.json"]
    assert LogSettings(drive_gains=[1.0, 2.0], columns="t=time").input_files() == []
