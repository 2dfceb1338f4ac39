"""hubo-arm: identify the dynamic model of a robot arm and use it for adaptive control.

The robot (``load_robot``), the command line (``hubo_arm.cli``), the stages
(``hubo_arm.stages``) and the pipeline. The robot-agnostic methods live in the
``identification`` and ``control`` packages.
"""

import os

# Small dense problems (38-column regressors, 6x6 solves) run fastest on one BLAS thread;
# OpenBLAS' thread wake-ups between Pinocchio calls cost up to 10x on a loaded 2-core machine.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from hubo_arm.errors import HuboArmError  # noqa: E402
from hubo_arm.robot import Robot, load_robot  # noqa: E402

__all__ = ["HuboArmError", "Robot", "load_robot"]
__version__ = "0.1.0"
