"""The prior weight's plausibility step (issue 25): among the weights whose fit is within
the fit bound, a held-out choice whose masses are implausible gives way to the
best-predicting plausible one; beyond the bound the data decide."""

from __future__ import annotations

import numpy as np
import pytest

from identification.physical.blocks import dense_blocks
from identification.physical.estimate import physical_estimate
from identification.physical.plausibility import masses_plausible, plausibility_report
from identification.physical.selection import one_standard_error
from identification.regressor.base_parameters import compute_base_parameters, random_states
from identification.regressor.observation import ColumnSet, observation_matrix
from tests.test_physical import perturbed_links

JOINTS = 4  # the first four joints of HUBO (the others locked): small and fast


@pytest.fixture(scope="module")
def arm():
    from hubo_arm.robot import load_robot

    full = load_robot("hubo_arm")
    return load_robot("hubo_arm", joints=full.joint_names[:JOINTS])


def simulate(robot, links: np.ndarray, prior_links: np.ndarray, negative_inertia: float,
             noise: float, seed: int, samples: int = 400) -> dict:
    """Random states of ``robot`` with links ``links``, friction and rotor inertia, plus
    an apparent joint inertia ``-negative_inertia * ddq`` per joint (kg m^2; model error no
    consistent model has: what the KUKA logs show, docs/benchmarks/physical.md (c)) and
    white noise; friction and rotor-inertia columns, ``prior_links`` as the prior."""
    rng = np.random.default_rng(seed)
    n = robot.nv
    columns = ColumnSet(friction=True, armature=True)
    base = compute_base_parameters(robot.model, robot.q_lower, robot.q_upper, columns)
    true = np.concatenate([links, rng.uniform(0.5, 1.5, n), rng.uniform(0.3, 1.2, n),
                           rng.uniform(0.03, 0.1, n)])
    prior = np.zeros(len(base.column_names))
    prior[: 10 * n] = prior_links
    q, dq, ddq = random_states(rng, robot.q_lower, robot.q_upper, samples)
    w = observation_matrix(robot.model, robot.data, q, dq, ddq, columns)
    tau = ((w @ true).reshape(samples, n) - negative_inertia * ddq
           + noise * rng.standard_normal((samples, n))).reshape(-1)
    return {"w": w, "tau": tau, "base": base, "prior": prior, "n": n, "true": true}


def worst_ratio(masses, reference) -> float:
    r = np.asarray(masses) / np.asarray(reference)
    return float(np.max(np.maximum(r, 1.0 / r)))


def report_mass_flags(theta, prior, robot) -> list[str]:
    """The mass and total flags of the full plausibility report (the oracle)."""
    flags = plausibility_report(theta, prior, robot.model).flags
    return [f for f in flags if "): mass " in f or f.startswith("total moving mass")]


def test_mass_plausibility_is_the_reports_mass_flags(arm):
    rng = np.random.default_rng(3)
    prior = arm.parameters()
    for _ in range(40):
        theta = prior * np.repeat(np.exp(rng.uniform(-1.6, 1.6, arm.nv)), 10)
        assert masses_plausible(theta, prior, arm.nv) == (not report_mass_flags(theta, prior,
                                                                                arm))
    # a link whose prior mass is not positive cannot be judged: the others decide
    zero = prior.copy()
    zero[0] = 0.0
    assert masses_plausible(zero, zero, arm.nv)


def test_implausible_held_out_choice_gives_way_to_the_best_plausible_weight(arm):
    """A consistent robot near its URDF, seen through an apparent negative joint inertia:
    the held-out blocks keep asking for smaller weights, whose masses run away (tens of
    times the truth); the estimate kept is the best-predicting plausible weight within
    the fit bound, and its masses are within 3x of the truth."""
    n = arm.nv
    links = perturbed_links(arm.parameters(), n, np.random.default_rng(41))
    p = simulate(arm, links, arm.parameters(), negative_inertia=0.1, noise=0.05, seed=5)
    blocks = dense_blocks(p["w"], p["tau"], p["base"], n)
    est = physical_estimate(p["w"], p["tau"], p["base"], p["prior"], n, blocks=blocks)
    assert est.weight_rule == "held-out blocks" and est.solver_status == "converged"
    true_masses = links[0::10]
    path = est.path
    table = np.array([s["heldout_blocks"] for s in path])
    fits = np.array([s["fit_excess"] for s in path])
    weights = [s["weight"] for s in path]
    # the held-out choice alone (largest weight within one standard error, within the bound)
    pick, _, _ = one_standard_error(table)
    bound = int(np.argmax(fits <= est.fit_limit))
    pick = max(pick, bound)
    assert report_mass_flags(np.repeat(path[pick]["masses"], 10), p["prior"], arm)
    assert worst_ratio(path[pick]["masses"], true_masses) > 5.0
    # the weight kept: by brute force over the path, with the report's flags as the oracle
    plausible = [i for i in range(len(path)) if fits[i] <= est.fit_limit
                 and not report_mass_flags(np.repeat(path[i]["masses"], 10), p["prior"], arm)]
    assert plausible
    best = min(plausible, key=lambda i: table[i].sum())
    assert est.prior_weight == weights[best] and est.prior_weight > weights[pick]
    assert "not plausible: kept the best-predicting weight" in est.plausibility_step
    assert est.summary()["plausibility_step"] == est.plausibility_step
    assert est.plausibility_step in est.message
    assert not report_mass_flags(est.theta, p["prior"], arm)
    assert worst_ratio(est.theta[0 : 10 * n : 10], true_masses) < 3.0


def test_masses_the_data_see_are_kept_although_implausible(arm):
    """A prior 0.3 x the true links (the truth is 3.3 x the prior: implausible by the
    prior's range) and white noise: the data see the heavier links, every plausible weight
    fits worse than the bound allows, so the held-out choice is kept: its identifiable
    part is OLS's (2 %), and the flags say it is implausible."""
    n = arm.nv
    links = arm.parameters()
    p = simulate(arm, links, 0.3 * links, negative_inertia=0.0, noise=0.05, seed=6)
    blocks = dense_blocks(p["w"], p["tau"], p["base"], n)
    est = physical_estimate(p["w"], p["tau"], p["base"], p["prior"], n, blocks=blocks)
    assert "no weight within the fit bound has plausible masses: kept" in est.plausibility_step
    assert est.fit_excess <= est.fit_limit
    base = p["base"]
    ols = np.linalg.lstsq(base.base_regressor(p["w"]), p["tau"], rcond=None)[0]
    assert np.linalg.norm(est.base_values - ols) <= 0.02 * np.linalg.norm(ols)
    assert report_mass_flags(est.theta, p["prior"], arm)
