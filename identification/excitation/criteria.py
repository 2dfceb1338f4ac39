"""Excitation criteria of a stacked base regressor Wb (paper eq. 19 and D-optimality).

``cond``: sigma_max / sigma_min of Wb; ``cond-scaled``: the same with every column scaled
to unit norm; ``logdet``: ``-log det(Wb^T Wb / n_samples)``. Exact values come from an SVD
(:func:`criterion_value`); the optimiser's fast path takes them from the Gram matrix
``Wb^T Wb`` (:func:`criteria_from_grams`) and falls back on the SVD (nan) where the Gram
matrix has lost the digits that matter.
"""

from __future__ import annotations

import math

import numpy as np

CRITERIA = ("cond", "cond-scaled", "logdet")
_GRAM_RATIO_FLOOR = 1e-13  # below this eigenvalue ratio the Gram matrix is not trusted


def singular_values(wb: np.ndarray) -> np.ndarray:
    """Singular values of a tall matrix, decreasing: QR over row chunks (each small enough
    for single-threaded LAPACK), then the SVD of the small triangular factor."""
    ncol = wb.shape[1]
    rows = max(ncol, 200_000 // max(1, ncol**2))
    r = np.zeros((0, ncol))
    for start in range(0, wb.shape[0], rows):
        r = np.linalg.qr(np.vstack([r, wb[start:start + rows]]), mode="r")
    return np.linalg.svd(r, compute_uv=False)


def criterion_from_gram(gram: np.ndarray, criterion: str, n_samples: int) -> float:
    """The criterion from ``Wb^T Wb`` (fast path); inf when Wb is rank deficient."""
    if criterion == "cond-scaled":
        d = np.sqrt(np.diag(gram))
        if np.any(d <= 0):
            return math.inf
        gram = gram / np.outer(d, d)
    eig = np.linalg.eigvalsh(gram)
    if criterion == "logdet":
        if eig[0] <= 0:
            return math.inf
        return float(-np.sum(np.log(eig / n_samples)))
    if eig[0] <= _GRAM_RATIO_FLOOR * eig[-1]:
        return math.nan  # caller falls back on the SVD
    return float(math.sqrt(eig[-1] / eig[0]))


def criterion_value(wb: np.ndarray, criterion: str, n_samples: int) -> float:
    """The criterion from the base regressor itself (SVD; exact, for reporting)."""
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion '{criterion}' (choose from {', '.join(CRITERIA)})")
    if wb.shape[0] < wb.shape[1]:
        return math.inf  # fewer rows than columns: rank deficient
    if criterion == "cond-scaled":
        norms = np.linalg.norm(wb, axis=0)
        if np.any(norms <= 0):
            return math.inf
        wb = wb / norms
    s = singular_values(wb)
    if criterion == "logdet":
        if s[-1] <= 0:
            return math.inf
        return float(-np.sum(np.log(s**2 / n_samples)))
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def criteria_from_grams(grams: np.ndarray, criterion: str, n_samples: int) -> np.ndarray:
    """:func:`criterion_from_gram` of a stack of Gram matrices (P, c, c), all at once;
    nan: use the SVD. ``logdet`` from Cholesky factors (a tenth of the cost of the
    eigenvalues; the same value to rounding)."""
    if criterion == "logdet":
        return _logdet_criteria(grams, n_samples)
    if criterion == "cond-scaled":
        d = np.sqrt(np.diagonal(grams, axis1=1, axis2=2))  # (P, c) column norms
        usable = np.all(d > 0, axis=1)
        d = np.where(usable[:, None], d, 1.0)
        values = _cond_criteria(grams / (d[:, :, None] * d[:, None, :]))
        return np.where(usable, values, math.inf)
    return _cond_criteria(grams)


def _cond_criteria(grams: np.ndarray) -> np.ndarray:
    """sqrt(lambda_max / lambda_min) per Gram matrix (P,); nan below the trusted ratio."""
    eig = np.linalg.eigvalsh(grams)  # (P, c), increasing; LAPACK per matrix
    lo, hi = eig[:, 0], eig[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        values = np.sqrt(hi / lo)
    return np.where(lo <= _GRAM_RATIO_FLOOR * hi, math.nan, values)


def _logdet_criteria(grams: np.ndarray, n_samples: int) -> np.ndarray:
    """-log det(G / n_samples) per Gram matrix (P,) from its Cholesky factor; nan (the
    caller's SVD decides) where it fails or a pivot is too small to trust."""
    values = np.full(grams.shape[0], math.nan)
    try:
        factors = np.linalg.cholesky(grams)
        usable = np.ones(grams.shape[0], dtype=bool)
    except np.linalg.LinAlgError:  # one matrix fails the whole stack: one at a time
        factors = np.ones_like(grams)
        usable = np.zeros(grams.shape[0], dtype=bool)
        for i, gram in enumerate(grams):
            try:
                factors[i] = np.linalg.cholesky(gram)
                usable[i] = True
            except np.linalg.LinAlgError:
                pass
    diag = np.diagonal(factors, axis1=1, axis2=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        logdet = 2.0 * np.sum(np.log(diag), axis=1) - grams.shape[1] * math.log(n_samples)
    values[usable] = -logdet[usable]
    # a pivot this small next to the largest diagonal entry: the Gram matrix has lost the
    # digits that matter, as in _cond_criteria; the caller falls back on the SVD
    scale = np.max(np.diagonal(grams, axis1=1, axis2=2), axis=1)
    untrusted = usable & (np.min(diag, axis=1) ** 2 <= _GRAM_RATIO_FLOOR * scale)
    return np.where(untrusted, math.nan, values)
