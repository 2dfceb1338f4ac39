"""Explicit options on logs with measured derivatives are never silently ignored:
``velocity_source="positions"`` on a log with dq_ and ddq_, a given cut-off where the
accelerations are measured, and upsampling (``rate`` above the log's own) in the stds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.stages.identify import run_identify
from identification.logs.data import ExperimentData, plan_segment
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.logs.segments import segment_variance_inflation
from identification.logs.velocity_source import choose_velocity_source
from identification.trajectories.fourier import FourierTrajectory

RATE = 100.0  # Hz
GIVEN = {"friction_model": "viscous"}  # as simulated: no model error, no friction masks


def _trajectory(hubo) -> FourierTrajectory:
    from identification.trajectories.fourier import coefficients_from_free, rest_basis

    rng = np.random.default_rng(21)
    a, b = coefficients_from_free(0.3 * rng.standard_normal(hubo.nv * 8), rest_basis(5),
                                  hubo.nv)
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    return FourierTrajectory(q0, a, b, 2 * np.pi / 6.0)


@pytest.fixture(scope="module")
def logs(hubo, tmp_path_factory):
    """One uniform 100 Hz log written three ways: with dq_ and ddq_ (``full``), with dq_
    only (``dq``), with positions only (``q``)."""
    folder = tmp_path_factory.mktemp("derivatives")
    n = hubo.nv
    trajectory = _trajectory(hubo)
    rng = np.random.default_rng(4)
    columns = simulate_log(hubo.model, trajectory, hubo.joint_names, rate=RATE, periods=2,
                           torque_noise=0.02, position_noise=1e-4, velocity_noise=0.01,
                           friction=JointFriction(np.full(n, 0.5), np.zeros(n), np.zeros(n)),
                           rng=rng)
    ddq = trajectory.evaluate(columns["t"])[2] + 0.05 * rng.standard_normal((len(columns["t"]),
                                                                           n))
    full = dict(columns) | {f"ddq_{j}": ddq[:, k] for k, j in enumerate(hubo.joint_names)}
    only_dq = dict(columns)
    only_q = {k: v for k, v in columns.items() if not k.startswith("dq_")}
    return {name: write_columns(folder / f"{name}.csv", cols)
            for name, cols in (("full", full), ("dq", only_dq), ("q", only_q))}


def _values(result) -> np.ndarray:
    return np.array([p.value for p in result.base_parameters])


def test_positions_drops_measured_velocities_and_accelerations():
    t = np.arange(400) / RATE
    q = np.sin(t)[:, None] * np.ones((1, 2))
    data = ExperimentData(t, q, np.zeros_like(q), ["a", "b"], dq=np.cos(t)[:, None] * [1, 1],
                          ddq=-q)
    (out,), choice = choose_velocity_source([data], 5.0, "positions")
    assert out.dq is None and out.ddq is None
    assert choice.mode == "positions" and choice.sources == ["positions", "positions"]
    for mode in ("auto", "measured"):  # measured accelerations are used as they are
        (kept,), choice = choose_velocity_source([data], 5.0, mode)
        assert kept is data and choice is None


def test_identify_positions_on_a_log_with_accelerations_uses_the_positions(hubo, logs,
                                                                          tmp_path):
    positions = run_identify(hubo, logs["full"], tmp_path / "p.json", cutoff=5.0,
                             velocity_source="positions", **GIVEN)
    # the oracle: the same log with its dq_ and ddq_ columns removed
    only_q = run_identify(hubo, logs["q"], tmp_path / "q.json", cutoff=5.0, **GIVEN)
    assert np.allclose(_values(positions), _values(only_q), rtol=1e-9, atol=1e-12)
    measured = run_identify(hubo, logs["full"], tmp_path / "m.json", cutoff=5.0,
                            velocity_source="measured", **GIVEN)
    assert not np.allclose(_values(positions), _values(measured), rtol=1e-3)
    record = json.loads((tmp_path / "p.json").read_text())
    assert record["derivatives"] == "estimated" and record["cutoff"] == 5.0
    assert record["import"]["velocity_source"]["mode"] == "positions"
    assert "dq_ and ddq_ are not used" in record["import"]["velocity_source"]["text"]
    (file,) = record["import"]["files"]
    assert file["velocity_source"].startswith("estimated from the positions")
    assert file["acceleration_source"].startswith("estimated from the positions")
    kept = json.loads((tmp_path / "m.json").read_text())
    assert kept["derivatives"] == "measured"
    assert kept["import"]["files"][0]["velocity_source"] == "measured (dq_ columns)"


def test_the_file_record_agrees_with_the_mode_without_accelerations(hubo, logs, tmp_path):
    run_identify(hubo, logs["dq"], tmp_path / "p.json", cutoff=5.0,
                 velocity_source="positions", **GIVEN)
    record = json.loads((tmp_path / "p.json").read_text())["import"]
    assert record["velocity_source"]["mode"] == "positions"
    assert record["files"][0]["velocity_source"].startswith("estimated from the positions")
    assert record["files"][0]["acceleration_source"] == "estimated"


def test_a_given_cutoff_on_measured_accelerations_is_warned_about(hubo, logs, tmp_path,
                                                                  capsys):
    result = run_identify(hubo, logs["full"], tmp_path / "c.json", cutoff=7.0, **GIVEN)
    lines = [line for line in capsys.readouterr().err.splitlines() if "cut-off 7 Hz" in line]
    assert len(lines) == 1
    assert f"not applied to {logs['full']}" in lines[0]
    assert "measured (ddq_ columns)" in lines[0] and "--velocity-source positions" in lines[0]
    assert result.derivatives == "measured" and result.cutoff is None
    # estimated derivatives: the cut-off is applied, nothing to warn about
    run_identify(hubo, logs["dq"], tmp_path / "d.json", cutoff=7.0, **GIVEN)
    assert "cut-off 7 Hz" not in capsys.readouterr().err


def test_payload_reads_with_the_same_rule(hubo, logs):
    from hubo_arm.stages.log_reading import LogSettings, data_specs, read_logs

    read = read_logs(hubo, data_specs(str(logs["full"])),
                     LogSettings(velocity_source="positions"), 5.0, None)
    assert all(s.dq is None and s.ddq is None for s in read.segments)
    assert all(p.filtered for p in read.plans.prepared)
    assert read.imported.files[0]["acceleration_source"].startswith("estimated")


def test_upsampled_variance_inflation_counts_the_logs_own_samples(logs):
    t = np.arange(1000) / 500.0
    q = np.sin(t)[:, None]
    measured = ExperimentData(t, q, q, ["a"], dq=q, ddq=q)
    info = plan_segment(measured)
    assert segment_variance_inflation(info, measured, 500.0) == 1.0
    assert segment_variance_inflation(info, measured, 100.0) == pytest.approx(5.0)
    positions = ExperimentData(t, q, q, ["a"])
    info = plan_segment(positions, cutoff=5.0)
    # not upsampled: the filter's own correction, unchanged
    assert segment_variance_inflation(info, positions, 500.0) == info.variance_inflation
    # the filter's band (about 2 x 5 Hz) is narrower than the log's own 100 Hz: no change
    assert segment_variance_inflation(info, positions, 100.0) == info.variance_inflation
    # a log of 8 Hz upsampled to 500: its 8 independent values per second count
    assert segment_variance_inflation(info, positions, 8.0) == pytest.approx(
        500.0 / info.decimate / 8.0)


@pytest.mark.parametrize("log, options", [
    ("full", {}),  # measured derivatives: the rows are the log's (interpolated) samples
    ("q", {"cutoff": 5.0}),  # estimated at a given cut-off
])
def test_upsampling_keeps_the_stds(hubo, logs, tmp_path, capsys, log, options):
    own = run_identify(hubo, logs[log], tmp_path / "own.json", **GIVEN, **options)
    up = run_identify(hubo, logs[log], tmp_path / "up.json", rate=5 * RATE, **GIVEN,
                      **options)
    err = capsys.readouterr().err
    assert err.count("resampled at 500 Hz, 5x its own 100 Hz") == 1
    std_own = np.array([p.std for p in own.base_parameters])
    std_up = np.array([p.std for p in up.base_parameters])
    ratio = std_up / std_own
    assert np.all(np.abs(ratio - 1.0) < 0.15), (ratio.min(), ratio.max())
    # the estimate is the same within its std
    assert np.all(np.abs(_values(up) - _values(own)) < std_own)


def test_payload_warns_about_a_given_cutoff_on_measured_accelerations(hubo, logs, tmp_path):
    """payload, like identify: a --cutoff given on a log whose accelerations are measured is
    not applied, and says so once; read from the params file it is not warned about."""
    from hubo_arm.stages.payload import run_payload

    params = tmp_path / "params.json"
    run_identify(hubo, logs["full"], params, **GIVEN)
    for given, expected in ((7.0, 1), (None, 0)):
        said: list[str] = []
        run_payload(hubo, params, logs["full"], tmp_path / f"payload_{given}.json",
                    cutoff=given, warn=said.append)
        unused = [line for line in said if "not applied to" in line]
        assert len(unused) == expected
        assert all("cut-off 7 Hz" in line and "--velocity-source positions" in line
                   for line in unused)
