"""hubo-arm: identify the dynamic model of a robot arm and use it for adaptive control.

The robot (``load_robot``), the command line (``hubo_arm.cli``), the stages
(``hubo_arm.stages``) and the pipeline. The robot-agnostic methods live in the
``identification`` and ``control`` packages.

Importing the package changes nothing in the process. The ``hubo-arm`` command sets
``OPENBLAS_NUM_THREADS=1`` (unless already set) before numpy loads, because the small dense
problems here (38-column regressors, 6x6 solves) run fastest on one BLAS thread; library
users may want to do the same before importing numpy.
"""

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, load_robot

__all__ = ["HuboArmError", "Robot", "load_robot"]
__version__ = "0.1.0"
