"""The library defaults that the command line shows in its help, without importing the
library (``hubo-arm --help`` must start at once). ``tests/test_cli.py`` checks that every
value here equals the library's own."""

from __future__ import annotations

# identification.excitation.problem
CRITERIA = ("cond", "cond-scaled", "logdet")
DEFAULT_ACCEL_LIMIT = 10.0  # rad/s^2
DEFAULT_SAMPLES = 200  # points of the optimisation grid
DEFAULT_ITERATIONS = 100  # hubo_arm.stages.excite.DEFAULT_ITERATIONS (the swarm's budget)
DEFAULT_RESTARTS = 5  # independent swarms sharing the swarm's iterations
# hubo_arm.stages.excite
DEFAULT_MAX_COND = 1e8
PAPER_TARGET_COND = 130.0
# hubo_arm.stages.measure.MeasureSettings (the realistic robot)
MEASURE_RATE = 100.0  # Hz
TORQUE_NOISE = 0.05  # N m
POSITION_NOISE = 1e-4  # rad
FRICTION_OFFSET = 0.25  # N m
# identification.excitation.collision
DEFAULT_MIN_DISTANCE = 0.02  # m
# identification.logs.data
DEFAULT_CUTOFF = 5.0  # Hz
# identification.regressor.friction and hubo_arm.stages.identify
FRICTION_MODELS = ("none", "viscous", "coulomb", "viscous-coulomb", "viscous-coulomb-offset")
DEFAULT_FRICTION_MODEL = "viscous-coulomb-offset"
# identification.streaming.cross_validation (identify's settings chosen by the log)
COULOMB_SPEEDS = (0.001, 0.00178, 0.00316, 0.00562, 0.01, 0.0178, 0.0316, 0.0562, 0.1)  # rad/s
CUTOFF_CANDIDATES = (5.0, 10.0, 20.0)  # Hz, those at most a quarter of the sampling rate
# hubo_arm.stages.validate
DEFAULT_MOVING_SPEED = 0.05  # rad/s
# identification.logs.log_import
DEFAULT_GAP_FACTOR = 5.0
# identification.estimation.estimators
DEFAULT_MAX_CONDITION = 1e4
# hubo_arm.stages.control
DEFAULT_DURATION = 20.0  # s
DEFAULT_RATE = 1000.0  # Hz
DEFAULT_ADAPTATION = "composite"  # ControlSettings.adaptation
DEFAULT_GAINS = "rule"  # ControlSettings.gains
DEFAULT_PLANT = "measured"  # ControlSettings.plant
ADAPTATIONS = ("gradient", "composite")  # control.slotine_li.ADAPTATIONS
GAIN_SOURCES = ("rule", "preset")  # hubo_arm.stages.control.GAIN_SOURCES
PLANTS = ("measured", "nominal")  # hubo_arm.stages.control.PLANTS
