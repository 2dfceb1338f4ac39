"""The payload stage's result (``payload.json``): the payload at a frame, its uncertainty,
what the loaded logs saw, the friction re-fit and the drive gains' scale."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hubo_arm.results.record import Json, Record, json_field, not_in_file

Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True, kw_only=True)
class PayloadResult(Record):
    """``payload.json`` (every field in docs/reference/file-formats.md; SI units): the
    robot and the unloaded parameters it was estimated against, the payload at ``frame``
    (mass kg, centre of mass m in ``frame``, inertia about it kg m^2 in ``frame``'s
    axes) with standard deviations, the fields of
    ``identification.payload.fit.PayloadEstimate.to_dict``, the drive gains' scale from a
    known mass (or null), the messages printed, how the logs were read and the inputs
    with their SHA-256; ``path`` the file, ``seconds`` the stage's wall time."""

    robot: str
    joint_names: tuple[str, ...]
    params: str
    params_method: str | None
    data: str | tuple[str, ...]
    frame: str
    joint: str
    mass: float
    com: tuple[float, ...]
    inertia: Matrix
    mass_std: float
    com_std: tuple[float, ...]
    inertia_std: Matrix | None
    mass_seen: bool
    inertia_identified: bool
    point_mass: bool
    inertia_note: str
    inertia_wald: float | None
    inertia_wald_threshold: float
    parameter_names: tuple[str, ...]
    parameters: tuple[float, ...]
    consistent: bool
    projected: bool
    least_squares: Json
    friction: Json
    residual_rms_unloaded: tuple[float, ...]
    residual_rms: tuple[float, ...]
    joint_weights: tuple[float, ...]
    equations_kept: tuple[int, ...]
    n_samples: int
    min_speed: float
    variance_inflation: float
    uncertainty_from: str
    least_squares_noise_std: tuple[float, ...]
    unloaded_fit_rms: tuple[float, ...] | None
    residual_correlation: Json = json_field(omit_none=True, default=None)
    # whether a payload is detectable (mass seen, centre of mass plausible) and why not
    payload_detectable: bool = True
    no_payload_reason: str | None = json_field(omit_none=True, default=None)
    com_distance: float | None = json_field(omit_none=True, default=None)  # m from frame
    com_limit: Json = json_field(omit_none=True, default=None)  # the plausible distance
    drive_gain_scale: Json
    messages: tuple[str, ...]
    cutoff: float | None
    decimate: int | None
    refit_friction: bool
    known_mass: float | None
    import_summary: Json = json_field(key="import")
    inputs: tuple[Json, ...]
    # the versions that wrote the file (hubo_arm.software); None in files written before
    software: dict[str, str] | None = json_field(omit_none=True, default=None)
    # the loaded logs' rows outside the states the unloaded model was identified on
    # (identification/estimation/state_range.py); None: the params file records none
    state_range: Json = json_field(omit_none=True, default=None)
    path: Path | None = not_in_file()
    seconds: float | None = not_in_file(compare=False)

    def check_usable(self, path: str | Path, joint_names: list[str], robot_name: str,
                     without: str) -> None:
        """Raise ``HuboArmError`` unless this payload can be attached to the robot of
        ``joint_names``: it must say a payload is detectable (``without``: how to run the
        stage with none) and be estimated for those joints."""
        from hubo_arm.errors import HuboArmError

        if not self.payload_detectable:
            raise HuboArmError(f"{path}: no payload detectable at {self.frame} "
                               f"({self.no_payload_reason or 'see the file'}): {without}",
                               file=str(path))
        if list(self.joint_names) != list(joint_names):
            raise HuboArmError(f"{path}: the payload was estimated for joints "
                               f"{', '.join(self.joint_names)}; robot {robot_name} has "
                               f"{', '.join(joint_names)}", file=str(path))

    def inertia_values(self) -> tuple[Any, ...]:
        """``(mass, com, inertia)`` as ``identification.payload.inertia.PayloadInertia``
        takes them."""
        return self.mass, list(self.com), [list(row) for row in self.inertia]

    def summary(self) -> dict[str, Any]:
        """What ``hubo-arm payload --json`` shows."""
        return {
            "payload": None if self.path is None else str(self.path),
            "frame": self.frame, "joint": self.joint, "mass": self.mass,
            "mass_std": self.mass_std, "com": list(self.com), "com_std": list(self.com_std),
            "mass_seen": self.mass_seen, "point_mass": self.point_mass,
            "payload_detectable": self.payload_detectable,
            "no_payload_reason": self.no_payload_reason,
            "inertia": [list(row) for row in self.inertia],
            "residual_rms_unloaded": list(self.residual_rms_unloaded),
            "residual_rms": list(self.residual_rms),
            "friction_refitted": self.friction is not None,
            "drive_gain_scale": self.drive_gain_scale, "messages": list(self.messages),
            "seconds": self.seconds,
        }
