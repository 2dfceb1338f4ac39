"""Logs at two rates, one with measured velocities that lag its positions: the lag is
measured per file and rate, the lagging file's velocities come from its positions (the
rule its warning states), the other file keeps its own choice, and the fit does not
depend on the order of the files. Ground truth: the simulation's truth sidecar."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hubo_arm.stages.identify import run_identify
from hubo_arm.stages.measure import run_measure
from identification.io.atomic import atomic_write_json
from identification.logs.measurement import write_columns
from tests.test_identify import fourier_trajectory

DELAY = 0.01  # s: 5 samples at 500 Hz, one at 100 Hz
OPTIONS = dict(armature=False, friction_model="viscous-coulomb-offset", coulomb_speed=0.01,
               cutoff=5.0)


def _columns(path: Path) -> dict[str, np.ndarray]:
    table = np.genfromtxt(path, delimiter=",", names=True)
    return {name: table[name] for name in table.dtype.names}


@pytest.fixture(scope="module")
def logs(hubo, tmp_path_factory):
    """A 100 Hz log with its dq_ on time and a 500 Hz log whose dq_ are ``DELAY`` late,
    the same robot; also the late log without its dq_ columns (positions only)."""
    folder = tmp_path_factory.mktemp("lag_rates")
    trajectory = fourier_trajectory(hubo, seed=5)
    atomic_write_json(folder / "traj.json", {"robot": hubo.name, "joint_names": hubo.joint_names,
                                             **trajectory.to_dict()})
    measure = dict(velocity_noise=0.002, armature=False,
                   torque_noise=0.01, position_noise=1e-4, friction=True)
    run_measure(hubo, folder / "traj.json", folder / "on_time.csv", rate=100.0, periods=3,
                seed=1, **measure)
    run_measure(hubo, folder / "traj.json", folder / "late_source.csv", rate=500.0, periods=2,
                seed=2, **measure)
    columns = _columns(folder / "late_source.csv")
    rows = round(DELAY * 500.0)
    late = {k: np.concatenate([v[:1].repeat(rows), v[:-rows]]) if k.startswith("dq_") else v
            for k, v in columns.items()}
    write_columns(folder / "late.csv", late)
    write_columns(folder / "late_positions.csv",
                  {k: v for k, v in columns.items() if not k.startswith("dq_")})
    return folder


def _fit(hubo, data, out, capsys, **changes):
    capsys.readouterr()
    result = run_identify(hubo, data, out, **OPTIONS, **changes)
    lines = [x for x in capsys.readouterr().err.splitlines() if "the derivative of q_" in x]
    params = json.loads(Path(out).read_text())
    return result, lines, np.array([p["value"] for p in params["base_parameters"]]), params


def test_the_lagging_file_takes_its_positions_whatever_the_order(hubo, logs, tmp_path, capsys):
    on_time, late = str(logs / "on_time.csv"), str(logs / "late.csv")
    first, lines, values, params = _fit(hubo, [on_time, late], tmp_path / "a.json", capsys)
    swapped, swapped_lines, swapped_values, _ = _fit(hubo, [late, on_time],
                                                     tmp_path / "b.json", capsys)
    # the warning names the lagging file only, per joint, with its delay
    for found in (lines, swapped_lines):
        assert len(found) == hubo.nv and all(x.split("warning: ")[1].startswith(f"{late}:")
                                             and " lags " in x for x in found)
        delays = [float(re.search(r" by ([0-9.]+) ms", x).group(1)) for x in found]
        assert np.allclose(delays, 1e3 * DELAY, atol=0.1)
    for result in (first, swapped):
        choice = result.import_summary["velocity_source"]
        assert choice["lagging_measured_velocities"] == {late: hubo.joint_names}
        assert set(choice["files"][late].values()) == {"positions"}  # as the warning says
        assert set(choice["files"][on_time].values()) == {"measured"}  # its dq_ are on time
        assert late in choice["text"] and on_time not in choice["text"]
    np.testing.assert_allclose(swapped_values, values, rtol=1e-7, atol=1e-9)
    # oracle: the same fit as the lagging file's positions alone (its dq_ columns removed)
    _, none, alone, _ = _fit(hubo, [on_time, str(logs / "late_positions.csv")],
                             tmp_path / "c.json", capsys)
    assert none == []
    np.testing.assert_allclose(values, alone, rtol=1e-7, atol=1e-9)
    # against the truth: the lag biased the fit that uses the measured dq_
    _, _, _, truth_fit = _fit(hubo, on_time, tmp_path / "t.json", capsys)
    truth = np.array([p["true_value"] for p in truth_fit["base_parameters"]])
    std = np.array([p["std"] for p in params["base_parameters"]])
    _, _, measured, lagged = _fit(hubo, [on_time, late], tmp_path / "m.json", capsys,
                                  velocity_source="measured")
    measured_std = np.array([p["std"] for p in lagged["base_parameters"]])
    z = np.sqrt(np.mean(((values - truth) / std) ** 2))
    z_measured = np.sqrt(np.mean(((measured - truth) / measured_std) ** 2))
    off = np.sqrt(np.mean(((measured - truth) / std) ** 2))  # in the chosen fit's std
    print(f"rms z: auto {z:.3g}, measured dq_ {z_measured:.3g} ({off:.3g} in auto's std)")
    assert z < 2.0  # the chosen fit agrees with the truth within its std
    assert z_measured > z and off > 3 * z  # the lagging dq_ biased the other


def _segment(rate: float, delay: float, file: str, position_noise: float = 1e-4,
             velocity_noise: float = 1e-3, seconds: float = 30.0):
    """Two joints' smooth motion sampled at ``rate`` (Hz) with their dq_ ``delay`` s late."""
    from identification.logs.data import ExperimentData

    rng = np.random.default_rng(round(rate))
    t = np.arange(0.0, seconds, 1.0 / rate)
    w = 2 * np.pi * np.array([0.3, 0.5])
    q = np.column_stack([np.sin(w[0] * t) + 0.3 * np.sin(3 * w[0] * t), 0.5 * np.sin(w[1] * t)])
    late = t - delay
    dq = np.column_stack([w[0] * np.cos(w[0] * late) + 0.9 * w[0] * np.cos(3 * w[0] * late),
                          0.5 * w[1] * np.cos(w[1] * late)])
    return ExperimentData(t=t, q=q + position_noise * rng.standard_normal(q.shape),
                          tau=np.zeros_like(q), joint_names=["a", "b"], source=file, file=file,
                          dq=dq + velocity_noise * rng.standard_normal(q.shape))


def test_the_delay_is_measured_per_file_and_rate_in_any_order():
    from identification.logs.velocity_lag import lag_groups, velocity_lags

    on_time, late = _segment(100.0, 0.0, "on_time"), _segment(500.0, DELAY, "late")
    with pytest.raises(ValueError, match="100 and 500 Hz"):
        velocity_lags([on_time, late])  # never one rate's delays for the other's
    for segments in ([on_time, late], [late, on_time]):
        groups = {g.source: g for g in lag_groups(segments)}
        assert set(groups) == {"on_time", "late"}
        assert np.allclose(groups["late"].lag.delay, DELAY, atol=0.1 / 500.0)
        assert groups["late"].lag.significant.all()
        assert not groups["on_time"].lag.significant.any()
    # one file's segments at one rate are measured together (a gap splits a file)
    pieces = [_segment(500.0, DELAY, "late", seconds=15.0) for _ in range(2)]
    (group,) = lag_groups(pieces)
    assert group.indices == [0, 1] and group.lag.significant.all()


def test_the_choice_applies_the_lag_to_its_own_file_only():
    from identification.logs.velocity_source import choose_velocity_source

    on_time, late = _segment(100.0, 0.0, "on_time"), _segment(500.0, DELAY, "late")
    outcomes = []
    for segments in ([on_time, late], [late, on_time]):
        out, choice = choose_velocity_source(segments, 5.0, "auto")
        by_file = {s.file: s for s in out}
        assert by_file["late"].dq is None  # every joint of the late file: the positions
        assert by_file["on_time"].dq is on_time.dq  # the noisy positions lose on time
        assert choice.lagging == {"late": ["a", "b"]} and choice.quieter == []
        assert choice.to_dict()["joints"] == {"a": "per file", "b": "per file"}
        assert "in late those of every joint from the positions" in choice.describe()
        outcomes.append(choice.to_dict())
    assert outcomes[0]["files"] == outcomes[1]["files"]
    out, choice = choose_velocity_source([on_time, late], 5.0, "measured")
    assert out[1].dq is late.dq and not choice.changed  # an explicit choice is kept
