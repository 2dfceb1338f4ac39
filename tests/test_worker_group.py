"""The pipe-fed worker group: results in order, equal to the same calls in this process,
and a worker's exception raised in the caller with the group still usable."""

import math
import os

import pytest

from identification.compute.worker_group import WorkerGroup


def _square_and_pid(x: float) -> tuple[float, int]:
    return x * x, os.getpid()


def _fail_on_negative(x: float) -> float:
    if x < 0:
        raise ValueError(f"negative input {x}")
    return math.sqrt(x)


def test_tasks_run_in_other_processes_and_come_back_in_order():
    group = WorkerGroup(2)
    try:
        group.submit(_square_and_pid, [3.0, 5.0])
        (a, pid_a), (b, pid_b) = group.collect()
        assert (a, b) == (9.0, 25.0)
        assert os.getpid() not in (pid_a, pid_b) and pid_a != pid_b
        group.submit(_square_and_pid, [7.0])  # fewer tasks than workers
        [(c, _)] = group.collect()
        assert c == 49.0
    finally:
        group.close()


def test_a_worker_error_reaches_the_caller_and_the_pipes_stay_in_step():
    group = WorkerGroup(2)
    try:
        group.submit(_fail_on_negative, [4.0, -1.0])
        with pytest.raises(ValueError, match="negative input -1.0"):
            group.collect()
        group.submit(_fail_on_negative, [9.0, 16.0])
        assert group.collect() == [3.0, 4.0]
    finally:
        group.close()


def test_more_tasks_than_workers_and_no_workers_are_refused():
    with pytest.raises(ValueError, match="at least 1 worker"):
        WorkerGroup(0)
    group = WorkerGroup(1)
    try:
        with pytest.raises(ValueError, match="2 tasks for 1 workers"):
            group.submit(_square_and_pid, [1.0, 2.0])
    finally:
        group.close()
