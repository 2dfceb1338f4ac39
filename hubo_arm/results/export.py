"""The export stage's result: the URDF written and the parameters it holds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hubo_arm.results.record import Json, Record, json_field


@dataclass(frozen=True, kw_only=True)
class ExportResult(Record):
    """The identified URDF (``urdf``) and its sidecar (``sidecar``: what a URDF cannot hold)
    made from ``source_urdf`` and the params file ``params``: per link mass (kg), per joint
    viscous (N m s/rad), Coulomb (N m) and offset (N m) friction and rotor inertia
    (kg m^2), the Coulomb smoothing speed (rad/s), which quantities went into the URDF
    (``in_urdf``) and which into the sidecar (``in_sidecar``), the largest relative
    difference of the reloaded URDF's parameters and of the reloaded pair's torques from
    the estimate, the total mass (kg, the payload included), the plausibility record of
    the unloaded estimate against the robot's URDF (``identification.physical.
    plausibility``) and the payload attached (file, frame, joint, mass kg, CoM m; None:
    none). The stage writes a URDF and its sidecar, no result file of its own: ``to_json``
    is what ``pipeline.json`` records."""

    urdf: str
    sidecar: str
    source_urdf: str
    joint_names: tuple[str, ...]
    masses: tuple[float, ...]
    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    offset: tuple[float, ...]
    armature: tuple[float, ...]
    coulomb_speed: float
    in_urdf: tuple[str, ...]
    in_sidecar: tuple[str, ...]
    reload_relative_difference: float
    torque_relative_difference: float
    params: str
    robot: str
    method: str | None
    total_mass: float
    nv: int
    plausibility: Json = json_field(omit_none=True, default=None)
    payload: Json = json_field(omit_none=True, default=None)

    def summary(self) -> dict[str, Any]:
        """What ``pipeline.json`` and ``hubo-arm export --json`` show."""
        return self.to_json()
