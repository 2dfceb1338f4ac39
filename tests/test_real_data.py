"""Real robot logs: time stamps, gaps, currents, windows, several runs, friction models,
measured velocities, the controller's samples and the point-to-point validation motion."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from identification.estimation.estimators import ols
from identification.excitation.problem import ExcitationLimits
from identification.logs.data import ExperimentData, prepare
from identification.logs.log_import import (
    import_log,
    import_logs,
    parse_data_spec,
    parse_drive_gains,
    read_table,
    resample,
    uniform_grid,
)
from identification.logs.measurement import (
    JointFriction,
    simulate_log,
    simulate_measurement,
    write_columns,
)
from identification.logs.segments import prepare_segments, segment_mask, stacked_system
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.friction import (
    FRICTION_MODELS,
    default_coulomb_speed,
    default_min_speed,
    friction_torque,
    masked_system,
    speed_mask,
    torque_bursts,
)
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.regressor.parameters import standard_parameters
from identification.signal.filters import lowpass, velocity_noise_std
from identification.trajectories.fourier import FourierTrajectory
from identification.trajectories.point_to_point import PointToPointTrajectory, point_to_point
from identification.trajectories.sampling import (
    joint_trajectory,
    sample_trajectory,
    write_joint_trajectory,
    write_samples_csv,
)
from identification.trajectories.trajectory_file import load_any_trajectory


@pytest.fixture(scope="module")
def trajectory(hubo) -> FourierTrajectory:
    """A 5-harmonic, 10 s trajectory at rest at both ends, centred in the limits."""
    rng = np.random.default_rng(3)
    from identification.trajectories.fourier import coefficients_from_free, rest_basis

    basis = rest_basis(5)
    a, b = coefficients_from_free(0.25 * rng.standard_normal(hubo.nv * 8), basis, hubo.nv)
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    return FourierTrajectory(q0, a, b, 2 * np.pi / 10.0)


def _friction(n: int, offset: bool = True, coulomb_speed: float = 0.0) -> JointFriction:
    return JointFriction(np.linspace(0.5, 1.0, n), np.linspace(0.8, 0.3, n), np.zeros(n),
                         offset=np.linspace(-0.4, 0.4, n) if offset else None,
                         coulomb_speed=coulomb_speed)


# ---------------------------------------------------------------- time stamps


def test_resampling_keeps_a_known_signal_within_its_interpolation_error():
    rng = np.random.default_rng(0)
    t = np.concatenate([[0.0], np.cumsum(0.01 + rng.uniform(-0.003, 0.003, 999))])
    f = 0.7  # Hz
    values = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    grid = uniform_grid(t[0], t[-1], 100.0)
    out = resample(t, values, grid)
    exact = np.column_stack([np.sin(2 * np.pi * f * grid), np.cos(2 * np.pi * f * grid)])
    # cubic spline error bound ~ (5/384) h^4 max|f''''| with h <= 13 ms
    bound = 5 / 384 * 0.013**4 * (2 * np.pi * f) ** 4
    assert np.max(np.abs(out - exact)) < 2 * bound + 1e-12
    assert np.allclose(np.diff(grid), 0.01)


def test_log_with_jitter_gap_repeats_is_split_and_resampled(tmp_path):
    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(0.012 + rng.uniform(-0.004, 0.004, 1499))])
    t[800:] += 0.5  # a 0.5 s gap after row 800
    q = np.sin(t)[:, None] * [1.0, 0.5]
    tau = q.copy()
    # a repeated stamp with other values: identify keeps the first
    t, q, tau = (np.insert(x, 101, x[100] if x is t else x[100] + 1e-3, axis=0)
                 for x in (t, q, tau))
    path = tmp_path / "log.csv"
    write_columns(path, {"t": t, "q_a": q[:, 0], "q_b": q[:, 1], "tau_a": tau[:, 0],
                         "tau_b": tau[:, 1]})
    segments, summary = import_log(path)
    assert summary["repeated_stamps_dropped"] == 1 and "stale_rows_dropped" not in summary
    assert len(segments) == 2 and len(summary["gaps"]) == 1
    assert summary["gaps"][0]["length_s"] > 0.5
    assert 0.004 < summary["original_steps_s"]["min"] < summary["original_steps_s"]["median"]
    for segment in segments:
        steps = np.diff(segment.t)
        assert np.allclose(steps, 1.0 / summary["rate_hz"])
        assert np.max(np.abs(segment.q[:, 0] - np.sin(segment.t))) < 1e-6
    assert segments[0].t[-1] <= t[800] and segments[1].t[0] >= t[801]  # nothing across the gap
    # validate's rows: a stale row (the row before written again at a later stamp) is
    # dropped and counted; the repeated stamp is scored, at its stamp; the uniform
    # segments are those of identify (the stale row's value never enters them)
    t, q, tau = (np.insert(x, 300, x[299] if x is not t else 0.5 * (x[299] + x[300]), axis=0)
                 for x in (t, q, tau))
    write_columns(path, {"t": t, "q_a": q[:, 0], "q_b": q[:, 1], "tau_a": tau[:, 0],
                         "tau_b": tau[:, 1]})
    rows, rows_summary = import_log(path, keep_rows=True)
    assert rows_summary["stale_rows_dropped"] == 1 and rows_summary["rows_scored"] == len(t) - 1
    assert sum(s.rows.n_rows for s in rows) == len(t) - 1
    scored_times = np.concatenate([s.rows.t for s in rows])
    assert not np.isin(t[300], scored_times) and np.count_nonzero(scored_times == t[100]) == 2
    for mine, theirs in zip(rows, segments, strict=True):
        np.testing.assert_allclose(mine.q, theirs.q, rtol=0, atol=1e-12)


def test_stamps_not_in_seconds_wrapped_angles_and_lower_rate(tmp_path):
    t = np.arange(2000) * 0.001
    angle = np.mod(3.0 * t + np.pi, 2 * np.pi) - np.pi  # wraps at +-pi
    path = tmp_path / "wrap.csv"
    write_columns(path, {"t": t, "q_a": angle, "tau_a": np.sin(2 * np.pi * t)})
    segments, summary = import_log(path, rate=200.0)
    assert summary["unwrapped_joints"] == ["a"]
    assert np.max(np.abs(np.diff(segments[0].q[:, 0]))) < 0.1
    assert summary["anti_alias_cutoff_hz"] == 80.0 and np.allclose(np.diff(segments[0].t), 0.005)
    write_columns(tmp_path / "ms.csv", {"t": t * 1e6, "q_a": t, "tau_a": t})
    with pytest.raises(ValueError, match="t must be in seconds"):
        import_log(tmp_path / "ms.csv")
    # whole-second stamps (a ROS 2 stamp's sec alone): the coarse clock is named, not ms
    write_columns(tmp_path / "sec.csv", {"t": np.floor(t * 5), "q_a": t, "tau_a": t})
    with pytest.raises(ValueError, match="rows repeat the stamp of the row before"):
        import_log(tmp_path / "sec.csv")
    # a stamp column that never changes (a header stamp a logger never set): said so
    write_columns(tmp_path / "zero.csv", {"t": 0.0 * t, "q_a": t, "tau_a": t})
    with pytest.raises(ValueError, match="column t holds one value .0 s. in all 2000 rows"):
        import_log(tmp_path / "zero.csv")
    # a 1 kHz log stamped in whole milliseconds: a step of exactly 1, named as ms
    write_columns(tmp_path / "ms1.csv", {"t": np.round(t * 1e3), "q_a": t, "tau_a": t})
    with pytest.raises(ValueError, match=r"median time step is 1 .* in ms\? --columns "
                                         r"'t=<its column>\*1e-3'"):
        import_log(tmp_path / "ms1.csv")


def test_rows_with_missing_values_are_dropped_and_counted(tmp_path):
    path = tmp_path / "merged.csv"
    path.write_text("t,q_a,tau_a\n0,0,0\n0.01,,0\n0.02,0.2,nan\n0.03,0.3,3\n0.04,0.4,4\n")
    segments, summary = import_log(path)
    assert summary["incomplete_rows_dropped"] == 2 and summary["rows_in_window"] == 3
    (tmp_path / "inf.csv").write_text("t,q_a,tau_a\n0,0,0\n0.01,inf,0\n0.02,0,0\n")
    with pytest.raises(ValueError, match="inf in column q_a at line 3"):
        import_log(tmp_path / "inf.csv")


def test_text_columns_and_white_space_separated_logs(tmp_path):
    # a joint-state export: a name column of text and a status that turns to text later
    # are not read; white space separates the fields of another logger; a text value in a
    # column the import needs is an error naming the line and column
    rows = [(0.01 * k, 0.1 * k, 0.5 * k) for k in range(6)]
    csv = tmp_path / "names.csv"
    csv.write_text("t,name,q_a,tau_a,status\n" + "".join(
        f"{t},joint_a,{q},{tau},{'0' if k < 3 else 'FAULT'}\n"
        for k, (t, q, tau) in enumerate(rows)))
    spaced = tmp_path / "spaced.txt"
    spaced.write_text("# logger v2\nt   q_a  tau_a\n" + "".join(f"{t}  {q}\t{tau}\n"
                                                          for t, q, tau in rows))
    expected = np.array(rows)
    for path in (csv, spaced):
        columns, _ = read_table(path)
        assert sorted(columns) == ["q_a", "t", "tau_a"]
        np.testing.assert_array_equal(np.column_stack([columns[k] for k in ("t", "q_a",
                                                                            "tau_a")]),
                                      expected)
        assert import_log(path)[1]["rows_read"] == len(rows)
    archive = tmp_path / "names.npz"  # and an NPZ with names and a setting beside
    np.savez(archive, t=expected[:, 0], q_a=expected[:, 1], tau_a=expected[:, 2],
             name=np.array(["joint_a"] * len(rows)), gain=np.array(14.5), poses=np.eye(3))
    columns, _ = read_table(archive)
    assert sorted(columns) == ["q_a", "t", "tau_a"]
    np.savez(archive, t=expected[:, 0], q_a=np.array(["x"] * len(rows)), tau_a=expected[:, 2])
    with pytest.raises(ValueError, match="array 'q_a' is not real-valued numeric"):
        read_table(archive)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q_a,tau_a\n0,0,0\n0.01,0.1,0\n0.02,stuck,0\n")
    with pytest.raises(ValueError, match="line 4, column q_a: 'stuck' is not a number"):
        import_log(bad)


def test_noisy_stamps_of_a_regular_clock_are_replaced_by_the_clock(hubo, trajectory, tmp_path):
    names = hubo.joint_names
    noisy = simulate_log(hubo.model, trajectory, names, rate=100.0, stamp_noise=0.003,
                         rng=np.random.default_rng(8))
    write_columns(tmp_path / "stamped.csv", noisy)
    clock, summary = import_log(tmp_path / "stamped.csv", names)
    assert summary["stamps"] == "clock" and 0.001 < summary["stamp_scatter_s"] < 0.002
    trusted, trusted_summary = import_log(tmp_path / "stamped.csv", names, stamps="measured")
    assert trusted_summary["stamps"] == "measured"
    # the true samples are at k / 100 s from 0
    error_clock = np.sqrt(np.mean((clock[0].q - trajectory.evaluate(clock[0].t)[0]) ** 2))
    error_trusted = np.sqrt(np.mean((trusted[0].q - trajectory.evaluate(trusted[0].t)[0]) ** 2))
    assert error_clock < 0.1 * error_trusted  # trusted: 1.7 ms RMS stamp noise x dq
    jittered = simulate_log(hubo.model, trajectory, names, rate=100.0, jitter=0.003,
                            rng=np.random.default_rng(8))
    write_columns(tmp_path / "jittered.csv", jittered)
    assert import_log(tmp_path / "jittered.csv", names)[1]["stamps"] == "measured"
    with pytest.raises(ValueError, match="do not scatter around a regular clock"):
        import_log(tmp_path / "jittered.csv", names, stamps="clock")


def test_decreasing_stamp_names_the_line(tmp_path):
    path = tmp_path / "back.csv"
    path.write_text("t,q_a,tau_a\n0,0,0\n0.01,0,0\n0.005,0,0\n0.02,0,0\n")
    with pytest.raises(ValueError, match=r"back.csv: time goes backwards at line 4"):
        import_log(path)


def test_window_syntax(tmp_path):
    assert parse_data_spec("run.csv@2.5:30").t_start == 2.5
    spec = parse_data_spec("run.csv@:30")
    assert spec.t_start is None and spec.t_end == 30 and str(spec.path) == "run.csv"
    assert parse_data_spec("run.csv@1e1:").t_start == 10.0
    with pytest.raises(ValueError, match="not after its start"):
        parse_data_spec("run.csv@5:3")
    with pytest.raises(ValueError, match="T0:T1"):
        parse_data_spec("run.csv@abc")
    t = np.arange(500) * 0.01
    path = tmp_path / "w.csv"
    write_columns(path, {"t": t, "q_a": np.sin(t), "tau_a": np.cos(t)})
    segments, summary = import_log(f"{path}@1:2.5")
    assert segments[0].t[0] >= 1.0 and segments[0].t[-1] <= 2.5
    assert summary["rows_in_window"] == 151
    with pytest.raises(ValueError, match=r"outside the data \(t from 0 to 4.99 s\)"):
        import_log(f"{path}@10:20")


# ---------------------------------------------------------------- currents


def test_currents_with_gains_equal_the_torques(hubo, trajectory, tmp_path):
    gains = np.linspace(20.0, 5.0, hubo.nv)
    common = dict(rate=100.0, torque_noise=0.01, rng=None)
    with_tau = simulate_log(hubo.model, trajectory, hubo.joint_names,
                            **{**common, "rng": np.random.default_rng(5)})
    with_current = simulate_log(hubo.model, trajectory, hubo.joint_names, drive_gains=gains,
                                **{**common, "rng": np.random.default_rng(5)})
    assert not any(k.startswith("tau_") for k in with_current)
    write_columns(tmp_path / "tau.csv", with_tau)
    write_columns(tmp_path / "cur.csv", with_current)
    json_gains = tmp_path / "gains.json"
    json_gains.write_text(json.dumps(dict(zip(hubo.joint_names, gains.tolist(), strict=True))))
    parsed = parse_drive_gains(str(json_gains), hubo.joint_names)
    assert np.allclose(parsed, gains)
    a, _ = import_log(tmp_path / "tau.csv", hubo.joint_names)
    b, summary = import_log(tmp_path / "cur.csv", hubo.joint_names, drive_gains=parsed)
    assert summary["torque_source"] == "current x drive gain"
    assert np.allclose(a[0].tau, b[0].tau, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="no drive gains: add --drive-gains"):
        import_log(tmp_path / "cur.csv", hubo.joint_names)


def test_tau_columns_are_preferred_unless_told(tmp_path):
    t = np.arange(100) * 0.01
    path = tmp_path / "both.csv"
    write_columns(path, {"t": t, "q_a": t, "tau_a": np.ones(100), "current_a": np.ones(100)})
    gains = parse_drive_gains("3", ["a"])
    assert np.allclose(import_log(path, drive_gains=gains)[0][0].tau, 1.0)
    assert np.allclose(import_log(path, drive_gains=gains, torque_source="current")[0][0].tau, 3)


@pytest.mark.parametrize("value, message", [
    ("1,2", "2 gains for 3 joints"),
    ("1,0,3", "gain of joint 'b' must be a finite, non-zero number"),
    ("1,x,3", "'x' is not a number"),
    ("1,1_000,3", "'1_000' is not a number"),
    ({"a": 1, "b": True, "c": 3}, "True is not a number"),
    ({"a": 1, "b": 2}, "no gain for joint 'c'"),
    ({"a": 1, "b": 2, "c": 3, "d": 4}, "'d' is not a joint"),
])
def test_bad_drive_gains_get_one_line(value, message):
    with pytest.raises(ValueError, match=message) as info:
        parse_drive_gains(value, ["a", "b", "c"])
    assert "\n" not in str(info.value)


def test_a_negative_drive_gain_is_a_mirrored_drive(tmp_path):
    """A negative gain turns the current's sign (a drive mounted mirrored): the torques are
    gain x current, as with a positive gain."""
    assert parse_drive_gains("-10,2.5,-1e1", ["a", "b", "c"]).tolist() == [-10, 2.5, -10]
    t = np.arange(100) * 0.01
    path = tmp_path / "current.csv"
    write_columns(path, {"t": t, "q_a": t, "current_a": np.full(100, 0.5)})
    segments, _ = import_log(path, drive_gains=parse_drive_gains("-4", ["a"]))
    assert np.allclose(segments[0].tau, -2.0)


# ---------------------------------------------------------------- derivatives


def test_measured_velocities_give_the_accelerations(hubo, trajectory):
    rng = np.random.default_rng(2)
    cols = simulate_log(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                        position_noise=1e-3, velocity_noise=1e-3, rng=rng)
    names = hubo.joint_names
    data = ExperimentData(cols["t"], np.column_stack([cols[f"q_{n}"] for n in names]),
                          np.column_stack([cols[f"tau_{n}"] for n in names]), names,
                          dq=np.column_stack([cols[f"dq_{n}"] for n in names]))
    prepared = prepare(data)
    assert "measured velocities" in prepared.sources["ddq"]
    assert prepared.sources["dq"].startswith("measured")
    _, dq_true, ddq_true = trajectory.evaluate(prepared.t)
    from_positions = prepare(ExperimentData(data.t, data.q, data.tau, names))
    assert "positions" in from_positions.sources["dq"]
    err_v = np.sqrt(np.mean((prepared.ddq - ddq_true) ** 2))
    err_q = np.sqrt(np.mean((from_positions.ddq - ddq_true) ** 2))
    assert err_v < 0.5 * err_q  # 1 mrad position noise differentiated twice is much worse
    expected = np.gradient(lowpass(data.dq, 200.0, prepared.cutoff), data.t, axis=0)
    assert np.allclose(prepared.ddq, expected[prepared.indices])


# ---------------------------------------------------------------- several runs


def test_several_files_are_filtered_apart(hubo, trajectory, tmp_path):
    rng = np.random.default_rng(4)
    cols = simulate_log(hubo.model, trajectory, hubo.joint_names, rate=100.0, periods=2,
                        torque_noise=0.02, position_noise=1e-4,
                        friction=_friction(hubo.nv, coulomb_speed=0.05), rng=rng)
    n = len(cols["t"])
    half = n // 2
    write_columns(tmp_path / "whole.csv", cols)
    first = {k: v[:half] for k, v in cols.items()}
    second = {k: v[half:] for k, v in cols.items()}
    write_columns(tmp_path / "a.csv", first)
    write_columns(tmp_path / "b.csv", second)
    both = import_logs([tmp_path / "a.csv", tmp_path / "b.csv"], hubo.joint_names)
    assert both.segment_files == [0, 1]
    assert [f["rows_in_window"] for f in both.files] == [half, n - half]
    prepared = prepare_segments(both.segments)
    alone = prepare(import_log(tmp_path / "a.csv", hubo.joint_names)[0][0])
    assert np.array_equal(prepared.prepared[0].q, alone.q)  # the second file changes nothing
    columns = ColumnSet(friction_model="viscous-coulomb-offset", coulomb_speed=0.05)
    base = compute_base_parameters(hubo.model, hubo.q_exc_lower, hubo.q_exc_upper,
                                   columns=columns)
    w, tau, rows = stacked_system(hubo.model, hubo.data, prepared, columns)
    assert rows[0].stop == rows[1].start and rows[1].stop == w.shape[0]
    split = ols(base.base_regressor(w), tau, hubo.nv)
    whole_prep = prepare_segments(import_logs([tmp_path / "whole.csv"], hubo.joint_names)
                                  .segments)
    w2, tau2, _ = stacked_system(hubo.model, hubo.data, whole_prep, columns)
    whole = ols(base.base_regressor(w2), tau2, hubo.nv)
    # the same estimate up to the trimmed edges: within 3 standard deviations
    z = np.abs(split.base_values - whole.base_values) / np.hypot(split.base_std, whole.base_std)
    assert np.max(z) < 3.0
    predicted = (base.base_regressor(w2) @ (split.base_values - whole.base_values))
    assert np.sqrt(np.mean(predicted**2)) < 0.01 * np.sqrt(np.mean(tau2**2))
    # a naive join of the two halves with a position jump is filtered across; ours is not
    jump = {k: (v + 0.3 if k.startswith("q_") else v) for k, v in second.items()}
    write_columns(tmp_path / "b_jump.csv", jump)
    jumped = prepare_segments(import_logs([tmp_path / "a.csv", tmp_path / "b_jump.csv"],
                                          hubo.joint_names).segments)
    assert np.array_equal(jumped.prepared[0].dq, prepared.prepared[0].dq)
    assert np.max(np.abs(jumped.prepared[1].dq - prepared.prepared[1].dq)) < 1e-9


# ---------------------------------------------------------------- friction


@pytest.mark.parametrize("model", FRICTION_MODELS)
@pytest.mark.parametrize("coulomb_speed", [0.0, 0.05])
def test_each_friction_model_recovers_its_values(hubo, trajectory, model, coulomb_speed):
    columns = ColumnSet(friction_model=model, coulomb_speed=coulomb_speed)
    n = hubo.nv
    viscous, coulomb, offset = columns.viscous, columns.coulomb, columns.offset
    z = np.zeros(n)
    truth = JointFriction(np.linspace(0.5, 1.0, n) if viscous else z,
                          np.linspace(0.8, 0.3, n) if coulomb else z, z,
                          offset=np.linspace(-0.4, 0.4, n) if offset else None,
                          coulomb_speed=coulomb_speed)
    data = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=50.0,
                                friction=truth, with_derivatives=True)
    base = compute_base_parameters(hubo.model, hubo.q_exc_lower, hubo.q_exc_upper,
                                   columns=columns)
    w = observation_matrix(hubo.model, hubo.data, data.q, data.dq, data.ddq, columns)
    est = ols(base.base_regressor(w), data.tau.reshape(-1), n)
    full = np.concatenate([standard_parameters(hubo.model), truth.column_values(columns)])
    assert np.allclose(est.base_values, base.project(full), rtol=1e-6, atol=1e-8)
    names = base.names
    for prefix, values in (("fv", truth.viscous), ("fc", truth.coulomb), ("f0", truth.offset)):
        found = [k for k in names if k.startswith(prefix + "_")]
        assert len(found) == (n if getattr(columns, {"fv": "viscous", "fc": "coulomb",
                                                     "f0": "offset"}[prefix]) else 0)
        for k in found:
            j = int(k.split("_")[1]) - 1
            assert est.base_values[names.index(k)] == pytest.approx(values[j], abs=1e-7)


def test_old_friction_flag_keeps_its_meaning():
    old = ColumnSet(friction=True)
    assert old.model == "viscous-coulomb" and old.coulomb_speed == 0.0
    assert old.names(2)[-4:] == ["fv_1", "fv_2", "fc_1", "fc_2"]
    assert ColumnSet(friction_model="viscous-coulomb-offset", armature=True).names(1)[-4:] == [
        "fv_1", "fc_1", "f0_1", "Ia_1"]
    assert ColumnSet().names(1) == ColumnSet(friction_model="none").names(1)


def test_unknown_friction_model_and_bad_speed_get_one_line():
    with pytest.raises(ValueError, match="unknown friction model 'stribeck' \\(choose from"):
        ColumnSet(friction_model="stribeck")
    with pytest.raises(ValueError, match="Coulomb speed must be finite and >= 0"):
        ColumnSet(friction_model="coulomb", coulomb_speed=-1)


def test_smooth_sign_and_speed_mask():
    dq = np.array([[-1.0, 0.0], [1e-4, 2.0]])
    assert np.array_equal(friction_torque(dq, 0.0, 1.0), np.sign(dq))
    smooth = friction_torque(dq, 0.0, 1.0, coulomb_speed=0.01)
    assert np.allclose(smooth, np.tanh(dq / 0.01))
    assert np.allclose(friction_torque(dq, 2.0, 0.0, 0.5), 2 * dq + 0.5)
    keep = speed_mask(dq, 0.5)
    # joint 1: -1 -> 1e-4 is a reversal (both samples dropped); joint 2: 0 is slow
    assert keep.tolist() == [[False, False], [False, True]]
    fast_reversal = np.array([[2.0], [1.0], [-1.0], [-2.0], [-2.0]])  # never below 0.5
    assert speed_mask(fast_reversal, 0.5)[:, 0].tolist() == [True, False, False, True, True]
    assert speed_mask(fast_reversal, 0.5, widen=1)[:, 0].tolist() == [
        False, False, False, False, True]
    assert speed_mask(fast_reversal, 0.0).all()  # min speed 0 keeps everything
    slow_in_middle = np.array([[1.0], [1.0], [1.0], [0.0], [1.0], [1.0], [1.0], [1.0]])
    assert speed_mask(slow_in_middle, 0.5, widen=2)[:, 0].tolist() == [
        True, False, False, False, False, False, True, True]
    assert default_min_speed(np.array([0.001, 0.004])) == pytest.approx(0.02)
    assert default_min_speed(0.0) == pytest.approx(0.01)
    w = np.arange(8.0).reshape(4, 2) + 1
    wm, taum = masked_system(w, np.ones(4), keep)
    assert np.array_equal(wm[[0, 1, 2]], np.zeros((3, 2))) and taum.tolist() == [0, 0, 0, 1]


def test_torque_bursts_find_steps_not_noise():
    rng = np.random.default_rng(4)
    rate, cutoff = 100.0, 5.0
    t = np.arange(3000) / rate
    smooth = np.sin(2 * np.pi * 0.3 * t)
    noisy = smooth + 0.01 * rng.standard_normal(t.shape)
    stepped = noisy + np.where(t > 15.005, 1.0, 0.0)  # a 1 N m step between two samples
    tau = np.column_stack([noisy, stepped])
    residual = tau - lowpass(tau, rate, cutoff)
    bursts = torque_bursts(residual)
    assert not bursts[:, 0].any()  # white noise alone: never 10 sigma
    hits = t[bursts[:, 1]]
    assert hits.size and np.all(np.abs(hits - 15.0) < 1.0 / cutoff)  # only around the step
    # segment_mask drops them (widened) on filtered data only, and not with min speed 0
    dq = np.ones_like(tau)
    keep = segment_mask(t, dq, True, cutoff, 0.01, torque_residual=residual)
    assert keep[:, 0].all() and not keep[np.abs(t - 15.0) < 0.05, 1].any()
    assert keep[np.abs(t - 15.0) > 1.5, 1].all()
    assert segment_mask(t, dq, False, None, 0.01, torque_residual=residual).all()
    assert segment_mask(t, dq, True, cutoff, 0.0, torque_residual=residual) is None


def test_velocity_noise_estimate_and_default_coulomb_speed():
    rng = np.random.default_rng(7)
    rate, cutoff = 100.0, 5.0
    t = np.arange(4000) / rate
    signal = np.column_stack([np.sin(2 * np.pi * 0.3 * t), np.cos(2 * np.pi * 0.5 * t)])
    noisy = signal + 0.02 * rng.standard_normal(signal.shape)
    sigma = velocity_noise_std(noisy, rate, cutoff, 4, differentiate=False)
    actual = np.std(lowpass(noisy - signal, rate, cutoff), axis=0)
    assert np.allclose(sigma, actual, rtol=0.15)
    q_noisy = signal + 1e-3 * rng.standard_normal(signal.shape)
    sigma_q = velocity_noise_std(q_noisy, rate, cutoff, 4, differentiate=True)
    actual_q = np.std(np.gradient(lowpass(q_noisy - signal, rate, cutoff), t, axis=0), axis=0)
    assert np.allclose(sigma_q, actual_q, rtol=0.15)
    assert default_coulomb_speed(sigma) == pytest.approx(3 * sigma.max())
    assert default_coulomb_speed(np.zeros(2)) == pytest.approx(1e-3)


# ---------------------------------------------------------------- output for the robot


def test_sampled_trajectory_matches_the_series(hubo, trajectory, tmp_path):
    samples = sample_trajectory(trajectory, 500.0, hubo.joint_names, periods=2,
                                model=hubo.model)
    path = write_samples_csv(tmp_path / "traj_500hz.csv", samples)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", f"q_{hubo.joint_names[0]}"]
    t = table[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2 * trajectory.period)
    assert np.allclose(np.diff(t), 1 / 500.0)
    q, dq, ddq = trajectory.evaluate(t)
    n = hubo.nv
    assert np.allclose(table[:, 1:1 + n], q, atol=1e-12)
    assert np.allclose(table[:, 1 + n:1 + 2 * n], dq, atol=1e-12)
    assert np.allclose(table[:, 1 + 2 * n:1 + 3 * n], ddq, atol=1e-12)
    data = hubo.model.createData()
    for k in (0, 777, len(t) - 1):
        assert np.allclose(table[k, 1 + 3 * n:], pin.rnea(hubo.model, data, q[k], dq[k], ddq[k]))
    assert np.allclose(table[0, 1 + n:1 + 3 * n], 0.0, atol=1e-12)  # row 0 is at rest
    # finite differences of the sampled positions agree with the velocities
    fd = np.gradient(table[:, 1:1 + n], t, axis=0)
    assert np.allclose(fd[1:-1], dq[1:-1], atol=1e-3 * np.abs(dq).max())


def test_joint_trajectory_json_loads_with_increasing_times(hubo, trajectory, tmp_path):
    samples = sample_trajectory(trajectory, 100.0, hubo.joint_names)
    path = write_joint_trajectory(tmp_path / "traj.json", samples)
    message = json.loads(path.read_text())
    assert message["joint_names"] == hubo.joint_names
    times = [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
             for p in message["points"]]
    assert np.all(np.diff(times) > 0) and times[0] == 0.0
    assert all(0 <= p["time_from_start"]["nanosec"] < 1_000_000_000 for p in message["points"])
    assert np.allclose([p["positions"] for p in message["points"]], samples.q)
    assert len(message["points"][5]["accelerations"]) == hubo.nv
    assert joint_trajectory(samples)["points"][3]["time_from_start"] == {"sec": 0,
                                                                         "nanosec": 30_000_000}


def test_point_to_point_stays_within_limits_and_rests(hubo, tmp_path):
    limits = ExcitationLimits.build(hubo.nv, hubo.q_exc_lower, hubo.q_exc_upper,
                                    hubo.model.velocityLimit, hubo.model.effortLimit, 3.0)
    motion = point_to_point(hubo.model, limits, 4, np.random.default_rng(11), rest=0.5)
    t = np.linspace(-0.2, motion.period + 0.2, 20001)
    q, qd, qdd = motion.evaluate(t)
    assert np.all(q >= limits.q_lower - 1e-12) and np.all(q <= limits.q_upper + 1e-12)
    assert np.all(np.abs(qd) <= limits.v_max + 1e-12)
    assert np.all(np.abs(qdd) <= limits.a_max + 1e-9)
    data = hubo.model.createData()
    tau = np.array([pin.rnea(hubo.model, data, q[k], qd[k], qdd[k]) for k in range(0, len(t), 7)])
    assert np.all(np.abs(tau) <= limits.tau_max)
    rests = motion.rest_intervals()
    assert len(rests) == 6
    for start, end in rests:
        inside = (t >= start) & (t <= end)
        assert np.all(qd[inside] == 0.0) and np.all(qdd[inside] == 0.0)
        assert np.ptp(q[inside], axis=0).max() < 1e-12
    moving = ~np.any([(t >= a) & (t <= b) for a, b in rests], axis=0) & (t > 0) & (
        t < motion.period)
    assert np.all(np.abs(qd[moving]).max(axis=1) > 0)
    assert np.allclose(q[0], motion.poses[0]) and np.allclose(q[-1], motion.poses[0])
    # continuity: velocities are the derivative of the positions
    fd = np.gradient(q, t, axis=0)
    assert np.allclose(fd[1:-1], qd[1:-1], atol=1e-3 * limits.v_max.max())
    path = tmp_path / "p2p.json"
    path.write_text(json.dumps({**motion.to_dict(), "joint_names": hubo.joint_names}))
    loaded, raw = load_any_trajectory(path)
    assert isinstance(loaded, PointToPointTrajectory) and raw["kind"] == "point-to-point"
    assert np.allclose(loaded.evaluate(t[::97])[0], q[::97])
    again = point_to_point(hubo.model, limits, 4, np.random.default_rng(11), rest=0.5)
    assert np.array_equal(again.poses, motion.poses)  # seeded


def test_simulated_log_has_idle_parts_jitter_and_offset(hubo, trajectory):
    n = hubo.nv
    cols = simulate_log(hubo.model, trajectory, hubo.joint_names, rate=1 / 0.012,
                        friction=_friction(n), jitter=0.004, idle_before=1.0, idle_after=0.5,
                        velocity_noise=0.0, rng=np.random.default_rng(0))
    steps = np.diff(cols["t"])
    assert steps.min() >= 0.008 - 1e-12 and steps.max() <= 0.016 + 1e-12
    assert cols["t"][-1] == pytest.approx(trajectory.period + 1.5, abs=0.016)
    idle = cols["t"] < 1.0
    names = hubo.joint_names
    q = np.column_stack([cols[f"q_{k}"] for k in names])
    tau = np.column_stack([cols[f"tau_{k}"] for k in names])
    assert np.ptp(q[idle], axis=0).max() == 0.0
    zero = np.zeros(n)
    data = hubo.model.createData()
    gravity = pin.rnea(hubo.model, data, q[0], zero, zero)
    assert np.allclose(tau[0], gravity + _friction(n).offset)  # at rest: gravity + offset


# ---------------------------------------------------------------- robot, stages, CLI


def test_urdf_without_its_meshes_loads(tmp_path, capsys):
    from hubo_arm.robot import KNOWN_ROBOTS, example_robot_data_dir, load_robot

    packaged = load_robot("ur5")
    capsys.readouterr()
    source = example_robot_data_dir() / KNOWN_ROBOTS["ur5"].urdf
    copy = tmp_path / "ur5_alone.urdf"  # its package://ur_description meshes are not beside it
    copy.write_text(source.read_text())
    robot = load_robot(copy)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "meshes not found" in err[0] and "ur5_alone.urdf" in err[0]
    assert robot.visual_model.ngeoms < packaged.visual_model.ngeoms
    assert robot.joint_names == packaged.joint_names
    q = np.random.default_rng(0).uniform(-1, 1, robot.nv)
    assert np.allclose(pin.rnea(robot.model, robot.data, q, q, q),
                       pin.rnea(packaged.model, packaged.data, q, q, q))
    from tests.conftest import run_cli

    info = run_cli("info", "--robot", str(copy))
    assert info.returncode == 0, info.stderr
    assert info.stderr.count("meshes not found") == 1


@pytest.fixture(scope="module")
def real_logs(hubo, trajectory, tmp_path_factory):
    """A fit log split in two files (currents, jitter, measured velocities, idle) and a
    point-to-point validation log; the true friction and the drive gains."""
    folder = tmp_path_factory.mktemp("real")
    n = hubo.nv
    friction = JointFriction(np.full(n, 1.0), np.full(n, 0.8), np.zeros(n),
                             offset=np.full(n, 0.25))
    gains = np.linspace(14.5, 10.0, n)
    common = dict(rate=1 / 0.012, torque_noise=0.02, position_noise=1e-4, velocity_noise=0.01,
                  friction=friction, jitter=0.004, drive_gains=gains)
    fit = simulate_log(hubo.model, trajectory, hubo.joint_names, periods=2, idle_before=1.0,
                       idle_after=1.0, rng=np.random.default_rng(1), **common)
    half = len(fit["t"]) // 2
    write_columns(folder / "a.csv", {k: v[:half] for k, v in fit.items()})
    write_columns(folder / "b.csv", {k: v[half:] for k, v in fit.items()})
    limits = ExcitationLimits.build(n, hubo.q_exc_lower, hubo.q_exc_upper, hubo.v_max,
                                    hubo.tau_max, 3.0)
    motion = point_to_point(hubo.model, limits, 3, np.random.default_rng(2), rest=0.5)
    check = simulate_log(hubo.model, motion, hubo.joint_names, rng=np.random.default_rng(3),
                         **common)
    write_columns(folder / "check.csv", check)
    (folder / "gains.json").write_text(json.dumps(dict(zip(hubo.joint_names, gains.tolist(),
                                                           strict=True))))
    return folder, friction, half


def test_cli_identify_and_validate_real_logs(hubo, real_logs):
    from tests.conftest import run_cli

    folder, friction, half = real_logs
    out = folder / "params.json"
    result = run_cli("identify", "--data", f"{folder / 'a.csv'}@0.5:", "--data",
                     str(folder / "b.csv"), "--drive-gains", str(folder / "gains.json"),
                     "--out", str(out), "--json")
    assert result.returncode == 0, result.stderr
    params = json.loads(out.read_text())
    assert params["friction_model"] == "viscous-coulomb-offset"
    # chosen by cross-validation on the two runs (issue 26), one of the candidates
    from identification.streaming.cross_validation import COULOMB_SPEEDS

    assert params["coulomb_speed_source"] == "cross-validated"
    assert params["coulomb_speed"] in COULOMB_SPEEDS
    assert params["settings_selection"]["blocks"] == "5 time blocks of each of 2 runs"
    assert [f["file"] for f in params["files"]] == [str(folder / "a.csv"), str(folder / "b.csv")]
    assert all(f["rows"] > 100 for f in params["files"])
    assert params["files"][0]["window"] == [0.5, None]
    # 0.1 mrad encoder noise differentiated leaves less noise than 0.01 rad/s measured
    # velocities: the positions are chosen for every joint, and the summary says so
    chosen = params["import"]["velocity_source"]
    assert chosen["mode"] == "auto" and set(chosen["joints"].values()) == {"positions"}
    assert all(a < b for a, b in zip(chosen["velocity_noise_positions"],
                                     chosen["velocity_noise_measured"], strict=True))
    assert "positions differentiated twice" in params["derivative_sources"]["ddq"]
    values = {p["name"]: p["value"] for p in params["base_parameters"]}
    for j in range(1, hubo.nv + 1):
        assert values[f"fv_{j}"] == pytest.approx(friction.viscous[j - 1], abs=0.1)
        assert values[f"fc_{j}"] == pytest.approx(friction.coulomb[j - 1], abs=0.1)
        assert values[f"f0_{j}"] == pytest.approx(friction.offset[j - 1], abs=0.1)
    report_path = folder / "report.json"
    result = run_cli("validate", "--params", str(out), "--data", str(folder / "check.csv"),
                     "--drive-gains", str(folder / "gains.json"), "--out", str(report_path),
                     "--plots", str(folder / "plots"), "--quiet")
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    moving = report["moving"]["joints"]
    for name in hubo.joint_names:
        assert moving[name]["n_samples"] > 50
        assert moving[name]["rms_error"] < 0.05  # torque noise 0.02 N m
        assert moving[name]["rms_error"] < report["joints"][name]["rms_error"]


@pytest.mark.parametrize("args, message", [
    (["--drive-gains", "1,2"], "2 gains for 6 joints"),
    (["--drive-gains", "1,1,1,1,1,0"], "gain of joint 'LWP' must be a finite, non-zero"),
    ([], "no drive gains: add --drive-gains"),
    (["--friction-model", "stribeck"], "invalid choice: 'stribeck'"),
    (["--window"], "outside the data"),
])
def test_cli_bad_real_log_input_gets_one_line(real_logs, args, message, capsys):
    from hubo_arm.cli import main

    folder, _, _ = real_logs
    data = f"{folder / 'b.csv'}@1000:2000" if args == ["--window"] else str(folder / "b.csv")
    if args == ["--window"]:
        args = ["--drive-gains", str(folder / "gains.json")]
    try:
        code = main(["identify", "--data", data, *args, "--out", str(folder / "bad.json")])
    except SystemExit as exc:  # argparse refuses a choice
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and message in err, err
    assert not (folder / "bad.json").exists()


def test_cli_point_to_point_and_sample(tmp_path):
    from tests.conftest import run_cli

    motion = tmp_path / "p2p.json"
    result = run_cli("point-to-point", "--points", "2", "--rest", "0.5", "--seed", "4",
                     "--out", str(motion), "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["feasible"] and json.loads(motion.read_text())["kind"] == "point-to-point"
    said = run_cli("point-to-point", "--points", "2", "--rest", "0.5", "--seed", "4",
                   "--out", str(tmp_path / "p2p_said.json"))  # the one-line summary
    assert said.returncode == 0, said.stderr
    assert said.stdout.strip().endswith("within every limit: True")
    csv = tmp_path / "p2p_200hz.csv"
    assert run_cli("sample", "--trajectory", str(motion), "--rate", "200", "--out", str(csv),
                   "--quiet").returncode == 0
    table = np.loadtxt(csv, delimiter=",", skiprows=1)
    loaded, _ = load_any_trajectory(motion)
    assert np.allclose(table[:, 1:7], loaded.evaluate(table[:, 0])[0])
    assert np.allclose(table[0, 7:19], 0.0)  # the first row is the rest pose
    ros = tmp_path / "p2p.json.traj.json"
    assert run_cli("sample", "--trajectory", str(motion), "--format", "joint-trajectory",
                   "--rate", "50", "--out", str(ros), "--quiet").returncode == 0
    points = json.loads(ros.read_text())["points"]
    assert len(points) == int(np.floor(loaded.period * 50 + 1e-9)) + 1
    bad = run_cli("sample", "--trajectory", str(motion), "--rate", "-1", "--out", str(csv))
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    # in the robot's names and units (ms, degrees as A1..An): the map that reads the
    # robot's logs gives the toolkit's columns back
    mapping = "t=time*0.001,q_{joint}=A{number}*0.017453292519943295"
    robot_csv = tmp_path / "p2p_robot.csv"
    assert run_cli("sample", "--trajectory", str(motion), "--rate", "200", "--columns",
                   mapping, "--out", str(robot_csv), "--quiet").returncode == 0
    own, _ = read_table(csv)
    written, _ = read_table(robot_csv)
    assert "A1" in written and "q_LSP" not in written
    assert written["time"][1] == pytest.approx(5.0)  # ms
    from identification.logs.column_map import parse_column_map

    joints = [name[2:] for name in own if name.startswith("q_")]
    back = parse_column_map(mapping).apply(written, joints, str(robot_csv))
    assert sorted(back) == sorted(own)
    for name, values in own.items():
        np.testing.assert_allclose(back[name], values, rtol=1e-12, atol=1e-12)


def test_a_long_log_keeps_its_rate(hubo, real_logs, tmp_path):
    """The stream reduces W as it goes: no memory budget lowers the rate any more."""
    from hubo_arm.stages import identify

    folder, _, _ = real_logs
    assert not hasattr(identify, "REGRESSOR_BUDGET")
    assert not hasattr(identify, "MAX_REGRESSOR_ENTRIES")
    identify.run_identify(hubo, folder / "b.csv", tmp_path / "p.json", cutoff=2.0,
                          drive_gains=str(folder / "gains.json"))
    params = json.loads((tmp_path / "p.json").read_text())
    assert "rate_lowered_for_memory_hz" not in params["import"]
    assert abs(params["import"]["files"][0]["rate_hz"] - 1 / 0.012) < 0.5  # the log's own


def test_a_log_in_its_own_names_and_units_identifies_like_the_toolkits(hubo, real_logs):
    # b.csv rewritten as a UR-like controller log: time in ns, angles in degrees,
    # velocities in deg/s, currents of the opposite sign, columns numbered from 0; the
    # column map undoes it and the parameters are those of the original file
    from hubo_arm.cli import main

    folder, _, _ = real_logs
    columns, _ = read_table(folder / "b.csv")
    degrees = 180.0 / np.pi
    foreign = {"timestamp": columns["t"] * 1e9}
    for index, joint in enumerate(hubo.joint_names):
        foreign[f"actual_q_{index}"] = columns[f"q_{joint}"] * degrees
        foreign[f"actual_qd_{index}"] = columns[f"dq_{joint}"] * degrees
        foreign[f"motor_current_{index + 1}"] = -columns[f"current_{joint}"]
    foreign["unused"] = np.zeros_like(columns["t"])
    write_columns(folder / "ur_like.csv", foreign)
    rad = 1.0 / degrees
    mapping = (f"t=timestamp*1e-9, q_{{joint}}=actual_q_{{index}}*{rad!r}, "
               f"dq_{{joint}}=actual_qd_{{index}}*{rad!r}, "
               "current_{joint}=motor_current_{number}*-1")
    gains = ["--drive-gains", str(folder / "gains.json"), "--quiet"]
    assert main(["identify", "--data", str(folder / "b.csv"), *gains,
                 "--out", str(folder / "own.json")]) == 0
    assert main(["identify", "--data", str(folder / "ur_like.csv"), "--columns", mapping,
                 *gains, "--out", str(folder / "mapped.json")]) == 0
    own, mapped = (json.loads((folder / f"{name}.json").read_text())
                   for name in ("own", "mapped"))
    values = {name: np.array([p["value"] for p in doc["base_parameters"]])
              for name, doc in (("own", own), ("mapped", mapped))}
    np.testing.assert_allclose(values["mapped"], values["own"], rtol=1e-6, atol=1e-9)
    assert mapped["import"]["files"][0]["column_map"]["t"] == "timestamp*1e-09"
    # the same map as a JSON file, for validate
    (folder / "map.json").write_text(json.dumps({
        "t": "timestamp*1e-9", "q_{joint}": f"actual_q_{{index}}*{rad!r}",
        "dq_{joint}": f"actual_qd_{{index}}*{rad!r}",
        "current_{joint}": "motor_current_{number}*-1"}))
    assert main(["validate", "--params", str(folder / "own.json"), "--data",
                 str(folder / "ur_like.csv"), "--columns", str(folder / "map.json"), *gains,
                 "--out", str(folder / "mapped_report.json"), "--plots", str(folder / "mp")]) == 0
    assert main(["validate", "--params", str(folder / "own.json"), "--data",
                 str(folder / "b.csv"), *gains, "--out", str(folder / "own_report.json"),
                 "--plots", str(folder / "op")]) == 0
    reports = [json.loads((folder / f"{name}_report.json").read_text())["overall"]
               for name in ("mapped", "own")]
    assert reports[0]["rms_error"] == pytest.approx(reports[1]["rms_error"], rel=1e-6)


@pytest.mark.parametrize("mapping, message", [
    ("q_{joint}=actual_q_{index}", "no column 'actual_q_0' for q_LSP"),
    ("q_{joint}=pos_{index}*deg", "the factor 'deg' is not a number"),
    ("position_{joint}=pos_{index}", "'position_{joint}' is not a column the toolkit reads"),
    ("q_{joint}=pos_{axis}", "unknown field '{axis}'"),
    ("t", "'t' is not target=source"),
])
def test_cli_bad_column_map_gets_one_line(real_logs, mapping, message, capsys):
    from hubo_arm.cli import main

    folder, _, _ = real_logs
    code = main(["identify", "--data", str(folder / "b.csv"), "--columns", mapping,
                 "--drive-gains", str(folder / "gains.json"), "--out", str(folder / "bad.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and message in err, err
    assert not (folder / "bad.json").exists()


@pytest.mark.parametrize("suffix", [".bag", ".db3", ".mcap", ".xyz"])
def test_a_ros_bag_gets_one_line_saying_what_to_export(tmp_path, suffix):
    from tests.conftest import run_cli

    path = tmp_path / f"run{suffix}"
    path.write_bytes(b"#ROSBAG V2.0\n\x00\x01")
    result = run_cli("identify", "--data", str(path), "--out", str(tmp_path / "p.json"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert f"unknown data format '{suffix}'" in result.stderr
    assert ("export its joint states" in result.stderr) == (suffix != ".xyz")


def test_a_utf16_csv_gets_one_line_saying_how_to_save_it(tmp_path):
    from tests.conftest import run_cli

    text = "t,q_LSP,tau_LSP\n0,0.1,0.2\n0.01,0.1,0.2\n"
    (tmp_path / "u16.csv").write_text(text, encoding="utf-16")  # with its BOM
    (tmp_path / "latin.csv").write_bytes(text.replace("0.2", "\xe9").encode("latin-1"))
    for name, needle in (("u16.csv", "a UTF-16 text file: save it as a UTF-8 CSV file"),
                         ("latin.csv", "not a text CSV file (not UTF-8)")):
        result = run_cli("identify", "--data", str(tmp_path / name), "--out",
                         str(tmp_path / "p.json"))
        assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
        assert needle in result.stderr
