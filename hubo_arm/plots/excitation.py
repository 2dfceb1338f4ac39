"""Excitation figure: each joint's position, velocity, acceleration and nominal torque
against its limits (paper Fig. 3 shows the positions), and the swarm convergence."""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin
from matplotlib.ticker import FormatStrFormatter, MaxNLocator

from hubo_arm.plots import save_figure
from identification.excitation.problem import ExcitationLimits
from identification.trajectories.fourier import FourierTrajectory

QUANTITIES = (("q", "position", "rad"), ("qd", "velocity", "rad/s"),
              ("qdd", "acceleration", "rad/s^2"), ("tau", "torque", "N m (nominal model)"))


def _signals(model: pin.Model, trajectory: FourierTrajectory, t: np.ndarray) -> dict:
    q, qd, qdd = trajectory.evaluate(t)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(t))])
    return {"q": q, "qd": qd, "qdd": qdd, "tau": tau}


def _bounds(limits: ExcitationLimits, key: str, j: int) -> tuple[float, float]:
    if key == "q":
        return float(limits.q_lower[j]), float(limits.q_upper[j])
    value = float({"qd": limits.v_max, "qdd": limits.a_max, "tau": limits.tau_max}[key][j])
    return -value, value


def _history_panel(ax, history: Sequence[float | None], criterion: str,
                   target: float | None) -> None:
    values = np.array([np.nan if v is None else float(v) for v in history], dtype=float)
    values[~np.isfinite(values)] = np.nan
    ax.plot(np.arange(len(values)), values, color="C0", lw=1.4, marker=".", ms=3,
            label=f"best {criterion}")
    ax.set_xlim(-0.5, max(len(values) - 1, 1) + 0.5)  # whole iterations, even for one
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if np.nanmin(values) > 0:
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax.tick_params(axis="y", which="minor", labelsize=7)
    if target is not None:
        ax.axhline(target, color="C3", ls="--", lw=1.0, label=f"target {target:g}")
    ax.set_xlabel("swarm iteration")
    ax.set_ylabel(f"best {criterion} (feasible)")
    ax.set_title("Particle swarm convergence", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def plot_excitation(
    model: pin.Model,
    trajectory: FourierTrajectory,
    joint_names: Sequence[str],
    limits: ExcitationLimits,
    history: Sequence[float | None],
    path: str | os.PathLike,
    criterion: str = "cond",
    target: float | None = None,
    title: str = "Excitation trajectory",
    reference: FourierTrajectory | None = None,
    reference_label: str = "paper Table III",
    distances: dict | None = None,
) -> None:
    """One row per joint: position (rad), velocity (rad/s), acceleration (rad/s^2) and the
    nominal model's torque (N m), each with its limits dashed; then the best criterion per
    swarm iteration (log scale when positive), only when there is a swarm history, and, with
    ``distances`` (``t``, ``distance``: the smallest distance over the checked pairs, m;
    ``min_distance``; ``closest``: (time, distance, pair)), the distance along the
    trajectory with its closest approach marked.
    Written atomically as PNG."""
    n = len(joint_names)
    has_history = any(v is not None and np.isfinite(float(v)) for v in history)
    bottom = has_history or distances is not None
    rows = n + (1 if bottom else 0)
    fig = plt.figure(figsize=(14, 1.9 * n + (2.6 if bottom else 0.6)))
    grid = fig.add_gridspec(rows, 4, height_ratios=[1.0] * n + ([1.4] if bottom else []))
    t = np.linspace(0.0, trajectory.period, 1001)
    signals = _signals(model, trajectory, t)
    ref = _signals(model, reference, t) if reference is not None else None
    for j, name in enumerate(joint_names):
        for c, (key, label, unit) in enumerate(QUANTITIES):
            ax = fig.add_subplot(grid[j, c])
            ax.plot(t, signals[key][:, j], color="C0", lw=1.3, label="trajectory")
            if ref is not None:
                ax.plot(t, ref[key][:, j], color="C2", lw=0.9, alpha=0.8, label=reference_label)
            low, high = _bounds(limits, key, j)
            ax.axhline(low, color="C3", ls="--", lw=1.0, label="limits")
            ax.axhline(high, color="C3", ls="--", lw=1.0)
            span = high - low
            ax.set_ylim(low - 0.08 * span, high + 0.08 * span)
            peak = np.max(np.abs(signals[key][:, j])) if key != "q" else None
            used = "" if peak is None else f", peak {100 * peak / high:.0f} % of limit"
            ax.set_title(f"{name} {label}{used}", fontsize=8)
            ax.set_ylabel(unit, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            if j == n - 1:
                ax.set_xlabel("time (s)", fontsize=8)
            if j == 0 and c == 0:
                handles, labels = ax.get_legend_handles_labels()
                fig.legend(handles, labels, fontsize=8, loc="upper right", ncol=len(labels))
    if has_history and distances is not None:
        _history_panel(fig.add_subplot(grid[n, :2]), history, criterion, target)
        _distance_panel(fig.add_subplot(grid[n, 2:]), distances)
    elif has_history:
        _history_panel(fig.add_subplot(grid[n, :]), history, criterion, target)
    elif distances is not None:
        _distance_panel(fig.add_subplot(grid[n, :]), distances)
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
    # clear of the title: below the point when it is in the upper half of the panel (the
    # curve's minimum: nothing of the curve lies under it), else above; to the point's
    # left when it is in the right part of the panel
    t = np.asarray(distances["t"], dtype=float)
    right = t.size > 1 and t_c > t.min() + 0.65 * (t.max() - t.min())
    low, high = ax.get_ylim()
    below = high > low and (d_c - low) / (high - low) > 0.5
    ax.annotate(f"{pair[0]} / {pair[1]}\n{d_c:.3f} m at {t_c:.2f} s", (t_c, d_c),
                textcoords="offset points", xytext=(-6 if right else 6, -6 if below else 6),
                va="top" if below else "bottom", ha="right" if right else "left", fontsize=7)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.set_title("Closest approach (self and obstacles)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right" if below else "upper right")
