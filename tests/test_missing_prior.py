"""The physical estimate's prior for links whose URDF gives no mass
(``identification.physical.missing_prior``), and plausibility without a prior mass."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from identification.physical import missing_prior
from identification.physical.estimate import physical_estimate
from identification.physical.missing_prior import box_parameters, filled_prior
from identification.physical.plausibility import plausibility_report
from identification.regressor.base_parameters import compute_base_parameters, random_states
from identification.regressor.observation import ColumnSet, observation_matrix
from identification.streaming.reduction import reduce_dense


def test_box_parameters_equal_pinocchios_box_moved_to_its_centre():
    rng = np.random.default_rng(0)
    for _ in range(5):
        lower = rng.uniform(-0.2, 0.1, 3)
        upper = lower + rng.uniform(0.01, 0.3, 3)
        size, centre = upper - lower, 0.5 * (lower + upper)
        density = rng.uniform(100.0, 3000.0)
        mass = density * np.prod(size)
        box = pin.Inertia.FromBox(mass, *size)  # about its centre
        moved = pin.SE3(np.eye(3), centre).act(box)
        np.testing.assert_allclose(box_parameters(lower, upper, density),
                                   moved.toDynamicParameters(), rtol=1e-12, atol=1e-15)


@pytest.fixture(scope="module")
def hubo_system(hubo):
    """Noise-free data of HUBO whose links are the boxes ``missing_prior`` makes of them at
    700 kg/m^3 (the URDF's own extents), with friction; the compressed system."""
    n = hubo.nv
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    zero = np.zeros(len(base.column_names))
    boxes = missing_prior._boxes(hubo.model, hubo.collision_model, zero, list(range(n)))
    assert all(source == "collision shapes" for *_, source in boxes)
    links = np.concatenate([box_parameters(lo, up, 700.0) for lo, up, _ in boxes])
    rng = np.random.default_rng(3)
    true = np.concatenate([links, rng.uniform(0.2, 1.0, n), rng.uniform(0.1, 0.5, n)])
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 300)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    tau = w @ true
    system = reduce_dense(base.base_regressor(w), tau, n)
    return {"base": base, "true": true, "w": w, "tau": tau, "n": n, "boxes": boxes,
            "factor": system.physical_factor(base.projection), "rows": system.rows}


def test_density_of_box_shaped_links_is_found_from_the_log(hubo, hubo_system):
    p = hubo_system
    n = p["n"]
    prior = np.zeros(len(p["base"].column_names))  # a URDF without inertials
    filled = filled_prior(prior, n, hubo.model, hubo.collision_model, p["factor"])
    assert filled is not None and filled.links == list(range(1, n + 1))
    assert filled.density == pytest.approx(700.0, rel=1e-6)
    np.testing.assert_allclose(filled.theta[: 10 * n], p["true"][: 10 * n], rtol=1e-6,
                               atol=1e-9)
    assert np.all(filled.theta[10 * n :] == 0.0)  # friction's prior stays zero
    json.dumps(filled.summary())
    # one link missing: only it is filled, the others stay the prior's
    known = p["true"].copy()
    known[10 * n :] = 0.0
    known[10 * 2 : 10 * 3] = 0.0
    filled = filled_prior(known, n, hubo.model, hubo.collision_model, p["factor"])
    assert filled.links == [3] and filled.density == pytest.approx(700.0, rel=1e-6)
    np.testing.assert_allclose(np.delete(filled.theta, np.s_[20:30]),
                               np.delete(known, np.s_[20:30]), rtol=0, atol=0)
    # every link with a mass: nothing to fill
    assert filled_prior(p["true"], n, hubo.model, hubo.collision_model, p["factor"]) is None


def test_links_without_shapes_get_one_mass_each_fitted_to_the_log(hubo):
    # no geometry at all: the boxes around the joint placements say nothing of the
    # volume, so each takes one mass; the truth is such boxes of 0.8 kg
    n = hubo.nv
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    zero = np.zeros(len(base.column_names))
    boxes = missing_prior._boxes(hubo.model, None, zero, list(range(n)))
    assert all(source == "joint placements" for *_, source in boxes)
    links = [box_parameters(lo, up) for lo, up, _ in boxes]
    true = np.concatenate([*(0.8 * b / b[0] for b in links), np.full(2 * n, 0.3)])
    rng = np.random.default_rng(4)
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 300)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    system = reduce_dense(base.base_regressor(w), w @ true, n)
    filled = filled_prior(zero, n, hubo.model, None, system.physical_factor(base.projection))
    assert filled.density is None and filled.shapeless_mass == pytest.approx(0.8, rel=1e-6)
    np.testing.assert_allclose(filled.theta[: 10 * n], true[: 10 * n], rtol=1e-6, atol=1e-9)
    assert all(b["source"] == "joint placements" for b in filled.summary()["boxes"])


def test_estimate_without_urdf_inertials_converges_to_the_truth(hubo):
    # the truth is the URDF's arm, the prior has no masses at all: the boxes' density is
    # fitted, then the estimate moves to the data (noise 0.05 N m)
    n = hubo.nv
    columns = ColumnSet(friction=True)
    base = compute_base_parameters(hubo.model, hubo.q_lower, hubo.q_upper, columns)
    rng = np.random.default_rng(5)
    true = np.concatenate([hubo.parameters(), rng.uniform(0.2, 1.0, n),
                           rng.uniform(0.1, 0.5, n)])
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 300)
    w = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    tau = w @ true + 0.05 * rng.standard_normal(w.shape[0])
    system = reduce_dense(base.base_regressor(w), tau, n)
    factor = system.physical_factor(base.projection)
    no_masses = np.zeros(len(base.column_names))
    unfilled = physical_estimate(None, None, base, no_masses, n, factor=factor,
                                 n_rows=system.rows)
    assert unfilled.theta[0 : 10 * n : 10].sum() < 1e-6  # before: pinned at zero mass
    filled = filled_prior(no_masses, n, hubo.model, hubo.collision_model, factor)
    est = physical_estimate(None, None, base, filled.theta, n, factor=factor,
                            n_rows=system.rows)
    masses = est.theta[0 : 10 * n : 10]
    truth = true[0 : 10 * n : 10]
    q, dq, ddq = random_states(rng, hubo.q_lower, hubo.q_upper, 200)
    w_val = observation_matrix(hubo.model, hubo.data, q, dq, ddq, columns)
    ols = base.standard_from_base(np.linalg.lstsq(base.base_regressor(w), tau, rcond=None)[0])
    err = [np.sqrt(np.mean((w_val @ (t - true)) ** 2)) for t in (est.theta, ols)]
    assert err[0] <= 1.02 * err[1]  # predicts as well as OLS on other states
    assert abs(masses.sum() / truth.sum() - 1) < 0.15
    assert abs(filled.theta[0 : 10 * n : 10].sum() / truth.sum() - 1) < 0.3  # the prior's
    # what the data cannot see follows the boxes, not the URDF's shapes: the right order
    assert np.all((masses / truth > 0.25) & (masses / truth < 4)), masses / truth


def test_links_without_a_prior_mass_are_not_judged(hubo):
    n = hubo.nv
    theta = hubo.parameters().copy()
    prior = theta.copy()
    prior[10 * 4] = 0.0  # link 5's mass unknown to the prior
    report = plausibility_report(theta, prior, hubo.model, hubo.collision_model)
    assert report.links[4].flags == [] and np.isnan(report.links[4].mass_ratio)
    assert not any("inf" in flag for flag in report.flags)
    record = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert record["links"][4]["mass_ratio"] is None
    assert record["worst_mass_ratio"] == pytest.approx(1.0)
    nothing = plausibility_report(theta, np.zeros_like(prior), hubo.model, None)
    assert nothing.flags == [] or all("centre of mass" in f for f in nothing.flags)
    assert json.loads(json.dumps(nothing.to_dict(), allow_nan=False))["total_mass_error"] is None
    assert len(nothing.links) == n


def test_identify_on_a_urdf_without_inertials_warns_and_fills_the_prior(hubo, tmp_path):
    import re

    from hubo_arm.stages.measure import run_measure
    from tests.conftest import run_cli
    from tests.test_identify import write_trajectory

    write_trajectory(hubo, tmp_path / "traj.json", seed=21)
    run_measure(hubo, tmp_path / "traj.json", tmp_path / "data.npz", ideal=True, rate=100.0,
                torque_noise=0.05, friction=True, armature=True, with_derivatives=True,
                seed=4)
    text = re.sub(r"<inertial>.*?</inertial>", "", hubo.urdf_path.read_text(), flags=re.S)
    (tmp_path / "bare.urdf").write_text(text)
    result = run_cli("identify", "--robot", str(tmp_path / "bare.urdf"), "--data",
                     str(tmp_path / "data.npz"), "--method", "physical", "--friction",
                     "--armature", "--out", str(tmp_path / "params.json"))
    assert result.returncode == 0, result.stderr
    assert "the URDF gives no mass for link(s) 1, 2, 3, 4, 5, 6" in result.stderr
    params = json.loads((tmp_path / "params.json").read_text())
    filled = params["estimator"]["prior_from_geometry"]
    assert filled["links"] == [1, 2, 3, 4, 5, 6] and filled["density"] > 0
    total = sum(link["mass"] for link in params["plausibility"]["links"])
    true_total = hubo.parameters()[0::10].sum()
    assert abs(total / true_total - 1) < 0.25
    assert params["plausibility"]["prior_total_mass"] > 0
