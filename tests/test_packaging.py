"""The wheel ships every package and the HUBO URDF (checked end to end by .ci/run)."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_source_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for top in ("hubo_arm", "identification", "control")
             for p in (ROOT / top).rglob("__init__.py")}
    assert found - listed == set()
    assert config["package-dir"]["hubo_arm.urdf"] == "urdf"
    assert (ROOT / "urdf" / "hubo_arm.urdf").is_file()


def test_broken_pipe_on_stdout_is_quiet():
    done = subprocess.run(f"{sys.executable} -m hubo_arm info | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert done.stdout.startswith("robot hubo_arm")
    assert "error" not in done.stderr.lower()
