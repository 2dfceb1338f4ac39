"""Plots of the control stage: tracking (paper Fig. 9), tracking error (Fig. 10), torques
(Fig. 11-12), parameter estimates, and a torque comparison of several runs."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from hubo_arm.plots import joint_grid, save_figure


def _limit_lines(ax, limit: float, data: np.ndarray, name: str) -> None:
    """Effort limits as dotted lines if they are within view, else in the subplot title."""
    peak = float(np.max(np.abs(data))) if data.size else 0.0
    if limit <= 1.5 * peak:
        for sign in (-1, 1):
            ax.axhline(sign * limit, color="k", ls=":", lw=0.8)
    else:
        ax.set_title(f"{name} (limit ±{limit:g} N m, off scale)", fontsize=10)


def _names(run: Mapping[str, Any], joint_names: Sequence[str] | None) -> list[str]:
    if joint_names is not None:
        return list(joint_names)
    if "joint_names" in run:
        return [str(x) for x in np.asarray(run["joint_names"])]
    return [f"joint {j + 1}" for j in range(np.asarray(run["q"]).shape[1])]


def plot_tracking(run: Mapping[str, Any], path: str | os.PathLike,
                  joint_names: Sequence[str] | None = None,
                  q_limits: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """Actual (solid) and desired (dashed) joint positions, rad, per joint; position limits
    (``q_limits`` = lower, upper) dotted where they are near the motion."""
    names = _names(run, joint_names)
    t = np.asarray(run["t"])
    fig, axes = joint_grid(names, "Joint tracking: actual (solid) and desired (dashed)",
                           "angle (rad)")
    q, q_d = np.asarray(run["q"]), np.asarray(run["q_d"])
    for j, ax in enumerate(axes):
        ax.plot(t, q[:, j], color="C0", lw=1.2, label="actual")
        ax.plot(t, q_d[:, j], color="C1", lw=1.0, ls="--", label="desired")
        if q_limits is not None:
            lo, hi = float(q_limits[0][j]), float(q_limits[1][j])
            span = max(float(np.ptp(q[:, j])), 1e-3)
            for limit in (lo, hi):
                if np.isfinite(limit) and (q[:, j].min() - span <= limit
                                           <= q[:, j].max() + span):
                    ax.axhline(limit, color="k", ls=":", lw=0.8)
    axes[0].legend(loc="upper right", fontsize=8)
    save_figure(fig, path)
    return Path(path)


def plot_tracking_error(run: Mapping[str, Any], path: str | os.PathLike,
                        joint_names: Sequence[str] | None = None) -> Path:
    """Tracking error q - q_d, rad, per joint (the unit of the report's tables)."""
    names = _names(run, joint_names)
    t = np.asarray(run["t"])
    e = np.asarray(run["q"]) - np.asarray(run["q_d"])
    fig, axes = joint_grid(names, "Tracking error q - q_d", "error (rad)")
    for j, ax in enumerate(axes):
        ax.plot(t, e[:, j], color="C3", lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
    save_figure(fig, path)
    return Path(path)


def plot_torques(run: Mapping[str, Any], path: str | os.PathLike,
                 joint_names: Sequence[str] | None = None,
                 tau_max: np.ndarray | None = None, title: str = "Joint torques") -> Path:
    """Applied joint torques, N m, with the effort limits dotted."""
    names = _names(run, joint_names)
    t = np.asarray(run["t"])
    tau = np.asarray(run["tau"])
    fig, axes = joint_grid(names, title, "torque (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, tau[:, j], color="C2", lw=0.9)
        if tau_max is not None:
            _limit_lines(ax, float(tau_max[j]), tau[:, j], names[j])
    save_figure(fig, path)
    return Path(path)


PARAMETER_KINDS = (("mass", (0,), "kg"), ("first moments m c", (1, 2, 3), "kg m"),
                   ("inertia about the joint frame", (4, 5, 6, 7, 8, 9), "kg m^2"))
FIELDS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


def plot_parameters(run: Mapping[str, Any], path: str | os.PathLike,
                    joint_names: Sequence[str] | None = None) -> Path:
    """Change of each adapted parameter since t = 0: one panel per kind of parameter (mass
    kg, first moments kg m, inertias kg m^2) with every link's in standard coordinates; one
    panel for all in base coordinates (each in the unit of its leading column); and one
    panel for the joint terms (friction, rotor inertia; the run's ``joint_terms``)."""
    names = _names(run, joint_names)
    t = np.asarray(run["t"])
    theta = np.asarray(run["theta_hat"])
    change = theta - theta[0]
    n = len(names)
    terms = [str(x) for x in np.asarray(run.get("joint_terms", []))]
    n_rigid = theta.shape[1] - len(terms) * n
    rigid, extra = change[:, :n_rigid], change[:, n_rigid:]
    if n_rigid == 10 * n:
        rows = len(PARAMETER_KINDS) + (1 if terms else 0)
        fig, axes = plt.subplots(rows, 1, figsize=(11, 8.5 + 2.0 * (rows - 3)), sharex=True)
        for ax, (kind, offsets, unit) in zip(axes, PARAMETER_KINDS, strict=False):
            for j in range(n):
                for k in offsets:
                    ax.plot(t, rigid[:, 10 * j + k], lw=0.9, color=f"C{j % 10}",
                            alpha=0.9 if k == offsets[0] else 0.6,
                            label=names[j] if k == offsets[0] else None)
            ax.set_title(f"{kind} ({', '.join(FIELDS[k] for k in offsets)} of every link)",
                         fontsize=9)
            ax.set_ylabel(f"change ({unit})")
            ax.grid(True, alpha=0.3)
        axes[0].legend(loc="upper left", fontsize=7, ncol=min(n, 7), title="link moved by")
        fig.suptitle("Parameter estimates: theta_hat(t) - theta_hat(0)")
    else:
        rows = 2 if terms else 1
        fig, axes = plt.subplots(rows, 1, figsize=(11, 4 * rows), sharex=True, squeeze=False)
        axes = axes[:, 0]
        axes[0].plot(t, rigid, lw=0.8)
        axes[0].set_ylabel("change (unit of each base parameter)")
        axes[0].grid(True, alpha=0.3)
        fig.suptitle(f"Base parameter estimates ({n_rigid}): theta_hat(t) - theta_hat(0)")
    if terms:
        ax = axes[-1]
        for k, term in enumerate(terms):
            for j in range(n):
                ax.plot(t, extra[:, k * n + j], lw=0.9, color=f"C{j % 10}",
                        ls=("-", "--", ":", "-.")[k % 4],
                        label=f"{term} {names[j]}" if j == 0 or k == 0 else None)
        ax.set_title(f"joint terms ({', '.join(terms)}: N m s/rad, N m, kg m^2)", fontsize=9)
        ax.set_ylabel("change")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=7, ncol=min(n + len(terms), 7))
    axes[-1].set_xlabel("time (s)")
    save_figure(fig, path)
    return Path(path)


def plot_torque_comparison(runs: Mapping[str, Mapping[str, Any]], path: str | os.PathLike,
                           joint_names: Sequence[str] | None = None,
                           tau_max: np.ndarray | None = None) -> Path:
    """Torques of several runs overlaid per joint (e.g. identified vs zero start, Fig. 11-12).

    ``runs`` maps a label to an npz-like mapping with ``t`` and ``tau``.
    """
    if not runs:
        raise ValueError("plot_torque_comparison: no runs given")
    first = next(iter(runs.values()))
    names = _names(first, joint_names)
    fig, axes = joint_grid(names, "Joint torques: " + " vs ".join(runs), "torque (N m)")
    for k, (label, run) in enumerate(runs.items()):
        t, tau = np.asarray(run["t"]), np.asarray(run["tau"])
        for j, ax in enumerate(axes):
            ax.plot(t, tau[:, j], color=f"C{k}", lw=0.9, alpha=0.85, label=label)
    if tau_max is not None:
        stacked = [np.asarray(run["tau"]) for run in runs.values()]
        for j, ax in enumerate(axes):
            column = np.concatenate([tau[:, j] for tau in stacked])
            _limit_lines(ax, float(tau_max[j]), column, names[j])
    axes[0].legend(loc="upper right", fontsize=8)
    save_figure(fig, path)
    return Path(path)


def plot_error_comparison(runs: Mapping[str, Mapping[str, Any]], path: str | os.PathLike,
                          joint_names: Sequence[str] | None = None) -> Path:
    """Tracking errors (rad) of several runs overlaid per joint."""
    if not runs:
        raise ValueError("plot_error_comparison: no runs given")
    first = next(iter(runs.values()))
    names = _names(first, joint_names)
    fig, axes = joint_grid(names, "Tracking error: " + " vs ".join(runs), "error (rad)")
    for k, (label, run) in enumerate(runs.items()):
        t = np.asarray(run["t"])
        e = np.asarray(run["q"]) - np.asarray(run["q_d"])
        for j, ax in enumerate(axes):
            ax.plot(t, e[:, j], color=f"C{k}", lw=0.9, alpha=0.85, label=label)
    axes[0].legend(loc="upper right", fontsize=8)
    save_figure(fig, path)
    return Path(path)


def run_plots(
    run: Mapping[str, Any], joint_names: Sequence[str], tau_max: np.ndarray | None = None,
    q_limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Callable[[Path], Path]]:
    """The plots of one control run: file name -> function drawing it into a given path."""
    return {
        "tracking.png": lambda path: plot_tracking(run, path, joint_names, q_limits),
        "tracking_error.png": lambda path: plot_tracking_error(run, path, joint_names),
        "torques.png": lambda path: plot_torques(run, path, joint_names, tau_max),
        "parameters.png": lambda path: plot_parameters(run, path, joint_names),
    }


def plot_run(run: Mapping[str, Any], joint_names: Sequence[str], out_dir: str | os.PathLike,
             tau_max: np.ndarray | None = None,
             q_limits: tuple[np.ndarray, np.ndarray] | None = None) -> list[Path]:
    """All plots of one control run into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    return [draw(out / name) for name, draw in run_plots(run, joint_names, tau_max,
                                                          q_limits).items()]
