"""Predicted against measured joint torque: the validation metrics (paper section V.C).

With ``e = tau_predicted - tau_measured`` over the samples counted for joint j (every
sample, or those a mask selects: the "moving" samples):

- ``rms_error``: sqrt(mean(e^2)), N m;
- ``normalised_rms``: rms_error / sqrt(mean(tau_measured^2)), dimensionless (the error's
  RMS as a fraction of the measured torque's RMS; None when the measured torque is zero);
- ``max_error``: max |e|, N m;
- ``variance_explained``: 1 - sum(e^2) / sum((tau_measured - mean(tau_measured))^2), the
  fraction of the measured torque's variance the prediction explains (1: all of it, 0: as
  good as the constant mean, negative: worse; None when the measured torque is constant);
- ``n_samples``: the samples counted.

The pooled entry (``overall``) adds the joints' sums: RMS over every (sample, joint) pair,
normalised RMS sqrt(sum e^2 / sum tau^2), the largest error, and 1 - sum e^2 / the sum of
each joint's squared deviations from its own mean (a joint's mean torque is not variance
to explain). ``ErrorSums.pooled`` gives the same over a subset of the joints (those of one
unit, when an arm's joints are not all in N m).

``validation_metrics`` is the one function: measured and predicted torques (and a moving
mask) in, the metrics over all samples and over the moving samples out. ``ErrorSums``
accumulates the same sums over blocks of samples (a long log scored in bounded memory):
one block gives ``validation_metrics``' numbers exactly, several blocks the same to
round-off (the centred sums are merged by Chan's pairwise update).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from identification.errors import InputError

METRIC_NAMES = ("rms_error", "normalised_rms", "max_error", "variance_explained")


@dataclass(frozen=True)
class ErrorMetrics:
    """The metrics of one joint, or of all joints pooled (see the module docstring)."""

    rms_error: float  # N m
    normalised_rms: float | None
    max_error: float  # N m
    variance_explained: float | None
    n_samples: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TorqueScore:
    """Per joint (None: no sample counted) and pooled over the joints (None: none)."""

    joints: dict[str, ErrorMetrics | None]
    overall: ErrorMetrics | None

    def to_dict(self) -> dict[str, Any]:
        return {"joints": {k: None if v is None else v.to_dict() for k, v in self.joints.items()},
                "overall": None if self.overall is None else self.overall.to_dict()}


@dataclass(frozen=True)
class ValidationMetrics:
    """The metrics over every sample (``all``) and over the samples where each joint moves
    (``moving``; None when no mask was given)."""

    all: TorqueScore
    moving: TorqueScore | None


def _ratio(a: float, b: float) -> float | None:
    return float(a / b) if b > 0 else None


class ErrorSums:
    """The sums behind the metrics, per joint, added block by block (``add``) and merged
    (``merge``); ``score`` gives the metrics."""

    def __init__(self, n_joints: int):
        self.count = np.zeros(n_joints, dtype=np.int64)
        self.error2 = np.zeros(n_joints)  # sum of e^2
        self.error_max = np.zeros(n_joints)  # max |e|
        self.measured2 = np.zeros(n_joints)  # sum of tau^2
        self.mean = np.zeros(n_joints)  # mean of tau
        self.centred2 = np.zeros(n_joints)  # sum of (tau - mean)^2

    def add(self, measured: np.ndarray, predicted: np.ndarray,
            mask: np.ndarray | None = None) -> None:
        """Add samples: torques (n, n_joints) in N m; ``mask`` (n, n_joints) booleans counts
        joint j's sample only where True (default: every sample)."""
        measured, predicted = _checked(measured, predicted, self.count.shape[0])
        if not measured.shape[0]:
            return
        error = predicted - measured
        if mask is None:
            count = np.full(measured.shape[1], measured.shape[0], dtype=np.int64)
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != measured.shape:
                raise InputError(f"moving mask {mask.shape} and torques {measured.shape} "
                                 "differ in shape", value=str(mask.shape))
            count = np.count_nonzero(mask, axis=0).astype(np.int64)
            error = np.where(mask, error, 0.0)
            measured = np.where(mask, measured, 0.0)
        total = np.sum(measured, axis=0)
        block_mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
        deviation = measured - block_mean
        if mask is not None:
            deviation = np.where(mask, deviation, 0.0)
        self._merge(count, np.sum(error**2, axis=0), np.max(np.abs(error), axis=0),
                    np.sum(measured**2, axis=0), block_mean, np.sum(deviation**2, axis=0))

    def _merge(self, count, error2, error_max, measured2, mean, centred2) -> None:
        both = self.count + count
        safe = np.maximum(both, 1)
        delta = mean - self.mean
        self.centred2 = self.centred2 + centred2 + delta**2 * (self.count * count) / safe
        self.mean = np.where(both > 0, self.mean + delta * count / safe, 0.0)
        self.count = both
        self.error2 = self.error2 + error2
        self.error_max = np.maximum(self.error_max, error_max)
        self.measured2 = self.measured2 + measured2

    def merge(self, other: ErrorSums) -> ErrorSums:
        """The sums of both sets of samples (a new accumulator)."""
        out = ErrorSums(self.count.shape[0])
        out._merge(self.count, self.error2, self.error_max, self.measured2, self.mean,
                   self.centred2)
        out._merge(other.count, other.error2, other.error_max, other.measured2, other.mean,
                   other.centred2)
        return out

    @property
    def n_counted(self) -> int:
        """(sample, joint) pairs counted."""
        return int(self.count.sum())

    def rms_error(self) -> np.ndarray:
        """RMS error per joint (N m), 0 where nothing was counted."""
        return np.sqrt(self.error2 / np.maximum(self.count, 1))

    def score(self, joint_names: Sequence[str]) -> TorqueScore:
        """The metrics per joint and pooled (a joint with no sample counted is None)."""
        names = list(joint_names)
        if len(names) != self.count.shape[0]:
            raise InputError(f"{len(names)} joint names for {self.count.shape[0]} torque "
                             "columns", value=len(names))
        joints = {name: _entry(self.error2[j], self.error_max[j], self.measured2[j],
                               self.centred2[j], int(self.count[j])) if self.count[j] else None
                  for j, name in enumerate(names)}
        return TorqueScore(joints, self.pooled(range(len(names))))

    def pooled(self, joints: Sequence[int]) -> ErrorMetrics | None:
        """The pooled entry (module docstring) of the joints ``joints`` (column indices)
        alone, None when none of their samples was counted: e.g. the joints of one unit,
        N m or N, on an arm with both revolute and prismatic joints."""
        pick = np.asarray(list(joints), dtype=int)
        total = int(self.count[pick].sum())
        if not total:
            return None
        return _entry(float(self.error2[pick].sum()), float(self.error_max[pick].max()),
                      float(self.measured2[pick].sum()), float(self.centred2[pick].sum()),
                      total)


def _entry(error2: float, error_max: float, measured2: float, centred2: float,
           count: int) -> ErrorMetrics:
    return ErrorMetrics(
        rms_error=float(np.sqrt(error2 / count)),
        normalised_rms=_ratio(float(np.sqrt(error2)), float(np.sqrt(measured2))),
        max_error=float(error_max),
        variance_explained=None if not centred2 > 0 else float(1.0 - error2 / centred2),
        n_samples=int(count),
    )


def _checked(measured: Any, predicted: Any, n_joints: int | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    measured = np.asarray(measured, dtype=float)
    predicted = np.asarray(predicted, dtype=float)
    if measured.shape != predicted.shape or measured.ndim != 2:
        raise InputError(f"measured {measured.shape} and predicted {predicted.shape} torques "
                         "differ in shape (both must be samples x joints)",
                         value=str(predicted.shape))
    if n_joints is not None and measured.shape[1] != n_joints:
        raise InputError(f"{measured.shape[1]} torque columns for {n_joints} joints",
                         value=measured.shape[1])
    if not (np.all(np.isfinite(measured)) and np.all(np.isfinite(predicted))):
        raise InputError("measured or predicted torques hold NaN or infinity")
    return measured, predicted


def validation_metrics(measured: np.ndarray, predicted: np.ndarray,
                       moving: np.ndarray | None = None,
                       joint_names: Sequence[str] | None = None) -> ValidationMetrics:
    """The metrics of ``predicted`` against ``measured`` torques, both (n_samples, n_joints)
    in N m, over every sample and, with ``moving`` ((n_samples, n_joints) booleans: where
    each joint moves), over the moving samples; joints named ``joint_names`` (default
    ``"0"``, ``"1"``, ...). InputError for shapes that differ, no sample or a non-finite
    value."""
    measured, predicted = _checked(measured, predicted)
    if measured.shape[0] == 0:
        raise InputError("no samples to compare", value=0)
    names = [str(j) for j in range(measured.shape[1])] if joint_names is None \
        else list(joint_names)
    every = ErrorSums(measured.shape[1])
    every.add(measured, predicted)
    moved = None
    if moving is not None:
        sums = ErrorSums(measured.shape[1])
        sums.add(measured, predicted, moving)
        moved = sums.score(names)
    return ValidationMetrics(every.score(names), moved)
