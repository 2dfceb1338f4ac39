"""Robot-agnostic adaptive control on Pinocchio models.

Nothing here knows about a particular robot: every function takes a
``pinocchio.Model`` and arrays in SI units.
"""

from control.recursive_regressor import recursive_slotine_li_regressor
from control.regressor import slotine_li_regressor
from control.simulation import Friction, Payload, SimulationResult, simulate
from control.slotine_li import SlotineLiController
from control.trajectories import Sinusoid, fit_sinusoid_to_limits

__all__ = [
    "Friction",
    "Payload",
    "SimulationResult",
    "Sinusoid",
    "SlotineLiController",
    "fit_sinusoid_to_limits",
    "recursive_slotine_li_regressor",
    "simulate",
    "slotine_li_regressor",
]
