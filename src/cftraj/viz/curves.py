"""Learning curves of several runs on one figure: validation metrics against optimiser
steps (log scale) and against seconds of training, and the training loss."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullFormatter, ScalarFormatter

from cftraj.train.logs import Curves
from cftraj.viz.figures import save_figure

__all__ = ["plot_learning_curves"]


def _smooth(values: np.ndarray, width: int) -> np.ndarray:
    """Running mean over ``width`` points (the noisy per-step training loss)."""
    if len(values) < width or width < 2:
        return values
    kernel = np.ones(width) / width
    return np.convolve(values, kernel, mode="valid")


#: What the GAIL trainer logs per round (cftraj.train.gail), drawn in a second row.
GAIL_PANELS = (
    ("disc_acc", "discriminator accuracy"),
    ("offroad_rate", "training episodes ending off the road"),
    ("collision_rate", "training episodes ending in a collision"),
)


def _train_series(curves: Curves, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """A per-step training series, smoothed over about a fiftieth of its length."""
    points = curves.train.get(key)
    if not points:
        return None
    steps, _, values = (np.array(c, dtype=float) for c in zip(*points, strict=True))
    width = max(1, len(values) // 50)
    return steps[width - 1 :], _smooth(values, width)


def plot_learning_curves(
    runs: Mapping[str, Curves],
    path: str | Path,
    metric: str = "val_ade",
    reference: Mapping[str, float] | None = None,
) -> Path:
    """Three panels: ``metric`` against steps (log-x) and against training seconds, and
    each run's own training loss (its ``train_loss_step``, smoothed) against steps.

    ``reference`` draws labelled horizontal lines on the metric's panels (constant
    velocity's validation ADE, say).  Runs of the GAIL models (which log
    ``disc_acc``) have no training loss: the third panel draws their ``policy_loss``
    (minus the mean discriminator reward), and a second row their discriminator's
    accuracy and how their training episodes ended, per round.
    """
    gail = any("disc_acc" in c.train for c in runs.values())
    rows = 2 if gail else 1
    fig, axes = plt.subplots(rows, 3, figsize=(15, 4.2 * rows), squeeze=False)
    a1, a2, a3 = axes[0]
    for label, curves in runs.items():
        val = curves.val.get(metric)
        if val:
            steps, secs, values = (np.array(c, dtype=float) for c in zip(*val, strict=True))
            (line,) = a1.plot(steps, values, marker=".", label=label)
            a2.plot(secs, values, marker=".", color=line.get_color(), label=label)
        loss, name = _train_series(curves, "train_loss_step"), label
        if loss is None:
            loss, name = _train_series(curves, "policy_loss"), f"{label} (policy_loss)"
        if loss is not None:
            a3.plot(*loss, label=name)
        for ax, (key, _) in zip(axes[1] if gail else (), GAIL_PANELS, strict=False):
            series = _train_series(curves, key)
            if series is not None:
                ax.plot(*series, label=label)
    for ref, value in (reference or {}).items():
        for ax in (a1, a2):
            ax.axhline(value, color="0.3", linestyle="--", linewidth=1, label=ref)
    step_name = "round" if gail else "optimiser step"
    a1.set(xscale="log", xlabel=step_name, ylabel=metric, title=f"{metric} by step")
    a2.set(xlabel="training time (s)", ylabel=metric, title=f"{metric} by wall time")
    a3.set(xscale="log", xlabel=step_name, ylabel="training loss", title="training loss")
    if gail:
        for ax, (key, title) in zip(axes[1], GAIL_PANELS, strict=True):
            ax.set(xlabel="round", ylabel=key, title=title)
    for ax in (a1, a3):  # plain step numbers, not 2 x 10^2
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both")
        if ax.lines:
            ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
