"""Plausibility of an identified robot against its prior: masses, centres of mass, total.

Physically consistent is not yet plausible: a link of 249 kg on a 14 kg arm is a rigid
body. Per link the report gives the mass against the prior's (flagged outside
``MASS_RATIO_RANGE``), the centre of mass against the link's extent (flagged when it
lies more than ``COM_MARGIN`` of the extent's diagonal outside it), and the total moving
mass against the prior's (flagged beyond ``TOTAL_MASS_TOLERANCE``). Flags are warnings:
the estimate is still written; the user decides.

A link's extent (joint frame, m) is the box around its collision shapes and the prior's
centre of mass when the link has shapes (``pinocchio.GeometryModel`` objects whose
parent joint is the link's: merged fixed links included), else the box around its
joint placements: the joint's origin, the origins of its child joints, the frames
attached to it (a tool frame, a fixed hand) and the prior's centre of mass with a
sphere of the prior's radius of gyration around it (so a link whose joints coincide,
a wrist, still has a size).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from identification.errors import InputError
from identification.physical.log_cholesky import N_LINK

MASS_RATIO_RANGE = (0.3, 3.0)  # a link's mass against its prior's
TOTAL_MASS_TOLERANCE = 0.25  # relative: the total moving mass against the prior's
COM_MARGIN = 0.1  # of the extent's diagonal: how far outside the extent a CoM may lie


@dataclass(frozen=True)
class LinkExtent:
    """An axis-aligned box in the link's joint frame (m) and what it was made from."""

    lower: np.ndarray
    upper: np.ndarray
    source: str  # "collision shapes" | "joint placements"

    @property
    def diagonal(self) -> float:
        """Length of the box's diagonal (m)."""
        return float(np.linalg.norm(self.upper - self.lower))

    def outside(self, point: np.ndarray) -> float:
        """How far ``point`` lies outside the box (m; 0 inside)."""
        below = np.maximum(self.lower - point, 0.0)
        above = np.maximum(point - self.upper, 0.0)
        return float(np.linalg.norm(below + above))


@dataclass
class LinkPlausibility:
    """One link's plausibility record (SI)."""

    link: int  # 1-based
    joint: str
    mass: float
    prior_mass: float
    mass_ratio: float  # mass / prior_mass (nan: the prior has no mass, not judged)
    com: list[float]
    com_outside: float  # m beyond the extent (0 inside)
    extent_lower: list[float]
    extent_upper: list[float]
    extent_source: str
    flags: list[str] = field(default_factory=list)


@dataclass
class PlausibilityReport:
    """Per-link records, the totals and every flag as one line."""

    links: list[LinkPlausibility]
    total_mass: float
    prior_total_mass: float
    total_mass_error: float  # relative: total / prior total - 1
    flags: list[str]
    mass_ratio_range: tuple[float, float] = MASS_RATIO_RANGE
    total_mass_tolerance: float = TOTAL_MASS_TOLERANCE
    com_margin: float = COM_MARGIN

    @property
    def plausible(self) -> bool:
        """No flag raised."""
        return not self.flags

    @property
    def worst_mass_ratio(self) -> float:
        """The largest ``max(r, 1/r)`` of the links' mass ratios (those judged; nan if none)."""
        ratios = [k.mass_ratio for k in self.links if np.isfinite(k.mass_ratio)]
        return max((max(r, 1.0 / r) for r in ratios), default=float("nan"))

    def to_dict(self) -> dict:
        """JSON-able record (for params.json and the export summary)."""
        out = asdict(self)
        for link in out["links"]:  # not judged: null (JSON has no nan)
            if not np.isfinite(link["mass_ratio"]):
                link["mass_ratio"] = None
        if not np.isfinite(self.total_mass_error):
            out["total_mass_error"] = None
        out["plausible"] = self.plausible
        worst = self.worst_mass_ratio
        out["worst_mass_ratio"] = worst if np.isfinite(worst) else None
        out["mass_ratio_range"] = list(self.mass_ratio_range)
        return out


def _corners(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.array([[(lower, upper)[(i >> a) & 1][a] for a in range(3)] for i in range(8)])


def _collision_boxes(geometry: pin.GeometryModel, joint: int) -> np.ndarray | None:
    """Corners (k, 3) of the local boxes of the joint's collision shapes, in its frame."""
    points = []
    for obj in geometry.geometryObjects:
        if obj.parentJoint != joint:
            continue
        shape = obj.geometry
        shape.computeLocalAABB()
        box = shape.aabb_local
        lower, upper = np.asarray(box.min_, dtype=float), np.asarray(box.max_, dtype=float)
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            continue
        placement = obj.placement
        points.append(_corners(lower, upper) @ placement.rotation.T + placement.translation)
    return np.vstack(points) if points else None


def link_extents(model: pin.Model, theta_prior: np.ndarray,
                 geometry: pin.GeometryModel | None = None) -> list[LinkExtent]:
    """The extent of every moving link (see the module docstring), joint frames."""
    n = model.nv
    out = []
    for joint in range(1, n + 1):
        block = theta_prior[N_LINK * (joint - 1) : N_LINK * joint]
        com = block[1:4] / block[0] if block[0] > 0 else None
        points = _collision_boxes(geometry, joint) if geometry is not None else None
        if points is not None:  # the shapes, and the prior's own CoM (the CAD's placement)
            if com is not None:
                points = np.vstack([points, com])
            out.append(LinkExtent(points.min(axis=0), points.max(axis=0), "collision shapes"))
            continue
        pts = [np.zeros(3)]
        pts += [model.jointPlacements[c].translation.copy() for c in range(1, model.njoints)
                if model.parents[c] == joint]
        pts += [f.placement.translation.copy() for f in model.frames if f.parentJoint == joint]
        if com is not None:
            radius = np.sqrt(max(0.5 * (block[4] + block[6] + block[9]) / block[0]
                                 - com @ com, 0.0))
            pts += [com - radius, com + radius]
        points = np.array(pts)
        out.append(LinkExtent(points.min(axis=0), points.max(axis=0), "joint placements"))
    return out


def masses_plausible(theta: np.ndarray, theta_prior: np.ndarray, n_joints: int) -> bool:
    """Every link's mass within ``MASS_RATIO_RANGE`` of its prior's and the total within
    ``TOTAL_MASS_TOLERANCE`` (the mass flags of ``plausibility_report``; links whose prior
    mass is not positive cannot be judged and are skipped)."""
    masses = np.asarray(theta, dtype=float)[0 : N_LINK * n_joints : N_LINK]
    prior = np.asarray(theta_prior, dtype=float)[0 : N_LINK * n_joints : N_LINK]
    judged = prior > 0
    if not np.any(judged):
        return True
    low, high = MASS_RATIO_RANGE
    ratio = masses[judged] / prior[judged]
    total = float(masses[judged].sum()) / float(prior[judged].sum()) - 1.0
    return bool(np.all((ratio >= low) & (ratio <= high)) and abs(total) <= TOTAL_MASS_TOLERANCE)


def plausibility_report(theta: np.ndarray, theta_prior: np.ndarray, model: pin.Model,
                        geometry: pin.GeometryModel | None = None,
                        joint_names: list[str] | None = None) -> PlausibilityReport:
    """Masses, centres of mass and total of ``theta`` against ``theta_prior`` (full
    vectors whose first ``10 n`` values are the links'; ``model`` gives the kinematics,
    ``geometry`` its collision shapes). Flags name the link, its joint and the values."""
    n = model.nv
    theta = np.asarray(theta, dtype=float).reshape(-1)
    theta_prior = np.asarray(theta_prior, dtype=float).reshape(-1)
    for label, vector in (("theta", theta), ("theta_prior", theta_prior)):
        if vector.size < N_LINK * n or not np.all(np.isfinite(vector[: N_LINK * n])):
            raise InputError(f"{label} must hold {N_LINK * n} finite link parameters first "
                             f"for {n} joints, got {vector.size} values")
    names = joint_names or [model.names[j] for j in range(1, n + 1)]
    extents = link_extents(model, theta_prior, geometry)
    low, high = MASS_RATIO_RANGE
    links, flags = [], []
    for k in range(n):
        block = theta[N_LINK * k : N_LINK * (k + 1)]
        prior_mass = float(theta_prior[N_LINK * k])
        mass = float(block[0])
        ratio = mass / prior_mass if prior_mass > 0 else float("nan")  # nan: not judged
        com = block[1:4] / mass if mass > 0 else np.full(3, np.nan)
        extent = extents[k]
        outside = extent.outside(com) if mass > 0 else float("inf")
        label = f"link {k + 1} ({names[k]})"
        link_flags = []
        if np.isfinite(ratio) and not low <= ratio <= high:
            link_flags.append(f"{label}: mass {mass:.4g} kg is {ratio:.3g}x the prior's "
                              f"{prior_mass:.4g} kg (plausible {low:g}x-{high:g}x)")
        if outside > COM_MARGIN * extent.diagonal:
            link_flags.append(f"{label}: centre of mass {outside:.3g} m outside the link's "
                              f"extent ({extent.source}, diagonal {extent.diagonal:.3g} m)")
        flags += link_flags
        links.append(LinkPlausibility(
            link=k + 1, joint=names[k], mass=mass, prior_mass=prior_mass, mass_ratio=ratio,
            com=[float(v) for v in com], com_outside=outside,
            extent_lower=[float(v) for v in extent.lower],
            extent_upper=[float(v) for v in extent.upper], extent_source=extent.source,
            flags=link_flags))
    total = float(np.sum(theta[0 : N_LINK * n : N_LINK]))
    prior_total = float(np.sum(theta_prior[0 : N_LINK * n : N_LINK]))
    error = total / prior_total - 1.0 if prior_total > 0 else float("nan")  # nan: not judged
    if np.isfinite(error) and abs(error) > TOTAL_MASS_TOLERANCE:
        flags.append(f"total moving mass {total:.4g} kg is {100 * error:+.0f} % from the "
                     f"prior's {prior_total:.4g} kg (plausible within "
                     f"{100 * TOTAL_MASS_TOLERANCE:.0f} %)")
    return PlausibilityReport(links, total, prior_total, error, flags)
