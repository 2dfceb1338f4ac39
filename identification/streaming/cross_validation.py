"""Settings chosen by the log itself: blocked cross-validation of the Coulomb speed, the
filter cut-off and the friction model.

**Folds.** Each run (file) of the identification log is cut on its own into ``FOLDS``
contiguous time blocks (a segment crossing a block edge is split there; each piece is
filtered on its own, so no filtered sample of a training block sees the left-out one, and
no block straddles two runs). Fold k fits on every block but the k-th of each run and
predicts those. Leaving whole runs out instead was measured and not kept: on the KUKA
logs (two runs, one predicted 6 x worse from the other than the held-out run is) it chose
settings 24-75 % worse on the held-out run (docs/design/identification.md).

**One regressor pass per cut-off.** Each block is streamed once per cut-off candidate
(``reduce_blocks``): the regressor of the full friction model (viscous, Coulomb at the
first candidate speed, offset, and rotor inertia when asked) plus one extra Coulomb column
per further candidate speed (``tanh(dq / v_s)``), filtered in parallel and folded into
per-block QR factors (``reduction``), exactly as the identification stream folds its rows.
A fold's training system is the left-out block's factors left out of the combination
(``ReducedSystem.combine``); a candidate friction model and Coulomb speed is a subset of
the columns, whose factor is the QR of those columns of the combined factor. No candidate
rebuilds the regressor.

**The score** is ``estimation.validation``'s pooled normalised RMS (sqrt(sum e^2 / sum
tau^2)) of every left-out block together, against the raw measured torque, on one fixed
set of rows for every candidate, on two state estimates (``reduce_blocks``):

- validate's own (the measured derivatives, else the low-pass at validate's default
  cut-off, ``scoring_cutoff``) for the friction model and the Coulomb speed: a Coulomb
  term's best smoothness is set by the noise and lag of the velocities it is evaluated on,
  so they are chosen on the states they will be judged on (on the widest band's noisier
  states the search chose 0.00316-0.01 rad/s where validate's states, on the fit log and
  on held-out runs alike, reward 0.001-0.002: docs/design/identification.md);
- each candidate's own (the states low-passed at that cut-off, on the rows every
  candidate keeps) for the cut-off: the filter is part of what is chosen, so each one is
  judged with the states it makes. Fixed states favour the candidate that made them:
  validate's 5 Hz states cut into a motion with content above 5 Hz, which no candidate can
  predict, so 5 Hz wins; the widest band's noisy states reward the model fitted on the
  same noise (errors in the regressor attenuate least squares toward what predicts noisy
  states), so the widest band wins, with parameters far from the truth
  (docs/design/identification.md).

The own-states score has a blind spot of its own: on a fast motion with encoder noise, the
widest band's states are noisy enough that least squares on them is biased (errors in the
regressor) while still predicting those noisy states best. So the cut-offs whose states are
*noise-dominated* (``signal.state_error``: the noise's share of the filtered accelerations'
power, the attenuation it puts into least squares, above ``ATTENUATION_WARNING`` and above
a lower cut-off's loss plus noise share, both measured from the log's spectrum) are left
out of the cut-off's choice (``cross_validate``'s ``rejected``; the lowest never is). And
where validate's default low-pass itself removes more than ``ATTENUATION_WARNING`` of the
motion (validate then warns and advises a higher cut-off), the friction model and Coulomb
speed are scored on the states of the lowest candidate that keeps it instead
(identify's settings choice, ``scoring_states_cutoff``).

The cut-off is the one whose best own-states score is lowest among those not left out; at
it, the friction model and Coulomb speed of the lowest score on validate's states.

When validate's cut-off is not a candidate (a given ``--cutoff``), its scored rows are
built in a pass of their own that estimates the states and builds the regressor of those
rows only (no filter of the regressor, no fit). The rows being the same, the denominator
is the same for every candidate and the choice is the one pooled RMS (N m) would make;
normalised, the score compares across logs. The fit of each candidate uses the equations
identify keeps (slow samples left out for the Coulomb term's sake, ``min_speed``); the
scoring uses every ``step``-th row, as validate scores every row.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from identification.errors import DataError, InputError
from identification.logs.data import ExperimentData, SegmentInfo, plan_segment
from identification.logs.segments import segment_mask, torque_above_cutoff
from identification.regressor.base_parameters import BaseParameters
from identification.regressor.friction import FRICTION_MODELS
from identification.regressor.observation import ColumnSet
from identification.signal.block_filter import SampledFiltFilt
from identification.signal.filters import DEFAULT_CUTOFF, DEFAULT_ORDER
from identification.streaming.reduction import QRAccumulator, ReducedSystem, _fold
from identification.streaming.stream import (
    CHUNK,
    THREADED,
    _Channels,
    _FilteredStates,
    _measured_velocities,
    _Pipeline,
    _raw_states,
    kept_velocities,
    nonzero_pattern,
)

FOLDS = 5  # contiguous time blocks of a single run
# rad/s: quarter decades from about a hard sign (below any speed an arm's encoders resolve
# usefully in its gears) to a smooth law over a tenth of a rad/s. Quarter, not half: near
# its minimum the held-out error changes by 2-5 % per half decade of the speed, so a half-
# decade grid alone can miss a 2 % target; the extra speeds are columns, not passes
COULOMB_SPEEDS = (0.001, 0.00178, 0.00316, 0.00562, 0.01, 0.0178, 0.0316, 0.0562, 0.1)
# octaves around the documented default cut-off (Hz): an arm's motion is slow whatever its
# logger's rate, and each candidate costs one regressor pass
CUTOFF_FACTORS = (1.0, 2.0, 4.0)
# the folds are fitted by least squares whatever identify's estimator: the settings act
# through the data; a ridge's own choice of its weight per fold (GCV) would cost an SVD each
CV_METHOD = "ols"
MAX_CUTOFF_FRACTION = 0.25  # of the sampling rate: at most half the Nyquist frequency
SCORE_SAMPLES_PER_PERIOD = 10  # scored rows per period of the default cut-off


def cutoff_candidates(rate: float) -> tuple[float, ...]:
    """The cut-off candidates (Hz) for a log sampled at ``rate`` Hz (``CUTOFF_FACTORS`` x
    ``DEFAULT_CUTOFF`` up to ``MAX_CUTOFF_FRACTION`` of the rate; at least the lowest)."""
    out = tuple(DEFAULT_CUTOFF * f for f in CUTOFF_FACTORS
                if DEFAULT_CUTOFF * f <= MAX_CUTOFF_FRACTION * rate)
    return out or (min(DEFAULT_CUTOFF * CUTOFF_FACTORS[0], 0.4 * rate),)


@dataclass(frozen=True)
class Candidate:
    """One combination of settings: cut-off (Hz, None with measured derivatives), friction
    model and Coulomb speed (rad/s; 0 when the model has no Coulomb term)."""

    cutoff: float | None
    friction_model: str
    coulomb_speed: float


def has_coulomb(friction_model: str) -> bool:
    return ColumnSet(friction_model=friction_model).coulomb


def candidates(cutoffs: Sequence[float | None], models: Sequence[str],
               speeds: Sequence[float]) -> list[Candidate]:
    """Every combination, in a fixed order (cut-offs, models, speeds)."""
    out = []
    for c in cutoffs:
        for m in models:
            for v in (speeds if has_coulomb(m) else (0.0,)):
                out.append(Candidate(c, m, float(v)))
    return out


# ---------------------------------------------------------------- the superset of columns


@dataclass
class Superset:
    """The base columns of the full model plus one extra Coulomb column per joint and
    further candidate speed: column ``n_base + i * nv + j`` is joint j's ``tanh(dq_j /
    speeds[i + 1])``; the base's own ``fc_j`` is at ``speeds[0]``."""

    base: BaseParameters
    columns: ColumnSet
    nv: int
    speeds: tuple[float, ...]
    joint_columns: list[np.ndarray] = field(init=False)
    kinds: dict[str, list[int]] = field(init=False)

    def __post_init__(self) -> None:
        names = self.columns.names(self.nv)
        base_names = [names[i] for i in self.base.base_indices]
        self.kinds = {}
        for kind in ("fv", "fc", "f0"):
            positions = []
            for j in range(self.nv):
                name = f"{kind}_{j + 1}"
                if name not in base_names:
                    raise InputError(f"friction column {name} is not a base parameter of its "
                                     "own; the friction model cannot be chosen by subsets",
                                     value=name)
                row = self.base.projection[base_names.index(name)] if hasattr(
                    self.base, "projection") else None
                if row is not None and np.count_nonzero(np.abs(row) > 1e-12) != 1:
                    raise InputError(f"friction column {name} is grouped with others in the "
                                     "base parameters", value=name)
                positions.append(base_names.index(name))
            self.kinds[kind] = positions

    @property
    def n_extra(self) -> int:
        return self.nv * (len(self.speeds) - 1)

    @property
    def n(self) -> int:
        return self.base.n_base + self.n_extra

    def extra_index(self, j: int, i: int) -> int:
        """The superset column of joint j's Coulomb column at ``speeds[i]`` (i >= 1)."""
        return self.base.n_base + (i - 1) * self.nv + j

    def subset(self, candidate: Candidate) -> list[int]:
        """Superset columns of ``candidate``'s model, in base order (the Coulomb column of
        joint j at the base's ``fc_j`` position)."""
        columns = ColumnSet(friction_model=candidate.friction_model)
        drop = set()
        if not columns.viscous:
            drop |= set(self.kinds["fv"])
        if not columns.offset:
            drop |= set(self.kinds["f0"])
        fc = self.kinds["fc"]
        swap: dict[int, int] = {}
        if not columns.coulomb:
            drop |= set(fc)
        else:
            i = self.speeds.index(candidate.coulomb_speed)
            if i:
                swap = {p: self.extra_index(j, i) for j, p in enumerate(fc)}
        return [swap.get(p, p) for p in range(self.base.n_base) if p not in drop]


def sub_system(system: ReducedSystem, subset: list[int]) -> ReducedSystem:
    """The reduced system of the columns ``subset`` (superset indices, in their order) of a
    superset system: per joint the QR of those columns of its factor."""
    position = {c: k for k, c in enumerate(subset)}
    columns, factors = [], []
    for j in range(system.n_joints):
        mine = [(position[c], k) for k, c in enumerate(system.columns[j]) if c in position]
        mine.sort()
        r = system.factors[j]
        cols = [k for _, k in mine]
        part = np.empty((r.shape[0], len(cols) + 1))
        part[:, :-1] = r[:, cols]
        part[:, -1] = r[:, -1]
        columns.append(np.array([p for p, _ in mine], dtype=int))
        factors.append(_fold(np.zeros((0, len(cols) + 1)), part))
    return ReducedSystem(len(subset), system.n_joints, system.n_samples, columns, factors,
                         system.joint_equations())


def residual_energy(system: ReducedSystem, subset: list[int], values: np.ndarray
                    ) -> tuple[float, float]:
    """``sum_j ||W_j x - tau_j||^2`` and ``sum_j ||tau_j||^2`` of a superset system for the
    subset's values ``values``."""
    position = {c: k for k, c in enumerate(subset)}
    error = torque = 0.0
    for j in range(system.n_joints):
        r = system.factors[j]
        cols = [k for k, c in enumerate(system.columns[j]) if c in position]
        x = values[[position[system.columns[j][k]] for k in cols]]
        v = r[:, cols] @ x - r[:, -1]
        error += float(v @ v)
        torque += float(r[:, -1] @ r[:, -1])
    return error, torque


# ---------------------------------------------------------------- one pass over a block


@dataclass
class BlockPass:
    """One block through one cut-off candidate: the superset system fitted on (filtered,
    slow samples left out), the one scored on (raw torque, validate's states: the Coulomb
    speed and friction model are chosen on it) and the one the cut-off is chosen on (raw
    torque, this candidate's own states, on rows every candidate keeps; the same object as
    ``score`` when there is one cut-off)."""

    fit: ReducedSystem
    score: ReducedSystem
    own: ReducedSystem


SIGN_CLIP = 40.0  # |dq / v| beyond which tanh is +-1 in double precision


def smooth_sign_into(dq: np.ndarray, speed: float, out: np.ndarray) -> None:
    """``out = tanh(dq / speed)`` (``regressor.friction``'s smooth sign) as ``1 - 2 / (exp(2
    dq / speed) + 1)``: the same to a few 1e-16, at half of ``np.tanh``'s cost (the extra
    Coulomb columns are a good part of a pass)."""
    x = np.multiply(dq, 2.0 / speed)
    np.clip(x, -SIGN_CLIP, SIGN_CLIP, out=x)
    np.exp(x, out=x)
    x += 1.0
    np.divide(-2.0, x, out=out)
    out += 1.0


def _fold_rows(acc: QRAccumulator, w: np.ndarray, channels: _Channels, superset: Superset,
               n_channels: int, keep: np.ndarray | None) -> None:
    nv = superset.nv
    if not w.shape[0]:
        return
    if not np.all(np.isfinite(w)):
        raise ValueError("regressor or torques contain NaN or inf")
    k = len(superset.speeds) - 1
    for j, sl in enumerate(channels.slices):
        extra = [n_channels + i * nv + j for i in range(k)]
        width = sl.stop - sl.start
        rows = np.empty((w.shape[0], width + k + 1))
        rows[:, :width] = w[:, sl]
        rows[:, width: width + k] = w[:, extra]
        rows[:, -1] = w[:, n_channels + superset.n_extra + j]
        if keep is not None and not keep[:, j].all():
            rows = rows[keep[:, j]]
        if rows.shape[0]:
            acc.add_joint_rows(j, rows)
    acc.count(w.shape[0])


Scored = Sequence[tuple[QRAccumulator, np.ndarray]]  # (accumulator, rows of the piece)


def reduce_piece(model: pin.Model, pin_data: pin.Data, piece: ExperimentData,
                 info: SegmentInfo, superset: Superset, channels: _Channels,
                 fit: QRAccumulator | None, scored: Scored, min_speed: float = 0.0) -> None:
    """Fold one piece of a block: its kept samples (``info``; the equations identify
    keeps at ``min_speed``, ``piece_mask``) into ``fit`` as the identification stream does
    (None: not fitted, only scored), and per ``(accumulator, rows)`` of ``scored`` those
    rows (indices into the piece) with the raw torque and the unfiltered regressor on
    ``info``'s states (estimated once for the mask, the fit and the scores)."""
    nv = model.nv
    n_ch = channels.n
    width = n_ch + superset.n_extra + nv
    speeds = superset.speeds
    marks = []
    for acc, rows in scored:
        mark = np.zeros(piece.n_samples if not info.filtered else info.n_rows, bool)
        mark[rows] = True
        marks.append((acc, mark))
    any_scored = np.zeros_like(marks[0][1]) if marks else None
    for _, mark in marks:
        any_scored |= mark

    def build(q, dq, ddq, tau, check):
        w = np.empty((q.shape[0], width), order="F")
        channels.build(model, pin_data, q, dq, ddq, w, piece.source, check=check)
        for i, v in enumerate(speeds[1:]):  # the extra speeds are the positive candidates
            smooth_sign_into(dq, v, w[:, n_ch + i * nv: n_ch + (i + 1) * nv])
        w[:, n_ch + superset.n_extra:] = tau
        return w

    def score_rows(w: np.ndarray, rows: slice | np.ndarray) -> None:
        for acc, mark in marks:
            sel = np.flatnonzero(mark[rows])
            if not sel.size:
                continue
            steps = np.diff(sel)
            if sel.size == 1 or np.all(steps == steps[0]):  # every step-th row: a view
                part = w[sel[0]: sel[-1] + 1: int(steps[0]) if sel.size > 1 else 1]
            else:
                part = w[sel]
            _fold_rows(acc, part, channels, superset, n_ch, None)

    if not info.filtered:
        idx = info.indices
        keep = None if fit is None else piece_mask(piece, info, min_speed)
        for start in range(0, len(idx), CHUNK):
            k = idx[start: start + CHUNK]
            if fit is None:
                sel_any = any_scored[k]
                if not sel_any.any():
                    continue
                k = k[sel_any]
            w = build(piece.q[k], piece.dq[k], piece.ddq[k], piece.tau[k], start == 0)
            if fit is not None:
                _fold_rows(fit, w, channels, superset, n_ch,
                           None if keep is None else keep[start: start + len(k)])
            score_rows(w, k)
        return
    n = info.n_rows
    states = _FilteredStates(piece.t, info, nv, None, velocities=_measured_velocities(piece))
    if fit is None:  # only the scored rows' regressor: no regressor filter
        for start in range(0, n, CHUNK):
            first, q_f, dq, ddq = states.push(_raw_states(piece, slice(start, start + CHUNK)))
            rows = np.arange(first, first + q_f.shape[0])
            sel = any_scored[rows]
            if not sel.any():
                continue
            w = build(q_f[sel], dq[sel], ddq[sel], piece.tau[rows[sel]], rows[0] == 0)
            for acc, mark in marks:
                mine = mark[rows[sel]]
                _fold_rows(acc, w[mine], channels, superset, n_ch, None)
        return
    parts = [states.push(_raw_states(piece, slice(start, start + CHUNK)))
             for start in range(0, n, CHUNK)]
    q_f, dq, ddq = (np.concatenate([p[i] for p in parts]) for i in (1, 2, 3))
    if q_f.shape[0] != n:
        raise ValueError(f"{piece.source}: {q_f.shape[0]} states estimated for {n} rows")
    keep = piece_mask(piece, info, min_speed, dq[info.indices])
    w_filter = SampledFiltFilt(n, width, info.rate, info.cutoff, info.order,
                               range(info.start, info.stop, info.decimate), None)

    def filter_and_fold(w_block: np.ndarray) -> None:
        pieces = w_filter.push(w_block)
        for first, values in pieces:
            mask = None if keep is None else keep[first: first + values.shape[0]]
            _fold_rows(fit, values, channels, superset, n_ch, mask)

    with _Pipeline(filter_and_fold, threaded=THREADED) as send:
        for start in range(0, n, CHUNK):
            rows = slice(start, min(start + CHUNK, n))
            w = build(q_f[rows], dq[rows], ddq[rows], piece.tau[rows], start == 0)
            score_rows(w, rows)
            send(w)


def piece_mask(piece: ExperimentData, info: SegmentInfo, min_speed: float,
               velocities: np.ndarray | None = None) -> np.ndarray | None:
    """The equations identify keeps of a piece (``segments.segment_mask``); ``velocities``
    the kept samples' (``kept_velocities``, estimated here when not given)."""
    if min_speed <= 0:
        return None
    residual = torque_above_cutoff(piece.tau, info) if info.filtered else None
    dq = kept_velocities(piece, info) if velocities is None else velocities
    return segment_mask(piece.t[info.indices], dq, info.filtered, info.cutoff, min_speed,
                        torque_residual=residual)


# ---------------------------------------------------------------- blocks and folds


def split_blocks(segments: Sequence[ExperimentData], segment_files: Sequence[int],
                 n_folds: int = FOLDS) -> tuple[list[list[ExperimentData]], str]:
    """The blocks of the logs: each run (file) cut on its own into ``n_folds`` contiguous
    pieces of equal sample count (segments cut at the edges); block k holds the k-th piece
    of every run. And what they are."""
    files = sorted(set(segment_files))
    blocks: list[list[ExperimentData]] = [[] for _ in range(n_folds)]
    for index in files:
        mine = [s for s, f in zip(segments, segment_files, strict=True) if f == index]
        total = sum(s.n_samples for s in mine)
        edges = np.linspace(0, total, n_folds + 1).round().astype(int)
        offset = 0
        for s in mine:
            for b in range(n_folds):
                lo, hi = max(edges[b], offset), min(edges[b + 1], offset + s.n_samples)
                if hi - lo >= 2:
                    blocks[b].append(_piece(s, lo - offset, hi - offset, b))
            offset += s.n_samples
    runs = "one run" if len(files) == 1 else f"each of {len(files)} runs"
    return blocks, f"{n_folds} time blocks of {runs}"


def _piece(s: ExperimentData, lo: int, hi: int, b: int) -> ExperimentData:
    if lo == 0 and hi == s.n_samples:
        return s
    cut = slice(lo, hi)
    return replace(s, t=s.t[cut], q=s.q[cut], tau=s.tau[cut],
                   dq=None if s.dq is None else s.dq[cut],
                   ddq=None if s.ddq is None else s.ddq[cut],
                   source=f"{s.source} (block {b + 1})", locate=None, rows=None)


@dataclass
class CutoffPass:
    """What a cut-off candidate needs: the blocks as it reads them (``split_blocks``; the
    same cuts for every candidate, the velocity source chosen at its cut-off) and the
    Coulomb mask's minimum speed (rad/s)."""

    cutoff: float | None
    blocks: list[list[ExperimentData]]
    min_speed: float


def plan_pieces(blocks: Sequence[Sequence[ExperimentData]], cutoff: float | None,
                decimate: int | None, order: int = DEFAULT_ORDER) -> list[list[SegmentInfo | None]]:
    """Each piece's plan at ``cutoff`` (None where the piece is too short to filter)."""
    out = []
    for block in blocks:
        plans = []
        for piece in block:
            try:
                plans.append(plan_segment(piece, cutoff, decimate, order))
            except (ValueError, InputError):
                plans.append(None)
        out.append(plans)
    return out


def scoring_cutoff(rate: float) -> float:
    """The cut-off of validate's own state estimate (``DEFAULT_CUTOFF``, validate's default;
    below the highest cut-off a log of ``rate`` Hz allows, as ``cutoff_candidates``) on
    which the Coulomb speed and the friction model are scored. A Coulomb term's best
    smoothness is set by the noise and lag of the velocities it is evaluated on (a sign of
    noisy velocities flips at random near a reversal): scored on the widest band's noisier
    states, the search prefers a smoother law than validate's states reward."""
    return min(DEFAULT_CUTOFF, 0.4 * rate)


def _scored_rows(info: SegmentInfo, among: Sequence[SegmentInfo] = ()) -> np.ndarray:
    """Every ``step``-th kept row of a piece (the fit's own rows when measured); with
    ``among``, only the rows every one of those plans keeps (a lower cut-off trims more)."""
    step = (max(1, int(info.rate // (SCORE_SAMPLES_PER_PERIOD * DEFAULT_CUTOFF)))
            if info.filtered else info.decimate)
    start = max([info.start, *[a.start for a in among]])
    stop = min([info.stop, *[a.stop for a in among]])
    return np.arange(start, stop, step)


def reduce_blocks(model: pin.Model, superset: Superset, passes: Sequence[CutoffPass],
                  decimate: int | None, say: Callable[[str], None] | None = None,
                  states: CutoffPass | None = None,
                  ) -> dict[float | None, list[BlockPass]]:
    """Every block through every cut-off candidate (one regressor pass each), on pieces
    every candidate can filter. Two sets of scored rows, each the same for every candidate
    (every ``step``-th kept row of its state estimate): validate's states (``states``, the
    pieces planned at ``scoring_cutoff``; None: the first pass's) and, when there are
    several cut-offs, each candidate's own states (on the rows every candidate keeps). The
    ``states`` rows are folded in the pass at the same cut-off, else in a pass of their own
    that builds the regressor of the scored rows only (no regressor filter, no fit)."""
    blocks = passes[0].blocks
    everything = list(passes) + ([states] if states is not None else [])
    if any(len(p.blocks) != len(blocks) or [len(b) for b in p.blocks] != [len(b) for b in blocks]
           for p in everything):
        raise ValueError("the cut-off candidates' blocks are not the same pieces")
    if states is None:
        states = passes[0]
    plans = {p.cutoff: plan_pieces(p.blocks, p.cutoff, decimate) for p in everything}
    usable = [[all(plans[p.cutoff][b][k] is not None for p in everything)
               for k in range(len(block))] for b, block in enumerate(blocks)]
    several = len(passes) > 1

    def rows_of(cutoff: float | None, among: Sequence[CutoffPass] = ()) -> list[list[np.ndarray]]:
        return [[_scored_rows(plans[cutoff][b][k], [plans[a.cutoff][b][k] for a in among])
                 for k in range(len(block)) if usable[b][k]] for b, block in enumerate(blocks)]

    score_rows = rows_of(states.cutoff)
    own_rows = rows_of(passes[0].cutoff, passes) if several else score_rows
    pattern = nonzero_pattern(model, superset.base, superset.columns)
    base_cols = [np.flatnonzero(row) for row in pattern]
    joint_cols = [np.concatenate([c, [superset.extra_index(j, i)
                                      for i in range(1, len(superset.speeds))]]).astype(int)
                  for j, c in enumerate(base_cols)]
    pin_data = model.createData()
    channels = _Channels(superset.base, pattern, model.nv, superset.columns)

    def new() -> QRAccumulator:
        return QRAccumulator(superset.n, model.nv, joint_cols)

    score_acc = [new() for _ in blocks]
    same_rows = all(np.array_equal(a, b) for sa, sb in zip(score_rows, own_rows, strict=True)
                    for a, b in zip(sa, sb, strict=True))
    # validate's states are the own states of the candidate at its cut-off: on the same
    # rows, one system serves both
    own_acc = {p.cutoff: score_acc if not several or (same_rows and p.cutoff == states.cutoff)
               else [new() for _ in blocks] for p in passes}
    order = list(passes)
    if all(p.cutoff != states.cutoff for p in passes):
        order = [states, *order]
    fits: dict[float | None, list[ReducedSystem]] = {}
    for p in order:
        fitted = any(p is q for q in passes)
        results = []
        for b, block in enumerate(p.blocks):
            fit = new() if fitted else None
            pieces = [(k, piece) for k, piece in enumerate(block) if usable[b][k]]
            for i, (k, piece) in enumerate(pieces):
                info = plans[p.cutoff][b][k]
                scored = []
                if p.cutoff == states.cutoff:
                    scored.append((score_acc[b], score_rows[b][i]))
                if several and fitted and own_acc[p.cutoff] is not score_acc:
                    scored.append((own_acc[p.cutoff][b], own_rows[b][i]))
                if fit is None and not scored:
                    continue
                reduce_piece(model, pin_data, piece, info, superset, channels, fit, scored,
                             p.min_speed if fitted else 0.0)
            if fit is not None:
                results.append(fit.system())
        if fitted:
            fits[p.cutoff] = results
        if say is not None:
            say(f"identify: cross-validation pass at cut-off "
                f"{'measured' if p.cutoff is None else f'{p.cutoff:g} Hz'} done"
                + ("" if fitted else " (validate's states only)"))
    score = [a.system() for a in score_acc]
    own = {c: score if accs is score_acc else [a.system() for a in accs]
           for c, accs in own_acc.items()}
    return {p.cutoff: [BlockPass(f, score[b], own[p.cutoff][b])
                       for b, f in enumerate(fits[p.cutoff])] for p in passes}


# ---------------------------------------------------------------- scoring and choice


@dataclass(frozen=True)
class Selection:
    """The cross-validated scores of every candidate (pooled normalised RMS over the
    left-out blocks) on validate's states (``scores``) and on each cut-off's own states
    (``own_scores``; None when there is one cut-off) and the best one: the cut-off whose
    best own-states score is lowest among those not ``rejected``, then at it the friction
    model and Coulomb speed of the lowest score (the first in candidate order on a tie)."""

    scores: dict[Candidate, float]
    chosen: Candidate
    folds: int
    blocks: str
    method: str
    own_scores: dict[Candidate, float] | None = None
    rejected: tuple[float, ...] = ()  # cut-offs (Hz) not eligible: noise-dominated states

    def profile(self, setting: str) -> list[tuple[Any, float]]:
        """Per value of ``setting`` (cutoff, friction_model, coulomb_speed) the best score
        over the other settings, in candidate order: the cut-off's on the own-states scores, the
        others' on the scores at the chosen cut-off."""
        best: dict[Any, float] = {}
        if setting == "cutoff":
            table = self.own_scores if self.own_scores is not None else self.scores
        else:
            table = {c: v for c, v in self.scores.items() if c.cutoff == self.chosen.cutoff}
        for c, v in table.items():
            if setting == "coulomb_speed" and not has_coulomb(c.friction_model):
                continue
            key = getattr(c, setting)
            best[key] = min(best.get(key, math.inf), v)
        return list(best.items())


def stacked_factor(system: ReducedSystem) -> np.ndarray:
    """Every joint's factor over all superset columns plus tau, stacked: a matrix ``A``
    whose ``||A[:, S] x - A[:, -1]||^2`` is the system's residual energy of the columns S
    at values x (``residual_energy``)."""
    return np.vstack([system.joint_factor(j) for j in range(system.n_joints)])


def subset_factor(system: ReducedSystem | np.ndarray, subset: list[int]) -> np.ndarray:
    """R ((p + 1) square) of the columns ``subset`` of a superset system (or its
    ``stacked_factor``), all joints stacked: ``sub_system(system, subset).factor()`` with
    one QR."""
    stacked = system if isinstance(system, np.ndarray) else stacked_factor(system)
    p = len(subset)
    return _fold(np.zeros((0, p + 1)), stacked[:, [*subset, stacked.shape[1] - 1]])


def least_squares(r: np.ndarray) -> np.ndarray:
    """The least-squares values of the system whose R factor (last column ``Q^T tau``) is
    ``r`` (the minimum-norm one when the regressor is rank deficient)."""
    p = r.shape[0] - 1
    diagonal = np.abs(np.diag(r[:p, :p]))
    if diagonal.size and diagonal.min() > 1e-10 * diagonal.max():
        return scipy.linalg.solve_triangular(r[:p, :p], r[:p, p])
    return np.linalg.lstsq(r[:p, :p], r[:p, p], rcond=None)[0]


def cross_validate(passes: dict[float | None, list[BlockPass]], superset: Superset,
                   grid: Sequence[Candidate], blocks_text: str,
                   rejected: Sequence[float] = ()) -> Selection:
    """Every candidate of ``grid`` fitted by least squares on each fold's training blocks
    (``CV_METHOD``) and scored on its left-out block (on validate's states and on the
    candidate's own states); the choice as ``Selection`` says, the cut-offs ``rejected``
    (Hz: noise-dominated states, ``signal.state_error.noise_dominated``) left out of the
    cut-off's choice (scored all the same)."""
    n_folds = len(next(iter(passes.values())))
    if n_folds < 2:
        raise DataError(f"cross-validation needs at least 2 blocks, got {n_folds}",
                        value=n_folds, limit=2)
    several = len(passes) > 1
    subsets = {c: superset.subset(c) for c in grid}
    sums = {name: ({c: 0.0 for c in grid}, {c: 0.0 for c in grid})
            for name in (("score", "own") if several else ("score",))}
    held_score = [stacked_factor(r.score) for r in next(iter(passes.values()))]  # every pass's
    for cutoff, results in passes.items():
        mine = [c for c in grid if c.cutoff == cutoff]
        held = {"score": held_score, "own": [stacked_factor(r.own) for r in results]}
        for k in range(n_folds):
            train = None
            for b, r in enumerate(results):
                if b != k and r.fit.n_samples:
                    train = r.fit if train is None else train.combine(r.fit)
            if train is None or not results[k].score.n_samples:
                continue
            stacked = _fold(np.zeros((0, superset.n + 1)), stacked_factor(train))
            for c in mine:
                try:
                    values = least_squares(subset_factor(stacked, subsets[c]))
                except np.linalg.LinAlgError:
                    for error, _ in sums.values():
                        error[c] = math.inf
                    continue
                for name, (error, torque) in sums.items():
                    a = held[name][k]
                    v = a[:, subsets[c]] @ values - a[:, -1]
                    error[c] += float(v @ v)
                    torque[c] += float(a[:, -1] @ a[:, -1])
    tables = {name: {c: math.sqrt(error[c] / torque[c]) if torque[c] > 0 else math.inf
                     for c in grid} for name, (error, torque) in sums.items()}
    scores, own = tables["score"], tables.get("own")

    def first_best(table: dict[Candidate, float], among: list[Candidate]) -> Candidate:
        return min(among, key=lambda c: (table[c], grid.index(c)))

    among = list(grid)
    if own is not None:
        eligible = [c for c in grid
                    if c.cutoff not in rejected and math.isfinite(own[c])] or among
        cutoff = first_best(own, eligible).cutoff
        among = [c for c in grid if c.cutoff == cutoff]
    chosen = first_best(scores, among)
    if not math.isfinite(scores[chosen]):
        raise DataError("cross-validation: no candidate could be fitted on the folds")
    return Selection(scores, chosen, n_folds, blocks_text, CV_METHOD, own,
                     tuple(c for c in rejected if c in {g.cutoff for g in grid}))


def friction_candidates(given: str | None) -> tuple[str, ...]:
    """The friction models searched: the given one, else every documented one."""
    return (given,) if given is not None else FRICTION_MODELS
