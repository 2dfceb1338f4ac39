"""Numbers from the reference paper, mapped to this project's joint order (chain order).

The paper orders the HUBO joints 1 shoulder yaw, 2 shoulder pitch, 3 shoulder roll,
4 elbow pitch, 5 elbow yaw, 6 wrist pitch; ``data.paper_to_chain`` maps them
to the physical chain order LSP, LSR, LSY, LEP, LWY, LWP.
"""

from __future__ import annotations

import numpy as np

from hubo_arm.hubo.data import paper_to_chain

# Table III: Fourier coefficients a_k, b_k (rad/s), rows k = 1..5, columns paper joints 1..6.
TABLE3_A_PAPER = np.array([
    [0.0809, 0.1578, 0.0747, -3.084e-4, -0.0175, 0.1089],
    [0.1870, -0.1432, -0.1236, 0.2508, 0.3013, 0.0044],
    [-0.0406, -0.1306, 0.3670, 0.0597, -0.0538, 0.1254],
    [-0.1554, -0.1242, 0.0960, 0.3006, 0.0482, 0.0967],
    [-0.0376, -0.0860, 0.1920, -0.1368, 0.0493, -0.1159],
])
TABLE3_B_PAPER = np.array([
    [-0.1426, -0.3889, -0.2593, 0.1383, 0.0924, 0.2347],
    [0.1021, 0.1311, 0.3530, -0.103, -0.0603, 0.1098],
    [0.1690, 0.0790, -0.1844, -0.0430, -0.0339, -0.2097],
    [0.1530, 0.3067, -0.4159, -0.0115, 0.1136, -0.0243],
    [0.3600, 0.1896, -0.2709, -0.1878, 0.2461, 0.1022],
])
TABLE3_HARMONICS = 5
TABLE3_OMEGA_F = 0.2 * np.pi  # rad/s (10 s period)
TABLE3_TARGET_COND = 130.0

# PSO constants (eq. 1-2, constriction factor method) and swarm size (section V.A).
PSO_INERTIA = 0.72894
PSO_COGNITIVE = 1.49618
PSO_SOCIAL = 1.49618
PSO_PARTICLES = 50

# Adaptive control (section V.D), paper order.
KD_PAPER = np.array([22.0, 10.0, 13.0, 13.0, 11.0, 12.0])
LAMBDA_PAPER = np.array([8.0, 30.0, 5.0, 0.1, 13.0, 0.1])
P_GAIN = 1e-6  # adaptation gain P = 1e-6 I_60
EQ62_AMPLITUDE_DEG_PAPER = 0.5 * np.array([180.0, 80.0, 180.0, 150.0, 120.0, 180.0])
EQ62_OFFSET_DEG_PAPER = 0.5 * np.array([0.0, 60.0, 90.0, -45.0, 0.0, 30.0])
EQ62_OMEGA = 5.0  # rad/s


def table3_coefficients() -> tuple[np.ndarray, np.ndarray]:
    """Table III's ``a`` and ``b`` (5 x 6, rad/s) in chain order."""
    return paper_to_chain(TABLE3_A_PAPER), paper_to_chain(TABLE3_B_PAPER)


def control_gains() -> tuple[np.ndarray, np.ndarray]:
    """The paper's K_D (N m s/rad) and Lambda (1/s) diagonals in chain order."""
    return paper_to_chain(KD_PAPER), paper_to_chain(LAMBDA_PAPER)


def eq62_trajectory() -> tuple[np.ndarray, np.ndarray, float]:
    """Eq. 62 in chain order: offset (rad), amplitude (rad), omega (rad/s)."""
    offset = np.radians(paper_to_chain(EQ62_OFFSET_DEG_PAPER))
    amplitude = np.radians(paper_to_chain(EQ62_AMPLITUDE_DEG_PAPER))
    return offset, amplitude, EQ62_OMEGA
