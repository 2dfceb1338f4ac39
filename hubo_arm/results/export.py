"""The export stage's result: the URDF written and the parameters it holds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hubo_arm.results.record import Record


@dataclass(frozen=True, kw_only=True)
class ExportResult(Record):
    """The identified URDF (``urdf``) made from ``source_urdf`` and the params file
    ``params``: per link mass (kg), per joint viscous (N m s/rad) and Coulomb (N m)
    friction and rotor inertia (kg m^2), the largest relative difference of the reloaded
    URDF's parameters from the estimate, the total mass (kg). The stage writes a URDF, no
    JSON file of its own: ``to_json`` is what ``pipeline.json`` records."""

    urdf: str
    source_urdf: str
    joint_names: tuple[str, ...]
    masses: tuple[float, ...]
    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    armature: tuple[float, ...]
    reload_relative_difference: float
    params: str
    robot: str
    method: str | None
    total_mass: float
    nv: int

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm export --json`` show."""
        return self.to_json()
