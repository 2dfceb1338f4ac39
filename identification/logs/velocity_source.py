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
one per joint for all the segments (sample-weighted noise over them), and stated. A file
whose measured velocities lag its positions (``velocity_lag``, measured per file and per
rate, ``lag_groups``) takes a lagging joint's velocity from the positions in that file
when the lag's error exceeds the positions' own velocity noise there: the rule the
import's lag warning states, and a choice that does not depend on the order of the files.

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
from identification.logs.velocity_lag import lag_groups, log_file
from identification.signal.filters import DEFAULT_ORDER, filtered_noise_std, sampling_rate

VELOCITY_SOURCES = ("auto", "measured", "positions")


def check_velocity_source(mode: str) -> str:
    """``mode`` if it is a known velocity source; a one-line ValueError otherwise."""
    if mode not in VELOCITY_SOURCES:
        raise ValueError(f"unknown velocity source '{mode}' "
                         f"(choose from {', '.join(VELOCITY_SOURCES)})")
    return mode


PER_FILE = "per file"  # a joint's source when files differ (VelocityChoice.files says)
SHIFTED = "lag or lead the positions"  # velocity_lag: shifted in time


@dataclass
class VelocityChoice:
    """Per joint: where the velocity comes from and the noise (1 sigma) each source would
    leave in the velocity (rad/s) and the acceleration (rad/s^2) estimates. ``sources``:
    "measured" or "positions", the same in every file, or ``PER_FILE`` when a lag makes a
    file take the positions (``files``: file -> per joint source); ``quieter``: the joints
    whose positions are less noisy (every file); ``lagging``: file -> the joints whose dq_
    lag (or lead) the positions there and are taken from the positions."""

    mode: str
    joint_names: list[str]
    sources: list[str]
    noise_measured: np.ndarray  # (2, n): velocity, acceleration noise from dq_
    noise_positions: np.ndarray  # (2, n): the same from q_
    lagging: dict[str, list[str]] = field(default_factory=dict)
    quieter: list[str] = field(default_factory=list)
    files: dict[str, list[str]] = field(default_factory=dict)

    @property
    def changed(self) -> bool:
        """True if some joint's velocity comes from the positions (in some file)."""
        return any(s != "measured" for s in self.sources)

    def from_positions(self, source: str) -> list[str]:
        """The joints whose velocity comes from the positions in file ``source``
        (``velocity_lag.log_file``)."""
        sources = self.files.get(source, self.sources)
        return [n for n, s in zip(self.joint_names, sources, strict=True) if s == "positions"]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary."""
        per_file = PER_FILE in self.sources
        return {
            "mode": self.mode,
            "joints": dict(zip(self.joint_names, self.sources, strict=True)),
            **({"files": {f: dict(zip(self.joint_names, s, strict=True))
                          for f, s in self.files.items()}} if per_file else {}),
            "velocity_noise_measured": self.noise_measured[0].tolist(),
            "velocity_noise_positions": self.noise_positions[0].tolist(),
            "acceleration_noise_measured": self.noise_measured[1].tolist(),
            "acceleration_noise_positions": self.noise_positions[1].tolist(),
            **({"lagging_measured_velocities": self.lagging} if self.lagging else {}),
        }

    def describe(self) -> str:
        """One line: which joints take their velocity from where (and why)."""
        if not self.changed:
            return "velocities from the measured dq_ columns"
        if self.mode == "positions":
            return ("velocities and accelerations from the positions (velocity source "
                    "positions: the measured dq_ and ddq_ are not used)")
        late = {f: [j for j in joints if j not in self.quieter]
                for f, joints in self.lagging.items()}
        late = {f: joints for f, joints in late.items() if joints}
        if all(s == "positions" for s in self.sources):
            why = (["less noisy than the measured dq_"] if self.quieter else []) + [
                f"the measured dq_ of {_names(joints, self.joint_names)} in {f} {SHIFTED}"
                for f, joints in late.items()]
            return f"velocities from the positions ({'; '.join(why)})"
        if not self.quieter:
            head = "velocities from the measured dq_ columns"
        elif len(self.quieter) == len(self.joint_names):
            head = "velocities from the positions (less noisy than the measured dq_)"
        else:
            head = (f"velocities of {', '.join(self.quieter)} from the positions (less "
                    "noisy), the others measured")
        tail = [f"in {f} those of {_names(joints, self.joint_names)} from the positions (its "
                f"dq_ {SHIFTED})" for f, joints in late.items()]
        return "; ".join([head, *tail])


def _names(joints: list[str], every: list[str]) -> str:
    """The joints, or "every joint" when they are all of ``every``."""
    return "every joint" if len(joints) == len(every) else ", ".join(joints)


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
    n = segments[0].n_joints
    names = list(segments[0].joint_names)
    quieter = (np.all(positions < measured, axis=0) if mode == "auto"
               else np.zeros(n, bool))
    candidates = [i for i, s in enumerate(segments) if _filtered_candidate(s, cutoff, order)]
    late = _lagging_files([segments[i] for i in candidates], cutoff, order, positions) \
        if mode == "auto" else {}
    use_of = {source: quieter | late.get(source, np.zeros(n, bool))
              for source in dict.fromkeys(log_file(segments[i]) for i in candidates)}
    per_joint = np.array(list(use_of.values()))  # (files, n)
    sources = ["positions" if per_joint[:, j].all() else
               "measured" if not per_joint[:, j].any() else PER_FILE for j in range(n)]
    choice = VelocityChoice(
        mode, names, sources, measured, positions,
        lagging={f: [m for m, x in zip(names, lagging, strict=True) if x]
                 for f, lagging in late.items() if lagging.any()},
        quieter=[m for m, x in zip(names, quieter, strict=True) if x],
        files={f: ["positions" if u else "measured" for u in use] for f, use in use_of.items()})
    out = list(segments)
    for i in candidates:
        segment, use = segments[i], use_of[log_file(segments[i])]
        if use.all():
            out[i] = replace(segment, dq=None)
        elif use.any():
            dq = segment.dq.copy()
            dq[:, use] = np.gradient(segment.q[:, use], segment.t, axis=0)
            out[i] = replace(segment, dq=dq)
    return out, choice


def _lagging_files(segments: list[ExperimentData], cutoff: float, order: int,
                   fallback: np.ndarray) -> dict[str, np.ndarray]:
    """Per file (``log_file``), per joint: whether its measured velocities lag the
    positions (``lag_groups``: per file and rate) by an error above the velocity noise the
    positions leave there (``fallback``, (2, n), when that rate cannot be filtered at
    ``cutoff``); a file is lagging when one of its rates is."""
    late: dict[str, np.ndarray] = {}
    for group in lag_groups(segments):
        if group.lag is None:
            continue
        own = source_noise([segments[i] for i in group.indices], cutoff, order)
        noise = (own[1] if own is not None else fallback)[0]
        found = group.lag.significant & (group.lag.bias > noise)
        late[group.source] = late.get(group.source, np.zeros_like(found)) | found
    return late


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
    out = []
    for index, summary in enumerate(files):
        pairs = [(b, a) for b, a, f in zip(before, after, segment_files, strict=True)
                 if f == index]
        record = dict(summary)
        name = log_file(pairs[0][0]) if pairs else None
        own = [] if choice is None or not pairs else choice.from_positions(name)
        late = [] if choice is None or not pairs else [
            j for j in choice.lagging.get(name, []) if j not in choice.quieter]
        if any(b.dq is not None and a.dq is None for b, a in pairs):
            why = ("dq_ columns not used: velocity source positions" if choice is None
                   or choice.mode != "auto" else f"its dq_ {SHIFTED}" if late
                   and not choice.quieter else "less noisy than the dq_ columns" if not late
                   else f"less noisy than the dq_ columns; the dq_ of {', '.join(late)} "
                   f"{SHIFTED}")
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
    (``VelocityChoice.to_dict()["joints"]``, joint -> measured | positions | per file):
    when only some joints' velocity columns hold differentiated positions, say so."""
    if not joints:
        return sources
    own = [name for name, source in joints.items() if source == "positions"]
    mixed = [name for name, source in joints.items() if source == PER_FILE]
    if (not own and not mixed) or len(own) == len(joints) \
            or "measured" not in sources.get("dq", ""):
        return sources
    out = dict(sources)
    every = list(joints)
    which = ([f"for {_names(own, every)}"] if own else []) + (
        [f"for {_names(mixed, every)} in some files (each file's velocity_source says which)"]
        if mixed else [])
    out["dq"] = "; ".join([sources["dq"], *(f"{w}: central differences of the positions, "
                                            "low-passed" for w in which)])
    out["ddq"] = "; ".join([sources.get("ddq", ""), *(f"{w}: the positions differentiated "
                                                      "twice" for w in which)])
    return out
