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


@pytest.fixture(scope="session")
def hubo() -> Robot:
    """The bundled HUBO arm."""
    return load_robot("hubo_arm")


@pytest.fixture(scope="session")
def panda() -> Robot:
    """The 7-DOF Panda arm from example-robot-data (fingers locked)."""
    return load_robot("panda")


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``hubo-arm`` in a subprocess and capture its output."""
    return subprocess.run(
        [sys.executable, "-m", "hubo_arm", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )
