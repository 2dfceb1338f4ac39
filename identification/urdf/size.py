"""Is a robot's size plausible in SI units? A URDF in mm (or inches) loads silently as metres.

The rule, on the model at its neutral pose (Pinocchio, every joint of the file):

- a joint or fixed-frame offset above ``MAX_OFFSET`` (10 m): no link of a serial arm is
  that long;
- a reach above ``MAX_REACH`` (20 m): the largest distance of a joint, frame or centre of
  mass from the base; the largest serial arms built reach less (industrial arms 4 m,
  the space station's 17.6 m);
- a link's radius of gyration ``sqrt(I_max / m)`` above ``MAX_GYRATION`` (10 m): each
  principal moment about the centre of mass is at most ``m R^2`` for a body within a
  ball of radius ``R``, so the body would be larger than any link (lengths in mm make
  it 1000 times too large; an inertia in g mm^2 read as kg m^2 too). Only links whose
  mass is not negligible against the robot's (above ``NEGLIGIBLE_MASS`` of the total)
  count: a near-massless placeholder link (a sensor frame of 1e-9 kg given a nominal
  inertia) has a meaningless ratio, and a URDF in other units scales every link alike.

The example-robot-data arms and humanoids stay below a tenth of each threshold (reach
1.5 m, offset 0.9 m, radius of gyration 1.6 m at most).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

MAX_OFFSET = 10.0  # m
MAX_REACH = 20.0  # m
MAX_GYRATION = 10.0  # m
NEGLIGIBLE_MASS = 1e-3  # share of the robot's total mass below which a link says nothing


def size_warning(model: pin.Model, where: str = "URDF") -> str | None:
    """One line naming what is implausibly large for SI units (see the module), or None."""
    links = {}
    for f in model.frames:  # each joint's child link: the first body frame it carries
        if f.type == pin.FrameType.BODY:
            links.setdefault(f.parentJoint, f"link '{f.name}'")
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    offsets = [(float(np.linalg.norm(model.jointPlacements[j].translation)),
                f"joint '{model.names[j]}'") for j in range(1, model.njoints)]
    offsets += [(float(np.linalg.norm(f.placement.translation)), f"frame '{f.name}'")
                for f in model.frames if f.type == pin.FrameType.FIXED_JOINT]
    points = [(float(np.linalg.norm(data.oMf[k].translation)), f"frame '{f.name}'")
              for k, f in enumerate(model.frames)]
    points += [(float(np.linalg.norm(data.oMi[j].act(model.inertias[j].lever))),
                "the centre of mass of "
                + links.get(j, f"joint '{model.names[j]}''s link"))
               for j in range(1, model.njoints)]
    gyration = []
    total = sum(float(model.inertias[j].mass) for j in range(1, model.njoints))
    for j in range(1, model.njoints):
        mass = float(model.inertias[j].mass)
        if mass > NEGLIGIBLE_MASS * total:
            largest = float(np.linalg.eigvalsh(model.inertias[j].inertia)[-1])
            gyration.append((float(np.sqrt(max(largest, 0.0) / mass)),
                             links.get(j, f"joint '{model.names[j]}''s link")))
    found = []
    offset = max(offsets, default=(0.0, ""))
    if offset[0] > MAX_OFFSET:
        found.append(f"{offset[1]} is {offset[0]:.4g} m from its parent (above {MAX_OFFSET:g} m)")
    reach = max(points, default=(0.0, ""))
    if reach[0] > MAX_REACH:
        found.append(f"{reach[1]} is {reach[0]:.4g} m from the base (a reach above "
                     f"{MAX_REACH:g} m)")
    radius = max(gyration, default=(0.0, ""))
    if radius[0] > MAX_GYRATION:
        found.append(f"{radius[1]} has a radius of gyration of {radius[0]:.4g} m (above "
                     f"{MAX_GYRATION:g} m: its inertia is too large for its mass)")
    if not found:
        return None
    return (f"{where}: implausible size for SI units (URDF lengths are m, inertias kg m^2): "
            + "; ".join(found) + ": are the lengths in mm (x 0.001), cm (x 0.01) or inches "
            "(x 0.0254)? The model is used as given")
