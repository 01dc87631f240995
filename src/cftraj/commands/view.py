"""``cftraj view``: one self-contained HTML page of a scene, its predictions and collisions."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cftraj.commands.predict import add_window_arguments
from cftraj.errors import CftrajError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="write an HTML page showing what models predict for a scene and where they collide",
        description="Writes one HTML file that opens offline in any browser (no script or "
        "data fetched): the windows of a dataset split (or of your own tracks file) with "
        "every agent's history, true future and each model's mean, 1σ/2σ ellipses and "
        "samples, collisions marked where and when they happen, a time slider, zoom and "
        "pan, and a picker over the windows with the most predicted collisions, the "
        "largest errors or the most agents.",
    )
    p.add_argument("--model", default=None, help="registry name (cv, cs-lstm, ...)")
    p.add_argument(
        "--pretrained",
        action="store_true",
        help="the packaged weights of --model (and of each learned --compare name)",
    )
    p.add_argument("--checkpoint", type=Path, default=None, help="run folder of a trained model")
    p.add_argument(
        "--compare",
        default=None,
        metavar="M1,M2",
        help="several models overlaid: names (with --pretrained, their packaged weights) or "
        "run folders, comma-separated",
    )
    p.add_argument("--dataset", default=None, help="dataset name, e.g. ethucy or synthetic")
    p.add_argument("--data-dir", type=Path, default=None, help="folder (or file) of the data")
    p.add_argument("--split", default=None, help="split (default: the dataset's)")
    p.add_argument("--part", choices=("test", "val"), default="test")
    p.add_argument("--input", type=Path, default=None, help="your own tracks .csv/.parquet")
    p.add_argument("--dt", type=float, default=None, help="seconds between frames of --input")
    p.add_argument("--frame-step", type=int, default=None, help="frame ids per step of --input")
    add_window_arguments(p)
    p.add_argument("--window", type=int, default=None, help="show this window (its index)")
    p.add_argument("--clip", default=None, help="show the windows of this clip or scene")
    p.add_argument(
        "--pick",
        choices=("collisions", "errors", "agents"),
        default="collisions",
        help="which windows the picker holds: most predicted collisions (default), largest "
        "errors, most agents (ranked by the first model)",
    )
    p.add_argument("--windows", type=int, default=5, help="windows in the picker (default 5)")
    p.add_argument("--samples", type=int, default=10, help="samples drawn per agent (default 10)")
    p.add_argument("--out", required=True, type=Path, help="the .html page written")
    p.set_defaults(func=run)


def _compared(args: argparse.Namespace) -> list[str]:
    """The names and run folders of ``--compare`` (none without it)."""
    return [e.strip() for e in (args.compare or "").split(",") if e.strip()]


def _predictors(args: argparse.Namespace) -> dict[str, Any]:
    from cftraj.models import get_predictor

    if args.compare is not None:
        if args.model is not None or args.checkpoint is not None:
            raise CftrajError("give --compare M1,M2 or --model/--checkpoint, not both")
        entries: list[str | None] = list(_compared(args))
        if not entries:
            raise CftrajError("--compare: no model named")
    elif args.model is None and args.checkpoint is None:
        raise CftrajError("give --model NAME [--pretrained], --checkpoint RUN or --compare M1,M2")
    else:
        entries = [None]
    out: dict[str, Any] = {}
    for entry in entries:
        if entry is None:
            p = get_predictor(args.model, args.checkpoint, args.pretrained)
            label = str(args.checkpoint) if args.checkpoint is not None else args.model
        elif Path(entry).is_dir():
            p, label = get_predictor(None, Path(entry), False), entry
        else:
            p, label = get_predictor(entry, None, args.pretrained), entry
        label = p.name if label in (None, p.name) else f"{p.name} ({label})"
        if label in out:
            raise CftrajError(f"--compare names {label} twice")
        out[label] = p
    return out


def _dataset_windows(args: argparse.Namespace, predictors: dict[str, Any]) -> tuple[Any, Any, str]:
    from cftraj.data.registry import get_dataset

    info = get_dataset(args.dataset)
    split = args.split or info.default_split
    if split not in info.splits or split == "all":
        raise CftrajError(
            f"unknown split {split!r} for dataset {info.name}; choose one of "
            f"{', '.join(s for s in info.splits if s != 'all')}"
        )
    if not args.data_dir.exists():
        raise CftrajError(f"{args.data_dir}: no such file or folder")
    ws = info.load(args.data_dir, split, args.part)
    # A model fitted to data (cv-sampled's spreads) is fitted as evaluate fits it: on the
    # training part of the split's training split, never on what is shown.
    fitted = [p for p in predictors.values() if callable(getattr(p, "fit", None))]
    if fitted:
        train = info.load(args.data_dir, info.train_split or split, "train")
        for p in fitted:
            p.fit(train)
    return ws, info.collision, f"{info.name}/{split} ({args.part} part) from {args.data_dir}"


def _own_windows(args: argparse.Namespace, predictors: dict[str, Any]) -> tuple[Any, Any, str]:
    from cftraj.commands.predict import untrained_window
    from cftraj.data.registry import CollisionGeometry
    from cftraj.data.table import check_dt, load_tracks
    from cftraj.data.windows import last_frame_windows, make_windows
    from cftraj.metrics.collisions import PEDESTRIAN_RADIUS

    if args.dt is None:
        raise CftrajError("--input needs --dt (seconds between consecutive frames)")
    check_dt(args.dt, "--dt")
    scene = load_tracks(args.input, dt=args.dt, frame_step=args.frame_step)
    contexts = [p.context for p in predictors.values() if hasattr(p, "context")]
    specs = {c.window for c in contexts}
    if len(specs) > 1:
        raise CftrajError("--compare: the models read different windows; compare models "
                          "trained at the same time step, history and horizon")  # fmt: skip
    if specs and (args.history is not None or args.horizon is not None):
        raise CftrajError(
            "--history and --horizon are for the untrained models (cv, cv-sampled) alone; "
            "a trained model reads its own window"
        )
    spec = specs.pop() if specs else untrained_window(args)
    ws = make_windows(scene, spec)
    where = f"{args.input} ({spec.n_hist} observed, {spec.n_fut} future points at {spec.dt:g} s)"
    if ws.num_windows == 0:
        ws = last_frame_windows(scene, spec)  # no truth: the futures after the last frame
        where += ", after its last frame"
    geometry = next((c.collision for c in contexts if c.collision is not None), None)
    if geometry is None:
        boxes = bool(len(ws.extent)) and bool((ws.extent > 0).all())
        geometry = (
            CollisionGeometry("box") if boxes else CollisionGeometry("circle", PEDESTRIAN_RADIUS)
        )
    return ws, geometry, where


def _chosen_windows(args: argparse.Namespace, ws: Any, first: Any, geometry: Any) -> list[int]:
    import numpy as np

    from cftraj.progress import progress_bar
    from cftraj.viz.scene_view import telling_windows

    if ws.num_windows == 0:
        raise CftrajError("no window to show: the data has no agent present over a whole window")
    candidates = np.arange(ws.num_windows)
    if args.window is not None:
        if not 0 <= args.window < ws.num_windows:
            raise CftrajError(
                f"--window {args.window}: the data has windows 0 to {ws.num_windows - 1}"
            )
        return [args.window]
    if args.clip is not None:
        wanted = {str(args.clip), f"clip-{args.clip}"}
        names = np.asarray([ws.scene_names[i] for i in ws.scene_index])
        candidates = np.nonzero(np.isin(names, list(wanted)))[0]
        if not len(candidates):
            shown = ", ".join(sorted(set(names.tolist()))[:5])
            raise CftrajError(
                f"--clip {args.clip}: no window of that clip or scene (there are {shown}, ...)"
            )
    if args.windows < 1 or args.windows > 50:
        raise CftrajError(f"--windows must be from 1 to 50, got {args.windows}")
    sub = ws.subset(candidates) if len(candidates) < ws.num_windows else ws
    with progress_bar("ranking windows", total=sub.num_windows) as advance:
        ranked = telling_windows(
            first, sub, geometry, pick=args.pick, count=args.windows, progress=advance
        )
    return [int(candidates[w]) for w in ranked]


def run(args: argparse.Namespace) -> int:
    from cftraj.commands._checks import model_inputs
    from cftraj.io import check_output_file
    from cftraj.viz.scene_view import draw_samples, scene_page
    from cftraj.viz.view_page import write_page

    if (args.input is None) == (args.dataset is None):
        raise CftrajError("give --dataset D --data-dir DIR, or --input tracks.csv --dt S")
    if args.dataset is not None and args.data_dir is None:
        raise CftrajError("--dataset needs --data-dir")
    if args.out.suffix.lower() not in (".html", ".htm"):
        raise CftrajError(f"--out {args.out}: the page is HTML; name it .html")
    compared = [Path(e) for e in _compared(args) if Path(e).is_dir()]
    inputs = [args.input or args.data_dir, *model_inputs(args), *compared]
    check_output_file(args.out, inputs=inputs)
    if not 0 <= args.samples <= 100:
        raise CftrajError(f"--samples must be from 0 to 100 for a page, got {args.samples}")
    predictors = _predictors(args)
    draw_samples(predictors, args.samples)
    if args.input is not None:
        ws, geometry, source = _own_windows(args, predictors)
    else:
        ws, geometry, source = _dataset_windows(args, predictors)
    chosen = _chosen_windows(args, ws, next(iter(predictors.values())), geometry)
    title = "cftraj: " + ", ".join(predictors)
    page = scene_page(
        ws, chosen, predictors, geometry, title=title, source=source, samples=args.samples
    )
    write_page(page, args.out)
    size = args.out.stat().st_size / 2**20
    print(f"wrote {args.out} ({len(chosen)} window(s), {size:.1f} MB): open it in a browser")
    return 0
