"""The HUBO arm's modified D-H table, derived from the CAD geometry (docs/design/dh.md).

Frame 0 is the torso frame at the chest centre (x forward, y left, z up). The
lengths come from the joint offsets of ``hubo_arm.hubo.data.CHAIN``:

- ``b1`` chest centre to shoulder centre (where the three shoulder axes meet), 0.2135 m;
- ``b2`` shoulder centre to the elbow axis, 0.1820 m, and ``e`` the elbow's forward offset,
  0.0220 m;
- ``b3`` elbow axis to the wrist centre (where wrist yaw and pitch meet), 0.1640 m;
- ``w`` link 6's frame offset from the wrist centre along the wrist pitch axis, 0.010 m;
  the palm frame (the tool) sits at the palm centre, ``PALM_CENTER`` in link 6's frame.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hubo_arm.dh import DHRow, ModifiedDH
from hubo_arm.hubo.data import CHAIN, PALM_CENTER

HALF_PI = np.pi / 2

B1 = CHAIN[0].offset[1] + CHAIN[1].offset[1]  # LSP and LSR offsets along y
B2 = -(CHAIN[2].offset[2] + CHAIN[3].offset[2])  # LSY and LEP offsets along -z
ELBOW_OFFSET = CHAIN[3].offset[0]  # LEP forward (x) offset
B3 = -(CHAIN[4].offset[2] + CHAIN[5].offset[2])  # LWY and LWP offsets along -z
PALM_OFFSET = -CHAIN[5].offset[1]  # LWP's frame sits this far right (-y) of the wrist centre


def hubo_dh() -> ModifiedDH:
    """The table, rows (a_{i-1}, alpha_{i-1}, d_i, theta_offset_i) in chain order."""
    rows = [
        DHRow(0.0, -HALF_PI, B1, HALF_PI, "LSP"),
        DHRow(0.0, HALF_PI, 0.0, -HALF_PI, "LSR"),
        DHRow(0.0, HALF_PI, -B2, HALF_PI, "LSY"),
        DHRow(ELBOW_OFFSET, -HALF_PI, 0.0, -np.pi, "LEP"),
        DHRow(ELBOW_OFFSET, -HALF_PI, -B3, 0.0, "LWY"),
        DHRow(0.0, HALF_PI, 0.0, 0.0, "LWP"),
    ]
    # Frame 6 at q = 0 has x6 = -x, y6 = z, z6 = y (torso axes); the palm frame keeps the
    # torso's orientation, at the palm centre: link 6's origin (PALM_OFFSET along -z6 from
    # the wrist centre) plus PALM_CENTER (link 6 axes), written in frame 6's axes.
    rotation = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    tool = np.eye(4)
    tool[:3, :3] = rotation
    tool[:3, 3] = rotation @ np.asarray(PALM_CENTER) + [0.0, 0.0, -PALM_OFFSET]
    return ModifiedDH(rows=rows, base=np.eye(4), tool=tool)


def dh_inertias(model: pin.Model, dh: ModifiedDH) -> list[pin.Inertia]:
    """The URDF model's link inertias re-expressed in the D-H link frames."""
    data = model.createData()
    q0 = np.zeros(model.nq)
    pin.forwardKinematics(model, data, q0)
    frames = dh.frames(q0)
    out = []
    for j in range(1, model.njoints):
        dh_in_link = data.oMi[j].inverse() * pin.SE3(frames[j][:3, :3], frames[j][:3, 3])
        out.append(dh_in_link.actInv(model.inertias[j]))
    return out
