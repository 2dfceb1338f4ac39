"""Self-collision and workspace distances of a serial arm, with Pinocchio's coal functions.

A :class:`CollisionChecker` holds the robot's collision geometry (a ``pin.GeometryModel``;
meshes replaced by their convex hulls, which contain them), the obstacles of a workspace
(boxes, spheres, half-spaces in the base frame, from a small JSON file) and the list of
pairs to keep apart:

- every pair of bodies that are not adjacent in the chain (a body is the set of geometry
  objects moved by one joint; the base is body 0), and every moving body against every
  obstacle;
- minus the pairs of the robot's own bodies already in contact at the neutral pose (the
  model's own overlaps, such as the housings of intersecting shoulder axes): they are
  listed in ``excluded`` with their distance, since no motion could keep them apart. An
  obstacle is never dropped for a moving body: one that touches or overlaps the arm at the
  neutral pose stays checked at the full minimum distance (so a trajectory must keep clear
  of it wherever it goes) and is listed in ``obstacle_contacts`` for the caller to warn
  about; only its pairs with the fixed base, which no motion changes, are excluded.

A pair of the robot's own bodies closer than the minimum distance D at the neutral pose
(UR5's upper arm is 1.4 cm from its base there, with the generous meshes of
example-robot-data) gets half its neutral distance as its own threshold instead of D
(``thresholds``; listed in ``reduced``): the rest pose must be allowed, such pairs are
links built close together whose distance changes with the joints between them (UR5's
wrist 1 / wrist 3: 13.5 to 14.3 mm, largest at rest), and they must still never touch.

Distances are signed (negative: penetration depth for convex shapes), in m, computed by
``pin.computeDistances``. The constraint's value along a trajectory (its shortfall, the
largest gap below the thresholds plus a small grid margin) takes the broad phase of
:mod:`.bounds` first, then exact distances coarse to fine along the trajectory, leaving out
the items that rigorous bounds (the broad phase's own, how far a pair's distance can
change between two configurations) show cannot raise it
(:meth:`CollisionChecker._advancing_shortfalls`), and exact distances of earlier
evaluations as bounds of later ones (:class:`.bounds.DistanceMemory`); without the broad
phase,
``pin.computeCollisions`` with a security margin equal to each threshold flags the samples
that get exact distances.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from identification.errors import InputError
from identification.excitation.bounds import SLACK, DistanceBounds, DistanceMemory
from identification.excitation.bounds import supports as bounds_support
from identification.io.json_file import read_json_object

DEFAULT_MIN_DISTANCE = 0.02  # m between any two non-adjacent bodies, and to any obstacle
# m added to every threshold on the (coarse) optimisation grid: between two samples 50 ms
# apart a distance can dip below its sampled values (measured in the benchmark)
DEFAULT_GRID_MARGIN = 0.002
# A pair closer than D at the neutral pose keeps this fraction of its distance there.
REDUCED_FRACTION = 0.5
OBSTACLE_KINDS = ("box", "sphere", "halfspace")
VIOLATION_SCALE_FLOOR = 0.01  # m: a shortfall counts relative to max(D, 1 cm)


# --- obstacles -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Obstacle:
    """A fixed obstacle in the base frame (m).

    ``box``: ``size`` (3 edge lengths), ``position`` (centre), ``rpy`` (rad, fixed axes x-y-z);
    ``sphere``: ``radius``, ``position``; ``halfspace``: the solid ``{x : normal . x <= offset}``
    (``normal`` points into free space, e.g. a floor at z = -0.8: normal (0, 0, 1), offset -0.8).
    """

    name: str
    kind: str
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] | None = None
    offset: float | None = None

    def placement(self) -> pin.SE3:
        """Pose of the shape in the base frame."""
        if self.kind == "halfspace":
            return pin.SE3.Identity()
        return pin.SE3(pin.rpy.rpyToMatrix(*self.rpy), np.array(self.position, dtype=float))

    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        if self.kind == "box":
            return coal.Box(*self.size)
        if self.kind == "sphere":
            return coal.Sphere(self.radius)
        return coal.Halfspace(np.array(self.normal, dtype=float), float(self.offset))

    def distance_to_point(self, point: np.ndarray) -> float:
        """Signed distance (m) of a point in the base frame to the obstacle (an oracle)."""
        p = np.asarray(point, dtype=float)
        if self.kind == "sphere":
            return float(np.linalg.norm(p - np.array(self.position)) - self.radius)
        if self.kind == "halfspace":
            return float(np.dot(self.normal, p) - self.offset)
        local = self.placement().actInv(p)
        half = 0.5 * np.array(self.size)
        outside = np.maximum(np.abs(local) - half, 0.0)
        inside = min(float(np.max(np.abs(local) - half)), 0.0)
        return float(np.linalg.norm(outside)) + inside

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (as read by :func:`load_obstacles`)."""
        out: dict[str, Any] = {"name": self.name, "type": self.kind}
        if self.kind == "box":
            out |= {"size": list(self.size), "position": list(self.position),
                    "rpy": list(self.rpy)}
        elif self.kind == "sphere":
            out |= {"radius": self.radius, "position": list(self.position)}
        else:
            out |= {"normal": list(self.normal), "offset": self.offset}
        return out


def _vector(where: str, entry: dict, key: str, default=None, positive: bool = False):
    if key not in entry:
        if default is None:
            raise ValueError(f"{where}: missing key '{key}'")
        return default
    value = entry[key]
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ValueError(f"{where}: '{key}' must be a list of 3 numbers, got {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"{where}: '{key}' has non-finite values")
    if positive and not all(v > 0 for v in value):
        raise ValueError(f"{where}: '{key}' must be positive (m), got {value}")
    return tuple(float(v) for v in value)


def _number(where: str, entry: dict, key: str, positive: bool = False) -> float:
    if key not in entry:
        raise ValueError(f"{where}: missing key '{key}'")
    value = entry[key]
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{where}: '{key}' must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{where}: '{key}' must be positive (m), got {value}")
    return float(value)


def parse_obstacles(doc: dict[str, Any], source: str = "obstacles") -> list[Obstacle]:
    """Obstacles from ``{"obstacles": [{"type": "box"|"sphere"|"halfspace", ...}, ...]}``."""
    items = doc.get("obstacles", [] if "allowed_pairs" in doc else None)
    if not isinstance(items, list):
        raise ValueError(f"{source}: expected a list under the key 'obstacles'")
    obstacles, names = [], set()
    for index, entry in enumerate(items):
        where = f"{source}: obstacle {index}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: must be an object")
        kind = entry.get("type")
        if kind not in OBSTACLE_KINDS:
            raise ValueError(f"{where}: unknown type {kind!r} (choose from "
                             f"{', '.join(OBSTACLE_KINDS)})")
        name = str(entry.get("name", f"obstacle_{index}"))
        if name in names:
            raise ValueError(f"{where}: duplicate name '{name}'")
        names.add(name)
        where = f"{source}: obstacle '{name}'"
        if kind == "box":
            obstacles.append(Obstacle(name, kind, size=_vector(where, entry, "size", positive=True),
                                      position=_vector(where, entry, "position"),
                                      rpy=_vector(where, entry, "rpy", (0.0, 0.0, 0.0))))
        elif kind == "sphere":
            obstacles.append(Obstacle(name, kind, radius=_number(where, entry, "radius", True),
                                      position=_vector(where, entry, "position")))
        else:
            normal = np.array(_vector(where, entry, "normal"))
            length = float(np.linalg.norm(normal))
            if length <= 1e-12:
                raise ValueError(f"{where}: 'normal' must not be zero")
            offset = _number(where, entry, "offset") / length
            obstacles.append(Obstacle(name, kind, normal=tuple((normal / length).tolist()),
                                      offset=offset))
    return obstacles


def load_obstacles(path: str | os.PathLike) -> list[Obstacle]:
    """Read an obstacle file (JSON, base frame, m); one-line errors naming the file."""
    return parse_obstacles(read_json_object(path, "obstacle file"), str(path))


def parse_allowed_pairs(doc: dict[str, Any], source: str = "obstacles"
                        ) -> list[tuple[str, str]]:
    """The optional ``"allowed_pairs": [["LINK_A", "LINK_B"], ...]`` of an obstacle file:
    pairs the user lets come closer than the minimum distance (not checked)."""
    items = doc.get("allowed_pairs", [])
    if not isinstance(items, list):
        raise InputError(f"{source}: 'allowed_pairs' must be a list of [name, name] pairs",
                         file=source)
    out = []
    for index, entry in enumerate(items):
        if (not isinstance(entry, list) or len(entry) != 2
                or not all(isinstance(x, str) and x.strip() for x in entry)):
            raise InputError(f"{source}: allowed pair {index} must be two names, got "
                             f"{entry!r}", file=source, value=entry)
        out.append((entry[0].strip(), entry[1].strip()))
    return out


def load_allowed_pairs(path: str | os.PathLike) -> list[tuple[str, str]]:
    """The ``allowed_pairs`` of an obstacle file (none when the key is absent)."""
    return parse_allowed_pairs(read_json_object(path, "obstacle file"), str(path))


def parse_pair(text: str) -> tuple[str, str]:
    """``"LINK_A,LINK_B"`` (the command line's ``--allow-pair``) -> (LINK_A, LINK_B)."""
    parts = [x.strip() for x in str(text).split(",")]
    if len(parts) != 2 or not all(parts):
        raise InputError(f"allowed pair '{text}': expected LINK_A,LINK_B", value=text)
    return parts[0], parts[1]


# --- geometry ------------------------------------------------------------------------------
def convex_collision_model(geometry_model: pin.GeometryModel) -> pin.GeometryModel:
    """A copy whose meshes are replaced by their convex hulls (which contain them; GJK on a
    hull is orders of magnitude cheaper than a mesh-to-mesh distance)."""
    out = geometry_model.copy()
    for obj in out.geometryObjects:
        geometry = obj.geometry
        if isinstance(geometry, coal.BVHModelBase):
            geometry.buildConvexHull(True, "Qt")
            if geometry.convex is None:
                raise ValueError(f"collision mesh '{obj.name}': cannot build its convex hull")
            obj.geometry = geometry.convex
    return out


def load_collision_model(model: pin.Model, urdf_path: str | os.PathLike,
                         package_dirs: Sequence[str] = ()) -> pin.GeometryModel:
    """The collision geometry of a URDF for ``model`` (same joints), meshes as convex hulls.

    For a model reduced from the URDF (locked joints), build the geometry with the full
    model and reduce both together instead (``pin.buildReducedModel``).
    """
    try:
        geometry = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.COLLISION,
                                         package_dirs=list(package_dirs))
    except (RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{urdf_path}: cannot load its collision geometry: {first}") from exc
    return convex_collision_model(geometry)


# --- the checker ---------------------------------------------------------------------------
@dataclass
class ClosestApproach:
    """The smallest distance over a set of configurations: where, between what, when."""

    distance: float  # m (negative: penetration)
    pair: tuple[str, str]
    sample: int
    time: float | None = None  # s, when the samples are times

    def to_dict(self) -> dict[str, Any]:
        """JSON-able."""
        return {"distance": self.distance, "pair": list(self.pair), "sample": self.sample,
                "time": self.time}


@dataclass
class CollisionChecker:
    """Pairs to keep ``min_distance`` apart, and distances over batches of configurations."""

    model: pin.Model
    geometry_model: pin.GeometryModel  # robot geometry and obstacles, with the active pairs
    min_distance: float
    obstacles: list[Obstacle] = field(default_factory=list)
    excluded: list[dict[str, Any]] = field(default_factory=list)
    pair_names: list[tuple[str, str]] = field(default_factory=list)
    # obstacles within the minimum distance of a moving body at the neutral pose (kept)
    obstacle_contacts: list[dict[str, Any]] = field(default_factory=list)

    thresholds: np.ndarray | None = None  # m, per pair (D, or less for pairs close at rest)
    reduced: list[dict[str, Any]] = field(default_factory=list)
    grid_margin: float = DEFAULT_GRID_MARGIN  # m, added to the thresholds by ``shortfall``
    # pairs the user allowed to come closer (not checked): {"pair", "reason"} each
    allowed: list[dict[str, Any]] = field(default_factory=list)
    # m per pair: the grid margin each pair gets (None: ``grid_margin`` for every pair;
    # less for a pair whose clearance at the rest pose is smaller: :meth:`fit_margins`)
    pair_margins: np.ndarray | None = None
    # the broad phase (None: every pair at every configuration, with Pinocchio)
    use_bounds: bool = True
    # with the broad phase: keep the exact distances computed, as bounds of later ones
    # (:class:`.bounds.DistanceMemory`; the same values, fewer exact distances)
    use_memory: bool = True

    def __post_init__(self) -> None:
        if self.thresholds is None:
            self.thresholds = np.full(self.n_pairs, self.min_distance)
        self.thresholds = np.asarray(self.thresholds, dtype=float)
        if not (math.isfinite(self.grid_margin) and self.grid_margin >= 0):
            raise ValueError(f"grid margin must be a finite value >= 0 m, got {self.grid_margin}")
        if self.pair_margins is None:
            self.pair_margins = np.full(self.n_pairs, float(self.grid_margin))
        self.pair_margins = np.asarray(self.pair_margins, dtype=float)
        self._grid_thresholds = self.thresholds + self.pair_margins
        self._new_data()

    def fit_margins(self, rest: np.ndarray) -> np.ndarray:
        """Grid margins that the rest pose ``rest`` (rad) keeps: per pair the smaller of
        ``grid_margin`` and half the pair's clearance there (distance minus threshold, when
        positive), so that motions shrunk towards the rest pose meet the grid check; set
        in place and returned (m)."""
        if self.n_pairs == 0:
            return self.pair_margins
        clearance = self.distances(np.asarray(rest, dtype=float)[None])[0] - self.thresholds
        self.pair_margins = np.minimum(self.grid_margin, np.maximum(0.5 * clearance, 0.0))
        self._grid_thresholds = self.thresholds + self.pair_margins
        self._new_data(keep_bounds=True)  # new data (a copy's are shared), the same bounds
        return self.pair_margins

    def _new_data(self, keep_bounds: bool = False) -> None:
        """Pinocchio and geometry data. Three geometry data: one for the margin check of
        :meth:`_shortfall_by_pairs`, whose collision requests carry the grid thresholds
        as security margins and keep GJK's guess from one configuration to the next (2x
        faster along a trajectory; reset at the start of each call, so a trajectory's
        shortfall does not depend on what was computed before); one for the exact
        distances of :meth:`distances`, without a cached guess (with it, a distance
        depended on the configurations computed before, to the GJK tolerance ~1e-6 m,
        so on how a dense grid was split over worker processes); one for the exact
        rounds of the broad phase, the grid thresholds as margins and no cached guess."""
        self.data = self.model.createData()
        self.geometry_data = pin.GeometryData(self.geometry_model)
        for request, margin in zip(self.geometry_data.collisionRequests, self._grid_thresholds,
                                   strict=True):
            request.security_margin = float(margin)
            request.enable_contact = False
        self._guessing_requests = [*self.geometry_data.collisionRequests,
                                   *self.geometry_data.distanceRequests]
        self._initial_guess = [(np.array(r.cached_gjk_guess),
                                np.array(r.cached_support_func_guess))
                               for r in self._guessing_requests]
        self.exact_data = _fixed_guess_data(self.geometry_model)
        # the exact rounds' data: the margin check's security margins, GJK from the fixed
        # default guess (the values of resetting the cached guess before each item, bit
        # for bit, without the four Python assignments that cost more than GJK itself)
        self.round_data = _fixed_guess_data(self.geometry_model, self._grid_thresholds)
        if not (keep_bounds and getattr(self, "bounds", None) is not None):
            self.bounds = None
            if self.use_bounds and self.n_pairs and bounds_support(self.model):
                pairs = [(int(c.first), int(c.second))
                         for c in self.geometry_model.collisionPairs]
                self.bounds = DistanceBounds(self.model, self.geometry_model, pairs)
        self._later, self._looseness = None, None
        if self.bounds is not None:
            # pairs the bounds' steps 2 and 3 do not clear at the neutral pose (built
            # close together): those steps wait until a trajectory falls short by more
            # than their looseness there (distance minus bound), which lowers the level a
            # bound must reach enough for them to clear items; else the exact rounds do
            q0 = pin.neutral(self.model)[None]
            frames, _ = self.bounds.frames(q0)
            limits = self._grid_thresholds + SLACK
            found = self.bounds.item_bounds(frames, np.zeros(self.n_pairs, np.intp),
                                            np.arange(self.n_pairs), limits)
            self._later = found < limits
            self._looseness = np.maximum(self.distances(q0)[0] - found, 0.0)
        self.memory = None  # a new one with new data (a copy's own, never shared)
        if (self.use_memory and self.bounds is not None and self.bounds.levers is not None):
            self.memory = DistanceMemory(self.bounds.levers)

    def forget(self) -> None:
        """Empty the memory of exact distances (the values stay the same; a benchmark
        timing one batch again and again starts each time from nothing)."""
        if self.memory is not None:
            self.memory = DistanceMemory(self.bounds.levers, self.memory.levels,
                                         self.memory.slots, self.memory.max_joints,
                                         self.memory.max_tables)

    def _reset_guesses(self) -> None:
        """GJK's cached guesses of the margin-check data back to their initial values."""
        for request, (guess, support) in zip(self._guessing_requests, self._initial_guess,
                                             strict=True):
            request.cached_gjk_guess = guess
            request.cached_support_func_guess = support

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for key in ("data", "geometry_data", "exact_data", "round_data", "_guessing_requests",
                    "_initial_guess", "bounds", "memory"):  # rebuilt on unpickling (spawned
            # workers; the memory empty)
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._new_data()

    @property
    def n_pairs(self) -> int:
        """Number of pairs checked."""
        return len(self.pair_names)

    @property
    def violation_scale(self) -> float:
        """Length (m) a distance shortfall is divided by in the constraint violation."""
        return max(self.min_distance, VIOLATION_SCALE_FLOOR)

    def distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distance (m) of every pair at every configuration, (T, n_pairs)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((q.shape[0], self.n_pairs))
        model, data, gm, gd = self.model, self.data, self.geometry_model, self.exact_data
        for k in range(q.shape[0]):
            pin.computeDistances(model, data, gm, gd, q[k])
            out[k] = [r.min_distance for r in gd.distanceResults]
        return out

    def min_distances(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per configuration: the smallest distance (m) and the index of its pair, (T,) each."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        dmin = np.empty(q.shape[0])
        which = np.empty(q.shape[0], dtype=int)
        model, data, gm, gd = self.model, self.data, self.geometry_model, self.exact_data
        results = gd.distanceResults
        for k in range(q.shape[0]):
            index = pin.computeDistances(model, data, gm, gd, q[k])
            which[k] = index
            dmin[k] = results[index].min_distance
        return dmin, which

    def closest(self, q: np.ndarray, times: np.ndarray | None = None) -> ClosestApproach:
        """The closest approach over the configurations ``q`` (T, n)."""
        if self.n_pairs == 0:
            return ClosestApproach(math.inf, ("", ""), -1, None)
        dmin, which = self.min_distances(q)
        k = int(np.argmin(dmin))
        return ClosestApproach(float(dmin[k]), self.pair_names[which[k]], k,
                               None if times is None else float(times[k]))

    def shortfalls(self, q: np.ndarray) -> np.ndarray:
        """:meth:`shortfall` of each trajectory of q (P, T, n), (P,) in m. With the broad
        phase (:class:`.bounds.DistanceBounds`) on every configuration at once: exact
        distances only for the (configuration, pair) items the bounds cannot clear, each
        computed alone (so a trajectory's value does not depend on the batch)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            q = q[None]
        if self.n_pairs == 0:
            return np.zeros(q.shape[0])
        if self.bounds is None:
            return np.array([self._shortfall_by_pairs(x) for x in q])
        return self._advancing_shortfalls(q)

    def _advancing_shortfalls(self, q: np.ndarray) -> np.ndarray:
        """:meth:`shortfalls` with the broad phase, then exact distances coarse to fine.

        The bounds (:class:`.bounds.DistanceBounds`, steps 1 to 3) clear most
        (configuration, pair) items (steps 2 and 3 of a pair they do not clear at the
        neutral pose wait for a trajectory whose shortfall found exceeds their looseness
        there). The items left, per group (one pair along one trajectory), get exact
        distances in rounds: first each group's item of least bound, then every f^2-th,
        every f-th item, then the rest, f the cube root of the trajectory's length
        (rounded; 6 for 200 samples: strides falling geometrically from about that length
        to 1, the change bound being worth little beyond a few dozen samples). After the
        first item of each group and after each round, an item is left out when it
        cannot raise its trajectory's shortfall found so far, that is when a lower bound
        of its distance is at or above its threshold minus that shortfall (plus
        :data:`EXACT_SLACK`): its own bound, or the exact distance of its nearest
        computed neighbour on either side minus the most the distance can change
        between the two configurations (:attr:`.bounds.DistanceBounds.levers` times the
        joints' differences; see :meth:`_leave_out`). Every bound is rigorous, so the
        value is the largest gap over every pair and configuration (the brute force's to
        GJK's tolerance): which bounds are used changes what is computed, never the
        value. The memory (:class:`.bounds.DistanceMemory`: the exact distances of
        earlier evaluations, minus the change) adds a bound per item after the groups,
        the ranks and the first items are chosen, so an item it does not close is computed
        in the same round, by the same call, as without it: the same bits with and
        without it, whatever was computed before. (The separating plane along a
        computed neighbour's normal cleared items too, but in numpy each plane cost
        some 1-2 us per item, more than the exact distances it saved once those start
        from a fixed guess without resetting one: measured on UR5 near a clear point,
        2.84x -> 2.56x an evaluation without the constraint when left out.)"""
        count, t = q.shape[0], q.shape[1]
        flat = q.reshape(count * t, -1)
        bounds, thresholds = self.bounds, self._grid_thresholds
        limits = thresholds + SLACK
        frames, first = bounds.frames(flat)
        pair, sample = np.nonzero(first < limits[:, None])  # by pair, then sample
        worst = np.zeros(count)
        if sample.size == 0:
            return worst
        # steps 2 and 3 of the bounds on what step 1 left, each pair on all at once
        # (one pass: clearing some items first by the change from others cost more)
        value = first[pair, sample]  # a lower bound of each item's distance (m)
        rest = np.arange(sample.size)
        rest = rest[~self._later[pair]]  # steps 2 and 3 now for the pairs they clear at rest
        value[rest] = np.maximum(value[rest], bounds.item_bounds(
            frames, sample[rest], pair[rest], limits[pair[rest]]))
        left = (value < limits[pair]) | self._later[pair]
        pair, sample, value = pair[left], sample[left], value[left]
        if sample.size == 0:
            return worst
        exact = np.full(sample.size, np.nan)
        memory = self.memory
        # the memory's bounds (distances computed before, minus the change), of the
        # computed distance (GJK's tolerance on both taken off)
        remembered = (memory.bounds(flat, sample, pair) - EXACT_SLACK if memory is not None
                      else None)
        # a trajectory with few items left gets its margin checks directly (the rounds'
        # own cost would exceed what they save); decided per trajectory, as everything
        # below, so a trajectory's value does not depend on its batch (nor on the memory:
        # decided before it, as is each item's round, so each item computed is computed
        # the same way with and without it)
        few = np.bincount(sample // t, minlength=count)[sample // t] < FEW_ITEMS
        if few.any():
            every = np.flatnonzero(few)
            if remembered is not None:  # at or above its threshold: cannot fall short
                every = every[remembered[every] < thresholds[pair[every]]]
            self._exact_round(flat, sample[every], pair[every], False, exact, every)
            np.maximum.at(worst, sample[every] // t, thresholds[pair[every]] - exact[every])
            if memory is not None:
                memory.store(flat, sample[every], pair[every], exact[every])
            if few.all():
                return np.maximum(worst, 0.0)
            keep = ~few
            pair, sample, value, exact = pair[keep], sample[keep], value[keep], exact[keep]
            if remembered is not None:
                remembered = remembered[keep]
        rounds = _Rounds(pair, sample, t, count)
        # first the item of least bound in each group: most likely the group's closest,
        # it sets the shortfall that lets the bounds clear the others
        least = rounds.least(value)
        if remembered is not None:
            # the memory's bounds join the item's own (after the choice of the first
            # items, which stays the bounds' alone: with the memory, an item is computed
            # in the same round, so the same way, or not at all); an item they put at or
            # above its threshold (plus the slack) cannot make its trajectory fall short
            value = np.maximum(value, remembered)
            rounds.remember(np.flatnonzero(value >= thresholds[pair] + EXACT_SLACK))
            least = least[rounds.open_mask[least]]
        self._exact_round(flat, sample[least], pair[least], True, exact, least)
        np.maximum.at(worst, sample[least] // t, thresholds[pair[least]] - exact[least])
        rounds.take(least)
        pending = self._later[pair].copy()  # items whose steps 2 and 3 wait
        # what the first items' shortfall already leaves out is not picked by the
        # first round (not by the change from them: one per group, far from most of it,
        # it cleared a few per cent of the items for the cost of the bound on all)
        self._leave_out(rounds, worst, value, exact, frames, flat, t, pending, levers=False)
        for stride, pick in rounds:
            self._exact_round(flat, sample[pick], pair[pick], stride > 1, exact, pick)
            gaps = thresholds[pair[pick]] - exact[pick]
            np.maximum.at(worst, sample[pick] // t, gaps)
            rounds.settle(pick, np.ones(pick.size, dtype=bool))
            if stride == 1 or not rounds.open_mask.any():
                break
            self._leave_out(rounds, worst, value, exact, frames, flat, t, pending,
                            remembered=remembered)
        if memory is not None:
            memory.store(flat, sample, pair, exact)
        return np.maximum(worst, 0.0)

    def _leave_out(self, rounds: _Rounds, worst: np.ndarray, value: np.ndarray,
                   exact: np.ndarray, frames: np.ndarray, flat: np.ndarray, t: int,
                   pending: np.ndarray, levers: bool = True,
                   remembered: np.ndarray | None = None) -> None:
        """Close the open items that cannot raise their trajectory's shortfall found
        (``worst``, m), the cheapest bound first: the item's own bound (``value``), its
        computed neighbours' distances minus the most the distance can change
        (:meth:`_advanced`; with ``levers``), then steps 2 and 3 of the bounds for the
        ``pending`` items (pairs they do not clear at rest) once the shortfall exceeds
        their looseness there (into ``value``; once per item, the plane of step 3 only
        where the capsules' bound is below what the item needs now, which only falls as
        the shortfall found grows)."""
        rest = rounds.open()
        need = (self._grid_thresholds[rounds.pair[rest]] - worst[rounds.sample[rest] // t]
                + EXACT_SLACK)
        for way in range(3):
            if rest.size == 0:
                return
            if way == 0:
                found = value[rest]
            elif way == 1:
                if not levers:
                    continue
                found = self._advanced(rounds, rest, exact, flat, remembered)
            else:
                now = pending[rest] & (worst[rounds.sample[rest] // t]
                                       > self._looseness[rounds.pair[rest]])
                if not now.any():
                    return
                items = rest[now]
                pending[items] = False
                value[items] = np.maximum(value[items], self.bounds.item_bounds(
                    frames, rounds.sample[items], rounds.pair[items], need[now]))
                found = value[rest]
            clear = found >= need
            rounds.settle(rest[clear], clear[clear])
            rest, need = rest[~clear], need[~clear]

    def _advanced(self, rounds: _Rounds, rest: np.ndarray, value: np.ndarray,
                  flat: np.ndarray, remembered: np.ndarray | None = None) -> np.ndarray:
        """Lower bounds (m) of the items ``rest`` from the values of their nearest
        computed neighbours (either side, same pair and trajectory) minus the most the
        distance can change between the configurations (-inf without a neighbour)."""
        if self.bounds.levers is None:
            return np.full(rest.size, -np.inf)
        near = np.concatenate(rounds.neighbours(rest))
        items = np.concatenate([rest, rest])
        ok = near >= 0
        items, sources = items[ok], near[ok]
        moved = np.abs(flat[rounds.sample[items]] - flat[rounds.sample[sources]])
        change = np.einsum("ij,ij->i", moved, self.bounds.levers[rounds.pair[items]])
        out = np.full(2 * rest.size, -np.inf)
        # a neighbour the memory closed: its bound (a lower bound minus the change is one)
        known = value[sources]
        if remembered is not None:
            known = np.where(rounds.done[sources], known, remembered[sources])
        out[np.flatnonzero(ok)] = known - change
        return np.maximum(out[:rest.size], out[rest.size:])

    def _exact_round(self, flat: np.ndarray, sample: np.ndarray, pair: np.ndarray,
                     distances: bool, exact: np.ndarray, where: np.ndarray) -> None:
        """Distances (m) of the items (sample, pair) into ``exact[where]``; without
        ``distances`` the margin check first (GJK stops once the pair is proven farther
        than its threshold; such an item gets +inf). GJK starts each from the fixed
        default guess (not from the item before: which items come before depends on
        what the bounds cleared, and that on rounding that can differ between batches;
        from a fixed guess each value is a function of the item alone, so a
        trajectory's shortfall is the same bits in any batch and with any ``jobs``)."""
        if sample.size == 0:
            return
        model, data, gm, gd = self.model, self.data, self.geometry_model, self.round_data
        order = np.lexsort((pair, sample))
        sample, pair, where = sample[order], pair[order], where[order]
        fresh = np.r_[True, sample[1:] != sample[:-1]].tolist()
        values = []
        update, distance, collide = (pin.updateGeometryPlacements, pin.computeDistance,
                                     pin.computeCollision)
        for k, j, new in zip(sample.tolist(), pair.tolist(), fresh, strict=True):
            if new:
                update(model, data, gm, gd, flat[k])
            if distances or collide(gm, gd, j):
                values.append(distance(gm, gd, j).min_distance)
            else:
                values.append(math.inf)
        exact[where] = values

    def extremes(self, q: np.ndarray) -> tuple[tuple[int, int, float], tuple[int, int, float]]:
        """The closest approach and the least clearance over configurations q (T, n):
        ((sample, pair, distance), (sample, pair, distance - threshold)), in m. With the
        broad phase, exact distances only for the items the bounds cannot put above a
        level, raised (x4 from 1 cm) until the best exact value is below it: the same
        answer as every distance, at a fraction of the cost on a dense grid."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if self.bounds is None:
            return _extremes_of(self.distances(q), self.thresholds)
        best: dict[str, tuple[int, int, float]] = {}
        exact: dict[tuple[int, int], float] = {}
        level = EXTREMES_FIRST_LEVEL
        while True:
            for key, limits in (("closest", np.full(self.n_pairs, level)),
                                ("worst", self.thresholds + level)):
                if key in best and best[key][2] < level:
                    continue
                sample, pair = self.bounds.candidates(q, limits)
                found = None
                for k, j in zip(sample.tolist(), pair.tolist(), strict=True):
                    if (k, j) not in exact:
                        exact[(k, j)] = self._exact_distance(q[k], j)
                    value = exact[(k, j)] - (0.0 if key == "closest" else self.thresholds[j])
                    if found is None or value < found[2]:
                        found = (k, j, value)
                if found is not None:
                    best[key] = found
            if all(key in best and best[key][2] < level for key in ("closest", "worst")):
                return best["closest"], best["worst"]
            if level > EXTREMES_LAST_LEVEL:  # every pair far: every distance, once
                return _extremes_of(self.distances(q), self.thresholds)
            level *= 4.0

    def _exact_distance(self, q: np.ndarray, pair: int) -> float:
        """The distance (m) of one pair at one configuration (no cached GJK guess)."""
        model, data, gm, gd = self.model, self.data, self.geometry_model, self.exact_data
        pin.updateGeometryPlacements(model, data, gm, gd, q)
        return float(pin.computeDistance(gm, gd, int(pair)).min_distance)

    def shortfall(self, q: np.ndarray) -> float:
        """Largest ``threshold + grid margin - distance`` over pairs and configurations
        ``q`` (T, n) (m), or 0 when every pair keeps it everywhere (see :meth:`shortfalls`;
        the pair-by-pair path without the broad phase: :meth:`_shortfall_by_pairs`)."""
        return float(self.shortfalls(np.asarray(q, dtype=float)[None])[0])

    def _shortfall_by_pairs(self, q: np.ndarray) -> float:
        """:meth:`shortfall` without the broad phase. Exact distances are computed
        only where the margin check (``pin.computeCollisions``) flags a pair; pairs it
        flags at the first configuration (e.g. those with a reduced threshold, which may
        stay within the margin all along) are left out of the check and get their exact
        distance at every configuration, so that one such pair does not cost the exact
        distances of all the others at every sample."""
        if self.n_pairs == 0:
            return 0.0
        model, data, gm, gd = self.model, self.data, self.geometry_model, self.geometry_data
        results, thresholds = gd.distanceResults, self._grid_thresholds
        self._reset_guesses()
        q = np.atleast_2d(np.asarray(q, dtype=float))
        worst = 0.0
        if not pin.computeCollisions(model, data, gm, gd, q[0], False):
            close: list[int] = []
        else:
            pin.computeDistances(gm, gd)
            worst = max(worst, float((thresholds - np.fromiter(
                (r.min_distance for r in results), float, self.n_pairs)).max()))
            close = [j for j, r in enumerate(gd.collisionResults) if r.isCollision()]
        for j in close:
            gd.deactivateCollisionPair(j)
        try:
            for k in range(1, q.shape[0]):
                if pin.computeCollisions(model, data, gm, gd, q[k], True):
                    pin.computeDistances(gm, gd)  # the active pairs (placements updated)
                    # a left-out pair's entry is stale: a distance already counted, or
                    # the largest float
                    gaps = thresholds - np.fromiter((r.min_distance for r in results), float,
                                                    self.n_pairs)
                    worst = max(worst, float(gaps.max()))
                for j in close:
                    worst = max(worst, thresholds[j] - pin.computeDistance(gm, gd, j).min_distance)
        finally:
            for j in close:
                gd.activateCollisionPair(j)
        return float(worst)

    def clearances(self, q: np.ndarray) -> np.ndarray:
        """Per configuration, the smallest ``distance - threshold`` over the pairs (m)."""
        return (self.distances(q) - self.thresholds).min(axis=1)

    def violation(self, q: np.ndarray) -> float:
        """The constraint violation of a sampled trajectory (shortfall / scale, >= 0)."""
        return self.shortfall(q) / self.violation_scale

    def violations(self, q: np.ndarray) -> np.ndarray:
        """:meth:`violation` of each trajectory of q (P, T, n), (P,)."""
        return self.shortfalls(q) / self.violation_scale

    def describe(self) -> dict[str, Any]:
        """JSON-able summary: minimum distance, pairs checked, pairs excluded and why."""
        return {"min_distance": self.min_distance, "pairs": [list(p) for p in self.pair_names],
                "excluded": self.excluded, "allowed": self.allowed,
                "reduced_thresholds": self.reduced,
                "obstacle_contacts": self.obstacle_contacts,
                "obstacles": [o.to_dict() for o in self.obstacles]}


# m: an item is left out of the exact round when a lower bound of its distance stays this
# much above what would raise the shortfall (twice GJK's tolerance of 1e-6 m: the value of
# an item left out is at most that far above the brute force's of the same item)
EXACT_SLACK = 2e-6
# items: below this many left by the bounds, every one gets its margin check directly (the
# rounds' numpy calls cost about 0.5 ms, some 60 exact distances of a convex hull)
FEW_ITEMS = 64


class _Rounds:
    """The coarse-to-fine rounds over items sorted by (pair, sample): groups are the
    items of one pair in one trajectory; a round takes the open items whose rank in
    their group is a multiple of its stride (each group's last item too), the strides
    f^2, f, 1 with f the cube root of the trajectory's length t (rounded, >= 2)."""

    def __init__(self, pair: np.ndarray, sample: np.ndarray, t: int, count: int) -> None:
        self.pair, self.sample = pair, sample
        group = pair * count + sample // t
        starts = np.r_[0, np.flatnonzero(np.diff(group)) + 1]
        lengths = np.diff(np.r_[starts, group.size])
        self.first = np.repeat(starts, lengths)  # index of the group's first item
        self.end = np.repeat(starts + lengths, lengths)  # one past its last
        self.rank = np.arange(group.size) - self.first
        self.open_mask = np.ones(group.size, dtype=bool)
        self.done = np.zeros(group.size, dtype=bool)  # computed
        self.known = np.zeros(group.size, dtype=bool)  # computed or bounded by the memory
        # from the trajectory's length t, not the batch's longest group: the rounds of a
        # trajectory do not depend on its batch
        factor = max(2, round(float(t) ** (1.0 / 3.0)))
        self.strides = [f for f in (factor * factor, factor) if f < t] + [1]

    def __iter__(self):
        for stride in self.strides:
            last = self.rank == (self.end - self.first - 1)
            pick = np.flatnonzero(self.open_mask & ((self.rank % stride == 0) | last))
            if pick.size == 0:
                continue
            self.done[pick] = True
            self.known[pick] = True
            yield stride, pick
            if not self.open_mask.any():
                return

    def least(self, value: np.ndarray) -> np.ndarray:
        """Per group, the item of least value (the first of equal ones; no sort: the
        groups are contiguous)."""
        starts = np.flatnonzero(self.rank == 0)
        lowest = np.minimum.reduceat(value, starts)
        at = np.flatnonzero(value == lowest[np.cumsum(self.rank == 0) - 1])
        return at[np.r_[True, self.first[at[1:]] != self.first[at[:-1]]]]

    def take(self, items: np.ndarray) -> None:
        """Mark items computed (and closed) outside the rounds."""
        self.done[items] = True
        self.known[items] = True
        self.open_mask[items] = False

    def remember(self, items: np.ndarray) -> None:
        """Close items the memory bounds (neighbours from then on, by their bound)."""
        self.known[items] = True
        self.open_mask[items] = False

    def settle(self, items: np.ndarray, cleared: np.ndarray) -> None:
        """Close the items given (computed ones always; others where ``cleared``)."""
        self.open_mask[items[cleared | self.done[items]]] = False

    def open(self) -> np.ndarray:
        """The items not computed nor cleared yet."""
        return np.flatnonzero(self.open_mask)

    def neighbours(self, items: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest computed (or remembered) item before and after each of ``items``
        in its group (-1: none)."""
        computed = np.flatnonzero(self.known)
        at = np.searchsorted(computed, items)
        before = computed[np.maximum(at - 1, 0)] if computed.size else np.zeros(0, np.intp)
        after = computed[np.minimum(at, computed.size - 1)] if computed.size else before
        if computed.size == 0:
            return np.full(items.size, -1), np.full(items.size, -1)
        before = np.where((at > 0) & (before >= self.first[items]), before, -1)
        after = np.where((at < computed.size) & (after < self.end[items]), after, -1)
        return before, after


EXTREMES_FIRST_LEVEL = 0.01  # m: the first level of :meth:`CollisionChecker.extremes`
EXTREMES_LAST_LEVEL = 2.0  # m: beyond it every distance is computed


def _extremes_of(distances: np.ndarray, thresholds: np.ndarray
                 ) -> tuple[tuple[int, int, float], tuple[int, int, float]]:
    """(sample, pair, value) of the smallest distance and of the least clearance."""
    k, j = (int(i) for i in np.unravel_index(int(np.argmin(distances)), distances.shape))
    clearance = distances - thresholds
    kw, jw = (int(i) for i in np.unravel_index(int(np.argmin(clearance)), clearance.shape))
    return (k, j, float(distances[k, j])), (kw, jw, float(clearance[kw, jw]))


def _fixed_guess_data(geometry_model: pin.GeometryModel,
                      margins: np.ndarray | None = None) -> pin.GeometryData:
    """Geometry data whose GJK starts every query from coal's default guess (no guess
    cached from the query before: each value a function of its configuration and pair
    alone); ``margins`` (m, per pair): the collision requests' security margins."""
    out = pin.GeometryData(geometry_model)
    with warnings.catch_warnings():  # the flag is deprecated, yet on by default
        warnings.simplefilter("ignore", DeprecationWarning)
        for request in (*out.collisionRequests, *out.distanceRequests):
            request.enable_cached_gjk_guess = False
            request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess
    if margins is not None:
        for request, margin in zip(out.collisionRequests, margins, strict=True):
            request.security_margin = float(margin)
            request.enable_contact = False
    return out


def body_of(model: pin.Model, geometry: pin.GeometryObject) -> int:
    """The joint that moves a geometry object (0: the fixed base)."""
    return int(geometry.parentJoint)


def adjacent(model: pin.Model, a: int, b: int) -> bool:
    """True when bodies (joint ids) are the same or one is the other's parent."""
    return a == b or model.parents[a] == b or model.parents[b] == a


def build_collision_checker(
    model: pin.Model,
    geometry_model: pin.GeometryModel,
    *,
    min_distance: float = DEFAULT_MIN_DISTANCE,
    obstacles: Sequence[Obstacle] = (),
    q_neutral: np.ndarray | None = None,
    grid_margin: float = DEFAULT_GRID_MARGIN,
    allowed_pairs: Sequence[Sequence[str]] = (),
    use_bounds: bool = True,
) -> CollisionChecker:
    """Collision pairs of ``geometry_model`` (a robot's collision geometry) plus obstacles.

    Pairs: non-adjacent bodies, and moving bodies against obstacles; pairs of the robot's
    own bodies whose distance at ``q_neutral`` (default ``pin.neutral``) is <= 0 are
    excluded and listed, as are obstacles against the fixed base; obstacles within the
    minimum distance of a moving body there are kept and listed in ``obstacle_contacts``.
    ``allowed_pairs``: (name, name) pairs the user lets come closer, each name a link, a
    geometry or an obstacle (every geometry pair between the two is left out, and listed in
    ``allowed``); InputError naming a name that is none of these. Meshes should already be
    convex (:func:`convex_collision_model`). ``use_bounds``: the broad phase of
    :mod:`.bounds` (the same distances, faster).
    """
    if not (isinstance(min_distance, (int, float)) and math.isfinite(min_distance)
            and min_distance >= 0):
        raise ValueError(f"minimum distance must be a finite value >= 0 m, got {min_distance}")
    gm = geometry_model.copy()
    gm.removeAllCollisionPairs()
    n_robot = gm.ngeoms
    for obstacle in obstacles:
        if any(gm.geometryObjects[i].name == obstacle.name for i in range(gm.ngeoms)):
            raise ValueError(f"obstacle name '{obstacle.name}' is already a robot geometry name")
        obj = pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement(), obstacle.geometry())
        gm.addGeometryObject(obj)
    robot_bodies = [body_of(model, gm.geometryObjects[i]) for i in range(n_robot)]
    candidates: list[tuple[int, int, str]] = []
    for i in range(n_robot):
        for j in range(i + 1, n_robot):
            if not adjacent(model, robot_bodies[i], robot_bodies[j]):
                candidates.append((i, j, "self"))
        for k in range(n_robot, gm.ngeoms):
            candidates.append((i, k, "obstacle"))
    names = [gm.geometryObjects[i].name for i in range(gm.ngeoms)]
    owners = [_owner_names(model, gm.geometryObjects[i]) for i in range(gm.ngeoms)]
    allowed, allowed_rows = _allowed(allowed_pairs, candidates, names, owners)
    candidates = [c for k, c in enumerate(candidates) if k not in allowed_rows]
    for i, j, _ in candidates:
        gm.addCollisionPair(pin.CollisionPair(i, j))
    q0 = pin.neutral(model) if q_neutral is None else np.asarray(q_neutral, dtype=float)
    data, gd = model.createData(), pin.GeometryData(gm)
    pin.computeDistances(model, data, gm, gd, q0)
    neutral = [r.min_distance for r in gd.distanceResults]
    keep, thresholds, excluded, reduced, contacts = [], [], [], [], []
    for (i, j, kind), distance in zip(candidates, neutral, strict=True):
        pair = [names[i], names[j]]
        if kind == "obstacle" and robot_bodies[i] == 0:
            excluded.append({"pair": pair, "distance": float(distance),
                             "reason": "the fixed base does not move relative to obstacles"})
        elif kind == "obstacle":  # never dropped: a trajectory must keep clear of it
            keep.append((i, j))
            thresholds.append(float(min_distance))
            if distance < min_distance:
                contacts.append({"pair": pair, "distance": float(distance),
                                 "min_distance": float(min_distance)})
        elif distance <= 0.0:
            excluded.append({"pair": pair, "distance": float(distance),
                             "reason": "in contact at the neutral pose"})
        else:
            keep.append((i, j))
            threshold = float(min_distance)
            if distance < min_distance:
                threshold = REDUCED_FRACTION * float(distance)
                reduced.append({"pair": pair, "threshold": threshold,
                                "neutral_distance": float(distance),
                                "reason": "closer than the minimum distance at the neutral "
                                "pose: keeps half its distance there"})
            elif distance < min_distance + 2.0 * grid_margin:
                # at the minimum, or just above: the neutral pose keeps twice the grid
                # margin (a rest pose there must keep the grid check, with room to move)
                threshold = max(REDUCED_FRACTION * float(distance),
                                float(distance) - 2.0 * float(grid_margin))
                reduced.append({"pair": pair, "threshold": threshold,
                                "neutral_distance": float(distance),
                                "reason": "within twice the grid margin of the minimum "
                                "distance at the neutral pose: keeps that much clear there"})
            thresholds.append(threshold)
    gm.removeAllCollisionPairs()
    for i, j in keep:
        gm.addCollisionPair(pin.CollisionPair(i, j))
    return CollisionChecker(model=model, geometry_model=gm, min_distance=float(min_distance),
                            obstacles=list(obstacles), excluded=excluded,
                            pair_names=[(names[i], names[j]) for i, j in keep],
                            thresholds=np.array(thresholds), reduced=reduced,
                            grid_margin=float(grid_margin), allowed=allowed,
                            use_bounds=use_bounds, obstacle_contacts=contacts)


def _owner_names(model: pin.Model, geometry: pin.GeometryObject) -> set[str]:
    """The names a geometry answers to in an allowed pair: its own, and its link's."""
    names = {geometry.name}
    frame = int(geometry.parentFrame)
    if 0 < frame < len(model.frames):
        names.add(model.frames[frame].name)
    return names


def _allowed(pairs: Sequence[Sequence[str]], candidates: list[tuple[int, int, str]],
             names: list[str], owners: list[set[str]]) -> tuple[list[dict[str, Any]], set[int]]:
    """The allowed pairs as records, and the rows of ``candidates`` they leave out."""
    known = set().union(*owners) if owners else set()
    records, rows = [], set()
    for entry in pairs:
        if isinstance(entry, str) or len(entry) != 2 or not all(isinstance(x, str) for x in entry):
            raise InputError(f"allowed pair {entry!r}: expected two names (LINK_A,LINK_B)",
                             value=entry)
        first, second = (x.strip() for x in entry)
        for name in (first, second):
            if name not in known:
                links = sorted(known - set(names)) + [n for n in names if n not in known]
                raise InputError(f"allowed pair {first},{second}: '{name}' is not a link, "
                                 f"geometry or obstacle of the robot (links: "
                                 f"{', '.join(links[:40]) or 'none'})", value=name)
        left = [k for k, (i, j, _) in enumerate(candidates)
                if (first in owners[i] and second in owners[j])
                or (second in owners[i] and first in owners[j])]
        rows.update(left)
        records.append({"pair": [first, second],
                        "geometry_pairs": [[names[candidates[k][0]], names[candidates[k][1]]]
                                           for k in left],
                        "reason": "allowed by the user (not checked)" if left else
                        "allowed by the user (not a checked pair: adjacent or the same body)"})
    return records, rows
