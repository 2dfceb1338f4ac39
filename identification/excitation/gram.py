"""Gram matrix ``Wb^T Wb`` of a stacked base regressor, skipping the chain's structural zeros.

Joint i's torque depends only on the inertia of the links carried by joint i (its
subtree): in a serial arm, row i of the joint torque regressor is zero in the columns of
links 1 .. i-1. Summing each joint's rows into the block of the Gram matrix that its
non-zero columns span costs about a third (6 joints: 47 %) of the dense product, and
gives the same matrix to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

_SYRK_VALUES = 200_000  # rows x columns^2 per BLAS call: below OpenBLAS's threading size


@dataclass(frozen=True)
class RowSupport:
    """The base columns that row ``row`` (a joint's velocity index) of the regressor can
    reach: ``columns`` (positions among the base columns, increasing); ``block`` is the
    same as a slice when they are contiguous (the usual case: a serial chain), else None."""

    row: int
    columns: np.ndarray
    block: slice | None


def row_supports(model: pin.Model, base_indices: np.ndarray) -> list[RowSupport]:
    """Per velocity index, the base columns (positions in ``base_indices``, which index the
    10 x njoints standard columns, 10 per joint in Pinocchio's order) of the links in its
    joint's subtree. Rows that reach no base column are left out."""
    base_indices = np.asarray(base_indices, dtype=np.intp)
    link_of_column = base_indices // 10 + 1  # joint id of each base column's link
    supports = []
    for joint in range(1, model.njoints):
        carried = np.isin(link_of_column, np.asarray(list(model.subtrees[joint]), dtype=np.intp))
        columns = np.flatnonzero(carried)
        if columns.size == 0:
            continue
        contiguous = columns[-1] - columns[0] + 1 == columns.size
        block = slice(int(columns[0]), int(columns[-1]) + 1) if contiguous else None
        first = model.idx_vs[joint]
        for row in range(first, first + model.nvs[joint]):
            supports.append(RowSupport(row, columns, block))
    return supports


def add_gram(x: np.ndarray, out: np.ndarray) -> None:
    """``out += x.T @ x`` in row chunks small enough for single-threaded BLAS (the same
    rounding whatever the process's BLAS thread count)."""
    rows = max(1, _SYRK_VALUES // max(1, x.shape[1] ** 2))
    for start in range(0, x.shape[0], rows):
        chunk = x[start:start + rows]
        out += chunk.T @ chunk  # numpy calls BLAS syrk for X.T @ X


def sparse_gram(wb: np.ndarray, supports: list[RowSupport], out: np.ndarray) -> np.ndarray:
    """``out = W^T W`` for base regressor blocks ``wb`` (samples, nv, c): each row's samples
    added into the block its support spans (zero elsewhere by the chain's structure)."""
    out[...] = 0.0
    for support in supports:
        rows = wb[:, support.row, :]
        if support.block is not None:
            add_gram(rows[:, support.block], out[support.block, support.block])
        else:
            part = np.zeros((support.columns.size, support.columns.size))
            add_gram(rows[:, support.columns], part)
            out[np.ix_(support.columns, support.columns)] += part
    return out


def add_gram_of_rows(x: np.ndarray, out: np.ndarray) -> None:
    """``out += x @ x.T`` for x (columns, samples), in sample chunks small enough for
    single-threaded BLAS (as :func:`add_gram`)."""
    step = max(1, _SYRK_VALUES // max(1, x.shape[0] ** 2))
    for start in range(0, x.shape[1], step):
        chunk = x[:, start:start + step]
        out += chunk @ chunk.T  # numpy calls BLAS syrk for X @ X.T


def sparse_gram_of_rows(rows: np.ndarray, samples: slice, supports: list[RowSupport],
                        out: np.ndarray) -> np.ndarray:
    """``out = Wb^T Wb`` of the samples ``samples`` of base regressor rows laid out as
    (nv, c, samples) (the batch regressor's layout), block by block as :func:`sparse_gram`."""
    out[...] = 0.0
    for support in supports:
        row = rows[support.row]
        if support.block is not None:
            add_gram_of_rows(row[support.block, samples], out[support.block, support.block])
        else:
            part = np.zeros((support.columns.size, support.columns.size))
            add_gram_of_rows(row[support.columns, samples], part)
            out[np.ix_(support.columns, support.columns)] += part
    return out


def supports_hold(regressor: np.ndarray, base_indices: np.ndarray,
                  supports: list[RowSupport]) -> bool:
    """Is a regressor sample (nv, 10 njoints) exactly zero outside the supports? (Rows
    without a support must be zero in every base column.)"""
    base = regressor[:, np.asarray(base_indices, dtype=np.intp)]
    inside = np.zeros(base.shape, dtype=bool)
    for support in supports:
        inside[support.row, support.columns] = True
    return not np.any(base[~inside])
