"""A prior for the links whose URDF gives no mass (no ``<inertial>``, or a zero mass).

Many URDFs of industrial arms carry kinematics and meshes only. For such a link the
physical estimate's prior (the log-det divergence to the URDF's pseudo-inertia) would pin
the mass at zero and push the data's mass onto its neighbours; with no link massive the
Newton solve does not converge at all. A missing inertial means "unknown", not "zero":
each such link gets a solid box of its extent (``plausibility.link_extents``: its
collision shapes, else its joint placements), every side at least ``MIN_SIDE_FRACTION`` of
its longest (a link is a body, not a segment); a link of no size at all (its joints and
frames coincide) gets a cube of ``EMPTY_LINK_FRACTION`` of the largest link's longest side.
The boxes of links with collision shapes share one density (kg/m^3); those of links
without (a box around joint origins says nothing of the body's volume: a wrist's is a
sliver) share one mass each. Both scales are the ones that, with the other links at the
URDF's values and free friction and rotor inertia, best fit the log (one linear least
squares on the compressed system; a scale the log leaves undetermined or not positive
falls back on the other group's mean mass). The data see the total masses well (gravity),
the boxes give the shape; the estimate then moves both as the data ask.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.errors import DataError
from identification.physical.log_cholesky import N_LINK
from identification.physical.plausibility import link_extents

MIN_SIDE_FRACTION = 0.2  # of a box's longest side: its shortest
EMPTY_LINK_FRACTION = 0.1  # of the largest link's longest side: a link of no size


@dataclass(frozen=True)
class FilledPrior:
    """The prior with a box for every link the URDF gives no mass, and how it was made."""

    theta: np.ndarray  # full prior vector
    links: list[int]  # 1-based links given a box
    density: float | None  # kg/m^3, of the boxes of links with collision shapes (None: none)
    boxes: list[dict]  # per box: link, lower, upper (joint frame, m), source, mass (kg)
    shapeless_mass: float | None = None  # kg, each box of a link without collision shapes

    def summary(self) -> dict:
        """JSON-able record (params.json)."""
        return {"links": list(self.links), "density": self.density,
                "shapeless_mass": self.shapeless_mass, "boxes": self.boxes,
                "rule": "a solid box of each link's extent: one density for the links with "
                        "collision shapes, one mass for those without, fitted to the log"}


def describe(summary: dict) -> str:
    """One sentence from a ``FilledPrior.summary()`` record: the links given a box and the
    scales the log fitted (for stderr and the report)."""
    scales = [f"{summary['density']:.5g} kg/m^3 for those with collision shapes"
              if summary.get("density") is not None else "",
              f"{summary['shapeless_mass']:.5g} kg each for those without"
              if summary.get("shapeless_mass") is not None else ""]
    return (f"the URDF gives no mass for link(s) {', '.join(map(str, summary['links']))}: "
            "their prior is a solid box of each link's extent, "
            f"{', '.join(x for x in scales if x)}, the scales that fit the log best "
            f"({sum(b['mass'] for b in summary['boxes']):.4g} kg in all)")


def massless_links(theta_prior: np.ndarray, n_joints: int) -> list[int]:
    """0-based links whose prior mass is not positive (or not finite)."""
    masses = np.asarray(theta_prior, dtype=float)[0 : N_LINK * n_joints : N_LINK]
    return [k for k, m in enumerate(masses) if not (np.isfinite(m) and m > 0)]


def box_parameters(lower: np.ndarray, upper: np.ndarray, density: float = 1.0) -> np.ndarray:
    """The 10 parameters (about the frame origin) of a solid box between two corners (m)."""
    size = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)
    mass = density * float(np.prod(size))
    a, b, c = size ** 2
    inertia = mass / 12.0 * np.diag([b + c, a + c, a + b])
    centre = 0.5 * (np.asarray(lower, dtype=float) + np.asarray(upper, dtype=float))
    return np.asarray(pin.Inertia(mass, centre, inertia).toDynamicParameters(), dtype=float)


def _boxes(model: pin.Model, geometry: pin.GeometryModel | None, theta_prior: np.ndarray,
           links: list[int]) -> list[tuple[np.ndarray, np.ndarray, str]]:
    extents = link_extents(model, theta_prior, geometry)
    longest = max(float(np.max(e.upper - e.lower)) for e in extents)
    empty = EMPTY_LINK_FRACTION * longest if longest > 0 else 0.1  # 0.1 m: nothing has size
    out = []
    for k in links:
        lower, upper = extents[k].lower.copy(), extents[k].upper.copy()
        side = upper - lower
        floor = MIN_SIDE_FRACTION * float(side.max()) if side.max() > 0 else empty
        grow = np.maximum(floor - side, 0.0)
        out.append((lower - 0.5 * grow, upper + 0.5 * grow, extents[k].source))
    return out


def filled_prior(theta_prior: np.ndarray, n_joints: int, model: pin.Model,
                 geometry: pin.GeometryModel | None, factor: np.ndarray) -> FilledPrior | None:
    """``theta_prior`` with a box (module docstring) for every link whose prior mass is not
    positive, or None when every link has a mass. ``factor``: the compressed system over
    the full columns (``ReducedSystem.physical_factor``; ``||factor [theta; -1]||`` is the
    fit residual). Raises ``DataError`` when the log asks for no positive mass at all."""
    theta_prior = np.asarray(theta_prior, dtype=float).copy()
    links = massless_links(theta_prior, n_joints)
    if not links:
        return None
    boxes = _boxes(model, geometry, theta_prior, links)
    known = theta_prior.copy()
    units = {SHAPED: np.zeros_like(known), SHAPELESS: np.zeros_like(known)}
    for k, (lower, upper, source) in zip(links, boxes, strict=True):
        known[N_LINK * k : N_LINK * (k + 1)] = 0.0
        unit = box_parameters(lower, upper)
        if source != SHAPED:  # one kilogram each
            unit = unit / unit[0]
        units[SHAPED if source == SHAPED else SHAPELESS][N_LINK * k : N_LINK * (k + 1)] = unit
    groups = [g for g in (SHAPED, SHAPELESS) if np.any(units[g])]
    scales = _fitted_scales(factor, known, [units[g] for g in groups], n_joints)
    where = ", ".join(str(k + 1) for k in links)
    if not any(np.isfinite(v) and v > 0 for v in scales):
        raise DataError(f"the URDF gives no mass for link(s) {where} and the log fits no "
                        f"positive mass for them (scales {', '.join(f'{v:.4g}' for v in scales)})"
                        ": give the URDF's inertials", value=float(scales[0]))
    scale = dict(zip(groups, scales, strict=True))
    if len(groups) == 2 and not all(np.isfinite(v) and v > 0 for v in scales):
        scale = _fall_back(scale, units, n_joints)
    theta = known + sum(scale[g] * units[g] for g in groups)
    records = [{"link": k + 1, "lower": [float(v) for v in lower],
                "upper": [float(v) for v in upper], "source": source,
                "mass": float(theta[N_LINK * k])}
               for k, (lower, upper, source) in zip(links, boxes, strict=True)]
    return FilledPrior(theta, [k + 1 for k in links], scale.get(SHAPED), records,
                       scale.get(SHAPELESS))


SHAPED, SHAPELESS = "collision shapes", "joint placements"


def _fitted_scales(factor: np.ndarray, known: np.ndarray, units: list[np.ndarray],
                   n_joints: int) -> np.ndarray:
    """The scales of ``units`` (with friction and rotor inertia free) that best fit."""
    a_theta, f = factor[:, :-1], factor[:, -1]
    extras = np.eye(len(known))[:, N_LINK * n_joints :]
    design = a_theta @ np.column_stack([*units, extras])
    solution = np.linalg.lstsq(design, f - a_theta @ known, rcond=None)[0]
    return solution[: len(units)]


def _fall_back(scale: dict[str, float], units: dict[str, np.ndarray],
               n_joints: int) -> dict[str, float]:
    """A group whose fitted scale is not positive takes the other group's mean link mass."""
    good = SHAPED if np.isfinite(scale[SHAPED]) and scale[SHAPED] > 0 else SHAPELESS
    masses = (scale[good] * units[good])[0 : N_LINK * n_joints : N_LINK]
    mean = float(masses[masses > 0].mean())
    other = SHAPELESS if good == SHAPED else SHAPED
    unit_masses = units[other][0 : N_LINK * n_joints : N_LINK]
    return {good: scale[good], other: mean / float(unit_masses[unit_masses > 0].mean())}
