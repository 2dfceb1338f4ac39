"""Streaming identification: block filter, incremental QR, estimators on the reduction,
validation stream, table reader; each against the dense whole-signal path."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from identification.estimation import estimators as dense
from identification.estimation.validation import validation_metrics
from identification.io.table_reader import read_csv
from identification.logs.data import ExperimentData, prepare, read_data, regression_system
from identification.logs.measurement import harmonic_drive_friction, simulate_measurement
from identification.physical.problem import PhysicalProblem, compress
from identification.regressor.base_parameters import compute_base_parameters
from identification.regressor.observation import ColumnSet, observation_matrix, stack_torques
from identification.signal.block_filter import BlockFiltFilt
from identification.signal.filters import lowpass
from identification.streaming import reduced_estimators as reduced
from identification.streaming.reduction import reduce_dense
from identification.streaming.stream import (
    Progress,
    new_accumulator,
    predict_segment,
    reduce_segment,
    reduce_segments,
)
from identification.trajectories.fourier import FourierTrajectory
from tests.test_identify import fourier_trajectory


def rel(a, b) -> float:
    """Normwise relative difference."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


# ---------------------------------------------------------------- block filter


@pytest.mark.parametrize("rate,n,push,block", [
    (100.0, 5000, 137, None),  # many small pushes, several backward blocks
    (100.0, 5000, 5000, 700),  # one push, forced small blocks
    (200.0, 3001, 1000, 1500),
    (100.0, 400, 64, None),  # shorter than one block
    (100.0, 200, 7, None),  # barely longer than the padding
])
def test_block_filter_equals_whole_signal_lowpass(rate, n, push, block):
    rng = np.random.default_rng(int(rate) + n)
    x = np.cumsum(rng.standard_normal((n, 3)), axis=0) + 3.0
    whole = lowpass(x, rate, 5.0)
    filt = BlockFiltFilt(n, 3, rate, 5.0, 4, block=block)
    out = np.full_like(x, np.nan)
    for k in range(0, n, push):
        first, y = filt.push(x[k:k + push])
        out[first:first + len(y)] = y
    assert filt.done
    # everywhere, file edges included (the first and last blocks pad like filtfilt)
    assert np.max(np.abs(out - whole)) < 1e-12 * np.max(np.abs(whole))


def test_block_filter_pieces_are_the_push_outputs_in_order():
    """``push_pieces`` (the backward pass chunk by chunk, its state carried) gives the very
    numbers of one backward pass over the whole forward output, in consecutive pieces."""
    rng = np.random.default_rng(5)
    n = 6000
    x = np.asfortranarray(np.cumsum(rng.standard_normal((n, 4)), axis=0))
    whole = lowpass(x, 100.0, 5.0)
    filt = BlockFiltFilt(n, 4, 100.0, 5.0, 4, block=900)
    done = 0
    for k in range(0, n, 250):
        for first, values in filt.push_pieces(x[k:k + 250]):
            assert first == done
            np.testing.assert_allclose(values, whole[first:first + len(values)], rtol=0,
                                       atol=1e-12 * np.max(np.abs(whole)))
            done += len(values)
    assert done == n and filt.done


def test_threaded_stream_is_the_serial_one_and_passes_errors_on(hubo, problems, monkeypatch):
    """W's blocks filtered and folded in a second thread: the same factors, bit for bit,
    and an error in that thread is raised to the caller as it is."""
    import identification.streaming.stream as streaming

    experiment, columns, options = problems["noisy-friction"]
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    factors = {}
    for threaded in (False, True):
        monkeypatch.setattr(streaming, "THREADED", threaded)
        system, _ = reduce_segments(hubo.model, [experiment], base, columns, block=700,
                                    **options)
        factors[threaded] = system.factors
    for a, b in zip(factors[False], factors[True], strict=True):
        np.testing.assert_array_equal(a, b)

    def consume(item):
        if item == 3:
            raise ValueError("third block is bad")

    with pytest.raises(ValueError, match="third block is bad"):
        with streaming._Pipeline(consume, threaded=True) as send:
            for item in range(50):
                send(item)


@pytest.mark.parametrize("path", ["pinocchio", "batch regressor gone wrong"])
def test_pinocchio_regressor_path_gives_the_batch_regressors_numbers(hubo, problems,
                                                                     monkeypatch, path):
    """Models whose joints the batch regressor does not take get Pinocchio's regressor, one
    sample at a time: the same reduction and predictions to rounding. A batch regressor
    that disagrees with Pinocchio on a stream's first samples is dropped for Pinocchio's."""
    import identification.regressor.batch as batch_regressor
    import identification.streaming.stream as streaming

    experiment, columns, options = problems["noisy-friction"]
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    theta = base.standard_from_base(base.project(np.concatenate(
        [hubo.parameters(), np.full(len(base.column_names) - 60, 0.1)])))
    results = []
    for other in (False, True):
        if other and path == "pinocchio":
            monkeypatch.setattr(streaming, "batch_regressor_supports", lambda model: False)
        elif other:
            compute_into = batch_regressor.BatchEntries.compute_into

            def wrong(self, q, qd, qdd, outputs, original=compute_into):
                original(self, q, qd, qdd, outputs)
                outputs[3][:] += 1e-3
            monkeypatch.setattr(batch_regressor.BatchEntries, "compute_into", wrong)
        system, _ = reduce_segments(hubo.model, [experiment], base, columns, block=700,
                                    **options)
        predicted = predict_segment(hubo.model, experiment, theta, columns).predicted
        results.append((reduced.estimate("ols", system).base_values, predicted))
    assert rel(results[1][0], results[0][0]) < 1e-12
    assert rel(results[1][1], results[0][1]) < 1e-13


def test_block_filter_refuses_bad_blocks():
    filt = BlockFiltFilt(500, 2, 100.0, 5.0, 4)
    with pytest.raises(ValueError, match="shape"):
        filt.push(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="announced"):
        filt.push(np.zeros((501, 2)))


# ---------------------------------------------------------------- streaming = dense


@pytest.fixture(scope="module")
def problems(hubo):
    """(name, experiment, columns, options): noise-free and noisy, with and without
    friction, estimated and measured derivatives."""
    friction = harmonic_drive_friction([100.0] * 6)
    trajectory = fourier_trajectory(hubo, seed=5)
    exact = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=100.0)
    noisy = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=200.0,
                                 periods=2, torque_noise=[0.05, 0.1, 0.02, 0.05, 0.01, 0.01],
                                 position_noise=2e-5, friction=friction,
                                 rng=np.random.default_rng(3))
    measured = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=50.0,
                                    torque_noise=0.03, friction=friction,
                                    with_derivatives=True, rng=np.random.default_rng(4))
    # the ill-conditioned filter: 1 kHz, 5 Hz cut-off, order 4, decimation 20
    fast = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=1000.0,
                                torque_noise=0.05, position_noise=1e-4, friction=friction,
                                rng=np.random.default_rng(5))
    return {
        "noisy-1khz": (fast, ColumnSet(friction=True, armature=True), {}),
        "noise-free": (exact, ColumnSet(), {}),
        "noisy-friction": (noisy, ColumnSet(friction=True, armature=True), {}),
        "noisy-friction-cutoff": (noisy, ColumnSet(friction=True), {"cutoff": 8.0,
                                                                  "decimate": 3}),
        "measured-derivatives": (measured, ColumnSet(friction=True), {"decimate": 2}),
    }


def _dense_and_streamed(robot, experiment, columns, options):
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    prepared = prepare(experiment, **options)
    w, tau = regression_system(robot.model, robot.data, prepared, columns)
    system, infos = reduce_segments(robot.model, [experiment], base, columns, **options)
    return base, prepared, base.base_regressor(w), tau, system, infos[0]


@pytest.mark.parametrize("name", ["noise-free", "noisy-friction", "noisy-friction-cutoff",
                                  "measured-derivatives", "noisy-1khz"])
def test_streamed_estimates_equal_the_dense_ones(hubo, problems, name):
    experiment, columns, options = problems[name]
    base, prepared, w, tau, system, info = _dense_and_streamed(hubo, experiment, columns,
                                                               options)
    assert system.n_samples == prepared.n_samples == info.n_samples
    assert np.array_equal(info.indices, prepared.indices)
    assert info.variance_inflation == pytest.approx(prepared.variance_inflation, rel=1e-15)
    assert reduced.check_conditioning(system, 1e4) == pytest.approx(
        dense.check_conditioning(w, 1e4), rel=1e-10)
    tau_scale = float(np.sqrt(np.mean(tau**2)))
    noisy = name != "noise-free"
    for method, opts in [("ols", {}), ("wls", {}), ("ridge", {"epsilon": 1e-3}),
                         ("svd", {}), ("svd", {"rtol": 1e-2}), ("ridge", {})]:
        want = dense.estimate(method, w, tau, hubo.nv, **opts)
        if method == "ridge" and not opts:  # GCV: compare at the same epsilon, and the choice
            got_gcv = reduced.estimate(method, system)
            if noisy:  # noise-free data: GCV picks a round-off-level epsilon either way
                assert got_gcv.extras["epsilon"] == pytest.approx(want.extras["epsilon"],
                                                                  rel=1e-4)
            assert rel(got_gcv.base_values, want.base_values) < 1e-8
            opts = {"epsilon": want.extras["epsilon"]}
        got = reduced.estimate(method, system, **opts)
        assert rel(got.base_values, want.base_values) < 1e-10, method
        assert got.condition_number == pytest.approx(want.condition_number, rel=1e-10)
        # noise-free residuals are the filter's own error, ~1e-5 of the torque
        assert np.max(np.abs(got.residual_rms - want.residual_rms)) < 1e-10 * tau_scale
        if noisy:
            assert rel(got.base_std, want.base_std) < 1e-10, method
            assert rel(got.residual_rms, want.residual_rms) < 1e-10
        for key in ("iterations", "rank", "dropped"):
            assert got.extras.get(key) == want.extras.get(key)


def test_weighted_system_and_physical_factor_keep_the_quadratic_form(hubo, problems):
    experiment, columns, options = problems["noisy-friction"]
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    prepared = prepare(experiment, **options)
    w_full, tau = regression_system(hubo.model, hubo.data, prepared, columns)
    w = base.base_regressor(w_full)
    system, _ = reduce_segments(hubo.model, [experiment], base, columns, **options)
    rng = np.random.default_rng(0)
    weights = rng.uniform(0.5, 3.0, hubo.nv)
    r = system.factor(weights)
    row_weights = np.tile(weights, prepared.n_samples)
    theta = rng.standard_normal(base.n_base)
    direct = np.linalg.norm(row_weights * (w @ theta - tau))
    assert np.linalg.norm(r @ np.append(theta, -1.0)) == pytest.approx(direct, rel=1e-12)
    # the physical estimate's compressed problem: same form as physical.compress over all
    # columns (W = W_base K up to the base parameters' rounding of beta)
    factor = system.physical_factor(base.projection)
    full = rng.standard_normal(len(base.column_names))
    want = np.linalg.norm(compress(w_full, tau, np.ones(len(tau))) @ np.append(full, -1.0))
    got = np.linalg.norm(factor @ np.append(full, -1.0))
    assert got == pytest.approx(want, rel=1e-8)
    assert got == pytest.approx(np.linalg.norm(w_full @ full - tau), rel=1e-8)


def test_segments_of_several_files_fold_into_one_system(hubo, problems):
    experiment, columns, _ = problems["noisy-friction"]
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    half = experiment.n_samples // 2
    parts = [ExperimentData(experiment.t[s], experiment.q[s], experiment.tau[s],
                            experiment.joint_names, source=f"part{i}")
             for i, s in enumerate([slice(0, half), slice(half, None)])]
    ws, taus = [], []
    for part in parts:
        w, tau = regression_system(hubo.model, hubo.data, prepare(part), columns)
        ws.append(base.base_regressor(w))
        taus.append(tau)
    w, tau = np.vstack(ws), np.concatenate(taus)
    seen: list[Progress] = []
    system, infos = reduce_segments(hubo.model, parts, base, columns, progress=seen.append)
    assert [i.source for i in infos] == ["part0", "part1"]
    assert system.n_samples * hubo.nv == len(tau)
    assert rel(reduced.wls(system).base_values, dense.wls(w, tau, hubo.nv).base_values) < 1e-10
    assert seen[-1].done == seen[-1].total == experiment.n_samples
    assert all(p.rate > 0 for p in seen)
    # two reductions combined give the same system
    one, _ = reduce_segments(hubo.model, parts[:1], base, columns)
    two, _ = reduce_segments(hubo.model, parts[1:], base, columns)
    combined = one.combine(two)
    assert rel(reduced.ols(combined).base_values, reduced.ols(system).base_values) < 1e-12


def test_normal_equations_lose_the_accuracy_the_reduction_keeps(hubo):
    """Noise-free, exact derivatives, motion scaled to 1% (condition number ~1e7): the
    normal equations square it; the R factor does not."""
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper)
    good = fourier_trajectory(hubo, seed=21)
    poor = FourierTrajectory(good.q0, 0.01 * good.a, 0.01 * good.b, good.omega_f)
    exp = simulate_measurement(hubo.model, poor, hubo.joint_names, rate=50.0,
                               with_derivatives=True)
    w = base.base_regressor(observation_matrix(hubo.model, hubo.data, exp.q, exp.dq, exp.ddq))
    tau = stack_torques(exp.tau)
    truth = base.project(hubo.parameters())
    assert dense.condition_number(w) > 1e6
    qr_error = rel(reduced.ols(reduce_dense(w, tau, hubo.nv)).base_values, truth)
    normal_error = rel(reduced.normal_equations_ols(w, tau), truth)
    assert qr_error < 1e-8
    assert normal_error > 100 * qr_error


def test_memory_does_not_grow_with_the_number_of_samples(hubo, monkeypatch):
    import identification.streaming.stream as streaming

    # one thread: the filter thread's lag (a few blocks, bounded) would make peaks vary
    monkeypatch.setattr(streaming, "THREADED", False)
    trajectory = fourier_trajectory(hubo, seed=5)
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    peaks = []
    for periods in (1, 2, 8):  # the first run only imports and warms up
        exp = simulate_measurement(hubo.model, trajectory, hubo.joint_names, rate=100.0,
                                   periods=periods, torque_noise=0.01)
        accumulator = new_accumulator(hubo.model, base, columns)
        tracemalloc.start()
        reduce_segment(hubo.model, exp, base, columns, accumulator, block=400)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    # 4x the samples (2000 -> 8000), the same peak, far below W's size
    w_bytes = 8000 * hubo.nv * len(base.column_names) * 8
    assert peaks[2] < 1.1 * peaks[1] and peaks[2] < 0.3 * w_bytes


# ---------------------------------------------------------------- validation stream


@pytest.mark.parametrize("name", ["noisy-friction", "measured-derivatives"])
def test_validation_stream_equals_the_dense_prediction(hubo, problems, name):
    experiment, columns, _ = problems[name]
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    rng = np.random.default_rng(1)
    theta = base.standard_from_base(base.project(
        np.concatenate([hubo.parameters(), rng.uniform(0, 1, len(base.column_names) - 60)])))
    prepared = prepare(experiment, decimate=1)
    w = observation_matrix(hubo.model, hubo.data, prepared.q, prepared.dq, prepared.ddq,
                           columns)
    predicted = (w @ theta).reshape(prepared.n_samples, hubo.nv)
    result = predict_segment(hubo.model, experiment, theta, columns)
    assert rel(result.predicted, predicted) < 1e-12
    np.testing.assert_array_equal(result.t, prepared.t)
    want = validation_metrics(prepared.tau_measured, predicted, joint_names=hubo.joint_names).all
    got = result.measured.score(hubo.joint_names)
    for key, value in want.overall.to_dict().items():
        assert getattr(got.overall, key) == pytest.approx(value, rel=1e-10)
    for joint in hubo.joint_names:
        assert got.joints[joint].rms_error == pytest.approx(want.joints[joint].rms_error,
                                                            rel=1e-10)
    if prepared.filtered:
        assert rel(result.tau_filtered, prepared.tau) < 1e-12
        filtered = validation_metrics(prepared.tau, predicted).all
        assert result.filtered.score(hubo.joint_names).overall.rms_error == \
            pytest.approx(filtered.overall.rms_error, rel=1e-10)


# ---------------------------------------------------------------- table reader


def _csv_text(delimiter: str = ",", quote: bool = False, rows: int = 50) -> tuple[str, np.ndarray]:
    names = ["t", "q_A", "tau_A"]
    if quote:
        names = [f'"{n}"' for n in names]
    values = np.column_stack([np.arange(rows) * 0.01, np.sin(np.arange(rows)),
                              np.cos(np.arange(rows))])
    lines = [delimiter.join(names)] + [delimiter.join(f"{v:.17g}" for v in row)
                                      for row in values]
    return "\n".join(lines) + "\n", values


def test_reader_header_bom_quotes_and_separators(tmp_path):
    text, values = _csv_text(quote=True)
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    notes: list[str] = []
    table = read_csv(path, note=notes.append)
    assert list(table.columns) == ["t", "q_A", "tau_A"] and not notes
    np.testing.assert_array_equal(table.columns["q_A"], values[:, 1])
    for sep, word in ((";", "semicolon"), ("\t", "tab")):
        text, values = _csv_text(sep)
        path = tmp_path / "sep.csv"
        path.write_text(text)
        notes = []
        table = read_csv(path, note=notes.append)
        assert len(notes) == 1 and word in notes[0] and "\n" not in notes[0]
        np.testing.assert_array_equal(table.columns["tau_A"], values[:, 2])
    path.write_text("t;q_A;tau_A\n0,5;1;2\n")
    with pytest.raises(ValueError, match="line 2, column t: '0,5' is not a number.*decimal"):
        read_csv(path, note=lambda _m: None)


def test_reader_blocks_give_the_whole_table_and_file_line_numbers(tmp_path):
    text, values = _csv_text(rows=2000)
    lines = text.splitlines()
    lines.insert(700, "")  # a blank line: skipped, but counted in line numbers
    path = tmp_path / "blocks.csv"
    path.write_text("\n".join(lines))  # no final newline
    table = read_csv(path, block_bytes=997)  # many blocks, cut mid-line
    np.testing.assert_array_equal(np.column_stack(list(table.columns.values())), values)
    assert table.where(0) == "line 2" and table.where(1500) == "line 1503"
    lines[1800] = lines[1800].replace(",", ",x", 1)
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"line 1801, column q_A: 'x.*' is not a number"):
        read_csv(path, block_bytes=997)


def test_a_partial_last_line_is_left_out_and_said_a_partial_middle_one_refused(tmp_path):
    text, values = _csv_text(rows=300)
    path = tmp_path / "stopped.csv"
    path.write_text(text.rstrip("\n") + "\n" + "2.99,0.1")  # the logger stopped mid-row
    notes: list[str] = []
    for block in (97, 1 << 20):  # the partial row alone in the last block, or not
        table = read_csv(path, note=notes.append, block_bytes=block)
        np.testing.assert_array_equal(np.column_stack(list(table.columns.values())), values)
        assert table.lines == 300
    assert len(notes) == 2 and "the last line (302) has 2 of" in notes[0]
    assert "left out" in notes[0]
    lines = text.splitlines()
    lines[150] = "0.5,0.1"  # a short row inside the file is no interrupted write
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="line 151 has 2 values"):
        read_csv(path, note=notes.append)


def test_reader_grows_its_table_when_later_rows_are_shorter(tmp_path):
    """The table is sized from the first block's bytes per row: short rows after long
    ones make it grow, with every row kept in order."""
    long_rows = np.random.default_rng(1).standard_normal((60, 3))
    lines = ["t,q_A,tau_A"] + [",".join(f"{v:.17g}" for v in row) for row in long_rows]
    lines += [f"{k},{k % 7},{k % 3}" for k in range(3000)]
    path = tmp_path / "grow.csv"
    path.write_text("\n".join(lines) + "\n")
    table = read_csv(path, block_bytes=2000)
    got = np.column_stack(list(table.columns.values()))
    want = np.vstack([long_rows, [[k, k % 7, k % 3] for k in range(3000)]])
    np.testing.assert_array_equal(got, want)
    assert table.lines == 3060 and table.where(3059) == "line 3061"


def test_read_data_and_the_block_reader_agree_on_a_comma_file(tmp_path):
    """read_data (strict: commas only, fuzz-tested) and the block reader give the same
    columns; the block reader also reads ';' files, which read_data refuses by name."""
    text, values = _csv_text(",", quote=True, rows=80)
    path = tmp_path / "data.csv"
    path.write_text(text)
    data = read_data(path)
    assert data.joint_names == ["A"]
    np.testing.assert_array_equal(data.q[:, 0], values[:, 1])
    np.testing.assert_array_equal(read_csv(path).columns["q_A"], values[:, 1])
    semi = tmp_path / "semi.csv"
    semi.write_text(_csv_text(";", quote=True, rows=80)[0])
    np.testing.assert_array_equal(read_csv(semi).columns["q_A"], values[:, 1])
    with pytest.raises(ValueError, match="separated by ';'"):
        read_data(semi)


def test_physical_problem_from_the_reduction_has_the_dense_data_terms(hubo):
    """The physical estimate compresses (W, tau) to R first: built from the reduction's
    factor (as a p + 1 row system) its data terms equal the dense ones. Only the row count
    (the noise variance's degrees of freedom) must still be passed in: ``n_rows``."""
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    exp = simulate_measurement(hubo.model, fourier_trajectory(hubo, seed=5), hubo.joint_names,
                               rate=100.0, torque_noise=0.05, position_noise=1e-5,
                               friction=harmonic_drive_friction([100.0] * 6),
                               rng=np.random.default_rng(1))
    w, tau = regression_system(hubo.model, hubo.data, prepare(exp), columns)
    prior = np.concatenate([hubo.parameters(), np.zeros(len(base.column_names) - 60)])
    dense_problem = PhysicalProblem(w, tau, base, prior, hubo.nv)
    system, _ = reduce_segments(hubo.model, [exp], base, columns)
    factor = system.physical_factor(base.projection)
    reduced_problem = PhysicalProblem(factor[:, :-1], factor[:, -1], base, prior, hubo.nv)
    assert rel(reduced_problem.theta_ols, dense_problem.theta_ols) < 1e-8
    assert reduced_problem.ols_energy == pytest.approx(dense_problem.ols_energy, rel=1e-8)
    assert rel(reduced_problem.theta0, dense_problem.theta0) < 1e-10
    form = [p.data_hessian * p.noise_variance for p in (reduced_problem, dense_problem)]
    assert rel(form[0], form[1]) < 1e-8
    assert dense_problem.n_rows == system.rows and reduced_problem.n_rows == base.n_base + 1
