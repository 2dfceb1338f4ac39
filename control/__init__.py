"""Robot-agnostic adaptive control on Pinocchio models.

Nothing here knows about a particular robot: every function takes a
``pinocchio.Model`` and arrays in SI units.
"""

from control.composite import CompositePredictor
from control.gain_rule import GainChoice, gains_from_inertia
from control.joint_terms import JOINT_TERMS, terms_from_names
from control.recursive_regressor import recursive_slotine_li_regressor
from control.regressor import slotine_li_regressor
from control.simulation import (
    Friction,
    JointLimits,
    LimitReport,
    Payload,
    SimulationResult,
    simulate,
)
from control.slotine_li import ADAPTATIONS, SlotineLiController
from control.trajectories import Sinusoid, fit_sinusoid_to_limits

__all__ = [
    "ADAPTATIONS",
    "JOINT_TERMS",
    "CompositePredictor",
    "Friction",
    "GainChoice",
    "JointLimits",
    "LimitReport",
    "Payload",
    "SimulationResult",
    "Sinusoid",
    "SlotineLiController",
    "fit_sinusoid_to_limits",
    "gains_from_inertia",
    "recursive_slotine_li_regressor",
    "simulate",
    "slotine_li_regressor",
    "terms_from_names",
]
