"""The HUBO arm's profile: Table II excitation limits, the paper's gains and adaptation gain,
its eq. 62 control trajectory and Table III excitation, the D-H table and the simulated hand."""

from __future__ import annotations

import numpy as np

from hubo_arm.hubo import paper
from hubo_arm.hubo.data import CHAIN, GEAR_RATIOS, excitation_limits_deg
from hubo_arm.hubo.dh_table import hubo_dh
from hubo_arm.profile import DesiredSinusoid, FourierPreset, RobotProfile

# The true robot of the pipeline holds a hand the URDF lacks (the CAD fingers are
# placeholders; a 0.2-0.3 kg hand is plausible): a point mass at the palm centre.
SIMULATED_HAND_MASS = 0.25  # kg


def _build() -> RobotProfile:
    joints = tuple(row.joint for row in CHAIN)
    lower, upper = np.radians(excitation_limits_deg()[0]), np.radians(excitation_limits_deg()[1])
    kd, lam = paper.control_gains()
    offset, amplitude, omega = paper.eq62_trajectory()
    a, b = paper.table3_coefficients()
    return RobotProfile(
        name="hubo_arm",
        full_arm=joints,
        excitation_lower=dict(zip(joints, lower.tolist(), strict=True)),
        excitation_upper=dict(zip(joints, upper.tolist(), strict=True)),
        gear_ratio=dict(zip(joints, GEAR_RATIOS, strict=True)),
        gains={j: (float(k), float(lm)) for j, k, lm in zip(joints, kd, lam, strict=True)},
        adaptation_gain=paper.P_GAIN,
        gains_source="paper (section V.D)",
        desired=DesiredSinusoid(offset, amplitude, omega, "paper eq. 62"),
        fourier_presets={"paper-table3": FourierPreset(a, b, paper.TABLE3_OMEGA_F,
                                                       "paper Table III")},
        dh_table=hubo_dh,
        simulated_hand_mass=SIMULATED_HAND_MASS,
    )


HUBO = _build()
