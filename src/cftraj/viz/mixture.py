"""Figure of the teacher's congestion mixture for one focal agent of one window.

Left: a top view of the window's agents (observed tracks, metres, equal axis scale): the
focal in red, the agents in its teacher graph in blue, the others grey, the graph's edges
at the last observed frame drawn with a width growing with the edge target
``τ / (τ + t_c)``, and each agent's id at its last observed point.

Right: per observed frame ``t``, the responsibilities ``p(m | z_t)`` of the focal's Q(o)
components for that frame's congestion latent (stacked, they sum to 1), and beside them
the mixture weights ``λ`` of Q(o) itself.  Responsibilities rather than mixtures of
history prefixes: the deep mixture is trained on the whole observation only, so a prefix
mixture would be untrained extrapolation, while responsibilities are exactly what EM
averages into ``λ`` (at a fixed point ``λ_m`` is their mean over frames).

Drawn with matplotlib's Agg backend (no display needed) and written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cftraj.io import atomic_path

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["mixture_figure", "save_figure"]

_FOCAL, _GRAPH, _OTHER, _EDGE = "#d62728", "#1f77b4", "#9a9a9a", "#ff7f0e"


@dataclass(frozen=True)
class _Tracks:
    """The window's agents as the top view draws them.

    Attributes:
        hist: ``(A, H, 2)`` observed positions, metres.
        hist_valid: ``(A, H)`` bool.
        focal: index of the focal agent in ``0..A-1``.
        labels: ``A`` agent labels (ids).
        in_graph: ``(A,)`` bool, agents in the focal's teacher graph.
        future: ``(A, F, 2)`` ground-truth future, metres, or None.
        future_valid: ``(A, F)`` bool for ``future``, or None.
    """

    hist: np.ndarray
    hist_valid: np.ndarray
    focal: int
    labels: Sequence[str]
    in_graph: np.ndarray
    future: np.ndarray | None
    future_valid: np.ndarray | None


@dataclass(frozen=True)
class _FrameSteps:
    """The observed frames as steps centred on them, for a step-wise stack plot.

    Attributes:
        t: ``(H,)`` frame times relative to the last observation, seconds.
        edges: ``(H + 1,)`` step boundaries, seconds.
        resp: ``(H + 1, M)`` responsibilities, zero at invalid frames, last row repeated
            to close the last step.
        dt: seconds per step.
    """

    t: np.ndarray
    edges: np.ndarray
    resp: np.ndarray
    dt: float


def _track(xy: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``(T, 2)`` with NaN at invalid steps, so lines break at gaps."""
    return np.where(valid[:, None], xy, np.nan)


def _layout() -> tuple[Figure, Axes, Axes, Axes]:
    """The figure and its three panels: top view, responsibilities, weights."""
    fig = Figure(figsize=(13.0, 5.6), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1, 3, width_ratios=[1.35, 1.0, 0.1])
    ax, axr, axw = (fig.add_subplot(grid[0, i]) for i in range(3))
    return fig, ax, axr, axw


def _draw_edges(ax: Axes, last: np.ndarray, edges: np.ndarray, n_agents: int) -> None:
    """Graph edges between the ``(A, 2)`` last observed points, wider and more opaque
    the stronger the ``(A, A)`` edge; weak ones are left out."""
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            s = float(edges[i, j])
            if s >= 0.1:  # pairs over ~9 s from closest approach would only clutter
                ax.plot(
                    *np.stack([last[i], last[j]]).T,
                    color=_EDGE,
                    lw=0.4 + 3.0 * s,
                    alpha=0.15 + 0.7 * s,
                    zorder=1,
                    solid_capstyle="round",
                )


def _draw_agent(ax: Axes, tracks: _Tracks, a: int, last: np.ndarray) -> None:
    """Agent ``a``'s observed track, its faint future if given, its ``(2,)`` last
    observed point and its label, coloured by its role (focal, in the graph, other)."""
    is_focal = a == tracks.focal
    colour = _FOCAL if is_focal else (_GRAPH if tracks.in_graph[a] else _OTHER)
    width = 2.6 if is_focal else 1.4
    hist, hist_valid = tracks.hist, tracks.hist_valid
    xy = _track(hist[a], hist_valid[a])
    ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=width, zorder=3)
    ax.plot(xy[:, 0], xy[:, 1], "o", color=colour, ms=2.5, zorder=3)
    if tracks.future is not None and tracks.future_valid is not None:
        fxy = _track(
            np.concatenate([hist[a, -1:], tracks.future[a]]),
            np.concatenate([hist_valid[a, -1:], tracks.future_valid[a]]),
        )
        ax.plot(fxy[:, 0], fxy[:, 1], ":", color=colour, lw=1.0, alpha=0.6, zorder=2)
    ax.plot(
        *last,
        "o",
        color=colour,
        ms=7 if is_focal else 5,
        zorder=4,
        markeredgecolor="white",
        markeredgewidth=0.8,
    )
    ax.annotate(
        str(tracks.labels[a]),
        last,
        xytext=(4, 4),
        textcoords="offset points",
        fontsize=9,
        color=colour,
        zorder=5,
        fontweight="bold" if is_focal else None,
        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
    )


def _draw_top_view(ax: Axes, tracks: _Tracks, edges: np.ndarray | None) -> None:
    """The left panel: edges under the tracks, the focal drawn last so it stays on top,
    metres on an equal scale."""
    n_agents = tracks.hist_valid.shape[0]
    last = tracks.hist[:, -1]
    if edges is not None:
        _draw_edges(ax, last, edges, n_agents)
    for a in [a for a in range(n_agents) if a != tracks.focal] + [tracks.focal]:
        _draw_agent(ax, tracks, a, last[a])
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.12)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("observed tracks (focal red, its graph blue, edges orange)", fontsize=10)


def _component_colours(n_comp: int) -> list[tuple[float, float, float]]:
    """One colour per mixture component, shared by the two right-hand panels; Dark2
    does not repeat the red/blue/orange of the top view."""
    palette = matplotlib.colormaps["Dark2"].colors
    return [palette[m % len(palette)] for m in range(n_comp)]


def _frame_steps(n_hist: int, resp: np.ndarray, frame_valid: np.ndarray, dt: float) -> _FrameSteps:
    """``(H, M)`` responsibilities as steps: one value per frame, so the stack plot shows
    steps centred on the frames, not ramps between them."""
    t = (np.arange(n_hist) - (n_hist - 1)) * dt
    r = np.where(frame_valid[:, None], resp, 0.0)
    edges_t = np.concatenate([t - dt / 2, t[-1:] + dt / 2])
    r_steps = np.concatenate([r, r[-1:]])
    return _FrameSteps(t, edges_t, r_steps, dt)


def _draw_responsibilities(
    fig: Figure,
    axr: Axes,
    steps: _FrameSteps,
    frame_valid: np.ndarray,
    weights: np.ndarray,
    colours: Sequence[tuple[float, float, float]],
) -> None:
    """The middle panel: stacked responsibilities per frame, frames without a latent
    greyed out, and the figure's legend of components with their ``λ``."""
    n_comp = weights.shape[0]
    t, dt = steps.t, steps.dt
    axr.stackplot(
        steps.edges,
        steps.resp.T,
        colors=colours,
        alpha=0.85,
        step="post",
        labels=[f"component {m}: λ = {weights[m]:.2f}" for m in range(n_comp)],
    )
    for k in np.nonzero(~frame_valid)[0]:
        axr.axvspan(t[k] - dt / 2, t[k] + dt / 2, color="0.85", zorder=3)
    axr.set_xlim(steps.edges[0], steps.edges[-1])
    axr.set_ylim(0.0, 1.0)
    axr.set_xlabel("time relative to the last observation [s]")
    axr.set_ylabel("responsibility p(m | z_t)")
    axr.set_title("which component explains each frame's latent z_t", fontsize=10)
    fig.legend(
        *axr.get_legend_handles_labels(),
        loc="outside lower center",
        ncol=min(n_comp, 4),
        fontsize=9,
        frameon=False,
    )
    axr.grid(True, axis="x", lw=0.4, alpha=0.5)


def _draw_weights(
    axw: Axes, weights: np.ndarray, colours: Sequence[tuple[float, float, float]]
) -> None:
    """The narrow right panel: the ``(M,)`` weights ``λ`` of Q(o) as one stacked bar,
    labelled where a segment is tall enough to hold its number."""
    bottom = 0.0
    for m in range(weights.shape[0]):
        axw.bar(0.0, weights[m], bottom=bottom, color=colours[m], alpha=0.85, width=0.8)
        if weights[m] >= 0.06:
            axw.text(
                0.0,
                bottom + weights[m] / 2,
                f"{weights[m]:.2f}",
                ha="center",
                va="center",
                fontsize=8,
                color="white",
                fontweight="bold",
            )
        bottom += float(weights[m])
    axw.set_xlim(-0.5, 0.5)
    axw.set_ylim(0.0, 1.0)
    axw.set_xticks([0.0], ["λ"])
    axw.set_yticks([])
    axw.set_title("Q(o)", fontsize=10)


def mixture_figure(
    hist: np.ndarray,
    hist_valid: np.ndarray,
    focal: int,
    labels: Sequence[str],
    resp: np.ndarray,
    frame_valid: np.ndarray,
    weights: np.ndarray,
    dt: float,
    in_graph: np.ndarray | None = None,
    edges: np.ndarray | None = None,
    future: np.ndarray | None = None,
    future_valid: np.ndarray | None = None,
    title: str = "",
) -> Figure:
    """Build the figure (see the module docstring).

    Args:
        hist: ``(A, H, 2)`` observed positions of the window's agents, metres.
        hist_valid: ``(A, H)`` bool.
        focal: index of the focal agent in ``0..A-1``.
        labels: ``A`` agent labels (ids).
        resp: ``(H, M)`` responsibilities per observed frame (rows of invalid frames
            are ignored).
        frame_valid: ``(H,)`` bool, frames with a congestion latent.
        weights: ``(M,)`` mixture weights ``λ`` of the focal's Q(o).
        dt: seconds per step.
        in_graph: ``(A,)`` bool, agents in the focal's teacher graph (default all).
        edges: ``(A, A)`` edge strengths in ``[0, 1]`` at the last observed frame, or None.
        future: optional ``(A, F, 2)`` ground-truth future, drawn faint and dotted.
        future_valid: ``(A, F)`` bool for ``future``.
        title: figure title.
    """
    n_agents, n_hist = hist_valid.shape
    n_comp = weights.shape[0]
    in_graph = np.ones(n_agents, dtype=bool) if in_graph is None else in_graph
    tracks = _Tracks(hist, hist_valid, focal, labels, in_graph, future, future_valid)
    fig, ax, axr, axw = _layout()
    _draw_top_view(ax, tracks, edges)
    colours = _component_colours(n_comp)
    steps = _frame_steps(n_hist, resp, frame_valid, dt)
    _draw_responsibilities(fig, axr, steps, frame_valid, weights, colours)
    _draw_weights(axw, weights, colours)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` to ``path`` atomically; the format follows the suffix (default png)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path
