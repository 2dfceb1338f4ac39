"""Identification figures (paper Fig. 4-7): measured vs estimated torque, and the error."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from hubo_arm.plots import joint_grid, save_figure

MODEL_COLOURS = ("tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:olive",
                 "tab:cyan", "tab:pink")


def _by_model(values: np.ndarray | Mapping[str, np.ndarray], label: str
              ) -> dict[str, np.ndarray]:
    """One array, or arrays by model name, as a dict."""
    return dict(values) if isinstance(values, Mapping) else {label: values}


def torque_fit_figure(
    t: np.ndarray,
    measured: np.ndarray,
    estimated: np.ndarray | Mapping[str, np.ndarray],
    joint_names: Sequence[str],
    title: str = "Measured and estimated joint torque",
) -> Figure:
    """One subplot per joint: measured torque (light dots, underneath) and the estimated
    torque of each model (``estimated``: one array, or arrays by model name, overlaid as
    lines on top), N m, so that all stay visible where they overlap."""
    models = _by_model(estimated, "estimated")
    fig, axes = joint_grid(joint_names, title, "torque (N m)")
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], ".", color="tab:red", ms=2.0, alpha=0.35, zorder=1,
                label="measured")
        for k, (name, values) in enumerate(models.items()):
            ax.plot(t, values[:, j], "-", color=MODEL_COLOURS[k % len(MODEL_COLOURS)],
                    lw=1.3 if len(models) == 1 else 1.0, zorder=2 + k, label=name)
    axes[0].legend(loc="upper right", fontsize=8)
    return fig


def torque_error_figure(
    t: np.ndarray,
    error: np.ndarray | Mapping[str, np.ndarray],
    joint_names: Sequence[str],
    title: str = "Torque estimation error (estimated - measured)",
    rms: Sequence[float] | Mapping[str, Sequence[float]] | None = None,
) -> Figure:
    """One subplot per joint: estimated minus measured torque (N m) of each model
    (``error``: one array, or arrays by model name, overlaid), with its RMS (``rms`` per
    joint, by model when several, when ``error`` is only the drawn part of a longer
    series)."""
    models = _by_model(error, "error")
    several = len(models) > 1
    given = None if rms is None else (dict(rms) if isinstance(rms, Mapping)
                                      else {next(iter(models)): rms})
    fig, axes = joint_grid(joint_names, title, "error (N m)")
    for j, ax in enumerate(axes):
        lines = []
        for k, (name, values) in enumerate(models.items()):
            colour = MODEL_COLOURS[k % len(MODEL_COLOURS)] if several else "tab:purple"
            ax.plot(t, values[:, j], "-", color=colour, lw=1.0, label=name, zorder=2 + k)
            value = (float(np.sqrt(np.mean(values[:, j] ** 2))) if given is None
                     else float(given[name][j]))
            lines.append(f"{name}: RMS {value:.3g} N m" if several else f"RMS {value:.3g} N m")
        ax.text(0.01, 0.95, "\n".join(lines), transform=ax.transAxes, va="top", fontsize=8,
                zorder=10, bbox={"facecolor": "white", "alpha": 0.75, "edgecolor": "none"})
    if several:
        axes[0].legend(loc="upper right", fontsize=8)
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


def tick_labels(values: Sequence[float], slots: int = 8) -> list[str]:
    """Labels of candidate values on a log axis, thinned so that they do not overlap: a
    value is labelled when it is at least 1/``slots`` of the axis's log span past the last
    labelled one (the first and the last always)."""
    logs = np.log10(np.asarray(values, dtype=float))
    span = float(logs.max() - logs.min()) if logs.size > 1 else 0.0
    labels, last = [], None
    for k, (value, log) in enumerate(zip(values, logs, strict=True)):
        near_end = span > 0 and logs[-1] - log < 0.9 * span / slots and k != len(values) - 1
        if k == len(values) - 1 or last is None or (
                log - last >= 0.9 * span / slots and not near_end):
            labels.append(f"{value:g}")
            last = log
        else:
            labels.append("")
    return labels


def settings_selection_figure(choices: Sequence, title: str = "Settings chosen by "
                              "cross-validation") -> Figure:
    """One panel per setting with candidates (``SettingChoice`` records): the
    cross-validated score (pooled normalised RMS of the left-out blocks) against the
    candidates, the chosen one marked; numbers on a log axis, names as bars."""
    shown = [c for c in choices if c.candidates]
    fig = Figure(figsize=(4.0 * max(len(shown), 1), 3.4))
    for k, choice in enumerate(shown):
        ax = fig.add_subplot(1, max(len(shown), 1), k + 1)
        scores = [np.nan if s is None else s for s in choice.scores]
        if all(isinstance(c, str) for c in choice.candidates):
            x = np.arange(len(choice.candidates))
            colours = ["tab:orange" if c == choice.chosen else "tab:blue"
                       for c in choice.candidates]
            ax.bar(x, scores, color=colours)
            ax.set_xticks(x, choice.candidates, rotation=30, ha="right", fontsize=7)
        else:
            values = [float(c) for c in choice.candidates]
            ax.plot(values, scores, "o-", color="tab:blue")
            if choice.chosen in choice.candidates:
                i = list(choice.candidates).index(choice.chosen)
                ax.plot([values[i]], [scores[i]], "o", color="tab:orange", ms=10,
                        label="chosen")
                ax.legend(fontsize=8)
            if min(values) > 0:
                ax.set_xscale("log")
                ax.set_xticks(values, tick_labels(values), fontsize=7, rotation=45,
                              ha="right", rotation_mode="anchor")
                ax.minorticks_off()
        unit = {"cutoff": " (Hz)", "coulomb_speed": " (rad/s)"}.get(choice.setting, "")
        ax.set_xlabel(choice.setting.replace("_", " ") + unit)
        ax.set_ylabel("cross-validated normalised RMS")
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    return fig
