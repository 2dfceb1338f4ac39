"""hubo-arm: identify the dynamic model of a robot arm and use it for adaptive control.

The robot (``load_robot``), the command line (``hubo_arm.cli``), the stages
(``hubo_arm.stages``) and the pipeline. The robot-agnostic methods live in the
``identification`` and ``control`` packages.

Importing the package changes nothing in the process and loads nothing heavy (``Robot``
and ``load_robot`` load Pinocchio on first use). The ``hubo-arm`` command sets
``OPENBLAS_NUM_THREADS=1`` (unless already set) before numpy loads, because the small dense
problems here (38-column regressors, 6x6 solves) run fastest on one BLAS thread; library
users may want to do the same before importing numpy.
"""

from __future__ import annotations

from typing import Any

from hubo_arm.errors import HuboArmError

__all__ = ["HuboArmError", "Robot", "load_robot"]
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name in ("Robot", "load_robot"):
        from hubo_arm import robot

        return getattr(robot, name)
    raise AttributeError(f"module 'hubo_arm' has no attribute {name!r}")
