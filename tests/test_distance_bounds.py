"""The distance constraint's broad phase (identification.excitation.bounds) and allowed pairs:
never clears an item whose exact distance is below its limit, and the shortfall it gives
equals Pinocchio's distances pair by pair."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from hubo_arm.robot import load_robot
from identification.errors import InputError
from identification.excitation.bounds import DistanceBounds, capsule_around, closest_points
from identification.excitation.collision import (
    Obstacle,
    build_collision_checker,
    convex_collision_model,
    parse_allowed_pairs,
)

OBSTACLES = [Obstacle("table", "box", size=(1.0, 1.0, 0.05), position=(0.5, 0.0, -0.6)),
             Obstacle("ball", "sphere", radius=0.1, position=(0.4, 0.3, 0.2)),
             Obstacle("floor", "halfspace", normal=(0.0, 0.0, 1.0), offset=-0.9)]


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def ur5_checker(ur5):
    return build_collision_checker(ur5.model, convex_collision_model(ur5.collision_model),
                                   obstacles=OBSTACLES)


def test_closest_points_of_segments_match_a_numerical_minimum():
    rng = np.random.default_rng(0)
    p1, q1, p2, q2 = (rng.normal(size=(3, 60)) for _ in range(4))
    q1[:, :10] = p1[:, :10]  # a point and a segment
    q2[:, 10:20] = p2[:, 10:20]
    q1[:, 20:25], q2[:, 20:25] = p1[:, 20:25], p2[:, 20:25]  # two points
    q2[:, 30:40] = p2[:, 30:40] + 0.7 * (q1[:, 30:40] - p1[:, 30:40])  # parallel
    a, b = closest_points(p1, q1, p2, q2)
    found = np.linalg.norm(a - b, axis=0)
    for k in range(60):
        def gap(st, k=k):
            s, t = np.clip(st, 0.0, 1.0)
            return np.linalg.norm(p1[:, k] + s * (q1[:, k] - p1[:, k])
                                  - p2[:, k] - t * (q2[:, k] - p2[:, k]))
        best = min(minimize(gap, x0, method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-12}).fun
                   for x0 in ([0.5, 0.5], [0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]))
        assert found[k] <= best + 1e-7 and found[k] >= best - 1e-7


def test_a_capsule_contains_the_points_it_is_fitted_round():
    rng = np.random.default_rng(1)
    points = (rng.normal(size=(200, 3)) * [0.3, 0.05, 0.08] + [0.1, -0.2, 0.4]).T
    capsule = capsule_around(points.T)
    ends = [np.repeat(x[:, None], 200, axis=1) for x in (capsule.start, capsule.end)]
    on_axis, _ = closest_points(*ends, points, points)  # a point is a segment too
    assert np.all(np.linalg.norm(points - on_axis, axis=0) <= capsule.radius)
    assert capsule.radius < 0.3  # along the long axis, not a sphere round it all


@pytest.mark.parametrize("name", ["hubo_arm", "ur5"])
def test_bounds_never_clear_an_item_below_its_limit(name, ur5_checker):
    """Random configurations: every (configuration, pair) whose exact distance (Pinocchio)
    is below the limit is among the candidates, for two limits; most others are not."""
    robot = load_robot(name)
    checker = (ur5_checker if name == "ur5" else build_collision_checker(
        robot.model, robot.collision_model, obstacles=OBSTACLES))
    gm = checker.geometry_model
    bounds = DistanceBounds(robot.model, gm, [(c.first, c.second) for c in gm.collisionPairs])
    q = np.random.default_rng(4).uniform(robot.q_exc_lower, robot.q_exc_upper,
                                         size=(400, robot.nv))
    exact = checker.distances(q)
    for limits in (checker.thresholds, checker.thresholds + 0.05):
        sample, pair = bounds.candidates(q, limits)
        flagged = np.zeros(exact.shape, dtype=bool)
        flagged[sample, pair] = True
        below = exact < limits
        assert not np.any(below & ~flagged)  # conservative: nothing below is cleared
        assert below.any() and flagged.sum() < 2.5 * below.sum() + 0.01 * exact.size


def test_batch_shortfalls_equal_the_pair_by_pair_distances(ur5, ur5_checker):
    q = np.random.default_rng(5).uniform(ur5.q_exc_lower, ur5.q_exc_upper, size=(6, 30, 6))
    short = ur5_checker.shortfalls(q)
    for k in range(6):
        gaps = (ur5_checker.thresholds + ur5_checker.pair_margins) - ur5_checker.distances(q[k])
        assert short[k] == pytest.approx(max(gaps.max(), 0.0), abs=2e-6)  # GJK tolerance
        assert ur5_checker.shortfall(q[k]) == short[k]  # alone or in a batch: the same
        assert ur5_checker._shortfall_by_pairs(q[k]) == pytest.approx(short[k], abs=2e-6)


def test_a_pair_allowed_by_name_is_not_checked(ur5):
    geometry = convex_collision_model(ur5.collision_model)
    plain = build_collision_checker(ur5.model, geometry)
    allowed = build_collision_checker(ur5.model, geometry,
                                      allowed_pairs=[("upper_arm_link", "base_link")])
    assert ("base_link_0", "upper_arm_link_0") in plain.pair_names
    assert ("base_link_0", "upper_arm_link_0") not in allowed.pair_names
    assert len(allowed.pair_names) == len(plain.pair_names) - 1
    assert allowed.allowed[0]["geometry_pairs"] == [["base_link_0", "upper_arm_link_0"]]
    # the upper arm swung down into the base: only that pair comes too close
    q = np.zeros((1, 6))
    q[0, 1] = 1.55
    gaps = plain.thresholds - plain.distances(q)[0]
    assert plain.pair_names[int(np.argmax(gaps))] == ("base_link_0", "upper_arm_link_0")
    assert plain.shortfall(q) > 0.0 and gaps.max() > 0.0
    others = [g for g, p in zip(gaps, plain.pair_names, strict=True)
              if p != ("base_link_0", "upper_arm_link_0")]
    assert max(others) + plain.grid_margin < 0 and allowed.shortfall(q) == 0.0
    with pytest.raises(InputError, match="'elbow' is not a link, geometry or obstacle .* "
                       "forearm_link"):
        build_collision_checker(ur5.model, geometry, allowed_pairs=[("elbow", "base_link")])
    assert parse_allowed_pairs({"allowed_pairs": [["a", "b"]]}) == [("a", "b")]
    with pytest.raises(InputError, match="allowed pair 0 must be two names"):
        parse_allowed_pairs({"allowed_pairs": [["a"]]}, "obstacles.json")
