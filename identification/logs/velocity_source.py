"""Which signal the velocities come from when a log has both positions and velocities.

A log with measured velocities ``dq_`` (and no accelerations) gives two estimates of
each joint's velocity: the low-passed measured velocity, and the derivative of the
low-passed positions. Which one is less noisy depends on the sensors (encoder
resolution, how the drive computes its velocity) and on nothing else, so it is
measured in the log itself: the white noise of each raw signal above the cut-off,
propagated through the zero-phase low-pass and the derivatives (velocity and
acceleration, ``friction.filtered_noise_std``). With ``mode="auto"`` a joint takes its
velocity (and acceleration) from the positions when that estimate is less noisy in
both the velocity and the acceleration, else from the measured velocity; the choice is
one per joint for all the segments (sample-weighted noise over them), and stated.

The positions' branch is applied before filtering by replacing that joint's measured
velocity with the central differences of its raw positions: differentiation and the
zero-phase low-pass are both linear and time-invariant, so the low-passed column equals
the derivative of the low-passed positions away from the (trimmed) edges, and
``data.prepare`` and the streaming stages need no change. When every joint takes the
positions the ``dq_`` columns are dropped altogether.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from identification.logs.data import ExperimentData
from identification.signal.filters import DEFAULT_ORDER, filtered_noise_std, sampling_rate

VELOCITY_SOURCES = ("auto", "measured", "positions")


def check_velocity_source(mode: str) -> str:
    """``mode`` if it is a known velocity source; a one-line ValueError otherwise."""
    if mode not in VELOCITY_SOURCES:
        raise ValueError(f"unknown velocity source '{mode}' "
                         f"(choose from {', '.join(VELOCITY_SOURCES)})")
    return mode


@dataclass
class VelocityChoice:
    """Per joint: where the velocity comes from and the noise (1 sigma) each source would
    leave in the velocity (rad/s) and the acceleration (rad/s^2) estimates."""

    mode: str
    joint_names: list[str]
    sources: list[str]  # "measured" or "positions" per joint
    noise_measured: np.ndarray  # (2, n): velocity, acceleration noise from dq_
    noise_positions: np.ndarray  # (2, n): the same from q_

    @property
    def changed(self) -> bool:
        """True if some joint's velocity comes from the positions."""
        return "positions" in self.sources

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary."""
        return {
            "mode": self.mode,
            "joints": dict(zip(self.joint_names, self.sources, strict=True)),
            "velocity_noise_measured": self.noise_measured[0].tolist(),
            "velocity_noise_positions": self.noise_positions[0].tolist(),
            "acceleration_noise_measured": self.noise_measured[1].tolist(),
            "acceleration_noise_positions": self.noise_positions[1].tolist(),
        }

    def describe(self) -> str:
        """One line: which joints take their velocity from where."""
        if not self.changed:
            return "velocities from the measured dq_ columns"
        if "measured" not in self.sources:
            return "velocities from the positions (less noisy than the measured dq_)"
        own = [n for n, s in zip(self.joint_names, self.sources, strict=True) if s == "positions"]
        return f"velocities of {', '.join(own)} from the positions, the others measured"


def _filtered_candidate(segment: ExperimentData, cutoff: float | None, order: int) -> bool:
    """True if ``segment`` will be filtered with measured velocities only."""
    return (cutoff is not None and segment.dq is not None and segment.ddq is None
            and segment.n_samples >= 8 * (order + 1))


def source_noise(segments: list[ExperimentData], cutoff: float, order: int = DEFAULT_ORDER
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """Sample-weighted RMS over the segments with measured velocities of the noise left
    in the velocity and acceleration estimates, ``(from dq_, from q_)``, each (2, n)
    (rad/s, rad/s^2); None if no segment has measured velocities to filter."""
    sums = np.zeros((2, 2, segments[0].n_joints)) if segments else None
    weight = 0
    for segment in segments:
        if not _filtered_candidate(segment, cutoff, order):
            continue
        rate = sampling_rate(segment.t, segment.source)
        if not 0 < cutoff < 0.5 * rate:
            continue
        n = segment.n_samples
        for k in (1, 2):
            sums[0, k - 1] += n * filtered_noise_std(segment.dq, rate, cutoff, order, k - 1) ** 2
            sums[1, k - 1] += n * filtered_noise_std(segment.q, rate, cutoff, order, k) ** 2
        weight += n
    if not weight:
        return None
    noise = np.sqrt(sums / weight)
    return noise[0], noise[1]


def choose_velocity_source(
    segments: list[ExperimentData],
    cutoff: float | None,
    mode: str = "auto",
    order: int = DEFAULT_ORDER,
) -> tuple[list[ExperimentData], VelocityChoice | None]:
    """The segments with each joint's velocity from the source ``mode`` chooses
    (``auto``: the positions where they leave less noise in both velocity and
    acceleration; ``measured``; ``positions``), and the choice (None when no segment has
    measured velocities to filter: nothing to choose). Segments with measured
    accelerations, or not filtered, are returned as they are."""
    check_velocity_source(mode)
    if cutoff is None or not segments:
        return segments, None
    noise = source_noise(segments, cutoff, order)
    if noise is None:
        return segments, None
    measured, positions = noise
    if mode == "auto":
        use = np.all(positions < measured, axis=0)
    else:
        use = np.full(segments[0].n_joints, mode == "positions")
    sources = ["positions" if u else "measured" for u in use]
    choice = VelocityChoice(mode, list(segments[0].joint_names), sources, measured, positions)
    if not use.any():
        return segments, choice
    out = []
    for segment in segments:
        if not _filtered_candidate(segment, cutoff, order):
            out.append(segment)
        elif use.all():
            out.append(replace(segment, dq=None))
        else:
            dq = segment.dq.copy()
            dq[:, use] = np.gradient(segment.q[:, use], segment.t, axis=0)
            out.append(replace(segment, dq=dq))
    return out, choice


def velocity_sources_text(sources: dict[str, str], joints: dict[str, str] | None
                          ) -> dict[str, str]:
    """``sources`` (``PreparedData.sources``) corrected for a per-joint choice ``joints``
    (``VelocityChoice.to_dict()["joints"]``, joint -> measured | positions): when only
    some joints' velocity columns hold differentiated positions, say so."""
    if not joints:
        return sources
    own = [name for name, source in joints.items() if source == "positions"]
    if not own or len(own) == len(joints) or "measured" not in sources.get("dq", ""):
        return sources
    out = dict(sources)
    out["dq"] = (f"{sources['dq']}; for {', '.join(own)}: central differences of the "
                 "positions (less noisy), low-passed")
    out["ddq"] = (f"{sources.get('ddq', '')}; for {', '.join(own)}: the positions "
                  "differentiated twice")
    return out
