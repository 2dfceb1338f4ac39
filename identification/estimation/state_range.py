"""The joint states an estimate was identified on, and how far another log leaves them.

An identified model is a fit to the states its data covered. Outside them it extrapolates:
gravity and inertia at configurations it never saw, friction at speeds (and in directions)
it never saw, where a fitted friction curve or a base parameter that traded one effect for
another has nothing to hold it. So identify records, per joint, the interval of positions
(rad, or m for a prismatic joint) and of velocities (rad/s, m/s) of the samples it fitted
(``StateRange``), and validate counts the rows of its logs where some joint is outside
them (``RangeExcess``), by more than a margin: ``POSITION_MARGIN`` of the identified
position span, ``VELOCITY_MARGIN`` of the identified top speed (each at least
``ABSOLUTE_MARGIN``, so the noise of a joint that hardly moved is not counted). A score
on such rows measures extrapolation, not the model's fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from identification.errors import InputError

POSITION_MARGIN = 0.05  # fraction of the identified position span
VELOCITY_MARGIN = 0.10  # fraction of the identified top speed
ABSOLUTE_MARGIN = 0.01  # rad (m) and rad/s (m/s): the least margin
OUTSIDE_WARNING = 0.01  # share of the scored rows outside: worth a warning
TURN = 2 * np.pi  # rad
RULE = (f"a row is outside when some joint's position is beyond the identified interval by "
        f"more than {POSITION_MARGIN:g} of its span, or its velocity beyond the identified "
        f"interval by more than {VELOCITY_MARGIN:g} of the identified top speed (each margin at "
        f"least {ABSOLUTE_MARGIN:g} in the joint's units: rad and rad/s, or m and m/s); a "
        "continuous joint's position counts modulo one turn")


@dataclass
class StateRange:
    """Per joint, the interval of positions and of velocities seen: ``(nv,)`` arrays,
    filled by ``update`` (empty: +inf / -inf)."""

    q_min: np.ndarray
    q_max: np.ndarray
    dq_min: np.ndarray
    dq_max: np.ndarray
    # joints whose positions count modulo one turn (URDF continuous joints); None: none
    periodic: np.ndarray | None = None

    @classmethod
    def empty(cls, nv: int) -> StateRange:
        return cls(np.full(nv, np.inf), np.full(nv, -np.inf), np.full(nv, np.inf),
                   np.full(nv, -np.inf))

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Widen by the rows ``q``, ``dq`` (n, nv); non-finite rows are ignored."""
        for lo, hi, x in ((self.q_min, self.q_max, q), (self.dq_min, self.dq_max, dq)):
            x = np.asarray(x, dtype=float)
            x = x[np.all(np.isfinite(x), axis=1)] if x.ndim == 2 else x[:0]
            if x.shape[0]:
                np.minimum(lo, x.min(axis=0), out=lo)
                np.maximum(hi, x.max(axis=0), out=hi)

    @property
    def seen(self) -> bool:
        return bool(np.all(np.isfinite(self.q_min)))

    def margins(self) -> tuple[np.ndarray, np.ndarray]:
        """The position and velocity margins per joint (rad or m, rad/s or m/s)."""
        q_margin = np.maximum(POSITION_MARGIN * (self.q_max - self.q_min), ABSOLUTE_MARGIN)
        top = np.maximum(np.abs(self.dq_min), np.abs(self.dq_max))
        return q_margin, np.maximum(VELOCITY_MARGIN * top, ABSOLUTE_MARGIN)

    def outside(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(n, nv) booleans: where joint j of row k is outside (``RULE``)."""
        q_margin, dq_margin = self.margins()
        q = np.asarray(q, dtype=float)
        if self.periodic is not None and self.periodic.any():  # the turn nearest the interval
            centre = 0.5 * (self.q_min + self.q_max)
            q = np.where(self.periodic, q - TURN * np.round((q - centre) / TURN), q)
        return ((q < self.q_min - q_margin) | (q > self.q_max + q_margin)
                | (dq < self.dq_min - dq_margin) | (dq > self.dq_max + dq_margin))

    def to_json(self, names: list[str]) -> dict[str, Any]:
        return {"rule": RULE, "joints": {
            name: {"q": [float(self.q_min[j]), float(self.q_max[j])],
                   "dq": [float(self.dq_min[j]), float(self.dq_max[j])]}
            for j, name in enumerate(names)}}

    @classmethod
    def from_json(cls, record: Any, names: list[str], where: str,
                  periodic: np.ndarray | None = None) -> StateRange | None:
        """The range a params file recorded, in the order of ``names`` (None: no record,
        or a joint of ``names`` it does not hold: nothing to compare with); InputError
        naming ``where`` when the record is malformed. ``periodic``: see the field."""
        joints = record.get("joints") if isinstance(record, dict) else None
        if not isinstance(joints, dict) or any(name not in joints for name in names):
            return None
        try:
            values = np.array([[*joints[n]["q"], *joints[n]["dq"]] for n in names], float)
        except (KeyError, TypeError, ValueError):
            values = np.empty((0, 4))
        if values.shape != (len(names), 4) or not np.all(np.isfinite(values)):
            raise InputError(f"{where}: state_range is malformed (each joint needs finite "
                             "q and dq intervals [min, max])", file=where)
        return cls(values[:, 0], values[:, 1], values[:, 2], values[:, 3],
                   None if periodic is None else np.asarray(periodic, dtype=bool))


@dataclass
class RangeExcess:
    """The rows of a log outside a ``StateRange``, accumulated over blocks: per joint the
    rows outside and the interval of positions and velocities seen."""

    identified: StateRange
    rows: int = 0
    rows_outside: int = 0
    joint_outside: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    seen: StateRange | None = None

    def add(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Count the rows ``q``, ``dq`` (n, nv)."""
        out = self.identified.outside(q, dq)
        if self.seen is None:
            self.seen = StateRange.empty(q.shape[1])
            self.joint_outside = np.zeros(q.shape[1], int)
        self.seen.update(q, dq)
        self.rows += q.shape[0]
        self.rows_outside += int(np.count_nonzero(out.any(axis=1)))
        self.joint_outside += np.count_nonzero(out, axis=0)

    def add_counts(self, other: RangeExcess) -> None:
        """Add another count made against the same identified range."""
        assert other.seen is not None
        if self.seen is None:
            self.seen = StateRange.empty(other.seen.q_min.shape[0])
            self.joint_outside = np.zeros(other.seen.q_min.shape[0], int)
        for lo, hi, olo, ohi in ((self.seen.q_min, self.seen.q_max, other.seen.q_min,
                                  other.seen.q_max),
                                 (self.seen.dq_min, self.seen.dq_max, other.seen.dq_min,
                                  other.seen.dq_max)):
            np.minimum(lo, olo, out=lo)
            np.maximum(hi, ohi, out=hi)
        self.rows += other.rows
        self.rows_outside += other.rows_outside
        self.joint_outside += other.joint_outside

    @property
    def share(self) -> float:
        return self.rows_outside / self.rows if self.rows else 0.0

    def worst(self, names: list[str], units: list[tuple[str, str]] | None = None) -> str:
        """The joint with the most rows outside, what of it is outside and by how much, as
        text (``units``: per joint the position and velocity unit; default rad, rad/s)."""
        j = int(np.argmax(self.joint_outside))
        assert self.seen is not None
        ident, seen = self.identified, self.seen
        unit_q, unit_dq = units[j] if units else ("rad", "rad/s")
        q_margin, dq_margin = ident.margins()
        parts = []
        if seen.dq_max[j] > ident.dq_max[j] + dq_margin[j] or (
                seen.dq_min[j] < ident.dq_min[j] - dq_margin[j]):
            parts.append(f"velocities {seen.dq_min[j]:.3g} to {seen.dq_max[j]:.3g} {unit_dq} "
                         f"against {ident.dq_min[j]:.3g} to {ident.dq_max[j]:.3g} identified")
        turning = ident.periodic is not None and bool(ident.periodic[j])
        if not (turning and parts) and (seen.q_max[j] > ident.q_max[j] + q_margin[j] or (
                seen.q_min[j] < ident.q_min[j] - q_margin[j])):
            parts.append(f"positions {seen.q_min[j]:.3g} to {seen.q_max[j]:.3g} {unit_q} "
                         f"against {ident.q_min[j]:.3g} to {ident.q_max[j]:.3g} identified")
        return f"{names[j]}: " + "; ".join(parts)

    def to_json(self, names: list[str]) -> dict[str, Any]:
        assert self.seen is not None
        logged = self.seen.to_json(names)["joints"]
        return {"rule": RULE, "rows": self.rows, "rows_outside": self.rows_outside,
                "share_outside": self.share,
                "joints": {name: {"rows_outside": int(self.joint_outside[j]),
                                  "logged": logged[name]}
                           for j, name in enumerate(names)}}


def merged(parts: list[RangeExcess]) -> RangeExcess:
    """One count of several (the files of a validation, each counted against the same
    identified range)."""
    counted = [p for p in parts if p.seen is not None]
    total = RangeExcess(parts[0].identified)
    for part in counted:
        total.add_counts(part)
    return total
