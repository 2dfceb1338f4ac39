"""The streamed ``identify`` and ``validate`` stages against the dense path they replace.

The oracle is the in-memory computation the stages did before: ``prepare_segments`` +
``stacked_system`` (observation matrix filtered as a whole, slow equations zeroed) and
the dense estimators of ``identification.estimation.estimators`` / ``physical_estimate`` on it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hubo_arm.stages.identify import prior_vector, run_identify
from hubo_arm.stages.validate import run_validate
from identification.estimation.estimators import estimate, ols, ridge_gcv_score
from identification.estimation.validation import validation_metrics
from identification.logs.data import read_data, write_data
from identification.logs.log_import import import_logs, parse_data_spec
from identification.logs.measurement import harmonic_drive_friction, simulate_measurement
from identification.logs.segments import prepare_segments, stacked_system
from identification.physical.estimate import physical_estimate
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.signal.filters import lowpass
from identification.streaming.reduction import reduce_dense
from tests.test_identify import fourier_trajectory

CUTOFF = 4.0  # Hz
COULOMB_SPEED = 0.02  # rad/s


@pytest.fixture(scope="module")
def logs(hubo, tmp_path_factory):
    """Two short noisy logs (100 Hz, positions and torques only) with joint friction."""
    folder = tmp_path_factory.mktemp("stream_stages")
    friction = harmonic_drive_friction([145, 100, 100, 100, 100, 100], armature=False)
    paths = []
    for k, seed in enumerate((3, 4)):
        data = simulate_measurement(hubo.model, fourier_trajectory(hubo, seed=seed),
                                    hubo.joint_names, rate=100.0, torque_noise=0.05,
                                    position_noise=1e-4, friction=friction,
                                    rng=np.random.default_rng(seed))
        paths.append(write_data(folder / f"run{k}.npz", data))
    return paths


def dense_reference(robot, paths, method, friction_model, min_speed, options):
    """Base values, std, per-joint residual RMS over kept equations, and the full vector,
    computed as the stage did with the whole observation matrix in memory."""
    specs = [parse_data_spec(p) for p in paths]
    imported = import_logs(specs, robot.joint_names)
    prepared = prepare_segments(imported.segments, cutoff=CUTOFF)
    columns = ColumnSet(friction_model=friction_model,
                        coulomb_speed=COULOMB_SPEED if "coulomb" in friction_model else 0.0)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=0)
    w, tau, rows = stacked_system(robot.model, robot.data, prepared, columns, min_speed)
    kept = np.any(w != 0.0, axis=1)
    if method == "physical":
        # the stage holds out each run (here one segment per file) to choose the weight
        blocks = None if len(paths) < 2 else [
            reduce_dense(base.base_regressor(w[r]), tau[r], robot.nv) for r in rows]
        result = physical_estimate(w, tau, base, prior_vector(robot, columns), robot.nv,
                                   blocks=blocks, **options)
        theta = np.asarray(result.theta)
        values = np.asarray(result.base_values)
        est = ols(base.base_regressor(w), tau, robot.nv)
    else:
        est = estimate(method, base.base_regressor(w), tau, robot.nv, **options)
        values = est.base_values
        theta = base.standard_from_base(values)
    inflation = prepared.prepared[0].variance_inflation
    n_kept, n_rows = int(kept.sum()), kept.shape[0]
    if n_kept < n_rows:
        inflation *= (n_rows - base.n_base) / (n_kept - base.n_base)
    std = est.base_std * np.sqrt(max(inflation, 1.0))
    residual = (tau - w @ theta).reshape(-1, robot.nv)
    mask = kept.reshape(-1, robot.nv)
    rms = np.sqrt([np.mean(residual[mask[:, j], j] ** 2) for j in range(robot.nv)])
    return values, std, rms, theta, mask.sum(axis=0), est, (base.base_regressor(w), tau)


def close(a, b, rtol=1e-10):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * np.abs(b).max())


CASES = [  # method, friction model, min_speed (rad/s), files, options
    ("ols", "viscous", 0.0, 1, {}),
    ("ols", "viscous-coulomb-offset", 0.05, 2, {}),
    ("wls", "viscous-coulomb-offset", 0.05, 2, {}),
    ("ridge", "viscous-coulomb", 0.0, 1, {"epsilon": 1e-3}),
    ("ridge", "viscous-coulomb-offset", 0.05, 1, {}),
    ("svd", "viscous-coulomb", 0.05, 2, {"rtol": 1e-3}),
    ("physical", "viscous-coulomb-offset", 0.05, 2, {}),
    ("physical", "viscous", 0.0, 1, {"prior_weight": 10.0}),
]


@pytest.mark.parametrize("method,friction_model,min_speed,n_files,options", CASES)
def test_streamed_identify_equals_the_dense_path(hubo, logs, tmp_path, method, friction_model,
                                                 min_speed, n_files, options):
    paths = logs[:n_files]
    out = tmp_path / "params.json"
    run_identify(hubo, paths if n_files > 1 else paths[0], out, method=method, cutoff=CUTOFF,
                 friction_model=friction_model, coulomb_speed=COULOMB_SPEED, armature=False,
                 min_speed=min_speed, **options)
    params = json.loads(out.read_text())
    values, std, rms, theta, kept, est, gcv_system = dense_reference(
        hubo, paths, method, friction_model, min_speed, options)
    entries = params["base_parameters"]
    gcv = method == "ridge" and "epsilon" not in options
    rtol = 1e-8 if gcv else 1e-10  # GCV's minimiser stops at its own tolerance (1e-5 on eps)
    if gcv:  # two minimisations of one flat score: both epsilons score as its minimum
        w_base, tau = gcv_system
        chosen, dense_eps = params["estimator"]["epsilon"], est.extras["epsilon"]
        assert chosen == pytest.approx(dense_eps, rel=1e-3)
        scores = [ridge_gcv_score(w_base, tau, hubo.nv, e) for e in (chosen, dense_eps)]
        assert scores[0] == pytest.approx(scores[1], rel=1e-9)
        off = ridge_gcv_score(w_base, tau, hubo.nv, 1.5 * dense_eps)  # the test can fail
        assert off > scores[1] * (1 + 1e-9)
    close([e["value"] for e in entries], values, rtol)
    close([e["std"] for e in entries], std, max(rtol, 1e-10))
    close(params["standard_estimate"], theta, rtol)
    close(params["residual_rms"], rms, rtol)
    assert sum(f["equations_kept"][j] for f in params["files"] for j in range(hubo.nv)) \
        == int(kept.sum())
    assert [sum(f["equations_kept"][j] for f in params["files"]) for j in range(hubo.nv)] \
        == [int(k) for k in kept]
    if min_speed > 0:
        assert params["equations_kept_fraction"] < 1.0


def test_physical_problem_from_the_factor_equals_the_dense_one(hubo, logs):
    """``physical_estimate(factor=..., n_rows=...)`` gives the dense numbers, noise variance
    and prior weight included (the row count, not the factor's p + 1 rows)."""
    imported = import_logs([parse_data_spec(logs[0])], hubo.joint_names)
    prepared = prepare_segments(imported.segments, cutoff=CUTOFF)
    columns = ColumnSet(friction_model="viscous-coulomb", coulomb_speed=COULOMB_SPEED)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns, seed=0)
    w, tau, _ = stacked_system(hubo.model, hubo.data, prepared, columns, 0.05)
    prior = prior_vector(hubo, columns)
    dense = physical_estimate(w, tau, base, prior, hubo.nv)
    system = reduce_dense(base.base_regressor(w), tau, hubo.nv)
    factor = system.physical_factor(base.projection)
    streamed = physical_estimate(None, None, base, prior, hubo.nv, factor=factor,
                                 n_rows=system.rows)
    assert streamed.noise_variance == pytest.approx(dense.noise_variance, rel=1e-10)
    assert streamed.prior_weight == pytest.approx(dense.prior_weight, rel=1e-10)
    # an iterative solve on the same system: each stops where its predicted decrease is
    # below 1e-9 noise variances, and at the small weights of the fit tolerance (1e-2 to
    # 1e-3 here) the directions the data hardly see are that flat: the cost agrees to
    # that, theta to about sqrt(1e-9 / weight) of its scale
    assert streamed.cost == pytest.approx(dense.cost, abs=1e-8)
    close(streamed.theta, dense.theta, rtol=1e-6)
    with pytest.raises(ValueError, match="n_rows"):
        physical_estimate(None, None, base, prior, hubo.nv, factor=factor, n_rows=0)
    with pytest.raises(ValueError, match="not both"):
        physical_estimate(w, tau, base, prior, hubo.nv, factor=factor, n_rows=system.rows)


def test_streamed_validate_equals_the_dense_prediction(hubo, logs, tmp_path):
    """validate in blocks gives the numbers of the whole signals in memory: every row of
    each log, states from the whole-signal low-pass at validate's cut-off and numpy's
    gradient (one-sided at the ends), the raw torques."""
    params_path = tmp_path / "params.json"
    run_identify(hubo, logs[0], params_path, cutoff=CUTOFF, coulomb_speed=COULOMB_SPEED,
                 armature=False)
    report = run_validate(hubo, params_path, logs, out_path=tmp_path / "report.json",
                          cutoff=3.0)
    params = json.loads(params_path.read_text())
    columns = ColumnSet(friction_model=params["friction_model"],
                        coulomb_speed=params["coulomb_speed"])
    theta = np.asarray(params["standard_estimate"])
    predicted, measured, velocities, rows = [], [], [], []
    for path in logs:
        data = read_data(path, hubo.joint_names)
        q = lowpass(data.q, 100.0, 3.0)
        dq = np.gradient(q, data.t, axis=0)
        ddq = np.gradient(dq, data.t, axis=0)
        w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
        predicted.append((w @ theta).reshape(-1, hubo.nv))
        measured.append(data.tau)
        velocities.append(dq)
        rows.append(data.n_samples)
    predicted, measured = np.concatenate(predicted), np.concatenate(measured)
    moving = np.abs(np.concatenate(velocities)) > report.moving_speed
    want = validation_metrics(measured, predicted, moving, hubo.joint_names)
    assert report.n_samples == predicted.shape[0] == sum(rows)
    for got, table in ((report.model, want.all), (report.moving, want.moving)):
        for name in hubo.joint_names:
            for key, value in table.joints[name].to_dict().items():
                assert getattr(got.joints[name], key) == pytest.approx(value, rel=1e-9)
        for key, value in table.overall.to_dict().items():
            assert getattr(got.overall, key) == pytest.approx(value, rel=1e-9)
    assert [f["rows"] for f in report.files] == rows
    start = 0
    for entry, n in zip(report.files, rows, strict=True):
        part = slice(start, start + n)
        start += n
        np.testing.assert_allclose(entry["rms_error"], np.sqrt(np.mean(
            (predicted[part] - measured[part]) ** 2, axis=0)), rtol=1e-9)


def test_log_import_keeps_the_file_columns_without_copies(tmp_path):
    """A uniformly sampled CSV whose joints' columns are side by side: the segment's q and
    tau are views of the table read (no stacked copy); other orders are stacked."""
    from identification.io.table_reader import side_by_side
    from identification.logs.log_import import import_log

    rng = np.random.default_rng(2)
    n = 400
    values = 0.1 * rng.standard_normal((n, 4))  # small steps: nothing to unwrap
    header = "t,q_a,q_b,tau_a,tau_b"
    body = "\n".join(",".join(f"{v:.17g}" for v in [k * 0.01, *row])
                     for k, row in enumerate(values))
    path = tmp_path / "side.csv"
    path.write_text(header + "\n" + body + "\n")
    segments, summary = import_log(path)
    data = segments[0]

    def owner(array):
        while isinstance(array.base, np.ndarray):
            array = array.base
        return array

    assert not summary["resampled"] and owner(data.q) is owner(data.tau)
    assert owner(data.q).shape[1] == 5  # the table read: t and the four signals
    np.testing.assert_array_equal(data.q, values[:, :2])
    np.testing.assert_array_equal(data.tau, values[:, 2:])
    table = np.asfortranarray(rng.standard_normal((10, 3)))
    apart = [table[:, 0], table[:, 2]]
    stacked = side_by_side(apart)
    assert stacked.base is None or stacked.base is not table
    np.testing.assert_array_equal(stacked, np.column_stack(apart))
    together = side_by_side([table[:, 1], table[:, 2]])
    assert owner(together) is table
    np.testing.assert_array_equal(together, table[:, 1:])


def test_identify_reports_stream_progress(hubo, logs, tmp_path, monkeypatch, capsys):
    """Progress lines of the stream go through the stage's progress callback (so --quiet
    and --json silence them); without a callback nothing is printed."""
    import identification.streaming.stream as streaming

    monkeypatch.setattr(streaming.time, "perf_counter", _fast_clock())
    messages: list[str] = []
    run_identify(hubo, logs[0], tmp_path / "p.json", cutoff=CUTOFF, progress=messages.append)
    lines = [m for m in messages if "samples/s" in m]
    assert lines and lines[-1].startswith("identify: ") and "(100%)" in lines[-1]
    capsys.readouterr()
    run_identify(hubo, logs[0], tmp_path / "q.json", cutoff=CUTOFF)
    assert "samples/s" not in capsys.readouterr().err


def _fast_clock():
    """A perf_counter that advances 5 s per call (every progress line is due)."""
    state = [0.0]

    def tick() -> float:
        state[0] += 5.0
        return state[0]

    return tick


def test_measured_velocities_stream_as_prepare_filters_them(hubo):
    """Logs with velocities but no accelerations: dq is the low-passed measured velocity
    and ddq its central differences, in the stream as in ``prepare``."""
    from identification.logs.data import ExperimentData, plan_segment, prepare, regression_system
    from identification.streaming import reduced_estimators
    from identification.streaming.stream import kept_velocities, reduce_segments

    rng = np.random.default_rng(7)
    exact = simulate_measurement(hubo.model, fourier_trajectory(hubo, seed=7), hubo.joint_names,
                                 rate=100.0, torque_noise=0.05, with_derivatives=True, rng=rng)
    data = ExperimentData(exact.t, exact.q, exact.tau, hubo.joint_names,
                          dq=exact.dq + 0.01 * rng.standard_normal(exact.dq.shape))
    prepared = prepare(data, cutoff=CUTOFF)
    close(kept_velocities(data, plan_segment(data, cutoff=CUTOFF)), prepared.dq, 1e-12)
    columns = ColumnSet(friction_model="viscous-coulomb", coulomb_speed=COULOMB_SPEED)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns, seed=0)
    system, _ = reduce_segments(hubo.model, [data], base, columns, cutoff=CUTOFF)
    w, tau = regression_system(hubo.model, hubo.data, prepared, columns)
    dense = ols(base.base_regressor(w), tau, hubo.nv)
    close(reduced_estimators.ols(system).base_values, dense.base_values)


def test_log_reader_reads_plain_csv_in_blocks_like_the_text_path(tmp_path, monkeypatch):
    """A plain CSV goes through the block reader with the text path's columns and line
    numbers; comment and blank lines still get their own file line numbers."""
    import identification.logs.log_files as log_import  # the reader lives there

    rows = np.random.default_rng(0).standard_normal((50, 3))
    body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in rows)
    plain = tmp_path / "plain.csv"
    plain.write_text("t,q_a,tau_a\n" + body + "\n")
    commented = tmp_path / "commented.csv"
    commented.write_text("t,q_a,tau_a\n# a comment\n\n" + body)
    fast, fast_lines = log_import.read_table(plain)
    assert log_import._read_plain_csv(plain) is not None
    monkeypatch.setattr(log_import, "_read_plain_csv", lambda _path: None)
    slow, slow_lines = log_import.read_table(plain)
    for name in ("t", "q_a", "tau_a"):
        assert np.array_equal(fast[name], slow[name])
    assert np.array_equal(fast_lines, slow_lines)
    monkeypatch.undo()
    assert log_import._read_plain_csv(commented) is None
    columns, lines = log_import.read_table(commented)
    assert lines[0] == 4 and np.array_equal(columns["q_a"], rows[:, 1])


def test_plot_rows_keep_every_extreme_of_a_long_series():
    from hubo_arm.stages.validate import plot_rows

    rng = np.random.default_rng(1)
    error = rng.standard_normal((100_003, 2))
    error[77_777, 1] = 50.0  # a spike
    rows = plot_rows(error, buckets=1000)
    assert rows.size <= (2 * 2 + 1) * 1000 + 101 and np.all(np.diff(rows) > 0)  # 5 per bucket
    assert 77_777 in rows and rows[0] == 0 and rows[-1] == 100_002
    assert np.max(error[rows], axis=0).tolist() == np.max(error, axis=0).tolist()
    assert np.min(error[rows], axis=0).tolist() == np.min(error, axis=0).tolist()
    assert np.array_equal(plot_rows(error[:3000], buckets=1000), np.arange(3000))


def test_row_velocities_hold_the_kept_ones_and_the_edges(hubo):
    """``row_velocities`` at the kept samples equals the dense path's (``prepare``: positions
    alone, and with measured velocities; decimated), and it covers every row, the filter's
    edges too."""
    from identification.logs.data import ExperimentData, plan_segment, prepare
    from identification.streaming.stream import row_velocities

    rng = np.random.default_rng(8)
    exact = simulate_measurement(hubo.model, fourier_trajectory(hubo, seed=8), hubo.joint_names,
                                 rate=100.0, torque_noise=0.05, with_derivatives=True, rng=rng)
    for dq in (None, exact.dq + 0.01 * rng.standard_normal(exact.dq.shape)):
        data = ExperimentData(exact.t, exact.q, exact.tau, hubo.joint_names, dq=dq)
        info = plan_segment(data, cutoff=CUTOFF, decimate=2)
        every = row_velocities(data, info)
        assert every.shape == exact.q.shape and info.n_samples < exact.q.shape[0]
        close(every[info.indices], prepare(data, cutoff=CUTOFF, decimate=2).dq, 1e-12)
        # away from the edges the estimate is the true velocity's, to the filter's error
        middle = slice(exact.q.shape[0] // 4, 3 * exact.q.shape[0] // 4)
        assert np.max(np.abs(every[middle] - exact.dq[middle])) < 0.05 * np.max(np.abs(exact.dq))
