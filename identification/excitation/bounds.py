"""Lower bounds of the distances between collision geometries over many configurations at
once: the broad phase of the distance constraint.

Each geometry is enclosed in a capsule (a segment and a radius, in its own frame; exact
for spheres and capsules, fitted around the corners of a box and the vertices of a convex
hull, which the capsule then contains), and its placement is computed for every
configuration by a traced forward-kinematics program (numpy, one ufunc per operation for
all configurations: :mod:`identification.regressor.array_program`). A pair is cleared at a
configuration in three steps, each on what the one before left:

1. the spheres round the two capsules are farther apart than the limit;
2. the capsules are (segment-to-segment distance minus both radii);
3. the separating-plane bound along the direction between the capsules' closest points,
   ``min_b u.b - max_a u.a`` with each shape's exact support function (sphere, capsule,
   cylinder, box, convex hull; the capsule's for other shapes): for convex shapes it is
   never above the signed distance (penetration depth included), and equal to it along the
   best direction.

What is left is returned: the (configuration, pair) items whose distance must be computed
exactly. Every bound is at or below the true signed distance, so a cleared item's distance
is above the limit; the items returned do not depend on how the configurations are batched
(every operation is element-wise). Units: m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from identification.regressor.array_program import Program, Tape, add, cos, mul, sin, sub, total

_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}
_UNALIGNED = {"JointModelRevoluteUnaligned": True, "JointModelPrismaticUnaligned": False}
_CHUNK = 4096  # configurations per run of the program
SLACK = 1e-9  # m: a bound must clear the limit by this much (rounding of the bounds)
_CAPSULE_STEPS = 11  # trial segment ends per side when fitting a capsule round points


@dataclass(frozen=True)
class Capsule:
    """A segment ``start`` - ``end`` and a radius (m), in a geometry's own frame."""

    start: np.ndarray
    end: np.ndarray
    radius: float


def _points(geometry: coal.CollisionGeometry) -> np.ndarray | None:
    """The corners of a box or the vertices of a convex polytope (its own frame), else None."""
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        return signs * half
    if isinstance(geometry, coal.ConvexBase):
        return np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
    return None


def capsule_around(points: np.ndarray) -> Capsule:
    """A capsule containing the points (so their convex hull): axis along their principal
    direction, segment ends chosen among a few trials for the smallest volume, radius the
    largest distance of a point to the segment (inflated by the rounding slack)."""
    points = np.asarray(points, dtype=float)
    centre = points.mean(axis=0)
    spread = points - centre
    if not np.any(spread):
        return Capsule(centre, centre.copy(), SLACK)
    axis = np.linalg.svd(spread, full_matrices=False)[2][0]
    along = spread @ axis
    low, high = float(along.min()), float(along.max())
    best = None
    for first in np.linspace(0.0, 0.5, _CAPSULE_STEPS):
        for last in np.linspace(0.0, 0.5, _CAPSULE_STEPS):
            a, b = low + first * (high - low), high - last * (high - low)
            if b < a:
                continue
            nearest = np.clip(along, a, b)
            radius = float(np.sqrt(np.max(np.sum((spread - nearest[:, None] * axis) ** 2,
                                                 axis=1))))
            volume = math.pi * radius**2 * (b - a) + 4.0 / 3.0 * math.pi * radius**3
            if best is None or volume < best[0]:
                best = (volume, a, b, radius)
    _, a, b, radius = best
    return Capsule(centre + a * axis, centre + b * axis, radius * (1 + 1e-9) + SLACK)


def capsule_of(geometry: coal.CollisionGeometry) -> Capsule:
    """A capsule containing a coal shape (its own frame): exact for a sphere and a capsule,
    the segment of the axis for a cylinder, fitted round a box's corners or a convex
    polytope's vertices, else the sphere of the shape's bounding box; every radius grown
    by the shape's swept-sphere radius."""
    core = _core_capsule(geometry)
    return Capsule(core.start, core.end, core.radius + _swept(geometry))


def _core_capsule(geometry: coal.CollisionGeometry) -> Capsule:
    """:func:`capsule_of` without the swept-sphere radius."""
    if isinstance(geometry, coal.Sphere):
        return Capsule(np.zeros(3), np.zeros(3), float(geometry.radius))
    if isinstance(geometry, (coal.Capsule, coal.Cylinder)):
        half = float(geometry.halfLength)
        return Capsule(np.array([0.0, 0.0, -half]), np.array([0.0, 0.0, half]),
                       float(geometry.radius) * (1 + 1e-12) + SLACK)
    points = _points(geometry)
    if points is not None:
        return capsule_around(points)
    geometry.computeLocalAABB()
    centre = np.asarray(geometry.aabb_center, dtype=float)
    return Capsule(centre, centre.copy(), float(geometry.aabb_radius) + SLACK)


def _joint_axes(model: pin.Model) -> list[tuple[int, pin.SE3, np.ndarray, bool, int]] | None:
    """Per joint (parent, placement, axis, revolute, q index), or None when a joint is not a
    1-DoF revolute or prismatic joint."""
    out = []
    for j in range(1, model.njoints):
        name = model.joints[j].shortname()
        if name in _REVOLUTE or name in _PRISMATIC:
            axis = np.zeros(3)
            axis[_REVOLUTE.get(name, _PRISMATIC.get(name))] = 1.0
            revolute = name in _REVOLUTE
        elif name in _UNALIGNED:
            axis = np.asarray(model.joints[j].extract().axis, dtype=float).copy()
            revolute = _UNALIGNED[name]
        else:
            return None
        if model.nqs[j] != 1 or model.nvs[j] != 1:
            return None
        out.append((int(model.parents[j]), model.jointPlacements[j], axis, revolute,
                    int(model.idx_qs[j])))
    return out


def supports(model: pin.Model) -> bool:
    """Can :class:`DistanceBounds` compute this model's placements (1-DoF revolute and
    prismatic joints only)?"""
    return model.nq == model.nv and _joint_axes(model) is not None


def _matmul(a, b):
    """3 x 3 product of nested tuples of values (floats or program nodes)."""
    return tuple(tuple(total(*(mul(a[i][k], b[k][j]) for k in range(3))) for j in range(3))
                 for i in range(3))


def _apply(r, p, x):
    """``r x + p`` for a rotation and translation of nested tuples and a constant x."""
    return tuple(add(total(*(mul(r[i][k], float(x[k])) for k in range(3))), p[i])
                 for i in range(3))


def _trace(model: pin.Model, frames: list[tuple[int, pin.SE3]],
           ) -> tuple[Tape, list, list]:
    """Program nodes of each frame's rotation and translation in the base frame (a frame:
    its joint and its placement in the joint's frame), from the inputs ``q``."""
    tape = Tape()
    q = tape.inputs("q", model.nq)
    identity = tuple(tuple(1.0 if i == j else 0.0 for j in range(3)) for i in range(3))
    rotations = [identity]
    translations = [(0.0, 0.0, 0.0)]
    for parent, placement, axis, revolute, index in _joint_axes(model):
        rp = tuple(tuple(float(x) for x in row) for row in np.asarray(placement.rotation))
        tp = tuple(float(x) for x in placement.translation)
        if revolute:
            k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                          [-axis[1], axis[0], 0.0]])
            s, c = sin(q[index]), cos(q[index])
            one_minus = sub(1.0, c)
            b, c2 = np.asarray(placement.rotation) @ k, np.asarray(placement.rotation) @ k @ k
            local = tuple(tuple(add(add(rp[i][j], mul(float(b[i, j]), s)),
                                    mul(float(c2[i, j]), one_minus)) for j in range(3))
                          for i in range(3))
            offset = tp
        else:
            local = rp
            moved = np.asarray(placement.rotation) @ axis
            offset = tuple(add(tp[i], mul(float(moved[i]), q[index])) for i in range(3))
        r_parent, p_parent = rotations[parent], translations[parent]
        rotations.append(_matmul(r_parent, local))
        translations.append(tuple(add(total(*(mul(r_parent[i][k], offset[k])
                                               for k in range(3))), p_parent[i])
                                  for i in range(3)))
    frame_rotations, frame_translations = [], []
    for joint, placement in frames:
        rg = tuple(tuple(float(x) for x in row) for row in np.asarray(placement.rotation))
        frame_rotations.append(_matmul(rotations[joint], rg))
        frame_translations.append(_apply(rotations[joint], translations[joint],
                                         placement.translation))
    return tape, frame_rotations, frame_translations


class DistanceBounds:
    """The broad phase of a geometry model's collision pairs (see the module docstring).

    ``pairs``: (geometry index, geometry index) per pair; ``halfspaces``: the geometry
    indices that are coal half-spaces (fixed obstacles), which only step 3 treats (exactly).
    """

    def __init__(self, model: pin.Model, geometry_model: pin.GeometryModel,
                 pairs: list[tuple[int, int]]) -> None:
        if not supports(model):
            raise ValueError("distance bounds need 1-DoF revolute and prismatic joints only")
        self.n_pairs = len(pairs)
        objects = list(geometry_model.geometryObjects)
        self.geometries = [o.geometry for o in objects]
        self.halfspace = np.array([isinstance(g, coal.Halfspace) for g in self.geometries])
        self.capsules = [None if h else capsule_of(g)
                         for g, h in zip(self.geometries, self.halfspace, strict=True)]
        used_now = {int(i) for pair in pairs for i in pair}
        self.supports = {g: SupportMap(self.geometries[g], self.capsules[g])
                         for g in used_now if not self.halfspace[g]}
        self.pairs = np.asarray(pairs, dtype=np.intp).reshape(-1, 2)
        self._pair_list = [(int(a), int(b)) for a, b in self.pairs]
        used = sorted({int(i) for i in self.pairs.ravel()})
        self._slot = {g: k for k, g in enumerate(used)}  # geometry -> frame slot
        frames = [(int(objects[g].parentJoint), objects[g].placement) for g in used]
        tape, rotations, translations = _trace(model, frames)
        outputs: list = []
        middles = []
        for g, rotation, translation in zip(used, rotations, translations, strict=True):
            outputs += [x for row in rotation for x in row] + list(translation)
            cap = self.capsules[g]
            middle = (0.5 * (cap.start + cap.end) if cap is not None else np.zeros(3))
            middles.append(tuple(add(total(*(mul(rotation[i][k], float(middle[k]))
                                              for k in range(3))), translation[i])
                                 for i in range(3)))
        self._n_frame_rows = len(outputs)
        # step 1 in the program: squared distance of the two capsules' middles per pair
        # (a half-space pair gets 0: always passed on)
        for a, b in self.pairs:
            if self.halfspace[a] or self.halfspace[b]:
                outputs.append(0.0)
                continue
            ma, mb = middles[self._slot[int(a)]], middles[self._slot[int(b)]]
            diff = [sub(ma[i], mb[i]) for i in range(3)]
            outputs.append(total(*(mul(d, d) for d in diff)))
        self.program = Program(tape, outputs)
        self.nq = model.nq
        self._reach = np.array([0.0 if self.halfspace[a] or self.halfspace[b] else
                                _half_length(self.capsules[a]) + self.capsules[a].radius
                                + _half_length(self.capsules[b]) + self.capsules[b].radius
                                for a, b in self.pairs])
        self.levers = lever_arms(model, objects, self.capsules, self.pairs)

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows of the program over configurations q (S, nq): (frames (slots, 12, S),
        squared middle distances (pairs, S))."""
        count = q.shape[0]
        rows = np.empty((self.program.n_outputs, count))
        for start in range(0, count, _CHUNK):
            part = slice(start, min(count, start + _CHUNK))
            self.program.run({"q": np.ascontiguousarray(q[part].T)}, list(rows[:, part]))
        frames = rows[:self._n_frame_rows].reshape(-1, 12, count)
        return frames, rows[self._n_frame_rows:]

    def candidates(self, q: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(configuration indices, pair indices) of the items whose distance may be below
        ``limits`` (m, per pair): every other item's distance is at least its limit plus
        :data:`SLACK`. Sorted by configuration, then pair."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        limits = np.asarray(limits, dtype=float) + SLACK
        if self.n_pairs == 0 or q.shape[0] == 0:
            return np.zeros(0, np.intp), np.zeros(0, np.intp)
        frames, middle_sq = self._frames(q)
        sample, pair = self.near(middle_sq, limits)
        order = np.lexsort((pair, sample))
        sample, pair = sample[order], pair[order]
        keep = self.item_bounds(frames, sample, pair, limits[pair]) < limits[pair]
        return sample[keep], pair[keep]

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every geometry's placement at the configurations q (S, nq), and step 1's lower
        bound per (pair, configuration) (pairs, S), m (-inf for a half-space pair)."""
        frames, middle_sq = self._frames(np.atleast_2d(np.asarray(q, dtype=float)))
        with np.errstate(invalid="ignore"):
            first = np.sqrt(middle_sq) - self._reach[:, None]
        first[self._reach == 0.0] = -np.inf
        return frames, first

    def near(self, middle_sq: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step 1: (samples, pairs) of the items whose capsules' spheres are within the
        limits (m, per pair, slack included), sorted by pair then sample."""
        reach = self._reach + limits
        near = middle_sq < (reach * reach)[:, None]  # step 1 (half-space pairs: always)
        near[self._reach == 0.0] = True
        pair, sample = np.nonzero(near)
        return sample, pair

    def item_bounds(self, frames: np.ndarray, sample: np.ndarray, pair: np.ndarray,
                    limits: np.ndarray) -> np.ndarray:
        """Steps 2 and 3 for the items (sample, pair): a lower bound (m) of each item's
        signed distance; the plane of step 3 only where the capsules' bound is below the
        item's limit (m), so a value at or above its limit may be the capsules' alone."""
        values = np.full(sample.size, -np.inf)
        if sample.size == 0:
            return values
        count = frames.shape[2]
        for index, items in self._by_pair(pair):
            a, b = self._pair_list[index]
            if 4 * items.size >= count and np.all(limits[items] == limits[items[0]]):
                every = np.arange(count)  # most samples: on every one, rows as views
                found = self._pair_bounds(frames, a, b, every,
                                          np.full(count, limits[items[0]]))
                values[items] = found[sample[items]]
            else:
                values[items] = self._pair_bounds(frames, a, b, sample[items],
                                                  limits[items])
        return values

    def _by_pair(self, pair: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """(pair index, the positions of its items) of each pair present in ``pair``."""
        order = np.argsort(pair, kind="stable")
        counts = np.bincount(pair, minlength=self.n_pairs)
        ends = np.cumsum(counts).tolist()
        return [(index, order[ends[index] - counts[index]:ends[index]])
                for index in np.flatnonzero(counts).tolist()]

    def _placement(self, frames: np.ndarray, geometry: int, sample: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3, 3, k) and translation (3, k) of a geometry at the samples
        (component-major: each entry a row of k values)."""
        block = frames[self._slot[geometry]]  # (12, S)
        if sample.size != block.shape[1]:  # every sample: views of the rows, no copy
            block = block[:, sample]
        return block[:9].reshape(3, 3, -1), block[9:]

    def _pair_bounds(self, frames, a: int, b: int, sample: np.ndarray, limits: np.ndarray
                     ) -> np.ndarray:
        """Steps 2 and 3 for one pair of geometries at the samples: lower bounds (m)."""
        if self.halfspace[a] or self.halfspace[b]:
            plane, shape = (a, b) if self.halfspace[a] else (b, a)
            r, p = self._placement(frames, shape, sample)
            rh, ph = self._placement(frames, plane, sample)
            half = self.geometries[plane]
            normal = _rotate(rh, np.asarray(half.n, dtype=float))  # solid: normal . x <= d
            offset = float(half.d) + np.sum(normal * ph, axis=0)
            # the shape's lowest point along the normal: minus its support along -normal
            low = -self.supports[shape](r, p, -normal)
            return low - offset - _swept(half)
        ra, pa = self._placement(frames, a, sample)
        rb, pb = self._placement(frames, b, sample)
        ca, cb = self.capsules[a], self.capsules[b]
        on_a, on_b = closest_points(_world(ra, pa, ca.start), _world(ra, pa, ca.end),
                                    _world(rb, pb, cb.start), _world(rb, pb, cb.end))
        gap = on_b - on_a
        length = np.sqrt(np.sum(gap * gap, axis=0))
        values = length - ca.radius - cb.radius  # step 2
        idx = np.flatnonzero((values < limits) & (length > 0.0))
        if idx.size == 0:
            return values
        u = gap[:, idx] / length[idx]  # from a towards b
        plane = self._plane(a, b, ra[:, :, idx], pa[:, idx], rb[:, :, idx], pb[:, idx], u)
        values[idx] = np.maximum(values[idx], plane)
        return values

    def _plane(self, a: int, b: int, ra, pa, rb, pb, u, exact: bool = False) -> np.ndarray:
        """Step 3: the separating-plane bound along u (from a towards b),
        ``u . (s_b(-u) - s_a(u))`` with each shape's support point (``exact``: every
        vertex of a polytope, not the spread subset). (Improving u by Frank-Wolfe
        iterations cleared more items, but in numpy each one cleared cost more than its
        exact distance: measured on UR5's close pairs.)"""
        return (-self.supports[b](rb, pb, -u, exact) - self.supports[a](ra, pa, u, exact))

    def plane_bounds(self, frames: np.ndarray, sample: np.ndarray, pair: np.ndarray,
                     directions: np.ndarray, origin: np.ndarray | None = None) -> np.ndarray:
        """The separating-plane bound (m) of the items (sample, pair) along given unit
        directions (3, k) of the base frame, from each pair's first geometry to its second
        (every vertex of a polytope): a lower bound of the signed distance for any
        direction, equal to it along the closest points' normal; -inf for a half-space
        pair (its bound of :meth:`item_bounds` is exact). With ``origin`` (samples, k),
        each direction is the one of that sample, carried to the item's sample with the
        first geometry (held in its frame: the motion common to the two leaves it as
        it was relative to them). (Not used by the shortfall's rounds, where it cost
        more than the exact distances it saved; the check of the support functions
        that step 3 uses.)"""
        values = np.full(sample.size, -np.inf)
        for index, items in self._by_pair(pair):
            a, b = self._pair_list[index]
            if not (self.halfspace[a] or self.halfspace[b]):
                ra, pa = self._placement(frames, a, sample[items])
                rb, pb = self._placement(frames, b, sample[items])
                u = directions[:, items]
                if origin is not None:
                    r0, _ = self._placement(frames, a, origin[items])
                    local = r0[0] * u[0] + r0[1] * u[1] + r0[2] * u[2]  # r0^T u
                    u = _rotate(ra, local)
                values[items] = self._plane(a, b, ra, pa, rb, pb, u, exact=True)
        return values


def lever_arms(model: pin.Model, objects: list, capsules: list, pairs: np.ndarray
               ) -> np.ndarray | None:
    """Per pair and joint (pairs, nq), a bound L (m/rad) such that the pair's signed
    distance at two configurations differs by at most ``sum_i L_i |q_i - q'_i|``; None
    when a joint is prismatic (its chain lengths would depend on q).

    Why: change one joint at a time. Turning joint i by an angle t moves the bodies on
    one side of it rigidly about its axis, each point by at most t times its distance
    from the axis; the distance of the pair is the same whether the side holding the
    pair's second geometry turns by t or the side holding its first turns by -t, so L_i
    is the smaller of the two geometries' reaches from the joint: along the chain, the
    lengths of the joint offsets in between plus the geometry's reach from its own joint
    (its capsule's), or the distance from the axis itself when the axis is fixed in the
    geometry's frame (the joint that moves it, or the first joint past a geometry on the
    common body). A signed distance (penetration included, convex shapes) moves by at
    most the largest displacement of the two shapes' points."""
    axes = _joint_axes(model)
    if axes is None or not all(revolute for _, _, _, revolute, _ in axes):
        return None
    parents = [int(p) for p in model.parents]
    offsets = [0.0] + [float(np.linalg.norm(pl.translation)) for _, pl, _, _, _ in axes]
    # axis of joint j (line through the origin of its frame) in its parent's frame
    points = [None] + [np.asarray(pl.translation, dtype=float) for _, pl, _, _, _ in axes]
    directions = [None] + [np.asarray(pl.rotation, dtype=float) @ axis
                           for _, pl, axis, _, _ in axes]
    own = [None] + [axis for _, _, axis, _, _ in axes]  # in the joint's own frame

    def ancestors(joint: int) -> list[int]:
        out = [joint]
        while out[-1] != 0:
            out.append(parents[out[-1]])
        return out

    def ends(g: int) -> tuple[np.ndarray, float] | None:
        """Points in the joint frame and a radius whose balls cover the geometry: a box's
        corners or a polytope's vertices (a distance from a point or a line is convex,
        so largest at a vertex of the hull) with the swept-sphere radius, else the
        capsule's ends and radius."""
        cap = capsules[g]
        if cap is None:
            return None
        placement = objects[g].placement
        geometry = objects[g].geometry
        points = _points(geometry)
        if points is not None:
            moved = points @ np.asarray(placement.rotation).T + placement.translation
            return moved, _swept(geometry) * (1.0 + 1e-9) + SLACK
        return np.array([placement.act(cap.start), placement.act(cap.end)]), cap.radius

    def off_line(g: int, point: np.ndarray, direction: np.ndarray) -> float:
        """Largest distance of the geometry from a line of its joint frame."""
        found = ends(g)
        if found is None:
            return math.inf
        corners, radius = found
        rel = corners - point
        perpendicular = rel - np.outer(rel @ direction, direction)
        return float(np.max(np.linalg.norm(perpendicular, axis=1))) + radius

    def reach(g: int) -> float:
        """Largest distance of the geometry from its joint's origin."""
        return off_line(g, np.zeros(3), np.zeros(3))

    def chain(top: int, joint: int, axis_of: int | None = None) -> float:
        """Bound of the distance between the origins of joint ``top`` and its descendant
        ``joint``; with ``axis_of`` (``top`` or ``joint``), of the distance from that
        joint's axis to the other origin: the offset next to the axis counts only its part
        across the axis (the axis is fixed in the frame it is written in)."""
        lengths, at = [], joint
        while at != top:
            lengths.append((at, offsets[at]))
            at = parents[at]
        total_length = sum(length for _, length in lengths)
        if lengths and axis_of == joint:  # joint's own offset, in its parent's frame
            t = points[joint]
            total_length += across(t, directions[joint]) - offsets[joint]
        elif lengths and axis_of == top:  # the first offset below top, in top's frame
            first = lengths[-1][0]
            t = points[first]
            total_length += across(t, own[top]) - offsets[first]
        return total_length

    def across(t: np.ndarray, direction: np.ndarray) -> float:
        return float(np.linalg.norm(t - (t @ direction) * direction))

    def side(g: int, body: int, joint: int, common: int) -> float:
        """Distance bound of geometry g (on ``body``) from the axis of ``joint``, a joint
        on the other branch below ``common`` (the geometry turning by -t about it)."""
        if body == common and parents[joint] == common:  # the axis is fixed in g's frame
            return off_line(g, points[joint], directions[joint])
        return chain(common, body) + reach(g) + chain(common, joint, axis_of=joint)

    def moving(g: int, body: int, joint: int) -> float:
        """Distance bound of geometry g from the axis of ``joint`` (g's ancestor or own)."""
        if joint == body:
            return off_line(g, np.zeros(3), own[joint])
        return chain(joint, body, axis_of=joint) + reach(g)

    out = np.zeros((len(pairs), model.nq))
    for row, (a, b) in enumerate(pairs):
        bodies = (int(objects[a].parentJoint), int(objects[b].parentJoint))
        up = [ancestors(x) for x in bodies]
        common = next(x for x in up[0] if x in up[1])
        for this, other in ((0, 1), (1, 0)):
            g, h = (a, b) if this == 0 else (b, a)
            for joint in up[this][:up[this].index(common)]:
                arm = min(moving(g, bodies[this], joint), side(h, bodies[other], joint, common))
                out[row, axes[joint - 1][4]] = arm * (1.0 + 1e-9) + SLACK
    return out


def _half_length(capsule: Capsule) -> float:
    return 0.5 * float(np.linalg.norm(capsule.end - capsule.start))


def _world(r: np.ndarray, p: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``r x + p`` per sample for a constant point x, (3, k)."""
    return r[:, 0] * x[0] + r[:, 1] * x[1] + r[:, 2] * x[2] + p


def _rotate(r: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``r x`` per sample for a constant vector x, (3, k)."""
    return r[:, 0] * x[0] + r[:, 1] * x[1] + r[:, 2] * x[2]


class SupportMap:
    """A shape's support function ``h(u) = max_{x in shape} u . x`` (m, base frame) for many
    placements and directions at once: closed forms for a sphere, capsule, cylinder and
    box, the best vertex of a convex polytope (centred, one matrix product), the
    capsule's for other shapes (it contains them). Swept-sphere radii included."""

    def __init__(self, geometry, capsule: Capsule) -> None:
        self.geometry = geometry
        self.capsule = capsule
        self.swept = _swept(geometry)
        self.kind = type(geometry).__name__
        points = _points(geometry)
        if isinstance(geometry, coal.Box):
            self.half = np.asarray(geometry.halfSide, dtype=float)
        elif points is not None:
            self.kind = "points"
            self.centre = points.mean(axis=0)
            # a large polytope: a spread subset of its vertices, and the largest distance
            # of any vertex to that subset added (every vertex is that close to one kept)
            self.points, self.slack = spread_subset(points - self.centre, SUPPORT_POINTS)
            self.every_point = points - self.centre

    def __call__(self, r: np.ndarray, p: np.ndarray, u: np.ndarray, exact: bool = False
                 ) -> np.ndarray:
        """``h(u)`` (k,) of the shape at rotations r (3, 3, k) and translations p (3, k)
        along unit directions u (3, k) of the base frame (``exact``: a polytope's every
        vertex, not the spread subset plus its slack)."""
        local = r[0] * u[0] + r[1] * u[1] + r[2] * u[2]  # r^T u
        offset = np.sum(u * p, axis=0) + self.swept
        g = self.geometry
        if self.kind == "Sphere":
            return offset + float(g.radius)
        if self.kind == "Capsule":
            return offset + float(g.halfLength) * np.abs(local[2]) + float(g.radius)
        if self.kind == "Cylinder":
            radial = np.sqrt(local[0] ** 2 + local[1] ** 2)
            return offset + float(g.halfLength) * np.abs(local[2]) + float(g.radius) * radial
        if self.kind == "Box":
            return offset + self.half @ np.abs(local)
        if self.kind == "points":
            if exact:
                return offset + self.centre @ local + _largest(self.every_point, local)
            return offset + self.slack + self.centre @ local + _largest(self.points, local)
        cap = self.capsule  # contains the shape (its radius holds the swept radius)
        return (offset - self.swept + np.maximum(cap.start @ local, cap.end @ local)
                + cap.radius)


SUPPORT_POINTS = 256  # vertices a polytope's support function looks at, at most
_FEW_DIRECTIONS = 512  # below: the products direction-major (numpy's reduction along
# the first axis of a narrow array costs a call per row)


def _largest(points: np.ndarray, local: np.ndarray) -> np.ndarray:
    """``max_v v . l`` over the rows v of points (N, 3) for each direction of local (3, k)."""
    if local.shape[1] < _FEW_DIRECTIONS:
        return np.max(local.T @ points.T, axis=1)
    return np.max(points @ local, axis=0)


def spread_subset(points: np.ndarray, count: int) -> tuple[np.ndarray, float]:
    """At most ``count`` of the points, each next one the farthest from those chosen
    (the first: the farthest from their mean), and the largest distance (m) of any point
    to the nearest chosen one (0 when all are kept)."""
    points = np.asarray(points, dtype=float)
    if len(points) <= count:
        return points, 0.0
    chosen = [int(np.argmax(np.sum((points - points.mean(axis=0)) ** 2, axis=1)))]
    nearest = np.sum((points - points[chosen[0]]) ** 2, axis=1)
    for _ in range(count - 1):
        chosen.append(int(np.argmax(nearest)))
        nearest = np.minimum(nearest, np.sum((points - points[chosen[-1]]) ** 2, axis=1))
    return points[chosen], float(np.sqrt(nearest.max())) * (1 + 1e-9) + SLACK


def _swept(geometry) -> float:
    """The shape's swept-sphere radius (m; coal inflates a shape by it), 0 if none."""
    getter = getattr(geometry, "getSweptSphereRadius", None)
    return float(getter()) if getter is not None else 0.0


def closest_points(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The closest points of segments p1-q1 and p2-q2 ((3, k) each, component-major;
    degenerate segments allowed), after Ericson, *Real-Time Collision Detection*, 5.1.9."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, axis=0)
    e = np.sum(d2 * d2, axis=0)
    f = np.sum(d2 * r, axis=0)
    c = np.sum(d1 * r, axis=0)
    b = np.sum(d1 * d2, axis=0)
    tiny = 1e-30
    long1, long2 = a > tiny, e > tiny
    safe_a, safe_e = np.where(long1, a, 1.0), np.where(long2, e, 1.0)
    denominator = a * e - b * b
    positive = denominator > 0.0
    s = np.where(positive, np.clip((b * f - c * e) / np.where(positive, denominator, 1.0),
                                   0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # a point for a segment: the nearest point of the other
    s = np.where(long2, s, np.clip(-c / safe_a, 0.0, 1.0))
    t = np.where(long2, t, 0.0)
    t = np.where(long1, t, np.clip(f / safe_e, 0.0, 1.0))
    s = np.where(long1, s, 0.0)
    t = np.where(long1 | long2, t, 0.0)
    return p1 + d1 * s, p2 + d2 * t


# --- a memory of exact distances across evaluations ------------------------------------------
MEMORY_JOINTS = 3  # a pair whose distance depends on more joints gets no memory
# m: the cells' sizes, as the most a distance can change across a cell (sum_i L_i h)
MEMORY_LEVELS = (0.002, 0.008)
MEMORY_SLOTS = 4096  # cells kept per pair and level (a direct-mapped table)
MEMORY_TABLES = 64  # pairs with tables, at most (the first that store a distance)
_CELL_RANGE = 1 << 20  # cell indices per joint in a key (clipped: a key is a hint only)


class DistanceMemory:
    """Exact distances computed before, per pair, as lower bounds of later ones.

    A pair's distance depends only on the joints between its two geometries in the chain
    (those of nonzero lever arm: for a fixed obstacle, every joint up to the body), and
    ``|d(q) - d(q')| <= sum_i L_i |q_i - q'_i|`` (:func:`lever_arms`). So a distance d'
    computed at q' bounds the one at any q by ``d' - sum_i L_i |q_i - q'_i|``. For a pair
    of at most :data:`MEMORY_JOINTS` such joints, a table per level of
    :data:`MEMORY_LEVELS` keeps, per cell of those joints quantised at the step
    h = level / sum_i L_i (rad: across a cell the distance changes by at most the level),
    one stored (distance, configuration): the one whose bound over the whole cell is the
    best (its distance minus the change to the cell's centre). An item's bound is the
    best of its cells' entries. Direct-mapped (a cell's slot is a hash of its indices; a
    newer cell replaces an older one in its slot), :data:`MEMORY_SLOTS` cells per level
    for each of at most :data:`MEMORY_TABLES` pairs: bounded (some 0.4 MB a pair).
    Whatever a slot holds, its bound is valid (a stored distance bounds any configuration
    of its pair; the cell only makes it tight), so collisions of the hash and the key's
    clipping cost tightness, never correctness. Units: m, rad.
    """

    def __init__(self, levers: np.ndarray, levels: tuple[float, ...] = MEMORY_LEVELS,
                 slots: int = MEMORY_SLOTS, max_joints: int = MEMORY_JOINTS,
                 max_tables: int = MEMORY_TABLES) -> None:
        self.levers = np.asarray(levers, dtype=float)
        self.levels, self.slots, self.max_tables = tuple(levels), int(slots), int(max_tables)
        self.max_joints = int(max_joints)
        self.joints = [np.flatnonzero(row > 0.0) for row in self.levers]
        self.active = np.array([0 < js.size <= max_joints for js in self.joints], dtype=bool)
        total_levers = np.where(self.active, self.levers.sum(axis=1), 1.0)
        # rad, per level and pair
        self.steps = [np.where(self.active, level / total_levers, np.inf) for level in levels]
        # per pair with tables: per level (keys (slots,), distances (slots,),
        # configurations (slots, joints)); empty slots hold -inf
        self.tables: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}

    def __len__(self) -> int:
        """Cells stored (over every pair and level)."""
        return int(sum(np.count_nonzero(np.isfinite(v)) for tables in self.tables.values()
                       for _, v, _ in tables))

    def _slots(self, step: float, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(keys, slots) of the cells (of side ``step``, rad) of joint values (k, joints)."""
        cells = np.clip(np.floor(joints / step), -_CELL_RANGE // 2,
                        _CELL_RANGE // 2 - 1).astype(np.int64) + _CELL_RANGE // 2
        key = np.zeros(joints.shape[0], dtype=np.uint64)
        for column in range(cells.shape[1]):
            key = key * np.uint64(_CELL_RANGE) + cells[:, column].astype(np.uint64)
        mixed = (key + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)  # wraps: a hash
        return key, ((mixed >> np.uint64(40)) % np.uint64(self.slots)).astype(np.intp)

    def _by_pair(self, pair: np.ndarray, only: dict | None = None):
        """(pair, positions of its items) for each pair with a memory among ``pair``
        (with ``only``: those among its keys)."""
        active = self.active if only is None else np.isin(np.arange(self.active.size),
                                                          list(only))
        mine = np.flatnonzero(active[pair])
        if mine.size == 0:
            return
        order = mine[np.argsort(pair[mine], kind="stable")]
        counts = np.bincount(pair[mine], minlength=self.active.size)
        ends = np.cumsum(counts).tolist()
        for index in np.flatnonzero(counts).tolist():
            yield index, order[ends[index] - counts[index]:ends[index]]

    def bounds(self, q: np.ndarray, sample: np.ndarray, pair: np.ndarray) -> np.ndarray:
        """Lower bounds (m) of the distances of the items (configurations ``q[sample]``,
        q (S, nq); pairs (k,)): the best over the item's cells of the stored distance minus
        the most the distance can change between the two configurations (-inf without
        one). A bound of the true signed distance; of a computed one (GJK's tolerance,
        1e-6 m, on both) less 2e-6 m (the caller's slack)."""
        out = np.full(pair.size, -np.inf)
        if not self.tables or pair.size == 0:
            return out
        for index, items in self._by_pair(pair, self.tables):
            tables = self.tables[index]
            joints = q[sample[items][:, None], self.joints[index]]
            levers = self.levers[index, self.joints[index]]
            best = np.full(items.size, -np.inf)
            for steps, (_, stored, where) in zip(self.steps, tables, strict=True):
                _, slot = self._slots(steps[index], joints)
                best = np.maximum(best, stored[slot] - np.abs(joints - where[slot]) @ levers)
            out[items] = best
        return out

    def store(self, q: np.ndarray, sample: np.ndarray, pair: np.ndarray,
              distance: np.ndarray) -> None:
        """Keep the distances (m) computed at configurations ``q[sample]`` for pairs (k,)
        (only positive, finite ones: a penetration's depth has EPA's tolerance, and only
        a distance above a threshold clears an item)."""
        keep = np.isfinite(distance) & (distance > 0.0) & self.active[pair]
        if not keep.any():
            return
        sample, pair, distance = sample[keep], pair[keep], distance[keep]
        for index, items in self._by_pair(pair):
            tables = self.tables.get(index)
            if tables is None:
                if len(self.tables) >= self.max_tables:
                    continue
                tables = [(np.zeros(self.slots, dtype=np.uint64), np.full(self.slots, -np.inf),
                           np.zeros((self.slots, self.joints[index].size)))
                          for _ in self.levels]
                self.tables[index] = tables
            joints = q[sample[items][:, None], self.joints[index]]
            levers = self.levers[index, self.joints[index]]
            for steps, (keys, stored, where) in zip(self.steps, tables, strict=True):
                step = steps[index]
                key, slot = self._slots(step, joints)
                centre = (np.floor(joints / step) + 0.5) * step
                # what an entry guarantees over its whole cell, less a constant: its
                # distance minus the change to the cell's centre
                worth = distance[items] - np.abs(joints - centre) @ levers
                held = stored[slot] - np.abs(where[slot] - centre) @ levers
                better = np.flatnonzero((keys[slot] != key) | (worth > held))
                # several items into one slot: the last one wins, so the best last
                better = better[np.argsort(worth[better], kind="stable")]
                at = slot[better]
                keys[at], stored[at], where[at] = key[better], distance[items][better], \
                    joints[better]
