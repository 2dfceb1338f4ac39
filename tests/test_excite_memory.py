"""The distance constraint's memory of exact distances (identification.excitation.bounds.
DistanceMemory) in a whole optimisation: the same search, bit for bit, with and without
it, in one process or two, with fewer exact distances."""

from __future__ import annotations

import dataclasses

import numpy as np

from identification.excitation.collision import CollisionChecker
from identification.excitation.optimiser import optimise_excitation
from tests.conftest import named_robot


def test_an_optimisation_is_the_same_with_and_without_the_memory(monkeypatch):
    robot = named_robot("ur5")
    checker = robot.collision_checker()
    computed = []
    original = CollisionChecker._exact_round

    def counting(self, flat, sample, *args):
        computed.append(sample.size)
        return original(self, flat, sample, *args)

    monkeypatch.setattr(CollisionChecker, "_exact_round", counting)
    args = (robot.model, robot.q_exc_lower, robot.q_exc_upper, robot.v_max, robot.tau_max)
    kw = dict(particles=8, iterations=6, restarts=2, seed=1, harmonics=3, period=4.0,
              n_samples=120)
    runs = {}
    for label, collision, jobs in (("memory", checker, 1),
                                   ("none", dataclasses.replace(checker, use_memory=False), 1),
                                   ("memory, two processes", checker, 2)):
        computed.clear()
        runs[label] = (optimise_excitation(*args, collision=collision, jobs=jobs, **kw),
                       sum(computed))
    with_memory, count = runs["memory"]
    without, count_without = runs["none"]
    assert 0 < count < count_without  # the memory left exact distances out (this process)
    for result, _ in runs.values():
        np.testing.assert_array_equal(result.trajectory.a, with_memory.trajectory.a)
        np.testing.assert_array_equal(result.trajectory.b, with_memory.trajectory.b)
        assert result.history == with_memory.history
        assert result.history_violation == with_memory.history_violation
