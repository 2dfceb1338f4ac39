"""Excitation figure: joint positions with their limits (paper Fig. 3) and swarm convergence."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FormatStrFormatter, MaxNLocator

from hubo_arm.plots import save_figure
from identification.fourier import FourierTrajectory


def plot_excitation(
    trajectory: FourierTrajectory,
    joint_names: Sequence[str],
    q_lower: np.ndarray,
    q_upper: np.ndarray,
    history: Sequence[float | None],
    path: str | os.PathLike,
    criterion: str = "cond",
    target: float | None = None,
    title: str = "Excitation trajectory",
    reference: FourierTrajectory | None = None,
    reference_label: str = "paper Table III",
    distances: dict | None = None,
) -> None:
    """One subplot per joint (position in rad, limits dashed), then the best criterion per
    swarm iteration (log scale when positive) and, with ``distances`` (``t``, ``distance``:
    the smallest distance over the checked pairs, m; ``min_distance``; ``closest``: (time,
    distance, pair)), the distance along the trajectory with its closest approach marked.
    Written atomically as PNG."""
    n = len(joint_names)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig = plt.figure(figsize=(11, 2.2 * rows + 3.0))
    grid = fig.add_gridspec(rows + 1, cols, height_ratios=[1.0] * rows + [1.3])
    t = np.linspace(0.0, trajectory.period, 2001)
    q, _, _ = trajectory.evaluate(t)
    q_ref = reference.evaluate(t)[0] if reference is not None else None
    for j, name in enumerate(joint_names):
        ax = fig.add_subplot(grid[j // cols, j % cols])
        ax.plot(t, q[:, j], color="C0", lw=1.4, label="trajectory")
        if q_ref is not None:
            ax.plot(t, q_ref[:, j], color="C2", lw=1.0, alpha=0.8, label=reference_label)
        ax.axhline(q_lower[j], color="C3", ls="--", lw=1.0, label="limits")
        ax.axhline(q_upper[j], color="C3", ls="--", lw=1.0)
        span = q_upper[j] - q_lower[j]
        ax.set_ylim(q_lower[j] - 0.08 * span, q_upper[j] + 0.08 * span)
        ax.set_title(name, fontsize=10)
        ax.set_ylabel("q (rad)")
        ax.grid(True, alpha=0.3)
        if j // cols == rows - 1 or j + cols >= n:
            ax.set_xlabel("time (s)")
        if j == 0:
            handles, labels = ax.get_legend_handles_labels()
            fig.legend(handles, labels, fontsize=8, loc="upper right", ncol=len(labels))
    ax = fig.add_subplot(grid[rows, :] if distances is None else grid[rows, 0])
    values = np.array([np.nan if v is None else float(v) for v in history], dtype=float)
    values[~np.isfinite(values)] = np.nan
    if np.any(np.isfinite(values)):
        ax.plot(np.arange(len(values)), values, color="C0", lw=1.4, marker=".", ms=3,
                label=f"best {criterion}")
        ax.set_xlim(-0.5, max(len(values) - 1, 1) + 0.5)  # whole iterations, even for one
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if np.nanmin(values) > 0:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
            ax.tick_params(axis="y", which="minor", labelsize=7)
    else:
        ax.text(0.5, 0.5, "no swarm history (built-in trajectory)", ha="center",
                va="center", transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
    if target is not None and np.any(np.isfinite(values)):
        ax.axhline(target, color="C3", ls="--", lw=1.0, label=f"target {target:g}")
    ax.set_xlabel("swarm iteration")
    ax.set_ylabel(f"best {criterion} (feasible)")
    ax.set_title("Particle swarm convergence", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if distances is not None:
        _distance_panel(fig.add_subplot(grid[rows, 1]), distances)
    fig.suptitle(title)
    save_figure(fig, path)


def _distance_panel(ax, distances: dict) -> None:
    """Smallest distance between checked pairs (m) over time, the minimum dashed."""
    ax.plot(distances["t"], distances["distance"], color="C0", lw=1.2,
            label="smallest distance")
    ax.axhline(distances["min_distance"], color="C3", ls="--", lw=1.0,
               label=f"minimum {distances['min_distance']:g} m")
    t_c, d_c, pair = distances["closest"]
    ax.plot([t_c], [d_c], "o", color="C3", ms=5)
    ax.annotate(f"{pair[0]} / {pair[1]}\n{d_c:.3f} m at {t_c:.2f} s", (t_c, d_c),
                textcoords="offset points", xytext=(6, 6), fontsize=7)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.set_title("Closest approach (self and obstacles)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
