"""Held-out blocks of an identification log, for choosing the prior weight by prediction.

A block is a piece of the regression ``W theta = tau`` compressed to a factor: a
``streaming.reduction.ReducedSystem`` (e.g. one file of a multi-file log, or one time
window of a single log) or a pair ``(factor, n_rows)`` with ``||factor [theta; -1]||^2``
the block's residual energy for every full vector theta (``ReducedSystem.physical_factor``).
The blocks together are the whole system: their energies add up to its energy.

Which blocks to use is the caller's choice; what they should be:

- several runs (files) of a log: one block per run. A run predicting another is what a
  model is for, and what a run shares in itself (a sensor offset, the temperature of
  the gears, a cable's pull) is shared by every time window of it, so windows of the
  same run are not independent enough (measured on the KUKA logs: design note);
- one run: ``DEFAULT_BLOCKS`` contiguous time windows of it (``dense_blocks`` for a
  system in memory; ``BlockedAccumulator`` for a streamed one).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from identification.errors import InputError
from identification.regressor.base_parameters import BaseParameters
from identification.streaming.reduction import QRAccumulator, ReducedSystem

DEFAULT_BLOCKS = 5  # contiguous time windows of a single run
MIN_BLOCKS = 2
GRAM_TOLERANCE = 1e-8  # relative: the blocks' quadratic forms must add up to the whole's


def block_factor(block: Any, projection: np.ndarray) -> tuple[np.ndarray, int]:
    """``(factor, n_rows)`` of a block: a ReducedSystem or a ``(factor, n_rows)`` pair."""
    if isinstance(block, ReducedSystem):
        return block.physical_factor(projection), int(block.rows)
    try:
        factor, rows = block
    except (TypeError, ValueError) as exc:
        raise InputError("a held-out block must be a ReducedSystem or a (factor, n_rows) "
                         f"pair, got {type(block).__name__}") from exc
    factor = np.asarray(factor, dtype=float)
    if factor.ndim != 2 or factor.shape[1] != projection.shape[1] + 1:
        raise InputError(f"held-out block factor has shape {factor.shape}, expected "
                         f"(k, {projection.shape[1] + 1})")
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or rows < 1:
        raise InputError(f"held-out block n_rows must be a whole number >= 1, got {rows!r}",
                         value=rows)
    return factor, int(rows)


def check_blocks(blocks: Sequence[tuple[np.ndarray, int]], factor: np.ndarray,
                 n_rows: int) -> None:
    """InputError unless the blocks are the whole system: their rows add up to ``n_rows``
    and their quadratic forms ``F_k^T F_k`` to the whole factor's (relative
    ``GRAM_TOLERANCE``)."""
    if len(blocks) < MIN_BLOCKS:
        raise InputError(f"{len(blocks)} held-out block given, at least {MIN_BLOCKS} needed",
                         value=len(blocks), limit=MIN_BLOCKS)
    rows = sum(r for _, r in blocks)
    if rows != n_rows:
        raise InputError(f"the held-out blocks have {rows} rows, the system {n_rows}",
                         value=rows, limit=n_rows)
    gram = factor.T @ factor
    parts = sum(f.T @ f for f, _ in blocks)
    difference = float(np.max(np.abs(parts - gram)))
    scale = float(np.max(np.abs(gram))) or 1.0
    if difference > GRAM_TOLERANCE * scale:
        raise InputError(f"the held-out blocks are not the system's rows (their quadratic "
                         f"forms differ by {difference / scale:.3g} relative)",
                         value=difference / scale, limit=GRAM_TOLERANCE)


def dense_blocks(w: np.ndarray, tau: np.ndarray, base: BaseParameters, n_joints: int,
                 n_blocks: int = DEFAULT_BLOCKS,
                 weights: np.ndarray | None = None) -> list[ReducedSystem]:
    """``n_blocks`` contiguous blocks of samples of a sample-major system in memory
    (``n_joints`` rows per sample), each a ReducedSystem of ``sqrt(weights)`` times its
    base-regressor rows, as ``physical_estimate(w, tau, ..., weights)`` compresses them."""
    w = np.asarray(w, dtype=float)
    tau = np.asarray(tau, dtype=float).reshape(-1)
    if w.ndim != 2 or w.shape[0] != tau.shape[0] or w.shape[0] % n_joints:
        raise InputError(f"observation matrix {w.shape} and {tau.shape[0]} torques are not "
                         f"whole samples of {n_joints} joints")
    n_samples = w.shape[0] // n_joints
    if not (isinstance(n_blocks, (int, np.integer)) and MIN_BLOCKS <= n_blocks <= n_samples):
        raise InputError(f"n_blocks must be between {MIN_BLOCKS} and the {n_samples} samples, "
                         f"got {n_blocks!r}", value=n_blocks)
    sqrt_w = np.ones(w.shape[0]) if weights is None else np.sqrt(
        np.asarray(weights, dtype=float).reshape(-1))
    w_base = base.base_regressor(w) * sqrt_w[:, None]
    tau = tau * sqrt_w
    edges = np.linspace(0, n_samples, n_blocks + 1).round().astype(int) * n_joints
    out = []
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        accumulator = QRAccumulator(base.n_base, n_joints)
        accumulator.add(w_base[start:stop], tau[start:stop])
        out.append(accumulator.system())
    return out


class BlockedAccumulator:
    """A ``QRAccumulator`` for ``streaming.stream.reduce_segment`` that keeps contiguous
    blocks of about ``block_samples`` samples apart: ``system()`` is the whole reduction,
    ``block_systems()`` one ReducedSystem per block, in time order. The stream adds a
    chunk of samples as each joint's rows (``add_joint_rows``) then their count
    (``count``); a chunk goes whole to the block its first sample falls in, so a block
    holds whole chunks: give ``reduce_segment`` ``block=`` well below ``block_samples``
    (the filtered stream may fold a few of its blocks at once)."""

    def __init__(self, template: QRAccumulator, block_samples: int):
        if not (isinstance(block_samples, (int, np.integer)) and block_samples >= 1):
            raise InputError(f"block_samples must be a whole number >= 1, got {block_samples!r}",
                             value=block_samples)
        self.template = template
        self.n_base = template.n_base
        self.n_joints = template.n_joints
        self.columns = template.columns
        self.block_samples = int(block_samples)
        self.blocks: list[QRAccumulator] = []
        self.n_samples = 0
        self._pending: list[tuple[int, np.ndarray]] = []

    def _new_block(self) -> QRAccumulator:
        return QRAccumulator(self.n_base, self.n_joints, [c.copy() for c in self.columns])

    def add_joint_rows(self, j: int, rows: np.ndarray) -> None:
        """Rows of joint j (restricted to its columns, tau last) of the current chunk."""
        self._pending.append((j, np.asarray(rows, dtype=float)))

    def count(self, n_samples: int) -> None:
        """The current chunk's samples: its rows go to the block of its first sample."""
        index = self.n_samples // self.block_samples
        while len(self.blocks) <= index:
            self.blocks.append(self._new_block())
        target = self.blocks[index]
        for j, rows in self._pending:
            target.add_joint_rows(j, rows)
        target.count(n_samples)
        self._pending = []
        self.n_samples += int(n_samples)

    def add(self, w_base: np.ndarray, tau: np.ndarray) -> None:
        """Fold in whole samples (as ``QRAccumulator.add``) into the current block."""
        n = np.asarray(tau).size // self.n_joints
        index = self.n_samples // self.block_samples
        while len(self.blocks) <= index:
            self.blocks.append(self._new_block())
        self.blocks[index].add(w_base, tau)
        self.n_samples += n

    def block_systems(self) -> list[ReducedSystem]:
        """One ReducedSystem per block of samples, in time order."""
        return [b.system() for b in self.blocks]

    def system(self) -> ReducedSystem:
        """The reduction of every row added (the blocks combined)."""
        systems = self.block_systems()
        if not systems:
            return self._new_block().system()
        out = systems[0]
        for other in systems[1:]:
            out = out.combine(other)
        return out
