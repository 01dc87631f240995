"""Which true collisions a prediction foresees, by how soon they happen.

    python benchmarks/studies/recall_by_time.py --data-dir syn_s22 syn_s23 syn_s24 \
        [--scorer conflicts_cv.safetensors --scorer-at 0.35] [--part test] \
        [--table-out FILE]

For every row of each synthetic dataset's ``--part`` (all four scenarios) whose true
future collides with another's (the ``gt`` kind of :func:`cftraj.evaluate.first_collisions`),
the time of that first true collision after the last observation, and whether the
prediction collides with another prediction (``pred_pred``; the recall of
docs/collisions.md, any time in the horizon).  Prints, per model, that recall for the
true collisions within each second of the future (``--edges``), pooled over the
datasets' rows, and the counts of truly colliding rows under them.  The models:
constant velocity, the packaged CS-LSTM and flagship (its joint selection), the
flagship with the refinement (1,000 steps) and, with ``--scorer``, the refinement
keeping (or committing) the scorer's conflicts (``refine_keep``, ``--scorer-at``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from cftraj.bench.collisions_page import REFINE, scored_variant
from cftraj.bench.tables import Table
from cftraj.bench.unseen import dataset_seeds, publish
from cftraj.data.registry import get_dataset
from cftraj.evaluate import first_collisions, iter_batches
from cftraj.models import get_predictor
from cftraj.progress import progress_bar
from cftraj.sampling import update


def recall_by_time(
    pred_first: np.ndarray, gt_first: np.ndarray, dt: float, n_fut: int, edges: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    """``(hits, counts)`` per time bucket ``(edges[b], edges[b + 1]]`` seconds: of the
    rows whose true first collision (step ``gt_first``, ``n_fut``: never) falls in it,
    how many, and how many of those a prediction collides for at all (``pred_first <
    n_fut``).  Step ``k`` is ``(k + 1) * dt`` seconds after the last observation."""
    truly = gt_first < n_fut
    when = np.round((gt_first + 1) * dt, 9)  # 3 * 0.1 is 0.30000000000000004
    bucket = np.searchsorted(np.asarray(edges), when, side="left") - 1  # (lo, hi]
    n = len(edges) - 1
    ok = truly & (bucket >= 0) & (bucket < n)
    counts = np.bincount(bucket[ok], minlength=n)
    hits = np.bincount(bucket[ok & (pred_first < n_fut)], minlength=n)
    return hits, counts


def firsts(predictor, data_dir: Path, part: str, batch_size: int):
    """The focal rows' first pred-pred and true collision steps over every scenario."""
    info = get_dataset("synthetic")
    pred, gt = [], []
    n_fut = dt = None
    for split in info.splits:
        ws = info.load(data_dir, split, part)
        with progress_bar(f"{data_dir.name} {split}", ws.num_windows) as advance:
            for batch in iter_batches(ws, batch_size):
                with torch.no_grad():
                    mean = predictor.predict(batch).mean
                f = first_collisions(batch, mean, info.collision, ("pred_pred", "gt"))
                pred.append(f["pred_pred"][batch.focal].numpy())
                gt.append(f["gt"][batch.focal].numpy())
                n_fut, dt = mean.shape[1], batch.dt
                advance(batch.num_windows)
    return np.concatenate(pred), np.concatenate(gt), n_fut, dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", nargs="+", type=Path, required=True)
    ap.add_argument("--part", choices=("train", "val", "test"), default="test")
    ap.add_argument("--scorer", type=Path, default=None, help="a conflict scorer file")
    ap.add_argument("--scorer-at", type=float, default=0.35)
    ap.add_argument("--edges", nargs="+", type=float, default=[0, 1, 2, 3, 4, 5])
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--table-out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for d in args.data_dir:
        if not (d / "manifest.json").is_file():
            raise SystemExit(f"{d}: not a cftraj simulate folder (no manifest.json)")
    if args.scorer is not None and not args.scorer.is_file():
        raise SystemExit(f"{args.scorer}: no such conflict scorer file")
    variants = [("cv", "cv", {}), ("cs-lstm", "cs-lstm", {}), ("cf-lstm", "cf-lstm", {}),
                ("cf-lstm + joint + refine", "cf-lstm", REFINE)]  # fmt: skip
    if args.scorer is not None:
        label, settings = scored_variant(args.scorer, args.scorer_at)
        variants.append((label, "cf-lstm", settings))
    edges = args.edges
    n = len(edges) - 1
    rows, counts = [], None
    for label, model, settings in variants:
        predictor = get_predictor(model, pretrained=model != "cv")
        update(predictor, **settings)
        hits = np.zeros(n, dtype=np.int64)
        total = np.zeros(n, dtype=np.int64)
        for d in args.data_dir:
            pred, gt, n_fut, dt = firsts(predictor, d, args.part, args.batch_size)
            h, c = recall_by_time(pred, gt, dt, n_fut, edges)
            hits += h
            total += c
        counts = total
        cells = [f"{h / c:.2f}" if c else "–" for h, c in zip(hits, total, strict=True)]
        rows.append([label, *cells, f"{hits.sum() / max(total.sum(), 1):.2f}"])
        print(label, cells, flush=True)
    assert counts is not None
    rows.append(["truly colliding rows", *map(str, counts), str(int(counts.sum()))])
    spans = [f"{edges[b]:g}–{edges[b + 1]:g} s" for b in range(n)]
    seeds = dataset_seeds(args.data_dir)
    command = " ".join(
        ["python benchmarks/studies/recall_by_time.py --data-dir",
         *(d.name for d in args.data_dir)]
        + (["--part", args.part] if args.part != "test" else [])
        + ([] if args.scorer is None else ["--scorer", args.scorer.name, "--scorer-at",
                                           f"{args.scorer_at:g}"])
    )  # fmt: skip
    table = Table(
        columns=("model", *(f"recall, true collision at {s}" for s in spans), "all"),
        rows=tuple(map(tuple, rows)),
        align="l" + "r" * (n + 1),
        about=f"pooled over seeds {seeds} ({args.part} parts, the four scenarios), "
        "packaged weights",
        command=command,
    )
    publish(table, args.table_out)


if __name__ == "__main__":
    main()
