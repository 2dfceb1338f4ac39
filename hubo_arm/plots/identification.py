"""Identification figures (paper Fig. 4-7): measured vs estimated torque, and the error."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from hubo_arm.plots import joint_grid, save_figure


def plot_torque_fit(
    t: np.ndarray,
    measured: np.ndarray,
    estimated: np.ndarray,
    joint_names: Sequence[str],
    path: str | os.PathLike,
    title: str = "Measured and estimated joint torque",
) -> None:
    """One subplot per joint: measured torque (dotted) and estimated torque (solid), N m."""
    fig, axes = joint_grid(joint_names, title, "torque (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, estimated[:, j], "-", color="tab:blue", lw=1.4, label="estimated")
        ax.plot(t, measured[:, j], ":", color="tab:red", lw=1.6, label="measured")
    axes[0].legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def plot_torque_error(
    t: np.ndarray,
    error: np.ndarray,
    joint_names: Sequence[str],
    path: str | os.PathLike,
    title: str = "Torque estimation error (estimated - measured)",
) -> None:
    """One subplot per joint: estimated minus measured torque (N m), with its RMS."""
    fig, axes = joint_grid(joint_names, title, "error (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, error[:, j], "-", color="tab:purple", lw=1.0)
        rms = float(np.sqrt(np.mean(error[:, j] ** 2)))
        ax.text(0.01, 0.95, f"RMS {rms:.3g} N m", transform=ax.transAxes, va="top", fontsize=8)
    save_figure(fig, path)
