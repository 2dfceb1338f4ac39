"""The drive gains' common scale from a payload of known mass.

Torques computed from motor currents are ``gain x current``; if every given gain is off by
one factor ``s`` (the true gains are ``s`` times the given ones), every torque of the logs
is ``1 / s`` times the true one, and so is every parameter identified from them: the
unloaded model, and the payload found on the loaded logs (the loaded minus the unloaded
torques). A payload of known mass ``M`` then gives ``s = M / m``, ``m`` the mass found,
with ``std(s) = s std(m) / m`` (delta method). Different errors per joint are averaged in
``s``, weighted as the payload's fit weights the joints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from identification.errors import DataError, InputError
from identification.payload.fit import PayloadEstimate


@dataclass(frozen=True)
class GainScale:
    """``true gain = scale x given gain`` and its standard deviation, from the known mass
    (kg) against the mass found with the given gains (kg, with its std)."""

    scale: float
    std: float
    known_mass: float
    found_mass: float
    found_mass_std: float

    @property
    def percent_off(self) -> float:
        """How far the given gains are from the true ones, % of the true ones (negative: the
        given gains are too low)."""
        return 100.0 * (1.0 / self.scale - 1.0)

    def line(self, from_currents: bool = True) -> str:
        """One line for the user: about the drive gains (torques from motor currents) or,
        ``from_currents`` False, about the logged torques' scale (torque sensors)."""
        side = "low" if self.scale > 1 else "high"
        if not from_currents:
            return (f"torque scale: the payload of known mass {self.known_mass:.4g} kg weighs "
                    f"{self.found_mass:.4g} +- {self.found_mass_std:.2g} kg with the logged "
                    f"torques: they read {abs(self.percent_off):.3g} % too {side}; multiply "
                    f"them by {self.scale:.4f} +- {self.std:.2g} (the torque sensors' scale) "
                    "and identify the unloaded robot again")
        return (f"drive gains: the payload of known mass {self.known_mass:.4g} kg weighs "
                f"{self.found_mass:.4g} +- {self.found_mass_std:.2g} kg with the given gains: "
                f"they are {abs(self.percent_off):.3g} % too {side}; multiply them by "
                f"{self.scale:.4f} +- {self.std:.2g} (and identify the unloaded robot again)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able fields (``payload.json``'s ``drive_gain_scale``)."""
        return {"scale": self.scale, "std": self.std, "known_mass": self.known_mass,
                "found_mass": self.found_mass, "found_mass_std": self.found_mass_std,
                "percent_off": self.percent_off}


def drive_gain_scale(estimate: PayloadEstimate, known_mass: float) -> GainScale:
    """The common scale of the drive gains (module docstring) from ``estimate`` (made with
    the given gains) and the payload's known mass (kg)."""
    if not (isinstance(known_mass, (int, float)) and math.isfinite(known_mass)
            and known_mass > 0):
        raise InputError(f"known payload mass must be a positive number of kg, got "
                         f"{known_mass}", value=known_mass)
    found, std = float(estimate.payload.mass), float(estimate.mass_std)
    if not estimate.mass_seen:
        raise DataError(f"payload at {estimate.frame}: its mass {found:.3g} +- {std:.2g} kg is "
                        "not seen in the loaded logs, so it cannot scale the drive gains",
                        value=found)
    scale = float(known_mass) / found
    return GainScale(scale, scale * std / found, float(known_mass), found, std)
