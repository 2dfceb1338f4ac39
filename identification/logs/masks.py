"""Which equations the friction masks drop, mask by mask, and how far they may be relaxed.

identify drops a joint's equations where the Coulomb term cannot be modelled (:func:`.segments.
segment_mask`): slow samples and velocity reversals (``slow``), bursts of the torque above the
filter cut-off (``bursts``, filtered segments), and the samples within one cut-off period of
either (``widened``). Each mask is there for accuracy, none for conditioning: on a log whose
motion is mostly slow they can leave too few rows in some direction and turn a well-excited
log into an ill-conditioned fit. :data:`MASK_LEVELS` are the ways the stage may take them back,
strictest first: all of them, the slow samples alone (no bursts, no widening), none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from identification.regressor.friction import speed_mask, torque_bursts

MASK_LEVELS = ("all", "slow only", "none")  # strictest first
MASK_KINDS = ("slow", "bursts", "widened")


@dataclass
class MaskCounts:
    """Equations (joint x sample) seen and dropped by each mask, summed over segments, at
    the mask level ``level`` (one of :data:`MASK_LEVELS`)."""

    level: str = MASK_LEVELS[0]
    equations: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MASK_KINDS, 0))

    @property
    def total_dropped(self) -> int:
        return int(sum(self.dropped.values()))

    def add(self, other: MaskCounts) -> None:
        self.equations += other.equations
        for kind in MASK_KINDS:
            self.dropped[kind] += other.dropped[kind]

    def describe(self) -> str:
        """``slow 120, bursts 4, widened 300 of 6000 equations`` (those that dropped any)."""
        parts = [f"{kind} {self.dropped[kind]}" for kind in MASK_KINDS if self.dropped[kind]]
        return (", ".join(parts) or "none") + f" of {self.equations} equations"

    def to_dict(self) -> dict:
        return {"level": self.level, "equations": int(self.equations),
                "dropped": {k: int(v) for k, v in self.dropped.items()},
                "kept": int(self.equations - self.total_dropped)}


def counted_mask(t: np.ndarray, dq: np.ndarray, filtered: bool, cutoff: float | None,
                 min_speed: float, torque_residual: np.ndarray | None = None,
                 level: str = MASK_LEVELS[0]) -> tuple[np.ndarray | None, MaskCounts]:
    """The equations kept (as :func:`.segments.segment_mask` at level ``all``; None: all)
    of one segment with times ``t`` (s) and velocities ``dq`` (rad/s), and the counts
    dropped by each mask in turn (slow, then bursts, then the widening of both)."""
    if level not in MASK_LEVELS:
        raise ValueError(f"unknown mask level '{level}' (choose from {', '.join(MASK_LEVELS)})")
    dq = np.atleast_2d(np.asarray(dq, dtype=float))
    counts = MaskCounts(level=level, equations=int(dq.size))
    if min_speed <= 0 or level == "none":
        return None, counts
    slow = speed_mask(dq, min_speed)
    counts.dropped["slow"] = int((~slow).sum())
    if level == "slow only":
        return slow, counts
    bursts = (torque_bursts(torque_residual) if filtered and torque_residual is not None
              else None)
    unwidened = slow if bursts is None else speed_mask(dq, min_speed, 0, bursts)
    counts.dropped["bursts"] = int((slow & ~unwidened).sum())
    seconds = 1.0 / cutoff if filtered and cutoff else 0.0
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    samples = int(math.ceil(seconds / step - 1e-9)) if seconds > 0 else 0
    keep = speed_mask(dq, min_speed, samples, bursts) if samples else unwidened
    counts.dropped["widened"] = int((unwidened & ~keep).sum())
    return keep, counts
