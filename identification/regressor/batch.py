"""Joint torque regressor of many samples at once (numpy, vectorised over the samples).

The same matrix as ``pin.computeJointTorqueRegressor`` (columns in Pinocchio's order
``[m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` per link, inertia about the joint frame
origin) for chains and trees of one-degree-of-freedom revolute and prismatic joints, but
for N samples in one pass: the recursion is traced once for the model (constants such as
the axes, the placements and the base's zero velocity folded in) and compiled into a
straight-line program of numpy operations (:mod:`identification.regressor.array_program`), so the
Python overhead is paid once per operation instead of once per sample.

Method (Featherstone's notation, everything in each joint's own frame): a forward pass
gives each link's spatial velocity ``(v, w)`` and acceleration ``(a, alpha)`` (gravity as
the base's acceleration); the torque of joint i due to link j's parameters is
``S_i^T iX_j^* Phi_j = (jX_i S_i)^T Phi_j``, with ``Phi_j`` the link's 6 x 10 body
regressor, so each pair (i, j) needs joint i's motion axis carried into frame j (one
motion transform per pair, from j's parent) and its dot products with ``Phi_j``'s
columns, whose structure is known.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from identification.regressor.array_program import Node, Program, Tape, add, cos, mul, neg, sin
from identification.regressor.array_program import sub as _sub
from identification.regressor.array_program import total as _sum

Vector = tuple  # three values, each a float or a Node

_CHUNK = 4096  # samples per run of the program (fewer: more Python overhead per sample)
_REVOLUTE = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
_PRISMATIC = {"JointModelPX": 0, "JointModelPY": 1, "JointModelPZ": 2}
_UNALIGNED = {"JointModelRevoluteUnaligned": True, "JointModelPrismaticUnaligned": False}


def _cross(x: Vector, y: Vector) -> Vector:
    return (_sub(mul(x[1], y[2]), mul(x[2], y[1])),
            _sub(mul(x[2], y[0]), mul(x[0], y[2])),
            _sub(mul(x[0], y[1]), mul(x[1], y[0])))


def _dot(x: Vector, y: Vector):
    return _sum(mul(x[0], y[0]), mul(x[1], y[1]), mul(x[2], y[2]))


def _vadd(x: Vector, y: Vector) -> Vector:
    return (add(x[0], y[0]), add(x[1], y[1]), add(x[2], y[2]))


def _scale(x: Vector, s) -> Vector:
    return (mul(x[0], s), mul(x[1], s), mul(x[2], s))


def _rotate(r: np.ndarray, x: Vector, transpose: bool = False) -> Vector:
    """``r x`` (or ``r^T x``) for a constant rotation ``r``."""
    m = r.T if transpose else r
    return tuple(_sum(*(mul(float(m[i, k]), x[k]) for k in range(3))) for i in range(3))


@dataclass(frozen=True)
class _Joint:
    """One joint: parent (0: the base), placement in the parent (rotation child -> parent,
    translation), motion axis in its own frame, revolute or prismatic, velocity index."""

    parent: int
    rotation: np.ndarray
    translation: Vector
    axis: Vector
    coordinate_axis: int | None  # 0, 1, 2 for x, y, z; None for another axis
    revolute: bool
    index: int


def _joints(model: pin.Model) -> list[_Joint] | None:
    """The model's joints, or None when one is not a 1-DoF revolute or prismatic joint."""
    joints = []
    for j in range(1, model.njoints):
        name = model.joints[j].shortname()
        if name in _REVOLUTE or name in _PRISMATIC:
            coordinate = _REVOLUTE.get(name, _PRISMATIC.get(name))
            axis = np.zeros(3)
            axis[coordinate] = 1.0
            revolute = name in _REVOLUTE
        elif name in _UNALIGNED:
            axis = np.asarray(model.joints[j].extract().axis, dtype=float).copy()
            revolute, coordinate = _UNALIGNED[name], None
        else:
            return None
        if model.nqs[j] != 1 or model.nvs[j] != 1:
            return None
        placement = model.jointPlacements[j]
        joints.append(_Joint(int(model.parents[j]), np.asarray(placement.rotation).copy(),
                             tuple(float(x) for x in placement.translation),
                             tuple(float(x) for x in axis), coordinate, revolute,
                             int(model.idx_vs[j])))
    return joints


class FallbackWarning(RuntimeWarning):
    """A model the batch regressor cannot take: its callers use Pinocchio's regressor one
    sample at a time instead (the same numbers, more Python overhead per sample)."""


_WARNED: set[tuple] = set()  # the models already warned about (name and joint types)


def supports(model: pin.Model) -> bool:
    """Can :class:`BatchRegressor` compute this model's regressor? (Every joint a 1-DoF
    revolute or prismatic joint.) When not, its callers fall back on Pinocchio's
    regressor, one sample at a time: a ``FallbackWarning`` says so, once per model."""
    if model.nq == model.nv and _joints(model) is not None:
        return True
    kinds = tuple(model.joints[j].shortname() for j in range(1, model.njoints))
    if (model.name, kinds) not in _WARNED:
        _WARNED.add((model.name, kinds))
        other = sorted({k for k in kinds if k not in _REVOLUTE and k not in _PRISMATIC
                        and k not in _UNALIGNED} or set(kinds))
        warnings.warn(f"model '{model.name}': the batch regressor takes 1-DoF revolute and "
                      f"prismatic joints only, not {', '.join(other)}; Pinocchio's regressor "
                      "is used one sample at a time (same numbers, slower)",
                      FallbackWarning, stacklevel=2)
    return False


@dataclass(frozen=True)
class _LinkTerms:
    """A link's body regressor ``Phi`` (force = Phi theta) by its structure, from its
    velocity (v, w) and acceleration (a, alpha): the mass column's force ``g = a + w x v``;
    ``K`` with ``s_l . (alpha x h + w x (w x h)) = (K s_l) . h`` (first moments h); and for
    each inertia parameter its torque per unit ``B_k = E_k alpha + w x (E_k w)``."""

    g: Vector
    k: tuple[Vector, Vector, Vector]
    b: tuple[Vector, ...]


def _link_terms(v: Vector, w: Vector, a: Vector, alpha: Vector) -> _LinkTerms:
    wx, wy, wz = w
    ax, ay, az = alpha
    g = _vadd(a, _cross(w, v))
    xx, yy, zz = mul(wx, wx), mul(wy, wy), mul(wz, wz)
    xy, xz, yz = mul(wx, wy), mul(wx, wz), mul(wy, wz)
    k = ((neg(add(yy, zz)), add(xy, az), _sub(xz, ay)),  # [w]x[w]x - [alpha]x
         (_sub(xy, az), neg(add(xx, zz)), add(yz, ax)),
         (add(xz, ay), _sub(yz, ax), neg(add(xx, yy))))
    b = ((ax, xz, neg(xy)),                                # Ixx
         (_sub(ay, xz), add(ax, yz), _sub(xx, yy)),        # Ixy
         (neg(yz), ay, xy),                                # Iyy
         (add(az, xy), _sub(zz, xx), _sub(ax, yz)),        # Ixz
         (_sub(yy, zz), _sub(az, xy), add(ay, xz)),        # Iyz
         (yz, neg(xz), az))                                # Izz
    return _LinkTerms(g, k, b)


def _to_child(joint: _Joint, c, s, x: Vector) -> Vector:
    """``R^T x``: a parent-frame vector in the joint's frame (R = placement * joint)."""
    if not np.array_equal(joint.rotation, np.eye(3)):
        x = _rotate(joint.rotation, x, transpose=True)
    if not joint.revolute:
        return x
    k = joint.coordinate_axis
    if k is not None:  # about a coordinate axis: a plane rotation
        i, j = (k + 1) % 3, (k + 2) % 3
        out = [0.0, 0.0, 0.0]
        out[k] = x[k]
        out[i] = add(mul(c, x[i]), mul(s, x[j]))
        out[j] = _sub(mul(c, x[j]), mul(s, x[i]))
        return tuple(out)
    a = joint.axis  # Rodrigues, transposed: c x - s (a x x) + (1 - c)(a . x) a
    across = _cross(a, x)
    along = mul(_sub(1.0, c), _dot(a, x))
    return tuple(add(_sub(mul(c, x[i]), mul(s, across[i])), mul(along, a[i])) for i in range(3))


def _motion_to_child(joint: _Joint, c, s, offset: Vector, linear: Vector, angular: Vector
                     ) -> tuple[Vector, Vector]:
    """A parent-frame motion vector (linear part at the parent's origin, angular) in the
    joint's frame: ``(R^T (v + w x p), R^T w)``, p = the joint's origin in the parent."""
    shifted = _vadd(linear, _cross(angular, offset))
    return _to_child(joint, c, s, shifted), _to_child(joint, c, s, angular)


def _trace(joints: list[_Joint], base_acceleration: tuple, columns: set[int], q: list[Node],
           qd: list[Node], qdd: list[Node]) -> dict[tuple[int, int], object]:
    """The regressor's entries {(row, standard column): value} of the wanted ``columns``,
    traced (entries not listed are zero)."""
    wanted: list[list[int]] = [[] for _ in range(len(joints) + 1)]
    for column in sorted(columns):
        wanted[column // 10 + 1].append(column)
    chains: list[list[int]] = []  # each joint's ancestors (1-based), itself included
    for j in range(1, len(joints) + 1):
        chain = [j]
        while joints[chain[0] - 1].parent != 0:
            chain.insert(0, joints[chain[0] - 1].parent)
        chains.append(chain)
    zero = (0.0, 0.0, 0.0)
    state: list[tuple[Vector, Vector, Vector, Vector]] = []
    axes: dict[tuple[int, int], tuple[Vector, Vector]] = {}  # joint i's axis in frame j
    values: dict[tuple[int, int], object] = {}
    for j, joint in enumerate(joints, start=1):
        k = joint.index
        offset = joint.translation
        if joint.revolute:
            c, s = cos(q[k]), sin(q[k])
        else:
            c = s = None
            offset = _vadd(offset, _rotate(joint.rotation, _scale(joint.axis, q[k])))
        if joint.parent == 0:
            v, w = zero, zero
            a, alpha = _motion_to_child(joint, c, s, offset, base_acceleration, zero)
        else:
            v_p, w_p, a_p, alpha_p = state[joint.parent - 1]
            v, w = _motion_to_child(joint, c, s, offset, v_p, w_p)
            a, alpha = _motion_to_child(joint, c, s, offset, a_p, alpha_p)
            for i in chains[joint.parent - 1]:
                axes[(i, j)] = _motion_to_child(joint, c, s, offset, *axes[(i, joint.parent)])
        rate = _scale(joint.axis, qd[k])  # S qd, in the joint frame
        if joint.revolute:
            w = _vadd(w, rate)
            a = _vadd(a, _cross(v, rate))
            alpha = _vadd(_vadd(alpha, _cross(w, rate)), _scale(joint.axis, qdd[k]))
            axes[(j, j)] = (zero, joint.axis)
        else:
            v = _vadd(v, rate)
            a = _vadd(_vadd(a, _cross(w, rate)), _scale(joint.axis, qdd[k]))
            axes[(j, j)] = (joint.axis, zero)
        state.append((v, w, a, alpha))
        if wanted[j]:
            terms = _link_terms(v, w, a, alpha)
            for i in chains[j - 1]:
                row = joints[i - 1].index
                for column in wanted[j]:
                    values[(row, column)] = _entry(column % 10, *axes[(i, j)], terms)
    return values


_PROGRAMS: dict[tuple, Program] = {}  # compiled programs by model and outputs
_PROGRAMS_KEPT = 16


def _program(model: pin.Model, spec: tuple) -> Program:
    """The compiled program of ``spec`` for the model (cached by the model's kinematics):
    ``("entries", ((row, column), ...))`` or ``("torques", theta)``."""
    joints = _joints(model)
    if joints is None or model.nq != model.nv:
        raise ValueError("the batch regressor takes 1-DoF revolute and prismatic joints only")
    gravity = tuple(float(x) for x in -np.asarray(model.gravity.linear))
    key = (tuple((j.parent, j.rotation.tobytes(), j.translation, j.axis, j.revolute, j.index)
                 for j in joints), gravity, spec)
    program = _PROGRAMS.get(key)
    if program is None:
        kind, content = spec
        tape = Tape()
        q, qd, qdd = (tape.inputs(name, model.nv) for name in ("q", "qd", "qdd"))
        if kind == "entries":
            values = _trace(joints, gravity, {c for _, c in content}, q, qd, qdd)
            outputs = [values.get(entry, 0.0) for entry in content]
        else:
            theta = content
            values = _trace(joints, gravity, {c for c in range(len(theta)) if theta[c] != 0.0},
                            q, qd, qdd)
            outputs = [_sum(*(mul(value, theta[c]) for (r, c), value in values.items()
                              if r == row)) for row in range(model.nv)]
        program = Program(tape, outputs)
        if len(_PROGRAMS) >= _PROGRAMS_KEPT:
            _PROGRAMS.pop(next(iter(_PROGRAMS)))
        _PROGRAMS[key] = program
    return program


def _run(program: Program, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, rows) -> None:
    """Run ``program`` over samples (N, nv) in chunks; ``rows(part)``: the output rows of
    those samples (arrays of the part's length)."""
    count = q.shape[0]
    for start in range(0, count, _CHUNK):
        part = slice(start, min(count, start + _CHUNK))
        inputs = {name: np.ascontiguousarray(x[part].T)
                  for name, x in (("q", q), ("qd", qd), ("qdd", qdd))}
        program.run(inputs, rows(part))


def _states(model: pin.Model, q, qd, qdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    arrays = tuple(np.asarray(x, dtype=float) for x in (q, qd, qdd))
    for name, x in zip(("q", "qd", "qdd"), arrays, strict=True):
        if x.ndim != 2 or x.shape[1] != model.nv:
            raise ValueError(f"{name} must have shape (N, {model.nv}), got {x.shape}")
    return arrays


class BatchRegressor:
    """``W(q, qd, qdd)`` of N samples at once for a model of 1-DoF revolute and prismatic
    joints (see :func:`supports`), equal to ``pin.computeJointTorqueRegressor`` sample by
    sample to rounding. ``columns``: the standard columns wanted (indices into the
    10 x njoints), in that order; default all. Each sample's numbers come from
    element-wise operations on that sample alone: they do not depend on N."""

    def __init__(self, model: pin.Model, columns: np.ndarray | None = None) -> None:
        n_standard = 10 * (model.njoints - 1)
        self.model = model
        self.nv = model.nv
        self.columns = (np.arange(n_standard) if columns is None
                        else np.asarray(columns, dtype=np.intp))
        if self.columns.size and (self.columns.min() < 0 or self.columns.max() >= n_standard):
            raise ValueError(f"columns must be in [0, {n_standard})")
        entries = tuple((row, int(c)) for row in range(self.nv) for c in self.columns)
        self.program = _program(model, ("entries", entries))

    def __reduce__(self):  # the compiled program is rebuilt, not pickled
        return (BatchRegressor, (self.model, self.columns))

    def compute(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                out: np.ndarray | None = None) -> np.ndarray:
        """Regressor of N samples (q, qd, qdd (N, nv) each, rad or m) as (nv, columns, N):
        ``out[i, c, k]`` is row i, wanted column c of sample k's regressor (N m or N per
        unit of the parameter). ``out`` (that shape) is filled and returned when given."""
        q, qd, qdd = _states(self.model, q, qd, qdd)
        shape = (self.nv, self.columns.size, q.shape[0])
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape:
            raise ValueError(f"out must have shape {shape}, got {out.shape}")
        c = self.columns.size
        _run(self.program, q, qd, qdd,
             lambda part: [out[i, k, part] for i in range(self.nv) for k in range(c)])
        return out


class BatchEntries:
    """Chosen entries ``(row, standard column)`` of the regressor of N samples, each
    written into its own output vector (for example a column of a column-major block)."""

    def __init__(self, model: pin.Model, entries: list[tuple[int, int]]) -> None:
        self.model = model
        self.entries = tuple((int(r), int(c)) for r, c in entries)
        self.program = _program(model, ("entries", self.entries))

    def compute_into(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     outputs: list[np.ndarray]) -> None:
        """``outputs[e][k]`` = entry e of sample k's regressor (N samples, (N, nv) each)."""
        q, qd, qdd = _states(self.model, q, qd, qdd)
        if len(outputs) != len(self.entries):
            raise ValueError(f"{len(self.entries)} outputs needed, got {len(outputs)}")
        _run(self.program, q, qd, qdd, lambda part: [o[part] for o in outputs])


class BatchTorques:
    """Rigid-body torques ``W(q, qd, qdd) theta`` of N samples at once (theta: the
    10 x njoints standard parameters, Pinocchio's order), without forming W."""

    def __init__(self, model: pin.Model, theta: np.ndarray) -> None:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (10 * (model.njoints - 1),):
            raise ValueError(f"theta must have {10 * (model.njoints - 1)} values, "
                             f"got {theta.size}")
        self.model = model
        self.program = _program(model, ("torques", tuple(float(x) for x in theta)))

    def compute(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Torques (N, nv), N m (or N for prismatic joints)."""
        q, qd, qdd = _states(self.model, q, qd, qdd)
        out = np.empty((self.model.nv, q.shape[0]))
        _run(self.program, q, qd, qdd, lambda part: [row[part] for row in out])
        return out.T


def _entry(parameter: int, sl: Vector, sa: Vector, terms: _LinkTerms):
    """``s^T Phi`` for one of a link's 10 parameters, s = (sl, sa) a row's joint axis in the
    link's frame: m -> sl . g; h -> K sl + g x sa; I_k -> sa . B_k."""
    if parameter == 0:
        return _dot(sl, terms.g)
    if parameter <= 3:
        p = parameter - 1
        i, j = (p + 1) % 3, (p + 2) % 3
        g = terms.g
        return _sum(_dot(terms.k[p], sl), mul(g[i], sa[j]), neg(mul(g[j], sa[i])))
    return _dot(sa, terms.b[parameter - 4])


__all__ = ["BatchEntries", "BatchRegressor", "BatchTorques", "FallbackWarning",
           "supports"]
