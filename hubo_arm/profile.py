"""What a robot needs beyond its URDF: excitation limits, controller gains, presets, the
simulated hand. ``RobotProfile`` is the interface; ``GENERIC`` is what any URDF arm gets, and
``hubo_arm.hubo.profile.HUBO`` is the bundled HUBO arm's.

Every method takes the robot's joint names (chain order) and answers for exactly those
joints: a profile whose numbers cover only the full arm returns ``None`` for a subset, and
the stages then fall back to the generic choice.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hubo_arm.dh import ModifiedDH

DEFAULT_GEAR_RATIO = 100.0  # harmonic drive, for a simulated robot's friction
GENERIC_KD = 10.0  # N m s/rad (then capped for the sampled loop)
GENERIC_LAMBDA = 5.0  # 1/s
DEFAULT_ADAPTATION_GAIN = 1e-6  # the paper's P = 1e-6 I


@dataclass(frozen=True)
class ControlGains:
    """Slotine-Li gains per joint: K_D (N m s/rad), Lambda (1/s), adaptation gain P."""

    kd: np.ndarray
    lam: np.ndarray
    gamma: float
    source: str


@dataclass(frozen=True)
class DesiredSinusoid:
    """A desired joint motion ``q_d = offset + amplitude sin(omega t)`` (rad, rad/s)."""

    offset: np.ndarray
    amplitude: np.ndarray
    omega: float
    label: str


@dataclass(frozen=True)
class FourierPreset:
    """Published Fourier coefficients (eq. 18): ``a``, ``b`` (harmonics x joints, rad/s)."""

    a: np.ndarray
    b: np.ndarray
    omega_f: float  # rad/s
    name: str


def _pick(table: dict[str, float] | None, joints: Sequence[str]) -> np.ndarray | None:
    """The values of ``table`` for ``joints`` in order, or None when one is missing."""
    if table is None or any(j not in table for j in joints):
        return None
    return np.array([table[j] for j in joints], dtype=float)


@dataclass(frozen=True)
class RobotProfile:
    """A robot's numbers beyond its URDF, keyed by joint name (SI units).

    ``full_arm`` lists the joints the whole-arm numbers (gains, presets, D-H table) are for;
    they apply only when the robot has exactly those joints in that order.
    """

    name: str = "generic"
    full_arm: tuple[str, ...] = ()
    excitation_lower: dict[str, float] | None = None  # rad
    excitation_upper: dict[str, float] | None = None  # rad
    gear_ratio: dict[str, float] = field(default_factory=dict)
    gains: dict[str, tuple[float, float]] | None = None  # joint -> (K_D, Lambda)
    adaptation_gain: float = DEFAULT_ADAPTATION_GAIN
    gains_source: str = "generic"
    desired: DesiredSinusoid | None = None  # the full arm's desired control trajectory
    fourier_presets: dict[str, FourierPreset] = field(default_factory=dict)
    dh_table: Callable[[], ModifiedDH] | None = None
    simulated_hand_mass: float = 0.0  # kg: the pipeline's true robot holds this at the tool

    def is_full_arm(self, joints: Sequence[str]) -> bool:
        """True when ``joints`` are exactly the full arm of this profile, in order."""
        return bool(self.full_arm) and tuple(joints) == self.full_arm

    def excitation_limits(self, joints: Sequence[str]) -> tuple[np.ndarray, np.ndarray] | None:
        """Excitation position limits (rad) for ``joints``, or None (use the URDF's)."""
        lower = _pick(self.excitation_lower, joints)
        upper = _pick(self.excitation_upper, joints)
        return None if lower is None or upper is None else (lower, upper)

    def gear_ratios(self, joints: Sequence[str]) -> np.ndarray:
        """Gear ratio per joint (the profile's, else ``DEFAULT_GEAR_RATIO``)."""
        return np.array([self.gear_ratio.get(j, DEFAULT_GEAR_RATIO) for j in joints], float)

    def control_gains(self, joints: Sequence[str]) -> ControlGains:
        """The profile's gains for ``joints`` when it has them for every joint, else the
        generic ones (K_D 10 N m s/rad, Lambda 5 1/s, P 1e-6)."""
        if self.gains is not None and all(j in self.gains for j in joints):
            kd = np.array([self.gains[j][0] for j in joints], float)
            lam = np.array([self.gains[j][1] for j in joints], float)
            return ControlGains(kd, lam, self.adaptation_gain, self.gains_source)
        n = len(joints)
        return ControlGains(np.full(n, GENERIC_KD), np.full(n, GENERIC_LAMBDA),
                            DEFAULT_ADAPTATION_GAIN, "generic")

    def desired_trajectory(self, joints: Sequence[str]) -> DesiredSinusoid | None:
        """The profile's desired control trajectory for the full arm, else None."""
        return self.desired if self.is_full_arm(joints) else None

    def fourier_preset(self, name: str, joints: Sequence[str]) -> FourierPreset | None:
        """A published excitation trajectory for the full arm, else None."""
        return self.fourier_presets.get(name) if self.is_full_arm(joints) else None

    def dh(self, joints: Sequence[str]) -> ModifiedDH | None:
        """The profile's hand-written D-H table for the full arm, else None (derive it)."""
        return self.dh_table() if self.dh_table is not None and self.is_full_arm(joints) else None


GENERIC = RobotProfile()
