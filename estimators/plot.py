"""The seed's Fig. 7: estimates with confidence intervals against the measurement index."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np

from .online import FilterHistory

SIGMAS = 3.0


def plot_estimates(history: FilterHistory, path: str | Path, truth: Mapping[str, float] | None = None,
                   final: Mapping[str, float] | None = None, title: str = "") -> Path:
    """One panel per uncertainty variable: the recursive estimate after each measurement with its
    +-3 sigma band, the true value (if known, dashed) and the batch estimate (if given, dotted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = history.measured
    index = np.arange(1, int(rows.sum()) + 1)
    mean, std = history.mean[rows], history.std[rows]
    n = len(history.names)
    columns = min(3, n)
    lines = math.ceil(n / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 2.8 * lines), squeeze=False)
    for k, name in enumerate(history.names):
        ax = axes[k // columns][k % columns]
        ax.fill_between(index, mean[:, k] - SIGMAS * std[:, k], mean[:, k] + SIGMAS * std[:, k], color="tab:blue",
                        alpha=0.2, label=f"±{SIGMAS:g}σ")
        ax.plot(index, mean[:, k], color="tab:blue", label="estimate")
        if truth and name in truth:
            ax.axhline(truth[name], color="black", linestyle="--", linewidth=1, label="true value")
        if final and name in final:
            ax.axhline(final[name], color="tab:red", linestyle=":", linewidth=1.2, label="batch estimate")
        _zoom(ax, mean[:, k], std[:, k], truth.get(name) if truth else None)
        ax.set_title(name)
        ax.set_xlabel("measurement index")
        ax.grid(True, alpha=0.3)
    for k in range(n, lines * columns):
        axes[k // columns][k % columns].axis("off")
    axes[0][0].legend(fontsize=7, loc="best")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _zoom(ax, mean: np.ndarray, std: np.ndarray, truth: float | None) -> None:
    """Shows the converged part: the band of the last 80 % of the measurements (prior bands can be huge)."""
    if mean.size < 5:
        return
    tail = slice(mean.size // 5, None)
    low = np.min(mean[tail] - SIGMAS * std[tail])
    high = np.max(mean[tail] + SIGMAS * std[tail])
    if truth is not None:
        low, high = min(low, truth), max(high, truth)
    pad = 0.1 * (high - low) or 1e-6
    ax.set_ylim(low - pad, high + pad)
