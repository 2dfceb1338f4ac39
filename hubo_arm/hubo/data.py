"""The HUBO2+ left upper limb: the one table of numbers the URDF is built from.

Source: ``shared/reference/hubo_arm_data.md`` (CAD export of openHubo's Hubo+
model). Lengths in m, masses in kg, inertia about the CoM in kg m^2 (axes of the
link frame), angles in degrees where marked, velocities in rad/s, torques in N m.
Joints are in physical chain order from the torso outwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinkRow:
    """One joint and the link it moves, as the data sheet gives them."""

    joint: str
    link: str
    description: str
    axis: tuple[float, float, float]
    offset: tuple[float, float, float]  # joint origin in the parent joint frame (m)
    mass: float  # kg
    com: tuple[float, float, float]  # in the link frame (m)
    inertia: tuple[float, float, float, float, float, float]  # Ixx Ixy Ixz Iyy Iyz Izz about CoM
    cad_limits_deg: tuple[float, float]
    paper_limits_deg: tuple[float, float]  # the paper's Table II, mapped to this joint
    velocity: float  # rad/s
    effort: float  # N m


BASE_LINK = "torso"

CHAIN: tuple[LinkRow, ...] = (
    LinkRow("LSP", "Body_LSP", "shoulder pitch", (0, 1, 0), (0.0, 0.1415, 0.0),
            0.646654803406, (0.016720721524, 0.057040679167, 0.000009918731),
            (8.93730666e-4, -1.56483989e-4, 4.98007e-7, 9.30159822e-4, 1.57095e-7, 1.243225119e-3),
            (-170, 170), (-170, 170), 6.48, 35.0),
    LinkRow("LSR", "Body_LSR", "shoulder roll", (1, 0, 0), (0.0269, 0.072, 0.0),
            0.413367772877, (-0.036207973807, -0.000083124345, -0.001266848323),
            (2.69283340e-4, 4.52571e-7, 3.236618e-6, 3.76789510e-4, 9.93935e-7, 3.60354691e-4),
            (-34, 150), (0, 180), 9.42, 35.0),
    LinkRow("LSY", "Body_LSY", "shoulder yaw", (0, 0, 1), (-0.0269, 0.0, -0.0245),
            1.154608561577, (0.004561211264, 0.000031057603, -0.090782377537),
            (3.654788538e-3, 2.054362e-6, 4.18448220e-4, 3.647313707e-3, -3.0964786e-5,
             6.06330376e-4),
            (-170, 170), (-90, 90), 9.42, 25.0),
    LinkRow("LEP", "Body_LEP", "elbow pitch", (0, 1, 0),
            (0.021993590404, -0.018, -0.157504553055),
            0.440940029986, (-0.021734910228, 0.017831394355, -0.061087268246),
            (5.02700471e-4, 3.645865e-6, -1.4138784e-5, 4.94150112e-4, 7.655278e-6, 1.31786442e-4),
            (-133, 14), (-150, 0), 7.85, 25.0),
    LinkRow("LWY", "Body_LWY", "wrist yaw (the paper's elbow yaw)", (0, 0, 1),
            (-0.021993590404, 0.018, -0.111408057359),
            0.537738149550, (-0.001220192079, 0.000635233335, -0.023804318643),
            (6.34569731e-4, -4.62486e-7, 6.206816e-6, 5.63917510e-4, 3.5404433e-5, 3.05422235e-4),
            (-170, 170), (-120, 120), 9.42, 9.0),
    LinkRow("LWP", "Body_LWP", "wrist pitch", (0, 1, 0), (0.0, -0.010, -0.05255),
            0.104392998329, (-0.000258199377, 0.011441986656, -0.046147242821),
            (9.7432742e-5, -5.22155e-7, -1.173170e-6, 1.44494281e-4, 9.492703e-6, 1.22681345e-4),
            (-94, 90), (-90, 90), 9.42, 9.0),
)

# The palm: a box rigidly attached to link 6 (the sheet gives mass and centre only;
# the box size is our choice, a plausible 3 x 8 x 9 cm palm).
PALM_LINK = "Body_palm"
PALM_JOINT = "LWP_palm"
PALM_MASS = 0.06
PALM_CENTER = (0.0, -0.00036, -0.07703)
PALM_SIZE = (0.03, 0.08, 0.09)

# Paper joint order (1 shoulder yaw, 2 shoulder pitch, 3 shoulder roll, 4 elbow pitch,
# 5 elbow yaw, 6 wrist pitch) -> chain index (0-based): paper (1..6) -> chain (3,1,2,4,5,6).
PAPER_TO_CHAIN = (2, 0, 1, 3, 4, 5)

# Gear ratios (hubo-ach): shoulder pitch 145:1, the other arm joints 100:1.
GEAR_RATIOS = (145.0, 100.0, 100.0, 100.0, 100.0, 100.0)


def paper_to_chain(values_in_paper_order) -> np.ndarray:
    """Reorder a per-joint vector (or the last axis of an array) from paper to chain order."""
    values = np.asarray(values_in_paper_order, dtype=float)
    out = np.empty_like(values)
    for paper_index, chain_index in enumerate(PAPER_TO_CHAIN):
        out[..., chain_index] = values[..., paper_index]
    return out


def chain_to_paper(values_in_chain_order) -> np.ndarray:
    """Reorder a per-joint vector (or the last axis of an array) from chain to paper order."""
    values = np.asarray(values_in_chain_order, dtype=float)
    return values[..., list(PAPER_TO_CHAIN)]


def inertia_matrix(row: LinkRow) -> np.ndarray:
    """The 3x3 inertia about the CoM of one link (kg m^2)."""
    ixx, ixy, ixz, iyy, iyz, izz = row.inertia
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def excitation_limits_deg() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table II intersected with the CAD limits, per chain joint (deg)."""
    lower = np.array([max(r.cad_limits_deg[0], r.paper_limits_deg[0]) for r in CHAIN], float)
    upper = np.array([min(r.cad_limits_deg[1], r.paper_limits_deg[1]) for r in CHAIN], float)
    return lower, upper
