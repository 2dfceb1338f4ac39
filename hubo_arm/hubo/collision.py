"""Collision geometry of the HUBO2+ left arm and torso: one table of simple primitives.

``scripts/build_hubo_urdf.py`` writes these as the URDF's ``<collision>`` elements (the
``<visual>`` elements stay the thin display shapes). Every shape is in its link's frame
(the frame of the joint that moves it; m). Sizes: the lengths between joints are the
data sheet's offsets (``hubo_arm.hubo.data.CHAIN``); the radii are envelopes of the openHubo CAD
links (shoulder housing about 8 cm across, upper arm 8 cm, forearm 7 cm, wrist 6 cm), and
the torso is a box round the chest, between the two shoulder-pitch housings (|y| <= 0.12 m;
the shoulder pitch axes are at |y| = 0.1415 m), plus a sphere for the head. The hand box
covers a 0.25 kg hand with fingers (the palm box of the data sheet is 3 x 8 x 9 cm).
The choices are ours (the CAD gives meshes, not primitives); they err on the large side.
"""

from __future__ import annotations

from dataclasses import dataclass

from hubo_arm.hubo.data import CHAIN


@dataclass(frozen=True)
class Primitive:
    """One collision shape.

    ``cylinder``: from ``start`` to ``end`` (m, link frame) with ``radius``;
    ``sphere``: centre ``start``, ``radius``; ``box``: centre ``start``, edge ``size``
    (axes of the link frame).
    """

    link: str
    kind: str
    start: tuple[float, float, float]
    end: tuple[float, float, float] | None = None
    radius: float | None = None
    size: tuple[float, float, float] | None = None


def _offset(link: str) -> tuple[float, float, float]:
    """Offset of the joint after ``link`` in the frame of ``link`` (m)."""
    names = [row.link for row in CHAIN]
    return CHAIN[names.index(link) + 1].offset


COLLISION_PRIMITIVES: tuple[Primitive, ...] = (
    # torso: chest box (x +-0.10, y +-0.12, z +0.05 .. -0.31) and the head
    Primitive("torso", "box", (0.0, 0.0, -0.13), size=(0.20, 0.24, 0.36)),
    Primitive("torso", "sphere", (0.0, 0.0, 0.22), radius=0.085),
    # link 1 (shoulder pitch housing): along y, from the pitch axis to the shoulder centre
    # (it overlaps the top of the upper arm: the shoulder is one compact assembly, and the
    # pair is excluded as in contact at the neutral pose)
    Primitive("Body_LSP", "cylinder", (0.0, 0.0, 0.0), (0.0, CHAIN[1].offset[1], 0.0),
              radius=0.04),
    # link 2 (shoulder roll): a ball round the shoulder centre (the three axes' meeting point)
    Primitive("Body_LSR", "sphere", (-CHAIN[1].offset[0], 0.0, 0.0), radius=0.045),
    # link 3 (upper arm): shoulder to elbow
    Primitive("Body_LSY", "cylinder", (0.0, 0.0, 0.0), _offset("Body_LSY"), radius=0.04),
    # link 4 (forearm, elbow to wrist yaw), stopping 2 cm short of the wrist yaw joint
    Primitive("Body_LEP", "cylinder", (0.0, 0.0, 0.0),
              (0.8 * _offset("Body_LEP")[0], 0.8 * _offset("Body_LEP")[1],
               _offset("Body_LEP")[2] + 0.02), radius=0.035),
    # link 5 (wrist yaw body): to the wrist pitch axis
    Primitive("Body_LWY", "cylinder", (0.0, 0.0, 0.0), _offset("Body_LWY"), radius=0.03),
    # link 6 (wrist pitch): a ball at the wrist, and the hand (on the palm link)
    Primitive("Body_LWP", "sphere", (0.0, 0.0, 0.0), radius=0.03),
    Primitive("Body_palm", "box", (0.0, 0.0, -0.025), size=(0.04, 0.09, 0.14)),
)


def primitives_of(link: str) -> list[Primitive]:
    """The collision primitives of one link, in table order."""
    return [p for p in COLLISION_PRIMITIVES if p.link == link]
