"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see hubo_arm/__init__.py

import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from hubo_arm.robot import Robot, load_robot  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


_NAMED: dict[str, Robot] = {}


def named_robot(name: str) -> Robot:
    """The packaged robot ``name``, loaded once per test session (a Panda or a Kinova takes
    about a second): for the tests that only read it; a test that changes a robot, or that
    tests the loading, calls ``load_robot`` itself."""
    if name not in _NAMED:
        _NAMED[name] = load_robot(name)
    return _NAMED[name]


@pytest.fixture(scope="session")
def hubo() -> Robot:
    """The bundled HUBO arm."""
    return named_robot("hubo_arm")


@pytest.fixture(scope="session")
def panda() -> Robot:
    """The 7-DOF Panda arm from example-robot-data (fingers locked)."""
    return named_robot("panda")


# What a fresh ``hubo-arm`` process starts without: the warn-once records (a warning
# given earlier in this session must still be given to the command line run after it).
_WARN_ONCE = (("hubo_arm.robot", "_WARNED"), ("hubo_arm.robot", "_WARNED_MESHES"),
              ("identification.regressor.batch", "_WARNED"))


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``hubo-arm`` and capture its output, as ``python -m hubo_arm`` would give it.

    In this process (a new interpreter per call cost ~1.5 s each, ~45 calls): ``main`` with
    stdout and stderr captured, the exit code it returns (or argparse's ``SystemExit``),
    Python's default warning filters and empty warn-once records, the working folder
    ``cwd``. An exception that escapes ``main`` (a traceback in a real process) fails the
    test. The real process is run by test_cli.py, test_fuzz.py, test_packaging.py and the
    SIGTERM tests.
    """
    import contextlib
    import importlib
    import io
    import warnings

    from hubo_arm.cli import main

    records = [getattr(importlib.import_module(m), name) for m, name in _WARN_ONCE]
    saved = [set(r) for r in records]
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        for record in records:
            record.clear()
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings():
            warnings.resetwarnings()  # the interpreter's defaults, not pytest's
            for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                             ResourceWarning):
                warnings.simplefilter("ignore", category)
            try:
                code = main(list(args))
            except SystemExit as exc:  # argparse: --help, usage errors
                code = exc.code if isinstance(exc.code, int) else (exc.code is not None)
    finally:
        os.chdir(here)
        for record, before in zip(records, saved, strict=True):
            record.clear()
            record.update(before)
    return subprocess.CompletedProcess([sys.executable, "-m", "hubo_arm", *args], int(code),
                                       out.getvalue(), err.getvalue())


def two_joint_urdf(pitch_effort: float = 20.0) -> str:
    """A two-joint arm: a yaw (no gravity torque) and a pitch holding a 1 kg link upright at
    q = 0 (the middle of its limits), the pitch's effort limit ``pitch_effort`` (N m)."""
    return f"""<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.05"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.0075" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.00125"/></inertial></link>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit effort="20" lower="-2" upper="2" velocity="2"/></joint>
  <joint name="pitch" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>
    <limit effort="{pitch_effort:g}" lower="-2" upper="2" velocity="2"/></joint>
</robot>
"""
