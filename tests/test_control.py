"""Control stage: Slotine-Li regressors, controller, closed-loop simulation, stage and CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from control import (
    Sinusoid,
    SlotineLiController,
    recursive_slotine_li_regressor,
    simulate,
    slotine_li_regressor,
)
from control.gain_rule import mass_matrices_from_parameters
from control.recursive_regressor import (
    forward_pass,
    recursive_torque,
    recursive_transpose_product,
)
from control.simulation import Payload, with_point_mass
from control.trajectories import fit_sinusoid_to_limits
from hubo_arm.cli import main
from hubo_arm.stages.control import parse_payload, run_control
from identification.io.atomic import atomic_write_json
from tests.conftest import named_robot, run_cli
from tests.helpers import truth_params

REGRESSORS = [slotine_li_regressor, recursive_slotine_li_regressor]


def full_mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    m = pin.crba(model, data, q)
    return np.triu(m) + np.triu(m, 1).T


def random_state(robot, rng):
    q = rng.uniform(robot.q_lower, robot.q_upper)
    return q, *(2.0 * rng.standard_normal((3, robot.nv)))


@pytest.fixture(params=["hubo", "panda"])
def robot(request):
    return request.getfixturevalue(request.param)


@pytest.mark.parametrize("regressor", REGRESSORS, ids=["fast", "recursive"])
def test_regressor_matches_crba_coriolis_gravity(robot, regressor):
    model, data = robot.model, robot.model.createData()
    theta = robot.parameters()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, qd_r, qdd_r = random_state(robot, rng)
        y = regressor(model, data, q, qd, qd_r, qdd_r)
        assert y.shape == (robot.nv, 10 * robot.nv)
        m = full_mass_matrix(model, data, q)
        c = pin.computeCoriolisMatrix(model, data, q, qd)
        g = pin.computeGeneralizedGravity(model, data, q)
        expected = m @ qdd_r + c @ qd_r + g
        np.testing.assert_allclose(y @ theta, expected, rtol=0, atol=1e-10)
        # also for other parameter vectors (Y itself, not only its product with the truth)
        other = theta * rng.uniform(0.5, 1.5, theta.shape)
        model2 = model.copy()
        for j in range(1, model.njoints):
            model2.inertias[j] = pin.Inertia.FromDynamicParameters(other[10 * (j - 1): 10 * j])
        data2 = model2.createData()
        expected2 = (full_mass_matrix(model2, data2, q) @ qdd_r
                     + pin.computeCoriolisMatrix(model2, data2, q, qd) @ qd_r
                     + pin.computeGeneralizedGravity(model2, data2, q))
        np.testing.assert_allclose(y @ other, expected2, rtol=0, atol=1e-10)


def test_fast_and_recursive_regressors_agree_and_recursions_are_consistent(robot):
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    q, qd, qd_r, qdd_r = random_state(robot, rng)
    y = slotine_li_regressor(model, data, q, qd, qd_r, qdd_r)
    np.testing.assert_allclose(recursive_slotine_li_regressor(model, data, q, qd, qd_r, qdd_r),
                               y, rtol=0, atol=1e-10)
    rec = forward_pass(model, data, q, qd, qd_r, qdd_r)
    theta, s = robot.parameters(), rng.standard_normal(robot.nv)
    np.testing.assert_allclose(recursive_torque(rec, theta), y @ theta, rtol=0, atol=1e-10)
    np.testing.assert_allclose(recursive_transpose_product(rec, s), y.T @ s, rtol=0, atol=1e-10)


@pytest.mark.parametrize("regressor", REGRESSORS, ids=["fast", "recursive"])
def test_coriolis_of_the_regressor_makes_mdot_minus_2c_skew(robot, regressor):
    model, data = robot.model, robot.model.createData()
    theta = robot.parameters()
    rng = np.random.default_rng(11)
    n = robot.nv
    for _ in range(3):
        q, qd, _, _ = random_state(robot, rng)
        g = pin.computeGeneralizedGravity(model, data, q)
        zero = np.zeros(n)
        c = np.column_stack(
            [regressor(model, data, q, qd, e, zero) @ theta - g for e in np.eye(n)]
        )
        h = 1e-6
        m_dot = (full_mass_matrix(model, data, q + h * qd)
                 - full_mass_matrix(model, data, q - h * qd)) / (2 * h)
        n_mat = m_dot - 2 * c
        scale = max(1.0, np.abs(m_dot).max())
        assert np.abs(n_mat + n_mat.T).max() < 1e-6 * scale
        # and it is not trivially skew: C is not zero
        assert np.abs(c).max() > 1e-3


def test_exact_parameters_without_adaptation_track_at_integration_precision(hubo):
    n = hubo.nv
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    controller = SlotineLiController(hubo.model, 0.2, 3.0, 0.0, hubo.parameters(), adapt=False)
    result = simulate(hubo.model, controller, traj, 1.0, dt=1e-3, control_dt=None)
    assert np.abs(result.q - result.q_d).max() < 1e-8
    assert np.abs(result.qd - result.qd_d).max() < 1e-7
    # the same controller with wrong parameters does not track that well (the test can fail)
    wrong = SlotineLiController(hubo.model, 0.2, 3.0, 0.0, 0.8 * hubo.parameters(), adapt=False)
    result = simulate(hubo.model, wrong, traj, 1.0, dt=1e-3, control_dt=None)
    assert np.abs(result.q - result.q_d).max() > 1e-4


def test_lyapunov_function_does_not_increase(hubo):
    model, data = hubo.model, hubo.model.createData()
    n = hubo.nv
    truth = hubo.parameters()
    rng = np.random.default_rng(2)
    theta0 = truth * (1.0 + 0.3 * rng.standard_normal(truth.shape))
    gamma = 0.05
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    controller = SlotineLiController(model, 0.2, 2.0, gamma, theta0)  # no tau_max: unsaturated
    result = simulate(model, controller, traj, 1.5, dt=1e-3, control_dt=None,
                      q0=traj(0.0)[0] + 0.1)
    values = []
    for k in range(0, len(result.t), 5):
        s = result.s[k]
        err = result.theta_hat[k] - truth
        values.append(0.5 * s @ full_mass_matrix(model, data, result.q[k]) @ s
                      + 0.5 * err @ err / gamma)
    values = np.array(values)
    assert np.diff(values).max() <= 1e-9 * values[0]
    assert values[-1] < values[0]  # and it really decreases (-s^T K_D s)


def test_sampled_controller_base_coordinates_equal_standard(hubo):
    params = truth_params(hubo)
    base = np.array(params["base_indices"])
    estimate = np.array(params["standard_estimate"])
    ctrl_std = SlotineLiController(hubo.model, 0.1, 2.0, 1e-6, estimate)
    ctrl_base = SlotineLiController(hubo.model, 0.1, 2.0, 1e-6, estimate[base],
                                    base_indices=base)
    rng = np.random.default_rng(4)
    q, qd, q_d, qd_d = (rng.uniform(-1, 1, hubo.nv) for _ in range(4))
    qdd_d = rng.uniform(-1, 1, hubo.nv)
    tau_std, _ = ctrl_std.step(q, qd, q_d, qd_d, qdd_d, 1e-3)
    tau_base, _ = ctrl_base.step(q, qd, q_d, qd_d, qdd_d, 1e-3)
    np.testing.assert_allclose(tau_base, tau_std, atol=1e-10)
    # the base estimate predicts the true torque (same null space as the truth)
    tau_true, _ = SlotineLiController(hubo.model, 0.1, 2.0, 0.0, hubo.parameters()).step(
        q, qd, q_d, qd_d, qdd_d, 1e-3)
    np.testing.assert_allclose(tau_base, tau_true, atol=1e-8)
    # step() and law() agree
    ctrl_std.theta_hat = estimate.copy()
    tau_law, theta_dot, _ = ctrl_std.law(q, qd, q_d, qd_d, qdd_d)
    np.testing.assert_allclose(ctrl_std.step(q, qd, q_d, qd_d, qdd_d, 1e-3)[0], tau_law,
                               atol=1e-12)
    np.testing.assert_allclose(ctrl_std.theta_hat, estimate + 1e-3 * theta_dot, atol=1e-15)


def test_base_coordinates_with_joint_terms_equal_standard(hubo):
    # the base columns followed by friction and rotor-inertia columns: the same torque as
    # the standard coordinates with the same joint terms (a buffer once sized for both
    # made every such step fail)
    params = truth_params(hubo)
    base = np.array(params["base_indices"])
    estimate = np.array(params["standard_estimate"])
    terms = ("fv", "fc", "f0", "Ia")
    extra = np.concatenate([np.full(hubo.nv, 0.5), np.full(hubo.nv, 0.3),
                            np.full(hubo.nv, 0.1), np.full(hubo.nv, 0.02)])
    ctrl_std = SlotineLiController(hubo.model, 0.1, 2.0, 1e-6, np.concatenate([estimate, extra]),
                                   joint_terms=terms)
    ctrl_base = SlotineLiController(hubo.model, 0.1, 2.0, 1e-6,
                                    np.concatenate([estimate[base], extra]),
                                    base_indices=base, joint_terms=terms)
    rng = np.random.default_rng(5)
    q, qd, q_d, qd_d, qdd_d = (rng.uniform(-1, 1, hubo.nv) for _ in range(5))
    tau_std, _ = ctrl_std.step(q, qd, q_d, qd_d, qdd_d, 1e-3)
    tau_base, _ = ctrl_base.step(q, qd, q_d, qd_d, qdd_d, 1e-3)
    np.testing.assert_allclose(tau_base, tau_std, atol=1e-10)


class _GeneralStep(SlotineLiController):
    """The same controller through the general path: simulate() skips step_stacked
    for a subclass that overrides step()."""

    def step(self, q, qd, q_d, qd_d, qdd_d, dt):
        return super().step(q, qd, q_d, qd_d, qdd_d, dt)


@pytest.mark.parametrize("lam", [np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.5]), "matrix"])
def test_stacked_fast_path_equals_step_bit_for_bit(hubo, lam):
    n = hubo.nv
    lam = np.diag([5.0, 4.0, 3.0, 2.0, 1.0, 0.5]) if isinstance(lam, str) else lam
    params = truth_params(hubo)
    base = np.array(params["base_indices"])
    kwargs = dict(kd=0.5, lam=lam, gamma=1e-3, tau_max=0.3 * hubo.tau_max)
    for base_indices, theta0 in ((None, hubo.parameters()),
                                 (base, np.array(params["standard_estimate"])[base])):
        one, two = (SlotineLiController(hubo.model, theta0=theta0, base_indices=base_indices,
                                        **kwargs) for _ in range(2))
        rng = np.random.default_rng(5)
        for _ in range(20):
            q, qd, q_d, qd_d, qdd_d = 2.0 * rng.standard_normal((5, n))
            x = np.concatenate([q, qd])
            tau1, s1 = one.step(q, qd, q_d, qd_d, qdd_d, 1e-3)
            tau2, s2 = two.step_stacked(x[:n], x[n:], x, np.concatenate([q_d, qd_d]), qdd_d,
                                        1e-3)
            assert np.array_equal(tau1, tau2) and np.array_equal(s1, s2)
            assert np.array_equal(one.theta_hat, two.theta_hat)
        assert one.saturation_count.sum() > 0  # the saturated branch ran
        np.testing.assert_array_equal(one.saturation_count, two.saturation_count)
    # and a whole run: the stacked loop gives the same bits as the general one
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    runs = [simulate(hubo.model, cls(hubo.model, theta0=np.zeros(10 * n), **kwargs), traj, 0.3,
                     q0=np.zeros(n)) for cls in (SlotineLiController, _GeneralStep)]
    for key, value in runs[0].arrays().items():
        assert np.array_equal(value, runs[1].arrays()[key]), key
    np.testing.assert_array_equal(runs[0].saturation_count, runs[1].saturation_count)


def test_saturation_is_counted_and_applied(hubo):
    controller = SlotineLiController(hubo.model, 50.0, 1.0, 0.0, np.zeros(60),
                                     tau_max=hubo.tau_max, adapt=False)
    q = np.zeros(hubo.nv)
    tau, _ = controller.step(q, np.full(hubo.nv, 10.0), q, q, q, 1e-3)
    np.testing.assert_allclose(np.abs(tau), hubo.tau_max)
    assert controller.saturation_count.tolist() == [1] * hubo.nv


def test_payload_adds_mass_at_the_tool(hubo):
    frame = hubo.model.frames[hubo.tool_frame_id()]
    payload = Payload(0.5, 1.0, np.array(frame.placement.translation), int(frame.parentJoint))
    loaded = with_point_mass(hubo.model, payload)
    jid = int(frame.parentJoint)
    assert loaded.inertias[jid].mass == pytest.approx(hubo.model.inertias[jid].mass + 0.5)
    q = np.zeros(hubo.nv)
    g0 = pin.computeGeneralizedGravity(hubo.model, hubo.model.createData(), q)
    g1 = pin.computeGeneralizedGravity(loaded, loaded.createData(), q)
    assert np.abs(g1 - g0).max() > 0.1


def test_eq62_is_fitted_into_the_limits_and_reported(hubo):
    from hubo_arm.hubo.paper import eq62_trajectory

    offset, amplitude, omega = eq62_trajectory()
    fit = fit_sinusoid_to_limits(offset, amplitude, omega, hubo.q_lower, hubo.q_upper,
                                 hubo.v_max)
    q, qd, _ = fit.trajectory(np.linspace(0, 2 * np.pi / omega, 400))
    assert np.all(q >= hubo.q_lower) and np.all(q <= hubo.q_upper)
    assert np.all(np.abs(qd) <= hubo.v_max + 1e-12)
    clipped = {row["joint"] for row in fit.report(hubo.joint_names)}
    assert "LEP" in clipped  # -22.5 +- 75 deg does not fit in -133 .. 14 deg
    assert "LSP" not in clipped


def test_identified_start_converges_faster_than_zero_start(hubo, tmp_path):
    params_path = tmp_path / "params.json"
    atomic_write_json(params_path, truth_params(hubo))
    runs = {}
    for tag, init, law in (("identified", "identified", "composite"),
                           ("zero", "zero", "composite"), ("zero_gradient", "zero", "gradient")):
        runs[tag] = run_control(hubo, params_path=params_path, init=init, duration=3.0,
                                adaptation=law, out_dir=tmp_path / tag, plots=False)
    ident, zero, grad = runs["identified"], runs["zero"], runs["zero_gradient"]
    assert ident.settings.trajectory["kind"] == "paper eq. 62"
    assert ident.settings.trajectory["clipped_to_limits"]
    assert ident.sliding_convergence_time is not None
    assert ident.sliding_convergence_time < 1.0
    # the paper's gradient law never gets there from zero; composite adaptation does
    assert grad.sliding_convergence_time is None
    assert zero.parameter_error.final < 0.1 * grad.parameter_error.final
    last = lambda run: np.linalg.norm(list(run.tracking_rms_last_s.values()))  # noqa: E731
    assert last(ident) < 0.75 * last(grad)
    assert ident.parameter_error.initial < 1e-8 < zero.parameter_error.initial
    data = np.load(tmp_path / "identified" / "control.npz")
    for key in ("t", "q", "q_d", "qd", "tau", "theta_hat", "s"):
        assert np.all(np.isfinite(data[key]))
    summary = json.loads((tmp_path / "identified" / "summary.json").read_text())
    assert set(summary["tracking_rms_first_s"]) == set(hubo.joint_names)


def test_unstable_gains_are_refused_and_a_diverging_simulation_stops_clearly(hubo, tmp_path):
    strong = dataclasses.replace(hubo, tau_max=np.full(hubo.nv, 1e9))
    out = tmp_path / "run"
    # the user's K_D of 100 N m s/rad: the sampled loop is unstable on the light wrist
    # (eig(M^-1 K_D) T far above 2, from crba): refused before any work, one line
    with pytest.raises(ValueError, match=r"gains: K_D makes the sampled velocity loop "
                       r"unstable: eig\(M\^-1 K_D\) T reaches [0-9.e+]+ \(stable below 2\) "
                       r"on the mode carried most by (LSP|LSR|LSY|LEP|LWY|LWP)"):
        run_control(strong, init="cad", duration=1.0, kd=np.full(hubo.nv, 100.0),
                    cap_gains=False, out_dir=out, plots=False)
    assert not out.exists() or not any(out.iterdir())
    # gains past the stable range in the library's simulation: it stops at the divergence
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(6), 2.0)
    ctrl = SlotineLiController(hubo.model, 5.0, 5.0, 0.0, hubo.parameters(), adapt=False)
    with pytest.raises(ValueError, match=r"diverged at t = [0-9.]+ s: (LSP|LSR|LSY|LEP|LWY|"
                       r"LWP)"):
        simulate(hubo.model, ctrl, traj, 1.0, qd_limit=10 * hubo.v_max,
                 joint_names=hubo.joint_names, q0=traj(0.0)[0] + 0.01)


def test_payload_string():
    assert parse_payload("0.5@5") == (0.5, 5.0)
    for bad in ("0.5", "a@1", "-1@2", "1@-2", "1@2@3"):
        with pytest.raises(ValueError, match="payload"):
            parse_payload(bad)


def test_cli_smoke(tmp_path):
    out = tmp_path / "ctl"
    result = run_cli("control", "--init", "cad", "--duration", "0.3", "--payload", "0.5@0.1",
                     "--json", "--no-plots", "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    for key in ("tracking_rms_first_s", "tracking_rms_last_s", "convergence_time",
                "peak_torque", "rms_torque", "saturation_count", "parameter_error"):
        assert key in summary
    assert summary["settings"]["payload"]["mass"] == 0.5
    assert (out / "control.npz").is_file() and not list(out.glob("*.png"))


def test_payload_loads_the_palm_and_plots_are_written(hubo, tmp_path):
    out = tmp_path / "pay"
    summary = run_control(hubo, init="cad", duration=0.4, payload=(0.5, 0.2), adapt=False,
                          start="desired", out_dir=out)
    frame = hubo.model.frames[hubo.tool_frame_id()]
    assert hubo.model.names[frame.parentJoint] == "LWP"
    data = np.load(out / "control.npz")
    loaded = with_point_mass(hubo.model, Payload(0.5, 0.2, frame.placement.translation,
                                                 frame.parentJoint))
    # after the grasp the plant is the loaded model: its torque differs from the CAD one,
    # so the fixed (CAD) controller now has a model error (N m) it had not before
    assert summary.parameter_error.initial < 1e-12 < summary.parameter_error.final
    assert np.all(np.isfinite(data["q"])) and summary.saturation_total == 0
    # the 0.5 kg at the palm centre (7.7 cm from the wrist pitch axis) loads LWP: its
    # gravity torque reaches m g r ~ 0.38 N m over random poses
    rng = np.random.default_rng(0)
    extra = [pin.computeGeneralizedGravity(loaded, loaded.createData(), q)[-1]
             - pin.computeGeneralizedGravity(hubo.model, hubo.model.createData(), q)[-1]
             for q in rng.uniform(hubo.q_lower, hubo.q_upper, (50, hubo.nv))]
    assert 0.2 < np.max(np.abs(extra)) <= 0.5 * 9.81 * 0.08
    names = sorted(p.name for p in out.glob("*.png"))
    assert names == ["parameters.png", "torques.png", "tracking.png", "tracking_error.png"]
    assert all((out / name).stat().st_size > 10_000 for name in names)
    assert sorted(Path(p).name for p in summary.plots) == names


def test_same_seed_writes_the_same_bytes_without_timings(hubo, tmp_path):
    kw = dict(init="zero", duration=0.2, noise_std=(1e-4, 1e-3), seed=5, plots=False)
    out = tmp_path / "run"
    first = run_control(hubo, out_dir=out, **kw)
    before = {name: (out / name).read_bytes() for name in ("summary.json", "control.npz")}
    run_control(hubo, out_dir=out, **kw)
    for name, content in before.items():
        assert (out / name).read_bytes() == content, name
    assert "timing" not in json.loads(before["summary.json"])
    assert first.timing["simulation_s"] > 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--payload", "heavy"], "payload 'heavy'"),
        (["--init", "identified"], "init identified needs a params file"),
        (["--params", "missing.json"], "missing.json: parameters file not found"),
        (["--init", "cad", "--duration", "1e-4"], "shorter than two control periods"),
        (["--init", "cad", "--duration", "1e12"], "duration 1e+12 s at 1000 Hz would store"),
        (["--init", "cad", "--payload", "0.5@100"], "is not before the end of the run (0.1 s)"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, message):
    if "--duration" not in args:
        args += ["--duration", "0.1"]
    code = main(["control", "--out", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("hubo-arm: error:") and message in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_params_file_is_checked_by_the_shared_reader(hubo, tmp_path, capsys):
    good = truth_params(hubo)
    cases = [
        ({**good, "joint_names": ["a", "b", "c", "d", "e", "f"]}, "its joints do not fit robot"),
        ({**good, "standard_estimate": good["standard_estimate"][:-1]},
         "'standard_estimate' has 59 values for 60 columns"),
        ({**good, "base_parameters": good["base_parameters"][::-1]},
         "'base_parameters' entry 1 is"),
    ]
    for k, (doc, message) in enumerate(cases):
        path = tmp_path / f"p{k}.json"
        atomic_write_json(path, doc)
        code = main(["control", "--params", str(path), "--duration", "0.1", "--no-plots",
                     "--out", str(tmp_path / f"x{k}")])
        err = capsys.readouterr().err.strip()
        assert code == 2 and message in err and f"p{k}.json" in err, err
        assert len(err.splitlines()) == 1 and not (tmp_path / f"x{k}").exists()


def test_trajectory_file_is_tracked(hubo, tmp_path):
    from hubo_arm.hubo.paper import TABLE3_OMEGA_F, table3_coefficients
    from identification.trajectories.fourier import FourierTrajectory

    a, b = table3_coefficients()
    q0 = 0.5 * (hubo.q_exc_lower + hubo.q_exc_upper)
    traj = FourierTrajectory(q0, 0.3 * a, 0.3 * b, TABLE3_OMEGA_F)
    path = tmp_path / "traj.json"
    atomic_write_json(path, {"robot": hubo.name, "joint_names": hubo.joint_names,
                             **traj.to_dict()})
    summary = run_control(hubo, init="cad", duration=0.5, trajectory_path=path,
                          adapt=False, out_dir=tmp_path / "run", plots=False)
    assert summary.settings.trajectory["kind"] == "file"
    assert summary.settings.start == "desired"  # not q = 0, far from the trajectory
    data = np.load(tmp_path / "run" / "control.npz")
    q_d, _, _ = traj.evaluate(data["t"])
    np.testing.assert_allclose(data["q_d"], q_d, atol=1e-12)
    np.testing.assert_allclose(data["q"][0], q_d[0], atol=1e-12)
    assert max(summary.tracking_rms_last_s.values()) < 1e-3
    # a trajectory for other joints is refused with the file named
    atomic_write_json(path, {"joint_names": [f"j{k}" for k in range(6)], **traj.to_dict()})
    with pytest.raises(ValueError, match="traj.json"):
        run_control(hubo, init="cad", duration=0.1, trajectory_path=path,
                    out_dir=tmp_path / "bad", plots=False)


def test_noise_dead_zone_and_projection_are_seeded_and_bounded(hubo):
    n = hubo.nv
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.2 * np.ones(n), 2.0)
    truth = hubo.parameters()

    def run(seed: int, dead_zone: float) -> np.ndarray:
        ctrl = SlotineLiController(hubo.model, 0.05, 3.0, 1e-3, truth, dead_zone=dead_zone,
                                   theta_lower=truth - 1e-4, theta_upper=truth + 1e-4)
        res = simulate(hubo.model, ctrl, traj, 0.3, noise_std=(1e-4, 1e-3),
                       rng=np.random.default_rng(seed))
        assert np.all(np.abs(res.theta_hat - truth) <= 1e-4 + 1e-15)
        return res.theta_hat

    a, b, c = run(1, 0.0), run(1, 0.0), run(2, 0.0)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0
    # a dead zone larger than the noise-driven s keeps the estimate where it started
    np.testing.assert_array_equal(run(1, 10.0), np.tile(truth, (a.shape[0], 1)))
    with pytest.raises(ValueError, match="seeded"):
        simulate(hubo.model, SlotineLiController(hubo.model, 0.05, 3.0, 0.0, truth), traj, 0.1,
                 noise_std=(1e-3, 0.0))


# ----------------------------------------------------------------------------- limits, gains,
# friction compensation, composite adaptation (issue 13)

from control.gain_rule import gains_from_inertia  # noqa: E402
from control.simulation import Friction, JointLimits  # noqa: E402


def _model_error(robot, theta_hat: np.ndarray, truth: np.ndarray, n_states: int = 30) -> float:
    """RMS (N m) of Y (theta_hat - truth) over seeded random states: Pinocchio's regressor."""
    rng = np.random.default_rng(99)
    data = robot.model.createData()
    rows = [pin.computeJointTorqueRegressor(robot.model, data,
                                            rng.uniform(robot.q_lower, robot.q_upper),
                                            rng.standard_normal(robot.nv),
                                            rng.standard_normal(robot.nv))
            for _ in range(n_states)]
    return float(np.sqrt(np.mean(np.square(np.vstack(rows) @ (theta_hat - truth)))))


def _rule_gains(robot, traj, duration: float = 2.0, dt: float = 1e-3):
    poses = traj(np.linspace(0.0, duration, 30))[0]
    return gains_from_inertia(robot.model, poses, dt)


def test_inertia_of_a_base_estimate_equals_crba(robot):
    # the gain rule's identified M(q) comes from the parameters through the regressor: any
    # standard vector with the true base projection (here the base values alone, zeros
    # elsewhere: no link has a mass) gives the true robot's crba, rotor inertia included
    from identification.regressor.base_parameters import compute_base_parameters
    from identification.regressor.parameters import standard_parameters

    model = robot.model.copy()
    rng = np.random.default_rng(4)
    model.armature = rng.uniform(0.01, 0.1, model.nv)
    base = compute_base_parameters(model, robot.q_lower, robot.q_upper, seed=0)
    theta = standard_parameters(model)
    projected = base.standard_from_base(base.project(theta))
    assert np.any(projected[::10] == 0.0)  # masses the inertia could not be built from
    poses = rng.uniform(robot.q_lower, robot.q_upper, size=(5, model.nv))
    data = model.createData()
    expected = [full_mass_matrix(model, data, q) for q in poses]
    for vector in (theta, projected):
        masses = mass_matrices_from_parameters(model, vector, model.armature, poses)
        np.testing.assert_allclose(masses, expected, rtol=1e-10, atol=1e-12)


def test_limit_violations_are_counted_and_can_stop_the_run(hubo):
    n = hubo.nv
    j = hubo.joint_names.index("LEP")
    offset = 0.5 * (hubo.q_lower + hubo.q_upper)
    amplitude = np.full(n, 0.1)
    offset[j], amplitude[j] = hubo.q_upper[j] - 0.2, 0.5  # crosses LEP's upper limit
    traj = Sinusoid(offset, amplitude, 2.0)
    gains = _rule_gains(hubo, traj)
    v_max = hubo.v_max.copy()
    v_max[0] = 0.1  # LSP moves at up to 0.2 rad/s: over this (made-up) speed limit
    limits = JointLimits(hubo.q_lower, hubo.q_upper, v_max)

    def controller():
        return SlotineLiController(hubo.model, gains.kd, gains.lam, 0.0, hubo.parameters(),
                                   adapt=False)

    result = simulate(hubo.model, controller(), traj, 1.0, limits=limits)
    report = result.limits
    # oracle: count the recorded states outside the limits directly
    pos = (result.q < hubo.q_lower) | (result.q > hubo.q_upper)
    vel = np.abs(result.qd) > v_max
    np.testing.assert_array_equal(report.position_count, pos.sum(axis=0))
    np.testing.assert_array_equal(report.velocity_count, vel.sum(axis=0))
    assert report.position_count[j] > 100 and report.position_count.sum() == \
        report.position_count[j]
    assert report.velocity_count[0] > 100
    # the desired LEP crosses its limit at asin(0.2 / 0.5) / 2 s, LSP its speed at t = 0
    assert report.first_kind == "velocity" and report.first_joint == 0
    t_cross = np.arcsin(0.2 / 0.5) / 2.0
    first_pos = result.t[np.argmax(pos[:, j])]
    assert abs(first_pos - t_cross) < 0.01
    assert "LSP speed" in report.message(hubo.joint_names)
    # stop at the first violation: the run ends at the first state outside the limits
    only_position = JointLimits(hubo.q_lower, hubo.q_upper, hubo.v_max)
    stopped = simulate(hubo.model, controller(), traj, 1.0, limits=only_position,
                       stop_at_limit=True)
    assert stopped.limits.stopped and stopped.limits.first_joint == j
    assert stopped.t[-1] == pytest.approx(first_pos)
    assert stopped.q[-1, j] > hubo.q_upper[j] >= stopped.q[-2, j]
    assert stopped.limits.position_count[j] == 1
    assert len(stopped.t) == len(stopped.tau) == len(stopped.theta_hat)
    # and a run inside the limits reports none
    inside = simulate(hubo.model, controller(), Sinusoid(0.5 * (hubo.q_lower + hubo.q_upper),
                                                          amplitude, 2.0), 0.3,
                      limits=only_position)
    assert inside.limits.position_count.sum() == 0 and inside.limits.first_time is None


@pytest.mark.parametrize("name", ["hubo_arm", "panda", "ur5", "talos_left_arm", "kinova"])
def test_gain_rule_gives_a_stable_well_damped_sampled_loop(name):
    robot = named_robot(name)
    n, dt = robot.nv, 1e-3
    offset = 0.5 * (robot.q_exc_lower + robot.q_exc_upper)
    amplitude = np.minimum(0.15 * (robot.q_exc_upper - robot.q_exc_lower), 0.3)
    traj = fit_sinusoid_to_limits(offset, amplitude, 1.0, robot.q_lower, robot.q_upper,
                                  robot.v_max, model=robot.model, tau_max=robot.tau_max).trajectory
    gains = _rule_gains(robot, traj, 4.0, dt)
    assert np.all(gains.kd > 0) and np.all(gains.lam > 0)
    # oracle: the sampled velocity loop s+ = (I - dt M^-1 K_D) s at poses of the run,
    # eigenvalues from the non-symmetric matrix: real, inside [1 - rho, 1)
    data, worst = robot.model.createData(), 0.0
    for q in traj(np.linspace(0.0, 4.0, 17))[0]:
        m = full_mass_matrix(robot.model, data, q)
        poles = np.linalg.eigvals(np.eye(n) - dt * np.linalg.solve(m, np.diag(gains.kd)))
        assert np.abs(poles.imag).max() < 1e-9
        assert poles.real.min() >= 0.5 - 1e-6 and poles.real.max() < 1.0
        loud = np.linalg.eigvals(np.eye(n) - dt * np.linalg.solve(m, np.diag(5 * gains.kd)))
        worst = max(worst, np.abs(loud).max())  # K_D beyond the margin of 4: unstable
    assert worst > 1.0
    # closed loop, exact model, from an offset start: the error decays without saturating
    ctrl = SlotineLiController(robot.model, gains.kd, gains.lam, 0.0, robot.parameters(),
                               tau_max=robot.tau_max, adapt=False)
    step = np.minimum(0.02, 0.3 * robot.tau_max / (gains.kd * gains.lam))  # K_D s unsaturated
    q0 = traj(0.0)[0] + np.where(traj(0.0)[0] < 0.5 * (robot.q_lower + robot.q_upper), step,
                                 -step)
    result = simulate(robot.model, ctrl, traj, 1.0, q0=q0, qd0=traj(0.0)[1])
    assert result.saturation_count.sum() == 0
    # exact model, velocity modes at least 2x faster than Lambda: e_j decays about as
    # exp(-Lambda_j t) (the coupled modes add a factor <= 3), without overshoot (well
    # damped: the error keeps its sign)
    e = result.q - result.q_d
    bound = 3.0 * np.abs(e[0]) * np.exp(-gains.lam * result.t[-1]) + 1e-3
    assert np.all(np.abs(e[-1]) <= bound), (np.abs(e[-1]), bound)
    big = np.abs(e) > 1e-3
    assert np.all(np.sign(e)[big] == np.broadcast_to(np.sign(e[0]), e.shape)[big])


def test_friction_compensation_removes_the_steady_error(hubo):
    n = hubo.nv
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    gains = _rule_gains(hubo, traj)
    plant = hubo.model.copy()
    plant.armature = np.full(n, 2e-3)  # rotor inertia the URDF lacks (kg m^2)
    fv, fc, f0 = np.full(n, 0.05), np.full(n, 0.04), np.linspace(-0.02, 0.03, n)
    friction = Friction(fv, fc, f0)
    truth = hubo.parameters()

    def last_error(terms, theta):
        ctrl = SlotineLiController(hubo.model, gains.kd, gains.lam, 0.0, theta,
                                   joint_terms=terms, adapt=False)
        result = simulate(plant, ctrl, traj, 1.5, friction=friction)
        return np.sqrt(np.mean(np.square(result.q - result.q_d)[-500:]))

    without = last_error((), truth)
    with_terms = last_error(("fv", "fc", "f0", "Ia"),
                            np.concatenate([truth, fv, fc, f0, plant.armature]))
    assert with_terms < 0.1 * without
    # adapted from zero: the friction and rotor inertia estimates stay >= 0 (projection)
    # and the error falls well below the uncompensated one
    ctrl = SlotineLiController(hubo.model, gains.kd, gains.lam, 1e-6,
                               np.concatenate([truth, np.zeros(4 * n)]),
                               joint_terms=("fv", "fc", "f0", "Ia"), adaptation="composite")
    result = simulate(plant, ctrl, traj, 3.0, friction=friction)
    extras = result.theta_hat[:, 10 * n:]
    assert extras[:, :2 * n].min() >= 0.0 and extras[:, 3 * n:].min() >= 0.0
    assert np.all(ctrl.theta_lower[10 * n + 2 * n:10 * n + 3 * n] == -np.inf)  # f0 signed
    assert np.sqrt(np.mean(np.square(result.q - result.q_d)[-500:])) < 0.2 * without
    # and the friction torque it predicts along the last second is close to the plant's
    # (within 30 %: over 3 s the offset partly trades against the gravity parameters)
    qd = result.qd[-1000:]
    est = ctrl.joint_estimate()
    predicted = est["fv"] * qd + est["fc"] * np.tanh(qd / 0.01) + est["f0"]
    actual = friction.torque(qd)
    assert np.sqrt(np.mean((predicted - actual) ** 2)) < 0.3 * np.sqrt(np.mean(actual ** 2))


def test_composite_keeps_an_exact_model_and_converges_from_zero(hubo):
    n = hubo.nv
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    gains = _rule_gains(hubo, traj)
    truth = hubo.parameters()
    noise = dict(noise_std=(1e-4, 1e-3), rng=np.random.default_rng(3))

    def run(adaptation, theta0, duration, gamma, **kw):
        ctrl = SlotineLiController(hubo.model, gains.kd, gains.lam, gamma, theta0,
                                   tau_max=hubo.tau_max, adaptation=adaptation)
        return ctrl, simulate(hubo.model, ctrl, traj, duration, **kw)

    # zero start: composite converges, the gradient law with the same (the paper's) P
    # barely moves
    start = _model_error(hubo, np.zeros(10 * n), truth)
    _, comp = run("composite", np.zeros(10 * n), 1.5, 1e-6)
    _, grad = run("gradient", np.zeros(10 * n), 1.5, 1e-6)
    assert _model_error(hubo, comp.theta_hat[-1], truth) < 0.1 * start
    assert _model_error(hubo, grad.theta_hat[-1], truth) > 0.9 * start
    # exact start with sensor noise: the model stays within the noise (0.1 % of the
    # zero-start error), and exactly where it is without noise
    ctrl, exact = run("composite", truth, 1.0, 1e-6, **noise)
    assert _model_error(hubo, exact.theta_hat[-1], truth) < 1e-3 * start
    ctrl, clean = run("composite", truth, 1.0, 1e-6)
    assert _model_error(hubo, clean.theta_hat[-1], truth) < 1e-6 * start
    assert np.abs(ctrl.composite.error).max() < 1e-5  # W theta = tau_f (N m) at the truth


def test_composite_lyapunov_function_decreases(hubo):
    model, data = hubo.model, hubo.model.createData()
    n = hubo.nv
    truth = hubo.parameters()
    rng = np.random.default_rng(2)
    theta0 = truth * (1.0 + 0.3 * rng.standard_normal(truth.shape))
    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(n), 2.0)
    gains = _rule_gains(hubo, traj)
    ctrl = SlotineLiController(model, gains.kd, gains.lam, 1e-6, theta0,
                               adaptation="composite")
    chunk, values = 0.05, []
    q, qd = traj(0.0)[0] + 0.05, np.zeros(n)
    for k in range(20):  # run in chunks to read P(t) between them
        shifted = lambda t, k=k: traj(np.asarray(t) + k * chunk)  # noqa: E731
        result = simulate(model, ctrl, shifted, chunk, q0=q, qd0=qd)
        q, qd = result.q[-1], result.qd[-1]
        s, err = result.s[-1], ctrl.theta_hat - truth
        values.append(0.5 * s @ full_mass_matrix(model, data, q) @ s
                      + 0.5 * err @ np.linalg.solve(ctrl.gain, err))
    values = np.array(values)
    assert np.diff(values).max() <= 1e-6 * values[0]
    assert values[-1] < 0.95 * values[0]  # it really decreases


def test_an_unmodelled_hand_no_longer_loses_the_arm_without_adaptation(hubo, tmp_path):
    """The issue's case: an identification of the robot with its 0.25 kg hand, control on
    the URDF plus the hand, adaptation off. The capped paper gains lose the wrist (LWP
    beyond its limits); the rule's gains hold every joint."""
    from hubo_arm.hubo.paper import TABLE3_OMEGA_F, table3_coefficients
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.measure import run_measure
    from identification.trajectories.fourier import FourierTrajectory

    a, b = table3_coefficients()
    traj = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), a, b, TABLE3_OMEGA_F)
    atomic_write_json(tmp_path / "traj.json", {"robot": hubo.name,
                                               "joint_names": hubo.joint_names,
                                               **traj.to_dict()})
    run_measure(hubo, tmp_path / "traj.json", tmp_path / "data.csv", ideal=True,
                with_derivatives=False, torque_noise=0.05, position_noise=1e-4, hand_mass=0.25)
    run_identify(hubo, tmp_path / "data.csv", tmp_path / "params.json", method="ridge",
                 ideal=True, warn=lambda _m: None)  # the data have no friction
    runs = {gains: run_control(hubo, tmp_path / "params.json", init="identified", adapt=False,
                               payload=(0.25, 0.0), plant="nominal", duration=20.0,
                               gains=gains, out_dir=tmp_path / gains, plots=False)
            for gains in ("rule", "preset")}
    worst = {k: max(v.tracking_max_last_s.values()) for k, v in runs.items()}
    assert worst["preset"] > 2.0 and runs["preset"].tracking_max_last_s["LWP"] > 2.0
    assert worst["rule"] < 0.8 and runs["rule"].tracking_max_last_s["LWP"] < 0.2
    assert runs["rule"].limit_violations.total < 0.2 * runs["preset"].limit_violations.total


def test_cli_stop_at_limit_ends_the_run_at_the_first_violation(hubo, tmp_path):
    from identification.trajectories.fourier import FourierTrajectory

    n = hubo.nv
    j = hubo.joint_names.index("LEP")
    q0 = 0.5 * (hubo.q_lower + hubo.q_upper)
    q0[j] = hubo.q_upper[j] - 0.1
    a, b = np.zeros((1, n)), np.zeros((1, n))
    a[0, j] = 0.5  # LEP: q0 + (0.5 / omega) sin(omega t) crosses the upper limit
    traj = FourierTrajectory(q0, a, b, 2.0)
    atomic_write_json(tmp_path / "traj.json", {"robot": hubo.name,
                                               "joint_names": hubo.joint_names,
                                               **traj.to_dict()})
    out = tmp_path / "stop"
    result = run_cli("control", "--init", "cad", "--duration", "2", "--trajectory",
                     str(tmp_path / "traj.json"), "--stop-at-limit", "--adaptation", "gradient",
                     "--gains", "preset", "--plant", "nominal", "--no-plots", "--json",
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    lim = summary["limit_violations"]
    assert lim["stopped"] and lim["first_joint"] == "LEP" and lim["first_kind"] == "position"
    assert "control stopped at the first limit violation: LEP position" in result.stderr
    data = np.load(out / "control.npz")
    # the desired LEP reaches the limit at asin(0.1 / 0.25) / 2 s; the run ends right there
    assert data["t"][-1] == pytest.approx(lim["first_time"])
    assert 0.0 < data["t"][-1] < 2.0 and abs(data["t"][-1] - np.arcsin(0.4) / 2) < 0.05
    assert data["q"][-1, j] > hubo.q_upper[j] >= data["q"][-2, j]
    settings = summary["settings"]
    assert (settings["adaptation"], settings["gains"], settings["plant"]["kind"]) == (
        "gradient", "preset", "nominal")
    assert settings["gains_source"].startswith("preset: paper")


def test_cli_truth_that_does_not_belong_is_a_one_line_error(tmp_path, capsys):
    data = tmp_path / "data.csv"
    data.write_text("t\n0\n")
    code = main(["control", "--init", "cad", "--duration", "0.1", "--truth", str(data),
                 "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "no truth sidecar" in err and "data.csv" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "x").exists()


def test_desired_trajectory_fits_the_torque_limits_of_talos():
    from hubo_arm.robot import load_robot

    talos = load_robot("talos_left_arm")
    lo, hi = talos.q_exc_lower, talos.q_exc_upper
    offset, amplitude = 0.5 * (lo + hi), np.minimum(0.3 * (hi - lo) / 2, 0.8)
    data = talos.model.createData()

    def peak(traj):  # oracle: Pinocchio's rnea over a period, finer than the fit's samples
        q, qd, qdd = traj(np.linspace(0.0, 2 * np.pi, 400))
        return np.max([np.abs(pin.rnea(talos.model, data, a, b, c)) / talos.tau_max
                       for a, b, c in zip(q, qd, qdd, strict=True)], axis=0)

    assert peak(Sinusoid(offset, amplitude, 1.0)).max() > 1.0  # the middle pose saturates
    fit = fit_sinusoid_to_limits(offset, amplitude, 1.0, talos.q_lower, talos.q_upper,
                                 talos.v_max, model=talos.model, tau_max=talos.tau_max)
    assert peak(fit.trajectory).max() <= 0.8 + 1e-3
    q = fit.trajectory(np.linspace(0.0, 2 * np.pi, 400))[0]
    assert np.all(q >= talos.q_lower) and np.all(q <= talos.q_upper)
    assert fit.clipped_joints and np.all(fit.trajectory.amplitude > 0)


def test_stage_compensates_the_identified_friction_and_rotor_inertia(hubo, tmp_path):
    from hubo_arm.hubo.paper import TABLE3_OMEGA_F, table3_coefficients
    from hubo_arm.stages.identify import run_identify
    from hubo_arm.stages.measure import run_measure
    from identification.trajectories.fourier import FourierTrajectory

    a, b = table3_coefficients()
    traj = FourierTrajectory(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), a, b, TABLE3_OMEGA_F)
    atomic_write_json(tmp_path / "traj.json", {"robot": hubo.name,
                                               "joint_names": hubo.joint_names,
                                               **traj.to_dict()})
    data = tmp_path / "data.csv"
    run_measure(hubo, tmp_path / "traj.json", data, ideal=True, friction=True, armature=True,
                with_derivatives=True)
    run_identify(hubo, data, tmp_path / "params.json", friction=True, armature=True,
                 warn=lambda _m: None)
    params = json.loads((tmp_path / "params.json").read_text())
    truth = json.loads((tmp_path / "data.csv.truth.json").read_text())
    runs = {terms: run_control(hubo, tmp_path / "params.json", truth_path=data,
                               duration=1.5, start="desired", joint_terms=terms,
                               out_dir=tmp_path / str(terms), plots=False)
            for terms in (True, False)}
    on, off = runs[True], runs[False]
    assert on.settings.joint_terms == ("fv", "fc", "Ia") and not off.settings.joint_terms
    # the gains come from the identified inertia (rotor inertia included), not the URDF's
    assert on.settings.gains_source.endswith("(inertia of the identified model)")
    plant = on.settings.plant
    assert plant.kind == "measured" and plant.friction and plant.armature
    n = hubo.nv
    start = on.joint_terms["initial"]
    np.testing.assert_allclose(start["fv"], params["standard_estimate"][10 * n:11 * n])
    np.testing.assert_allclose(start["Ia"], params["standard_estimate"][12 * n:13 * n])
    # the identified friction is close to the plant's, and compensating it pays
    np.testing.assert_allclose(start["fv"], truth["friction"]["fv"], rtol=0.1)
    assert all(min(v) >= 0 for v in on.joint_terms["final"].values())
    last = lambda run: np.linalg.norm(list(run.tracking_rms_last_s.values()))  # noqa: E731
    assert last(on) < 0.5 * last(off)


# --- issue 27: every arm from zero ---------------------------------------------------------
def test_inertia_directions_the_data_do_not_determine_come_from_the_prior(hubo):
    """An identified M(q) with one direction shrunk 25x (as a ridge estimate does where the
    data are silent) and a parameter uncertainty there 3x the shrunk value: that direction
    comes from the prior (the URDF's crba), the others are kept; the gain rule on it
    gives the gains of the true inertia within 10 %, on the shrunk one far lower ones."""
    from control.gain_rule import gains_from_masses, mass_matrices, resolve_masses

    traj = Sinusoid(0.5 * (hubo.q_exc_lower + hubo.q_exc_upper), 0.3 * np.ones(6), 2.0)
    poses = traj(np.linspace(0.0, 2.0, 12))[0]
    truth = mass_matrices(hubo.model, poses)
    shrunk, sensitivities = truth.copy(), np.zeros((len(poses), 2, 6, 6))
    for i, m in enumerate(truth):
        values, vectors = np.linalg.eigh(m)
        v = vectors[:, 0]
        shrunk[i] = m - (1 - 1 / 25) * values[0] * np.outer(v, v)
        sensitivities[i, 0] = np.outer(v, v)  # a parameter that moves that direction only
        sensitivities[i, 1] = np.outer(vectors[:, -1], vectors[:, -1])
    std = np.array([3.0 * np.linalg.eigvalsh(shrunk[0])[0], 1e-9])
    resolved = resolve_masses(shrunk, sensitivities, std, truth)
    assert resolved.replaced >= 1 and resolved.directions == 6 * len(poses)
    for r, t in zip(resolved.masses, truth, strict=True):
        np.testing.assert_allclose(np.linalg.eigvalsh(r), np.linalg.eigvalsh(t), rtol=1e-9)
    good = gains_from_masses(truth, 1e-3).kd
    assert np.all(np.abs(gains_from_masses(resolved.masses, 1e-3).kd / good - 1) < 0.1)
    assert np.min(gains_from_masses(shrunk, 1e-3).kd / good) < 0.3
    # no uncertainty: nothing replaced
    assert resolve_masses(shrunk, sensitivities, np.zeros(2), truth).replaced == 0


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_zero_start_with_default_settings_ends_within_the_limits(name, tmp_path):
    """Two arms of the zoo, the control stage from zero parameters with every default
    (composite adaptation, gains from the identified inertia; here an exact
    identification): no divergence, and at the end every joint inside its position
    range and below its speed limit, the model error a fraction of the start's."""
    robot = named_robot(name)
    params = tmp_path / "params.json"
    atomic_write_json(params, truth_params(robot))
    summary = run_control(robot, params, init="zero", duration=3.0, out_dir=tmp_path / "c",
                          plots=False)
    data = np.load(tmp_path / "c" / "control.npz")
    q, qd = data["q"][-1], data["qd"][-1]
    assert np.all((q >= robot.q_lower) & (q <= robot.q_upper))
    assert np.all(np.abs(qd) <= robot.v_max)
    error = summary.parameter_error
    assert error.final < 0.5 * error.initial


def test_a_robot_without_inertials_is_refused_naming_a_joint(hubo, tmp_path):
    import re

    from hubo_arm.errors import HuboArmError
    from hubo_arm.robot import load_robot
    from hubo_arm.stages.control import check_simulable

    q = np.zeros(hubo.nv)
    check_simulable(hubo.model, pin.crba(hubo.model, hubo.data, q), q)  # a real arm: fine
    text = hubo.urdf_path.read_text()
    last = text
    for link in ("Body_LWP", "Body_palm"):  # the last link and the palm fixed to it
        last = re.sub(rf'(<link name="{link}">.*?)<inertial>.*?</inertial>', r"\1", last,
                      count=1, flags=re.S)
    assert last.count("<inertial>") == text.count("<inertial>") - 2
    (tmp_path / "last.urdf").write_text(last)
    bare = load_robot(tmp_path / "last.urdf")
    mass = pin.crba(bare.model, bare.model.createData(), q)
    with pytest.raises(HuboArmError, match="joint 'LWP' has no inertia of its own"):
        check_simulable(bare.model, np.triu(mass) + np.triu(mass, 1).T, q)
    with pytest.raises(HuboArmError, match="not finite"):
        check_simulable(bare.model, np.full((hubo.nv, hubo.nv), np.nan), q)


ONE_JOINT = ('<robot name="one"><link name="a"/><joint name="j" type="revolute"><parent '
             'link="a"/><child link="b"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" '
             'effort="10" velocity="1"/></joint><link name="b"><inertial><origin xyz="0.1 0 0"/>'
             '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
             'izz="0.01"/></inertial></link></robot>')


def test_a_one_joint_arm_gets_regressors_and_a_trajectory(tmp_path: Path) -> None:
    from control.regressor import torque_regressor
    from hubo_arm.robot import load_robot
    from identification.regressor.parameters import standard_parameters

    (tmp_path / "one.urdf").write_text(ONE_JOINT)
    robot = load_robot(tmp_path / "one.urdf")  # Pinocchio gives its one row as a 1-D array
    model, data = robot.model, robot.model.createData()
    theta = standard_parameters(model)
    q, qd, qd_r, qdd_r = np.array([0.4]), np.array([0.7]), np.array([-0.3]), np.array([1.2])
    expected = (pin.crba(model, data, q) @ qdd_r
                + pin.computeCoriolisMatrix(model, data, q, qd) @ qd_r
                + pin.computeGeneralizedGravity(model, data, q))
    for y in (slotine_li_regressor(model, data, q, qd, qd_r, qdd_r),
              recursive_slotine_li_regressor(model, data, q, qd, qd_r, qdd_r)):
        assert y.shape == (1, 10)
        np.testing.assert_allclose(y @ theta, expected, atol=1e-12)
    assert torque_regressor(model, data, q, qd, qdd_r).shape == (1, 10)
    np.testing.assert_allclose(mass_matrices_from_parameters(model, theta, np.zeros(1), q),
                               pin.crba(model, data, q)[None], atol=1e-12)
    result = run_cli("excite", "--robot", str(tmp_path / "one.urdf"), "--iterations", "1",
                     "--out", str(tmp_path / "traj.json"), "--quiet")
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "traj.json").read_text())["condition_number"] > 0
