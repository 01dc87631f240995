"""``cftraj plot KIND``: figures of data and models, one nested sub-command per kind.

Adding a kind means one :class:`PlotKind` entry in :data:`KINDS` (its arguments and its
``run``); ``cftraj plot`` dispatches on the name.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cftraj.errors import CftrajError
from cftraj.io import check_output_file

if TYPE_CHECKING:
    import numpy as np


@dataclass(frozen=True)
class PlotKind:
    """One ``cftraj plot`` sub-command."""

    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


# -- plot mixture ---------------------------------------------------------------------------


def _mixture_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--teacher", required=True, type=Path, help="trained teacher run folder")
    p.add_argument("--dataset", required=True, help="dataset name, e.g. ethucy")
    p.add_argument("--data-dir", required=True, type=Path, help="folder (or file) of the data")
    p.add_argument("--split", default=None, help="dataset split (default: the dataset's)")
    p.add_argument("--part", default="test", choices=("train", "val", "test"), help="default test")
    p.add_argument(
        "--clip",
        required=True,
        help="a clip (scene) name of the split part, whose first window is drawn, or a "
        "window index 0..W-1",
    )
    p.add_argument(
        "--agent", type=int, default=None, help="focal agent id (default: the first evaluated)"
    )
    p.add_argument(
        "--mixture",
        default=None,
        choices=("deep", "global"),
        help="which Q(o) (default: the teacher's own)",
    )
    p.add_argument("--future", action="store_true", help="also draw the ground-truth future")
    p.add_argument("--out", required=True, type=Path, help="image file, e.g. fig.png")


def resolve_window(
    scene_names: list[str], scene_index: np.ndarray, num_windows: int, clip: str
) -> int:
    """The window a ``--clip`` value names: first window of the scene of that name, else
    the window of that index."""
    import numpy as np

    if clip in scene_names:
        hits = np.nonzero(scene_index == scene_names.index(clip))[0]
        if len(hits):
            return int(hits[0])
    try:
        w = int(clip)
    except ValueError:
        w = -1
    if not 0 <= w < num_windows:
        raise CftrajError(
            f"--clip {clip!r}: no clip of that name and not a window index 0..{num_windows - 1}"
        )
    return w


def _run_mixture(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from cftraj.data.batch import collate_windows
    from cftraj.data.registry import get_dataset
    from cftraj.models import load_model
    from cftraj.models.teacher import Teacher, edge_targets
    from cftraj.viz.mixture import mixture_figure, save_figure

    check_output_file(args.out, inputs=[args.teacher, args.data_dir])
    info = get_dataset(args.dataset)
    split = args.split or info.default_split
    if split not in info.splits:
        raise CftrajError(f"unknown split {split!r} for {info.name}; choose from {info.splits}")
    teacher = load_model(args.teacher)
    if not isinstance(teacher, Teacher):
        raise CftrajError(f"{args.teacher}: holds a {teacher.name!r} model, not a teacher")
    if args.mixture == "deep" and teacher.head is None:
        raise CftrajError(f"{args.teacher}: trained with mixture: global; it has no deep Q(o)")
    ws = info.load(args.data_dir, split, args.part)
    if ws.num_windows == 0:
        raise CftrajError(f"{info.name}/{split}/{args.part}: no windows in {args.data_dir}")
    w = resolve_window(ws.scene_names, ws.scene_index, ws.num_windows, args.clip)
    start, stop = int(ws.window_ptr[w]), int(ws.window_ptr[w + 1])
    ids = ws.agent_id[start:stop]
    if args.agent is None:
        focal_rows = np.nonzero(ws.focal[start:stop])[0]
        row = int(focal_rows[0]) if len(focal_rows) else 0
    else:
        hits = np.nonzero(ids == args.agent)[0]
        if not len(hits):
            raise CftrajError(
                f"--agent {args.agent}: not in window {w}; its agents are {ids.tolist()}"
            )
        row = int(hits[0])

    batch = collate_windows(ws, [w])
    with torch.no_grad():
        enc = teacher.encode(batch)
        resp = teacher.responsibilities(batch, kind=args.mixture)[row]
        weights = teacher.mixture(batch, kind=args.mixture).w[row]
    g = enc.graphs
    slots = g.rows[row][g.slot_valid[row]].numpy()
    in_graph = np.zeros(stop - start, dtype=bool)
    in_graph[slots] = True
    strength = edge_targets(g.adj[row, -1], teacher.config.edge_time).numpy()
    edges = np.zeros((stop - start, stop - start))
    keep = g.slot_valid[row].numpy()
    edges[np.ix_(slots, slots)] = strength[np.ix_(keep, keep)]

    scene = ws.scene_names[int(ws.scene_index[w])] if ws.scene_names else "?"
    kind = args.mixture or teacher.config.mixture
    fig = mixture_figure(
        batch.hist.numpy(),
        batch.hist_valid.numpy(),
        row,
        [str(i) for i in ids],
        resp.numpy(),
        enc.frame_valid[row].numpy(),
        weights.numpy(),
        batch.dt,
        in_graph=in_graph,
        edges=edges,
        future=batch.fut.numpy() if args.future else None,
        future_valid=batch.fut_valid.numpy() if args.future else None,
        title=f"{info.name}/{split}/{args.part}: window {w} ({scene}), focal agent {ids[row]}, "
        f"{kind} Q(o) with {teacher.n_components} components",
    )
    save_figure(fig, args.out)
    print(f"wrote {args.out}")
    return 0


# -- plot curves ----------------------------------------------------------------------------


def _curves_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", type=Path, help="training run folders (cftraj train)")
    p.add_argument("--out", required=True, type=Path, help="image file, e.g. fig.png")
    p.add_argument(
        "--labels", default=None, help="comma-separated legend labels (default: folder names)"
    )
    p.add_argument("--metric", default="val_ade", help="validation metric drawn (default val_ade)")
    p.add_argument(
        "--reference",
        action="append",
        default=[],
        metavar="LABEL=VALUE",
        help="a dashed horizontal line on the metric's panels, e.g. 'cv=3.89'; repeatable",
    )


def _references(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        label, sep, value = item.rpartition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not sep or not label or not math.isfinite(number):
            raise CftrajError(f"--reference {item!r}: give LABEL=VALUE, VALUE a finite number")
        out[label] = number
    return out


def _run_curves(args: argparse.Namespace) -> int:
    from cftraj.train.logs import read_curves
    from cftraj.viz.curves import plot_learning_curves

    check_output_file(args.out, inputs=args.runs)
    reference = _references(args.reference)
    labels = args.labels.split(",") if args.labels else [r.name for r in args.runs]
    if len(labels) != len(args.runs):
        raise CftrajError(f"--labels gives {len(labels)} labels for {len(args.runs)} runs")
    runs = {label: read_curves(run) for label, run in zip(labels, args.runs, strict=True)}
    if not any(args.metric in c.val for c in runs.values()):
        known = sorted({k for c in runs.values() for k in c.val})
        raise CftrajError(f"no run logged {args.metric!r}; logged: {', '.join(known)}")
    plot_learning_curves(runs, args.out, metric=args.metric, reference=reference)
    print(f"wrote {args.out}")
    return 0


KINDS: dict[str, PlotKind] = {
    "curves": PlotKind(
        help="learning curves of several training runs on one figure",
        description="Validation metric against optimiser steps (log scale) and training "
        "seconds, and each run's training loss, for every run folder given; for GAIL runs, "
        "a second row of their discriminator's accuracy and how their training episodes "
        "ended, per round.",
        add_arguments=_curves_arguments,
        run=_run_curves,
    ),
    "mixture": PlotKind(
        help="a window's tracks and the teacher's congestion mixture for one agent",
        description="Left: the window's observed tracks (top view, metres) with the focal "
        "agent's teacher graph. Right: per observed frame, the responsibilities of the "
        "focal's Q(o) components for that frame's congestion latent, and Q(o)'s weights.",
        add_arguments=_mixture_arguments,
        run=_run_mixture,
    ),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="draw a figure (curves: learning curves; mixture: the teacher's mixture)",
        description="Draw figures of data and trained models.",
    )
    kinds = p.add_subparsers(dest="kind", required=True, metavar="KIND")
    for name, kind in KINDS.items():
        kind.add_arguments(kinds.add_parser(name, help=kind.help, description=kind.description))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return KINDS[args.kind].run(args)
