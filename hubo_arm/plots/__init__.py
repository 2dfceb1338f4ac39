"""Matplotlib figures (PNG) for every stage: one figure per topic, one subplot per joint.

This module holds the shared layout; each stage has its own module
(``excitation``, ``identification``, ``control``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from identification.io.atomic import atomic_write  # noqa: E402


def joint_grid(
    joint_names: Sequence[str], title: str, ylabel: str, xlabel: str = "time (s)"
) -> tuple[Figure, list[Axes]]:
    """A figure with one subplot per joint (two columns), titled and labelled with units."""
    n = len(joint_names)
    cols = 2 if n > 1 else 1
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.3 * rows + 0.8), sharex=True, squeeze=False)
    flat = list(axes.ravel())
    for ax, name in zip(flat, joint_names, strict=False):
        ax.set_title(name, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    for ax in flat[n:]:
        ax.set_visible(False)
    for ax in flat[max(0, n - cols) : n]:  # the lowest visible panel of each column
        ax.set_xlabel(xlabel)
        ax.tick_params(axis="x", labelbottom=True)  # sharex shows them on the last row only
    fig.suptitle(title)
    return fig, flat[:n]


def save_figure(fig: Figure, path: str | os.PathLike) -> None:
    """Save ``fig`` as PNG atomically and close it."""
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
