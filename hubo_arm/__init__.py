"""hubo-arm: identify the dynamic model of a robot arm and use it for adaptive control.

The robot (``load_robot``), the command line (``hubo_arm.cli``), the stages
(``hubo_arm.stages``) and the pipeline. The robot-agnostic methods live in the
``identification`` and ``control`` packages.
"""

from hubo_arm.errors import HuboArmError
from hubo_arm.robot import Robot, load_robot

__all__ = ["HuboArmError", "Robot", "load_robot"]
__version__ = "0.1.0"
