"""Dead or stuck sensors: constant torque columns, stuck positions, measured velocities that
disagree with the positions' derivative (identification.logs.sensor_checks)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from identification.logs.log_import import import_logs
from identification.logs.measurement import JointFriction, simulate_log, write_columns
from identification.logs.sensor_checks import sensor_warnings
from identification.trajectories.fourier import FourierTrajectory

ROOT = Path(__file__).resolve().parents[1]
KUKA = next((folder / "shared" / "data" / "kuka_lwr4" for folder in ROOT.parents
             if (folder / "shared" / "data" / "kuka_lwr4").is_dir()), ROOT / "missing")
KUKA_MAP = ("t=times,q_{joint}=positions[{index}],dq_{joint}=velocities[{index}],"
            "ddq_{joint}=accelerations[{index}],tau_{joint}=torques[{index}]")


def _trajectory(hubo, resting: int | None = None) -> FourierTrajectory:
    """A smooth 6 s excitation of every joint (``resting``: that joint never moves)."""
    from identification.trajectories.fourier import coefficients_from_free, rest_basis

    rng = np.random.default_rng(11)
    basis = rest_basis(5)
    a, b = coefficients_from_free(0.25 * rng.standard_normal(hubo.nv * 8), basis, hubo.nv)
    if resting is not None:
        a[resting], b[resting] = 0.0, 0.0
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    return FourierTrajectory(q0, a, b, 2 * np.pi / 6.0)


def _log(hubo, resting: int | None = None, gains=None, seed: int = 3) -> dict[str, np.ndarray]:
    n = hubo.nv
    return simulate_log(hubo.model, _trajectory(hubo, resting), hubo.joint_names, rate=100.0,
                        periods=2, torque_noise=0.02, position_noise=1e-4,
                        velocity_noise=0.01, jitter=0.002, drive_gains=gains,
                        friction=JointFriction(np.full(n, 0.5), np.full(n, 0.3), np.zeros(n)),
                        rng=np.random.default_rng(seed))


def _warnings(hubo, columns, tmp_path, name="log.csv", gains=None) -> list[str]:
    path = write_columns(tmp_path / name, columns)
    return sensor_warnings(import_logs([path], hubo.joint_names, drive_gains=gains))


def test_ordinary_logs_raise_no_warning(hubo, tmp_path):
    assert _warnings(hubo, _log(hubo), tmp_path) == []
    # a joint that never moves compares noise with noise: no warning either
    assert _warnings(hubo, _log(hubo, resting=2), tmp_path, "rest.csv") == []
    # positions only (nothing to compare) and currents: no warning
    gains = np.full(hubo.nv, 2.0)
    log = {k: v for k, v in _log(hubo, gains=gains).items() if not k.startswith("dq_")}
    assert _warnings(hubo, log, tmp_path, "currents.csv", gains) == []


@pytest.mark.parametrize("prefix", ["tau", "current"])
def test_a_constant_torque_column_is_named(hubo, tmp_path, prefix):
    gains = np.full(hubo.nv, 2.0) if prefix == "current" else None
    columns = _log(hubo, gains=gains)
    joint = hubo.joint_names[4]
    value = 0.0 if prefix == "tau" else 1.25
    columns[f"{prefix}_{joint}"] = np.full_like(columns["t"], value)
    lines = _warnings(hubo, columns, tmp_path, gains=gains)
    assert len(lines) == 1, lines
    assert f"log.csv: column {prefix}_{joint} is constant" in lines[0]
    # the value as the fit sees it: the current times the gain
    assert f"({value * (2.0 if gains is not None else 1.0):g} N m" in lines[0]


def test_stuck_position_while_the_velocity_moves(hubo, tmp_path):
    columns = _log(hubo)
    joint = hubo.joint_names[1]
    columns[f"q_{joint}"] = np.full_like(columns["t"], 0.3)
    lines = _warnings(hubo, columns, tmp_path)
    assert len(lines) == 1, lines
    assert f"column q_{joint} is constant (0.3) while dq_{joint} moves" in lines[0]
    # the numbers are the velocity's own: its RMS below the check's cut-off
    dq = columns[f"dq_{joint}"]
    rms = float(np.sqrt(np.mean(dq**2)))
    reported = float(lines[0].split("RMS ")[1].split(" ")[0])
    assert reported == pytest.approx(rms, rel=0.1)


@pytest.mark.parametrize("change, gain", [
    (lambda dq: -dq, -1.0),  # sign flipped
    (lambda dq: np.degrees(dq), 57.3),  # degrees per second
    (lambda dq: 0.3 * dq, 0.3),  # a wrong scale
    (lambda dq: np.full_like(dq, dq[0]), 0.0),  # stuck at its first value
])
def test_velocities_that_disagree_with_the_positions(hubo, tmp_path, change, gain):
    columns = _log(hubo)
    joint = hubo.joint_names[3]
    columns[f"dq_{joint}"] = change(columns[f"dq_{joint}"])
    lines = _warnings(hubo, columns, tmp_path)
    assert len(lines) == 1, lines
    assert f"column dq_{joint} disagrees with the derivative of q_{joint}" in lines[0]
    reported = float(lines[0].split("gain ")[1].split(" ")[0])
    assert reported == pytest.approx(gain, abs=0.05 * max(1.0, abs(gain)))


def test_the_stage_warns_on_stderr_and_records_it(hubo, tmp_path, capsys):
    from hubo_arm.stages.log_reading import LogSettings, data_specs, import_for_identify

    columns = _log(hubo)
    joint = hubo.joint_names[0]
    columns[f"tau_{joint}"] = np.zeros_like(columns["t"])
    path = write_columns(tmp_path / "dead.csv", columns)
    logs = import_for_identify(hubo, data_specs(str(path)), LogSettings())
    err = capsys.readouterr().err
    assert f"hubo-arm: warning: {path}: column tau_{joint} is constant (0 N m" in err
    assert logs.summary["sensor_warnings"] == [line.split("warning: ", 1)[1]
                                               for line in err.splitlines()
                                               if "is constant" in line]


@pytest.mark.skipif(not KUKA.is_dir(), reason="KUKA LWR4+ logs not present")
def test_the_kuka_logs_raise_no_sensor_warning():
    from identification.logs.column_map import parse_column_map

    joints = [f"lwr_{i}_joint" for i in range(7)]
    for run in (1, 2, 3):
        logs = import_logs([KUKA / f"measurements_{run}.npz"], joints,
                           column_map=parse_column_map(KUKA_MAP))
        assert sensor_warnings(logs) == [], run


@pytest.mark.parametrize("scale", [1.0, -1.0, 2.0])
def test_accelerations_that_disagree_with_the_velocities(hubo, tmp_path, scale):
    """Measured ddq_ (the true accelerations with noise) against the derivative of dq_:
    as logged no warning; a flipped sign or a factor of 2 on one joint is named, with its
    gain."""
    log = _log(hubo)
    rng = np.random.default_rng(8)
    ddq = _trajectory(hubo).evaluate(log["t"])[2] + 0.05 * rng.standard_normal(
        (len(log["t"]), hubo.nv))
    ddq[:, 1] *= scale
    log |= {f"ddq_{j}": ddq[:, k] for k, j in enumerate(hubo.joint_names)}
    lines = _warnings(hubo, log, tmp_path)
    if scale == 1.0:
        assert lines == []
        return
    assert len(lines) == 1 and f"column ddq_{hubo.joint_names[1]} disagrees" in lines[0]
    gain = float(lines[0].split("gain ")[1].split(" ")[0])
    assert abs(gain - scale) < 0.1


def _shifted(columns: dict[str, np.ndarray], rows: int) -> dict[str, np.ndarray]:
    """The log with every dq_ column ``rows`` samples late (negative: early)."""
    out = dict(columns)
    for key, value in columns.items():
        if key.startswith("dq_"):
            out[key] = np.roll(value, rows)
    return out


def test_a_velocity_that_leads_the_positions_is_said_to_lead(hubo, tmp_path):
    """dq_ two samples (20 ms) early: "leads ... by 20 ms", and the likely cause is late
    positions or a shifted column, not a drive's filter."""
    lines = [x for x in _warnings(hubo, _shifted(_log(hubo), -2), tmp_path)
             if "derivative of q_" in x]
    assert len(lines) == hubo.nv, lines
    for line in lines:
        assert " leads the derivative" in line and " lags " not in line
        delay = float(line.split(" by ")[1].split(" ms")[0])
        assert delay == pytest.approx(20.0, abs=1.0)  # the size, without a sign
        assert "positions logged late" in line and "filtered velocity" not in line
    late = _warnings(hubo, _shifted(_log(hubo), 2), tmp_path, "late.csv")
    assert all(" lags the derivative" in x and "filtered velocity" in x for x in late)


def test_the_lag_warning_names_what_the_stage_biases(hubo, tmp_path, capsys):
    """identify: the fit; validate (which fits nothing): the states it scores; a log with
    measured ddq_ too: velocity source auto keeps them, and the line says so."""
    from hubo_arm.stages.log_reading import LogSettings, data_specs, read_rows

    path = write_columns(tmp_path / "late.csv", _shifted(_log(hubo), 2))
    logs = import_logs([path], hubo.joint_names)
    fit, score = sensor_warnings(logs), sensor_warnings(logs, use="score")
    assert fit and all("it biases the fit (velocity source auto takes" in x for x in fit)
    assert len(score) == len(fit) and all("the fit" not in x for x in score)
    assert all("it biases the states the score is computed on" in x for x in score)
    capsys.readouterr()
    read_rows(hubo, data_specs(str(path)), LogSettings())  # how validate reads a log
    said = [x for x in capsys.readouterr().err.splitlines() if "derivative of q_" in x]
    assert said == [f"hubo-arm: warning: {x}" for x in score]
    with pytest.raises(ValueError, match="unknown use"):
        sensor_warnings(logs, use="plot")
    columns = _shifted(_log(hubo), 2)
    for joint in hubo.joint_names:
        columns[f"ddq_{joint}"] = np.gradient(columns[f"dq_{joint}"], columns["t"])
    explicit = sensor_warnings(import_logs([write_columns(tmp_path / "ddq.csv", columns)],
                                           hubo.joint_names))
    lags = [x for x in explicit if "derivative of q_" in x]
    assert lags and all("auto keeps measured dq_ and ddq_" in x for x in lags)
