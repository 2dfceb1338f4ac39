"""The distance constraint's broad phase (identification.excitation.bounds) and allowed pairs:
never clears an item whose exact distance is below its limit, and the shortfall it gives
equals Pinocchio's distances pair by pair."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from identification.errors import InputError
from identification.excitation.bounds import DistanceBounds, capsule_around, closest_points
from identification.excitation.collision import (
    Obstacle,
    build_collision_checker,
    convex_collision_model,
    parse_allowed_pairs,
)
from identification.excitation.problem import ExcitationProblem
from tests.conftest import named_robot

OBSTACLES = [Obstacle("table", "box", size=(1.0, 1.0, 0.05), position=(0.5, 0.0, -0.6)),
             Obstacle("ball", "sphere", radius=0.1, position=(0.4, 0.3, 0.2)),
             Obstacle("floor", "halfspace", normal=(0.0, 0.0, 1.0), offset=-0.9)]


@pytest.fixture(scope="module")
def ur5():
    return named_robot("ur5")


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
    robot = named_robot(name)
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


# --- the exact rounds of the shortfall (conservative advancement) ---------------------------
@pytest.fixture(scope="module")
def arms():
    """HUBO (with a box, a ball and a floor), UR5 and Panda, each with its checker."""
    out = {}
    for name in ("hubo_arm", "ur5", "panda"):
        robot = named_robot(name)
        obstacles = OBSTACLES if name == "hubo_arm" else ()
        out[name] = (robot, robot.collision_checker(obstacles=obstacles))
    return out


def _trajectories(robot, checker, count: int, rng) -> np.ndarray:
    """Rest-to-rest Fourier trajectories of the excitation problem (200 samples), at full
    amplitude and shrunk towards their centre: far, near and past the thresholds."""
    from identification.excitation.problem import DEFAULT_ACCEL_LIMIT, ExcitationLimits

    limits = ExcitationLimits.build(robot.nv, robot.q_exc_lower, robot.q_exc_upper,
                                    robot.v_max, robot.tau_max, DEFAULT_ACCEL_LIMIT,
                                    robot.joint_names)
    problem = ExcitationProblem(robot.model, limits, collision=checker)
    z = problem.initial_swarm(count, rng)
    z = z * np.repeat([1.0, 0.3, 0.1], count // 3 + 1)[:count, None]
    _, q, _, _ = problem.kinematics(z)
    return q


def _brute_force(checker, q: np.ndarray) -> np.ndarray:
    """Every pair at every configuration: the largest threshold + margin - distance."""
    limits = checker.thresholds + checker.pair_margins
    return np.array([max(float((limits - checker.distances(x)).max()), 0.0) for x in q])


@pytest.mark.parametrize("name", ["hubo_arm", "ur5", "panda"])
def test_lever_arms_bound_the_change_of_every_distance(name, arms):
    """|d(q') - d(q)| <= sum_i L_i |q'_i - q_i| for every pair, near and far apart."""
    robot, checker = arms[name]
    levers = checker.bounds.levers
    rng = np.random.default_rng(11)
    q = rng.uniform(robot.q_exc_lower, robot.q_exc_upper, size=(60, robot.nv))
    for step in (0.02, 0.3):
        moved = q + step * rng.standard_normal(q.shape)
        change = np.abs(checker.distances(moved) - checker.distances(q))
        bound = np.abs(moved - q) @ levers.T
        assert np.all(change <= bound + 2e-6)  # GJK's tolerance on each distance
        assert np.median(change / bound) > 0.02  # a bound, not a wall


@pytest.mark.parametrize("name", ["hubo_arm", "ur5"])
def test_plane_along_a_direction_is_below_the_distance_and_equal_along_the_normal(name, arms):
    robot, checker = arms[name]
    rng = np.random.default_rng(12)
    q = rng.uniform(robot.q_exc_lower, robot.q_exc_upper, size=(40, robot.nv))
    frames, _ = checker.bounds.frames(q)
    gm, gd = checker.geometry_model, checker.exact_data
    sample, pair, normal, exact = [], [], [], []
    for k in range(q.shape[0]):
        pin.computeDistances(robot.model, checker.data, gm, gd, q[k])
        for j, result in enumerate(gd.distanceResults):
            sample.append(k)
            pair.append(j)
            normal.append(np.asarray(result.normal) / np.linalg.norm(result.normal))
            exact.append(result.min_distance)
    sample, pair, exact = np.array(sample), np.array(pair), np.array(exact)
    normal = np.array(normal).T
    along = checker.bounds.plane_bounds(frames, sample, pair, normal)
    shapes = np.isfinite(along)  # half-space pairs: -inf (their own bound is exact)
    assert np.all(along[shapes] <= exact[shapes] + 2e-6)
    separated = shapes & (exact > 1e-4)
    # along GJK's normal (exact for polytopes, to its tolerance on curved shapes): tight
    assert np.all(exact[separated] - along[separated] <= 1e-4)
    assert np.median(exact[separated] - along[separated]) <= 2e-6
    random = rng.standard_normal(normal.shape)
    random /= np.linalg.norm(random, axis=0)
    assert np.all(checker.bounds.plane_bounds(frames, sample, pair, random)[shapes]
                  <= exact[shapes] + 2e-6)
    # carried from another configuration with the first geometry: still a lower bound
    other = (sample + 1) % q.shape[0]
    carried = checker.bounds.plane_bounds(frames, sample, pair,
                                          normal[:, other * checker.n_pairs + pair], other)
    assert np.all(carried[shapes] <= exact[shapes] + 2e-6)


def counted_exact_rounds(monkeypatch, checker) -> list[int]:
    """A list that gets the number of items of every exact round the checker's class runs."""
    computed: list[int] = []
    original = type(checker)._exact_round

    def counting(self, flat, sample, *args):
        computed.append(sample.size)
        return original(self, flat, sample, *args)

    monkeypatch.setattr(type(checker), "_exact_round", counting)
    return computed


@pytest.mark.parametrize("name", ["hubo_arm", "ur5", "panda"])
def test_shortfalls_equal_every_pair_at_every_sample(name, arms, monkeypatch):
    """Random excitation trajectories (full, 30 % and 10 % amplitude): the shortfall
    equals the brute force's to GJK's tolerance, alone or in a batch, while exact
    distances are computed for a small part of the items."""
    robot, checker = arms[name]
    q = _trajectories(robot, checker, 9, np.random.default_rng(13))
    computed = counted_exact_rounds(monkeypatch, checker)
    found = checker.shortfalls(q)
    brute = _brute_force(checker, q)
    assert found == pytest.approx(brute, abs=2e-6)
    assert sum(computed) < 0.1 * q.shape[0] * q.shape[1] * checker.n_pairs
    assert checker.shortfall(q[2]) == found[2]  # alone or in a batch: the same
    # every trajectory alone, and in the batch reversed or halved, gives its bits again
    # (rounds and the few-items path are decided per trajectory: jobs never matter)
    alone = np.array([checker.shortfall(x) for x in q])
    assert np.array_equal(alone, found)
    assert np.array_equal(checker.shortfalls(q[::-1])[::-1], found)
    assert np.array_equal(np.r_[checker.shortfalls(q[:4]), checker.shortfalls(q[4:])], found)
    if name == "ur5":  # some trajectories keep every distance, some do not
        assert (brute > 1e-3).any() and (brute == 0.0).any()


def _planted(ur5) -> tuple[np.ndarray, int]:
    """UR5 swinging its shoulder slowly (clear of everything), with one sample, between
    those the coarse rounds compute, where the upper arm drops into the base."""
    t = np.linspace(0.0, 1.0, 200)
    q = np.zeros((200, 6))
    q[:, 0] = 0.4 * np.sin(2 * np.pi * t)
    q[:, 1] = -0.6 + 0.2 * np.sin(2 * np.pi * t)
    k = 103  # not a multiple of the rounds' strides
    q[k, 1] = 1.5  # the upper arm swung down into the base (see the allowed-pair test)
    return q, k


def test_a_close_approach_planted_between_computed_samples_is_found(ur5, arms, monkeypatch):
    """The planted sample is the trajectory's only shortfall: found with every way of
    leaving items out, and with the change bound from the neighbours alone (no first
    item per group). With lever arms of zero (a distance assumed not to change between
    samples) the rounds leave it out and miss it: this test checks the skips."""
    from identification.excitation import collision

    checker = arms["ur5"][1]
    q, k = _planted(ur5)
    brute = _brute_force(checker, q[None])[0]
    alone = _brute_force(checker, np.delete(q, k, axis=0)[None])[0]
    assert brute > 0.01 and alone == 0.0
    assert checker.shortfall(q) == pytest.approx(brute, abs=2e-6)
    monkeypatch.setattr(collision._Rounds, "least", lambda self, value: np.zeros(0, np.intp))
    levers = checker.bounds.levers
    try:
        assert checker.shortfall(q) == pytest.approx(brute, abs=2e-6)
        checker.bounds.levers = np.zeros_like(levers)
        assert checker.shortfall(q) < brute - 0.005  # missed
    finally:
        checker.bounds.levers = levers


@pytest.mark.parametrize("name", ["hubo_arm", "ur5", "panda"])
def test_item_bounds_for_any_limits_stay_below_the_distance(name, arms):
    """Steps 2 and 3 with per-item limits (the rounds pass what each item needs, which
    skips the plane where the capsules' bound reaches it): never above the exact
    distance, whatever the limit; at or above the limit wherever the capsules' bound is."""
    robot, checker = arms[name]
    rng = np.random.default_rng(21)
    q = _trajectories(robot, checker, 3, rng).reshape(-1, robot.nv)[::3]
    exact = checker.distances(q)
    frames, _ = checker.bounds.frames(q)
    sample, pair = (x.ravel() for x in np.indices(exact.shape))
    limits = exact[sample, pair] + rng.uniform(-0.05, 0.05, sample.size)
    found = checker.bounds.item_bounds(frames, sample, pair, limits)
    assert np.all(found <= exact[sample, pair] + 2e-6)  # GJK's tolerance
    every = checker.bounds.item_bounds(frames, sample, pair, np.full(sample.size, np.inf))
    assert np.all(every <= exact[sample, pair] + 2e-6)
    assert np.all(every >= found - 1e-12)  # the plane only ever raises the bound
    assert np.median(exact[sample, pair] - every) < 0.02  # a bound, not a wall


def test_support_functions_are_exact_for_few_and_many_directions(arms):
    """A polytope's support function (direction-major products below a few hundred
    directions, vertex-major above) equals the largest product over its vertices."""
    from identification.excitation.bounds import _FEW_DIRECTIONS

    checker = arms["ur5"][1]
    rng = np.random.default_rng(22)
    shapes = [s for s in checker.bounds.supports.values() if s.kind == "points"]
    assert shapes
    for support in shapes:
        vertices = support.every_point + support.centre
        for k in (7, _FEW_DIRECTIONS - 1, _FEW_DIRECTIONS + 5):
            r = np.stack([np.linalg.qr(rng.standard_normal((3, 3)))[0] for _ in range(k)], -1)
            p = rng.standard_normal((3, k))
            u = rng.standard_normal((3, k))
            u /= np.linalg.norm(u, axis=0)
            world = np.einsum("ijk,vj->vik", r, vertices) + p  # (vertices, 3, k)
            brute = np.max(np.einsum("vik,ik->vk", world, u), axis=0) + support.swept
            assert np.allclose(support(r, p, u, exact=True), brute, rtol=0, atol=1e-12)
            assert np.all(support(r, p, u) >= brute - 1e-12)  # the spread subset's


def test_the_rounds_distances_are_the_exact_ones_bit_for_bit(arms):
    """Each exact distance of the rounds is a function of its item alone: the same bits
    as the fixed-guess distance of :meth:`distances` (GJK from coal's default guess, no
    guess carried from the item before), in any order; the margin check flags exactly
    the items closer than their grid threshold (away from GJK's tolerance)."""
    robot, checker = arms["ur5"]
    rng = np.random.default_rng(23)
    q = _trajectories(robot, checker, 3, rng).reshape(-1, robot.nv)[::5]
    exact = checker.distances(q)
    sample, pair = (x.ravel() for x in np.indices(exact.shape))
    order = rng.permutation(sample.size)[: sample.size // 2]
    for chosen in (order, order[::-1]):
        got = np.full(sample.size, np.nan)
        checker._exact_round(q, sample[chosen], pair[chosen], True, got, chosen)
        assert np.array_equal(got[chosen], exact[sample[chosen], pair[chosen]])
    got = np.full(sample.size, np.nan)
    everything = np.arange(sample.size)
    checker._exact_round(q, sample, pair, False, got, everything)
    limit = checker._grid_thresholds[pair]
    clear = exact[sample, pair] > limit + 1e-5
    close = exact[sample, pair] < limit - 1e-5
    assert np.all(np.isinf(got[clear])) and clear.any()
    assert np.array_equal(got[close], exact[sample, pair][close]) and close.any()


# --- the memory of exact distances across evaluations ---------------------------------------
def _without_memory(checker):
    import dataclasses

    return dataclasses.replace(checker, use_memory=False)


def _dipped(robot, checker, q: np.ndarray, rng) -> tuple[np.ndarray, int]:
    """q (T, n) with one sample (not on a round's grid) moved to a configuration where a
    pair falls more than 1 cm short of its grid threshold."""
    limits = checker.thresholds + checker.pair_margins
    for _ in range(200):
        pose = rng.uniform(robot.q_exc_lower, robot.q_exc_upper)
        if float((limits - checker.distances(pose[None])[0]).max()) > 0.01:
            out = q.copy()
            out[103] = pose
            return out, 103
    raise AssertionError("no configuration in collision found")


@pytest.mark.parametrize("name", ["hubo_arm", "ur5", "panda"])
def test_a_warm_memory_never_changes_a_shortfall(name, arms, monkeypatch):
    """With the memory warmed by other evaluations (trajectories a little off the ones
    checked, and the checked ones themselves), every trajectory's shortfall is the bits
    of the checker without memory and the brute force's to GJK's tolerance, a trajectory
    that dips into a collision at one sample included, while the memory leaves exact
    distances out."""
    robot, checker = arms[name]
    import dataclasses

    plain = _without_memory(checker)
    warm = dataclasses.replace(checker)  # its own memory, empty
    assert warm.memory is not None and len(warm.memory) == 0
    rng = np.random.default_rng(31)
    q = _trajectories(robot, checker, 6, rng)
    twin = int(np.argmin(plain.shortfalls(q)))  # the clearest (10 % amplitude)
    dipped, _ = _dipped(robot, checker, q[twin], rng)
    q = np.concatenate([q, dipped[None]])
    # nearby particles: each trajectory moved by a few mrad per joint
    warm.shortfalls(q[:-1] + 0.003 * rng.standard_normal((q.shape[0] - 1, 1, q.shape[2])))
    warm.shortfalls(q[twin:twin + 1])  # the dipped one's twin: its neighbourhood known
    computed = counted_exact_rounds(monkeypatch, checker)
    without = plain.shortfalls(q)
    cold = sum(computed)
    computed.clear()
    found = warm.shortfalls(q)
    assert np.array_equal(found, without)
    assert found == pytest.approx(_brute_force(checker, q), abs=2e-6)
    assert found[-1] > 0.01 and found[-1] > found[twin] + 0.005  # the dip is found
    if name == "ur5":  # its close pairs get exact distances: the memory leaves many out
        assert len(warm.memory) > 0 and sum(computed) < 0.8 * cold
    assert np.array_equal(warm.shortfalls(q), without)  # warmer still: the same bits


@pytest.mark.parametrize("name", ["hubo_arm", "ur5", "panda"])
def test_memory_bounds_never_exceed_the_exact_distance(name, arms):
    """A stored distance minus the most the distance can change is at or below the exact
    distance (Pinocchio's) at random configurations, near the stored ones and far; equal
    at the stored configurations themselves; a bound, not a wall, nearby."""
    from identification.excitation.bounds import DistanceMemory

    robot, checker = arms[name]
    memory = DistanceMemory(checker.bounds.levers)
    rng = np.random.default_rng(32)
    stored = rng.uniform(robot.q_exc_lower, robot.q_exc_upper, size=(40, robot.nv))
    exact = checker.distances(stored)
    sample, pair = (x.ravel() for x in np.indices(exact.shape))
    memory.store(stored, sample, pair, exact[sample, pair])
    assert 0 < len(memory) <= len(memory.levels) * memory.slots * memory.max_tables
    active = memory.active[pair] & (exact[sample, pair] > 0)
    at = memory.bounds(stored, sample, pair)
    assert np.all(at <= exact[sample, pair] + 1e-12)
    # its own entry where it kept its cell (another in the same cell may have won)
    assert np.mean(at[active] == exact[sample, pair][active]) > 0.5
    for step in (0.003, 0.03, 0.3, None):
        q = (rng.uniform(robot.q_exc_lower, robot.q_exc_upper, size=stored.shape)
             if step is None else stored + step * rng.standard_normal(stored.shape))
        truth = checker.distances(q)
        bound = memory.bounds(q, sample, pair)
        assert np.all(bound <= truth[sample, pair] + 2e-6)  # GJK's tolerance
        if step == 0.003:  # mostly still in the cell of their stored twin: a near bound
            near = active & np.isfinite(bound)
            assert np.mean(near[active]) > 0.5
            assert np.median(truth[sample, pair][near] - bound[near]) < 0.01


def test_memory_is_rebuilt_empty_on_pickling_and_never_shared(arms):
    """A pickled checker (a spawned worker's) starts with an empty memory; a copy's
    margins fitted start a new one; the shortfalls are the same bits either way."""
    import copy
    import pickle

    robot, checker = arms["ur5"]
    rng = np.random.default_rng(33)
    q = _trajectories(robot, checker, 3, rng)
    first = checker.shortfalls(q)
    assert len(checker.memory) > 0
    clone = pickle.loads(pickle.dumps(checker))
    assert clone.memory is not None and len(clone.memory) == 0
    assert np.array_equal(clone.shortfalls(q), first)
    other = copy.copy(checker)
    other.fit_margins(np.zeros(robot.nv))
    assert other.memory is not checker.memory and len(other.memory) == 0
    checker.forget()
    assert len(checker.memory) == 0 and np.array_equal(checker.shortfalls(q), first)
    assert _without_memory(checker).memory is None
