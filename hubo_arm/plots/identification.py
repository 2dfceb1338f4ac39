"""Identification figures (paper Fig. 4-7): measured vs estimated torque, and the error."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from hubo_arm.plots import joint_grid, save_figure


def torque_fit_figure(
    t: np.ndarray,
    measured: np.ndarray,
    estimated: np.ndarray,
    joint_names: Sequence[str],
    title: str = "Measured and estimated joint torque",
) -> Figure:
    """One subplot per joint: measured torque (light dots, underneath) and estimated torque
    (solid line on top), N m, so that both stay visible where they overlap."""
    fig, axes = joint_grid(joint_names, title, "torque (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], ".", color="tab:red", ms=2.0, alpha=0.35, zorder=1,
                label="measured")
        ax.plot(t, estimated[:, j], "-", color="tab:blue", lw=1.3, zorder=2,
                label="estimated")
    axes[0].legend(loc="upper right", fontsize=8)
    return fig


def torque_error_figure(
    t: np.ndarray,
    error: np.ndarray,
    joint_names: Sequence[str],
    title: str = "Torque estimation error (estimated - measured)",
    rms: Sequence[float] | None = None,
) -> Figure:
    """One subplot per joint: estimated minus measured torque (N m), with its RMS (``rms``
    per joint when ``error`` is only the drawn part of a longer series)."""
    fig, axes = joint_grid(joint_names, title, "error (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, error[:, j], "-", color="tab:purple", lw=1.0)
        value = float(np.sqrt(np.mean(error[:, j] ** 2))) if rms is None else float(rms[j])
        ax.text(0.01, 0.95, f"RMS {value:.3g} N m", transform=ax.transAxes, va="top",
                fontsize=8)
    return fig


def figure_png(fig: Figure) -> bytes:
    """``fig`` as PNG bytes (laid out and rendered like ``save_figure``), then closed."""
    import matplotlib.pyplot as plt

    try:
        fig.tight_layout()
        buffer = io.BytesIO()
        fig.savefig(buffer, dpi=110, format="png")
        return buffer.getvalue()
    finally:
        plt.close(fig)


def plot_torque_fit(
    t: np.ndarray,
    measured: np.ndarray,
    estimated: np.ndarray,
    joint_names: Sequence[str],
    path: str | os.PathLike,
    title: str = "Measured and estimated joint torque",
) -> None:
    """``torque_fit_figure`` saved as a PNG file."""
    save_figure(torque_fit_figure(t, measured, estimated, joint_names, title), path)


def plot_torque_error(
    t: np.ndarray,
    error: np.ndarray,
    joint_names: Sequence[str],
    path: str | os.PathLike,
    title: str = "Torque estimation error (estimated - measured)",
) -> None:
    """``torque_error_figure`` saved as a PNG file."""
    save_figure(torque_error_figure(t, error, joint_names, title), path)
