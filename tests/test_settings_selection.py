"""Identify's settings chosen by blocked cross-validation (issue 26): the Coulomb speed of a
known smooth Coulomb law is bracketed, a cut-off below a known band limit is not chosen, a
given setting is not searched, and the choice is deterministic (threaded or not)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hubo_arm.stages.settings_choice as settings_choice
import identification.streaming.cross_validation as cv
from hubo_arm.robot import load_robot
from hubo_arm.stages.identify import run_identify
from identification.logs.data import write_data
from identification.logs.measurement import JointFriction, simulate_measurement
from tests.test_identify import fourier_trajectory


@pytest.fixture(scope="module")
def robot():
    return load_robot("hubo_arm")


def _log(robot, path, *, rate, period, harmonics, periods, friction, derivatives,
         torque_noise, position_noise, seed, fraction=0.8):
    trajectory = fourier_trajectory(robot, seed=seed, harmonics=harmonics, period=period,
                                    fraction=fraction)
    data = simulate_measurement(robot.model, trajectory,
                                robot.joint_names, rate=rate, periods=periods,
                                torque_noise=torque_noise, position_noise=position_noise,
                                friction=friction, with_derivatives=derivatives,
                                rng=np.random.default_rng(seed))
    write_data(path, data)
    return path


def _friction(robot, speed: float) -> JointFriction:
    n = robot.nv
    return JointFriction(np.full(n, 0.5), np.full(n, 3.0), np.zeros(n), coulomb_speed=speed)


TRUE_SPEED = 0.02  # rad/s, between the candidates 0.01 and 0.0316


@pytest.fixture(scope="module")
def coulomb_log(robot, tmp_path_factory):
    path = tmp_path_factory.mktemp("cv") / "coulomb.csv"
    return _log(robot, path, rate=200.0, period=10.0, harmonics=5, periods=3,
                friction=_friction(robot, TRUE_SPEED), derivatives=True,
                torque_noise=0.01, position_noise=0.0, seed=3)


def test_smooth_coulomb_speed_is_bracketed(robot, coulomb_log, tmp_path):
    result = run_identify(robot, coulomb_log, tmp_path / "params.json", armature=False)
    record = result.settings_selection
    assert record is not None
    speed = record.choice("coulomb_speed")
    assert speed.source == "cross-validated"
    assert result.coulomb_speed == speed.chosen  # what validate, control, export read
    grid = cv.COULOMB_SPEEDS
    i = grid.index(speed.chosen)
    assert grid[max(i - 1, 0)] <= TRUE_SPEED <= grid[min(i + 1, len(grid) - 1)]
    assert cv.has_coulomb(result.friction_model)
    # measured accelerations: no filter, so no cut-off to choose
    assert record.choice("cutoff").source.startswith("not searched")
    # one score per candidate, the chosen one the lowest
    scores = dict(zip(speed.candidates, speed.scores, strict=True))
    assert scores[speed.chosen] == min(scores.values())
    saved = json.loads((tmp_path / "params.json").read_text())
    assert saved["settings_selection"]["choices"][1]["setting"] == "coulomb_speed"
    assert saved["coulomb_speed"] == speed.chosen
    # validate (and control, export: the same reader) predict with the chosen speed
    from hubo_arm.params_file import read_params
    from hubo_arm.stages.validate import run_validate

    assert read_params(tmp_path / "params.json").columns.coulomb_speed == speed.chosen
    scored = run_validate(robot, tmp_path / "params.json", coulomb_log)
    assert scored.models[0].coulomb_speed == speed.chosen
    # the report's figure: one panel per setting with candidates
    from hubo_arm.plots.identification import settings_selection_figure

    figure = settings_selection_figure(record.choices)
    assert len(figure.axes) == sum(1 for c in record.choices if c.candidates) == 2


def test_cutoff_at_or_above_the_band_limit(robot, tmp_path):
    # harmonics of 0.5 Hz up to 8 Hz with equal velocity amplitudes: most of the
    # acceleration (and the inertial torque) lies between 5 and 8 Hz
    band_limit = 8.0
    path = _log(robot, tmp_path / "band.csv", rate=200.0, period=2.0, harmonics=16,
                periods=8, friction=None, derivatives=False, torque_noise=0.02,
                position_noise=1e-5, seed=4, fraction=0.15)
    result = run_identify(robot, path, tmp_path / "params.json", friction_model="none",
                          armature=False)
    cutoff = result.settings_selection.choice("cutoff")
    assert cutoff.source == "cross-validated"
    assert cutoff.candidates == cv.cutoff_candidates(200.0)
    assert any(c < band_limit for c in cutoff.candidates)  # the search could miss it
    assert cutoff.chosen >= band_limit
    assert result.cutoff == cutoff.chosen


def _count_passes(monkeypatch) -> list[list]:
    calls: list[list] = []
    real = settings_choice.reduce_blocks

    def counting(model, superset, passes, decimate, say=None, states=None):
        calls.append([p.cutoff for p in passes])
        return real(model, superset, passes, decimate, say, states=states)

    monkeypatch.setattr(settings_choice, "reduce_blocks", counting)
    return calls


def test_given_settings_are_not_searched(robot, tmp_path, monkeypatch):
    path = _log(robot, tmp_path / "band.csv", rate=100.0, period=10.0, harmonics=5,
                periods=2, friction=_friction(robot, 0.0), derivatives=False,
                torque_noise=0.05, position_noise=1e-5, seed=5)
    calls = _count_passes(monkeypatch)
    given = run_identify(robot, path, tmp_path / "a.json", cutoff=4.0)
    assert calls == [[4.0]]  # one regressor pass: the given cut-off's
    record = given.settings_selection
    assert record.choice("cutoff").source == "given"
    assert record.choice("cutoff").candidates == (4.0,)
    assert {g["cutoff"] for g in record.grid} == {4.0}
    assert given.cutoff == 4.0

    speed = run_identify(robot, path, tmp_path / "b.json", coulomb_speed=0.05)
    assert {g["coulomb_speed"] for g in speed.settings_selection.grid} <= {0.0, 0.05}
    assert speed.coulomb_speed in (0.0, 0.05)
    assert speed.coulomb_speed_source in ("given", "cross-validated")

    model = run_identify(robot, path, tmp_path / "c.json", friction_model="viscous")
    assert {g["friction_model"] for g in model.settings_selection.grid} == {"viscous"}
    assert model.friction_model == "viscous"

    calls.clear()
    fixed = run_identify(robot, path, tmp_path / "d.json", cutoff=4.0, coulomb_speed=0.05,
                         friction_model="viscous-coulomb")
    assert calls == []  # nothing left to choose: no cross-validation at all
    assert fixed.settings_selection is None
    assert "settings_selection" not in json.loads((tmp_path / "d.json").read_text())


def test_selection_is_deterministic_threaded_or_not(robot, tmp_path, monkeypatch):
    path = _log(robot, tmp_path / "log.csv", rate=100.0, period=10.0, harmonics=5,
                periods=2, friction=_friction(robot, 0.01), derivatives=False,
                torque_noise=0.05, position_noise=1e-5, seed=6)
    first = run_identify(robot, path, tmp_path / "a.json", seed=2)
    again = run_identify(robot, path, tmp_path / "b.json", seed=2)
    monkeypatch.setattr(cv, "THREADED", not cv.THREADED)
    other = run_identify(robot, path, tmp_path / "c.json", seed=2)
    assert first.settings_selection == again.settings_selection == other.settings_selection
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    assert first.standard_estimate == other.standard_estimate


def test_folds_leave_the_left_out_block_out(robot):
    """The training system of a fold is the other blocks' rows: combining the factors
    without block k gives the normal equations of the rows without block k."""
    rng = np.random.default_rng(0)
    from identification.streaming.reduction import QRAccumulator

    blocks = []
    rows = []
    for _ in range(3):
        w = rng.standard_normal((40, 4))
        tau = rng.standard_normal(40)
        acc = QRAccumulator(4, 1)
        acc.add(w, tau)
        blocks.append(acc.system())
        rows.append((w, tau))
    train = blocks[0].combine(blocks[2])
    r = cv.subset_factor(train, [0, 1, 2, 3])
    w = np.vstack([rows[0][0], rows[2][0]])
    tau = np.concatenate([rows[0][1], rows[2][1]])
    expected = np.linalg.lstsq(w, tau, rcond=None)[0]
    assert np.allclose(cv.least_squares(r), expected, atol=1e-10)
    # a subset of columns: the least squares of those columns alone
    r2 = cv.subset_factor(train, [0, 2])
    assert np.allclose(cv.least_squares(r2), np.linalg.lstsq(w[:, [0, 2]], tau,
                                                             rcond=None)[0], atol=1e-10)
    e, t = cv.residual_energy(blocks[1], [0, 2], np.array([0.3, -0.2]))
    w1, tau1 = rows[1]
    assert e == pytest.approx(float(np.sum((w1[:, [0, 2]] @ [0.3, -0.2] - tau1) ** 2)))
    assert t == pytest.approx(float(tau1 @ tau1))


def test_blocks_are_contiguous_pieces_of_each_run(robot):
    """Each run cut on its own: block k holds the k-th piece of every run, the pieces of a
    run are contiguous, cover it and never straddle two runs."""
    rng = np.random.default_rng(1)

    def segment(n, t0, name):
        from identification.logs.data import ExperimentData

        return ExperimentData(t0 + np.arange(n) * 0.01, rng.standard_normal((n, robot.nv)),
                              rng.standard_normal((n, robot.nv)), robot.joint_names,
                              source=name)

    segments = [segment(300, 0.0, "a1"), segment(200, 5.0, "a2"), segment(700, 0.0, "b")]
    blocks, text = cv.split_blocks(segments, [0, 0, 1], n_folds=5)
    assert text == "5 time blocks of each of 2 runs" and len(blocks) == 5
    for run, total in (("a", 500), ("b", 700)):
        pieces = [p for block in blocks for p in block if p.source.startswith(run)]
        assert sum(p.n_samples for p in pieces) == total
        times = np.concatenate([p.t for p in sorted(pieces, key=lambda p: p.t[0])])
        assert np.all(np.diff(times) > 0)  # contiguous, in order, no overlap
    for block in blocks:  # every block has a piece of both runs
        assert {p.source[0] for p in block} == {"a", "b"}


def test_score_only_states_pass_equals_the_pass_at_that_cutoff(robot, tmp_path):
    """The Coulomb speed and friction model are scored on validate's states (the low-pass
    at ``scoring_cutoff``) whatever cut-offs are fitted: the scored systems built by a
    states-only pass (regressor of the scored rows only, no regressor filter) equal those
    of a fitted pass at that cut-off, and differ from the scores on a wider band's states."""
    from hubo_arm.stages.log_reading import LogSettings, data_specs, import_for_identify
    from hubo_arm.stages.settings_choice import cutoff_passes, plan_logs
    from identification.regressor.base_parameters import compute_base_parameters
    from identification.regressor.observation import ColumnSet

    path = _log(robot, tmp_path / "log.csv", rate=100.0, period=10.0, harmonics=5,
                periods=1, friction=_friction(robot, 0.01), derivatives=False,
                torque_noise=0.05, position_noise=1e-4, seed=8)
    imported = import_for_identify(robot, data_specs(path), LogSettings())
    at = cv.scoring_cutoff(100.0)
    assert at == 5.0  # validate's default cut-off
    read = {c: plan_logs(imported, LogSettings(), c, None) for c in (at, 20.0)}
    speeds = (0.002, 0.02)
    columns = ColumnSet(armature=False, friction_model="viscous-coulomb-offset",
                        coulomb_speed=speeds[0])
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns, seed=0)
    superset = cv.Superset(base, columns, robot.nv, speeds)
    (low, high), _ = cutoff_passes(read, None, True)
    fitted = cv.reduce_blocks(robot.model, superset, [low], None)
    scored_only = cv.reduce_blocks(robot.model, superset, [high], None, states=low)
    wide = cv.reduce_blocks(robot.model, superset, [high], None)
    x = np.random.default_rng(0).standard_normal(superset.n)
    every = list(range(superset.n))
    for a, b, c in zip(fitted[at], scored_only[20.0], wide[20.0], strict=True):
        assert a.score.n_samples == b.score.n_samples > 0
        e_a, t_a = cv.residual_energy(a.score, every, x)
        e_b, t_b = cv.residual_energy(b.score, every, x)
        assert e_b == pytest.approx(e_a, rel=1e-9) and t_b == pytest.approx(t_a, rel=1e-9)
        e_c, _ = cv.residual_energy(c.score, every, x)
        assert abs(e_c - e_a) > 1e-6 * e_a  # other states, other scores
        assert b.fit.n_samples == c.fit.n_samples  # the fit is the 20 Hz pass's


def test_chosen_speed_validates_near_the_best_candidate(robot, tmp_path):
    """Scored as validate scores (its states, every row): the cross-validated Coulomb speed
    predicts a held-out run of another trajectory within 2 % of the best candidate speed
    (validate's pooled normalised RMS; the other settings as chosen)."""
    friction = _friction(robot, 0.003)
    kwargs = dict(rate=100.0, period=10.0, harmonics=5, friction=friction,
                  derivatives=False, torque_noise=0.05, position_noise=2e-4)
    fit = _log(robot, tmp_path / "fit.csv", periods=3, seed=9, **kwargs)
    check = _log(robot, tmp_path / "check.csv", periods=1, seed=10, **kwargs)
    from hubo_arm.stages.validate import run_validate

    chosen = run_identify(robot, fit, tmp_path / "default.json", armature=False)
    assert chosen.settings_selection.choice("coulomb_speed").source == "cross-validated"
    paths = []
    for i, v in enumerate(cv.COULOMB_SPEEDS):
        paths.append(tmp_path / f"v{i}.json")
        run_identify(robot, fit, paths[-1], armature=False, cutoff=chosen.cutoff,
                     coulomb_speed=v, friction_model=chosen.friction_model)
    scores = [m.overall.normalised_rms for m in run_validate(robot, paths, check).models]
    mine = scores[cv.COULOMB_SPEEDS.index(chosen.coulomb_speed)]
    assert mine <= 1.02 * min(scores)


def test_a_cutoff_whose_state_noise_biases_the_fit_is_not_chosen(robot, tmp_path):
    """Positions only, with encoder noise, of a slow motion: differentiated twice, the widest
    band's accelerations are noisy enough to bias least squares (errors in the regressor)
    toward a model that predicts only those noisy states well. Each cut-off scored on its own
    states, the chosen one predicts a held-out run within 2 % of the best candidate cut-off,
    both as validate scores a noisy log (its states) and on the true states (a log of the
    same run with exact derivatives and no noise: the parameters themselves)."""
    from hubo_arm.stages.validate import run_validate

    kwargs = dict(rate=100.0, period=10.0, harmonics=5, friction=_friction(robot, 0.01))
    noisy = dict(derivatives=False, torque_noise=0.01, position_noise=5e-4)
    fit = _log(robot, tmp_path / "fit.csv", periods=3, seed=12, **kwargs, **noisy)
    check = _log(robot, tmp_path / "check.csv", periods=1, seed=13, **kwargs, **noisy)
    exact = _log(robot, tmp_path / "exact.csv", periods=1, seed=13, **kwargs,
                 derivatives=True, torque_noise=0.0, position_noise=0.0)
    chosen = run_identify(robot, fit, tmp_path / "default.json", armature=False)
    cutoff = chosen.settings_selection.choice("cutoff")
    assert cutoff.source == "cross-validated" and len(cutoff.candidates) >= 2
    paths = []
    for c in cutoff.candidates:
        paths.append(tmp_path / f"c{c:g}.json")
        run_identify(robot, fit, paths[-1], armature=False, cutoff=c,
                     coulomb_speed=chosen.coulomb_speed, friction_model=chosen.friction_model)
    mine = cutoff.candidates.index(chosen.cutoff)
    for log in (check, exact):
        scores = [m.overall.normalised_rms for m in run_validate(robot, paths, log).models]
        assert scores[mine] <= 1.02 * min(scores), (log.name, scores)
        assert max(scores) > 1.1 * min(scores), (log.name, scores)  # the noise matters here
