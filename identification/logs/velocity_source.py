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

``mode="positions"`` is honoured on every log with measured velocities, also those with
measured accelerations ``ddq_``: both are dropped and estimated from the positions (an
explicit choice is never ignored). ``file_sources`` restates each file's
``velocity_source`` / ``acceleration_source`` record after the choice.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from identification.logs.data import ExperimentData
from identification.logs.velocity_lag import velocity_lags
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
    lagging: list[str] = field(default_factory=list)  # dq_ behind the positions (velocity_lag)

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
            **({"lagging_measured_velocities": self.lagging} if self.lagging else {}),
        }

    def describe(self) -> str:
        """One line: which joints take their velocity from where."""
        if not self.changed:
            return "velocities from the measured dq_ columns"
        if self.mode == "positions":
            return ("velocities and accelerations from the positions (velocity source "
                    "positions: the measured dq_ and ddq_ are not used)")
        late = (f" (the measured dq_ of {', '.join(self.lagging)} lag the positions)"
                if self.lagging else "")
        if "measured" not in self.sources:
            return "velocities from the positions (less noisy than the measured dq_)" + late
        own = [n for n, s in zip(self.joint_names, self.sources, strict=True) if s == "positions"]
        return f"velocities of {', '.join(own)} from the positions, the others measured" + late


def _filtered_candidate(segment: ExperimentData, cutoff: float | None, order: int,
                        accelerations: bool = False) -> bool:
    """True if ``segment`` will be filtered with measured velocities only (with
    ``accelerations``: also when it has measured accelerations, which are then dropped)."""
    return (cutoff is not None and segment.dq is not None
            and (accelerations or segment.ddq is None)
            and segment.n_samples >= 8 * (order + 1))


def source_noise(segments: list[ExperimentData], cutoff: float, order: int = DEFAULT_ORDER,
                 accelerations: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """Sample-weighted RMS over the segments with measured velocities of the noise left
    in the velocity and acceleration estimates, ``(from dq_, from q_)``, each (2, n)
    (rad/s, rad/s^2); None if no segment has measured velocities to filter (with
    ``accelerations``: segments with measured accelerations count too)."""
    sums = np.zeros((2, 2, segments[0].n_joints)) if segments else None
    weight = 0
    for segment in segments:
        if not _filtered_candidate(segment, cutoff, order, accelerations):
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
    measured velocities to filter: nothing to choose). With ``positions`` every segment's
    measured velocities and accelerations are dropped (estimated from the positions);
    otherwise segments with measured accelerations, or not filtered, are returned as they
    are."""
    check_velocity_source(mode)
    if mode == "positions":
        return _from_positions(segments, cutoff, order)
    if cutoff is None or not segments:
        return segments, None
    noise = source_noise(segments, cutoff, order)
    if noise is None:
        return segments, None
    measured, positions = noise
    lagging = np.zeros(segments[0].n_joints, bool)
    if mode == "auto":
        lag = velocity_lags([s for s in segments if _filtered_candidate(s, cutoff, order)])
        # a lag whose error exceeds the positions' own velocity noise: the positions
        lagging = (np.zeros_like(lagging) if lag is None
                   else lag.significant & (lag.bias > positions[0]))
        use = np.all(positions < measured, axis=0) | lagging
    else:
        use = np.full(segments[0].n_joints, mode == "positions")
    sources = ["positions" if u else "measured" for u in use]
    choice = VelocityChoice(mode, list(segments[0].joint_names), sources, measured, positions,
                            [n for n, late in zip(segments[0].joint_names, lagging, strict=True)
                             if late])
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


def _from_positions(segments: list[ExperimentData], cutoff: float | None, order: int
                    ) -> tuple[list[ExperimentData], VelocityChoice | None]:
    """Every segment without its measured dq_ and ddq_, and the choice (its noise over the
    segments that had measured velocities; None when none had or ``cutoff`` is None)."""
    out = [replace(s, dq=None, ddq=None) if s.dq is not None or s.ddq is not None else s
           for s in segments]
    noise = None if cutoff is None or not segments else \
        source_noise(segments, cutoff, order, accelerations=True)
    if noise is None:
        return out, None
    n = segments[0].n_joints
    return out, VelocityChoice("positions", list(segments[0].joint_names), ["positions"] * n,
                               noise[0], noise[1])


def file_sources(files: list[dict[str, Any]], segment_files: list[int],
                 before: list[ExperimentData], after: list[ExperimentData],
                 choice: VelocityChoice | None) -> list[dict[str, Any]]:
    """The per-file import summaries with ``velocity_source`` and ``acceleration_source``
    as the segments ``after`` the choice have them (``before``: as imported): a file whose
    dq_ (ddq_) columns were dropped says so, and one whose velocities come from the
    positions for some joints names them."""
    own = [] if choice is None else [
        name for name, source in zip(choice.joint_names, choice.sources, strict=True)
        if source == "positions"]
    out = []
    for index, summary in enumerate(files):
        pairs = [(b, a) for b, a, f in zip(before, after, segment_files, strict=True)
                 if f == index]
        record = dict(summary)
        if any(b.dq is not None and a.dq is None for b, a in pairs):
            why = ("less noisy than the dq_ columns" if choice is not None
                   and choice.mode == "auto" else "dq_ columns not used: velocity source "
                   "positions")
            record["velocity_source"] = f"estimated from the positions ({why})"
        elif own and any(b.dq is not None and a.dq is not b.dq for b, a in pairs):
            record["velocity_source"] = (f"{summary.get('velocity_source', 'measured')}; for "
                                         f"{', '.join(own)}: from the positions")
        if any(b.ddq is not None and a.ddq is None for b, a in pairs):
            record["acceleration_source"] = ("estimated from the positions (ddq_ columns not "
                                             "used: velocity source positions)")
        out.append(record)
    return out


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
