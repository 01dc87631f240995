"""Fit the conflict scorer that tells the refinement which predicted collisions are real.

    python benchmarks/studies/conflict_scorer.py --data-dir syn_s0 [syn_s1 ...] \
        --out conflicts.safetensors [--model cf-lstm] [--part train] \
        [--pairs predicted|predicted+cv] [--force]

Predicts every window of each dataset's ``--part`` (the training part by default;
``all``: its training, validation and test parts, for datasets the model was not
trained on) with the packaged ``--model`` as it is packaged (the flagship: with its
joint selection), gathers every pair of one window whose predicted futures collide with
each other, and with ``--pairs predicted+cv`` those whose constant-velocity futures do
(:func:`cftraj.models.components.conflicts.candidate_pairs`), labels it by whether the
pair's true futures collide, and fits a
:class:`~cftraj.models.components.conflicts.ConflictScorer` to those pairs.  Prints the
pairs and true conflicts of each dataset and, on the training pairs, how many true
conflicts and pairs the scorer keeps at each threshold, and writes the scorer to
``--out`` (an existing file only with ``--force``).  Use it with
``cftraj evaluate ... --sample refine_steps=1000 --sample refine_keep=FILE
--sample refine_keep_at=P``.

With ``--val-dir``, the thresholds ``--at`` are then compared on those datasets'
validation parts: constant velocity, CS-LSTM, the packaged flagship, the flagship with
the refinement after its first second (docs/collisions.md) and with the refinement
keeping the conflicts the scorer gives at least each threshold, as mean ± std over the
datasets (``cftraj.bench.collisions_page.seed_table``; ``--table-out`` writes it).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from cftraj.bench.collisions_page import (
    REFINE_AFTER_1S,
    averages,
    scored_variant,
    seed_table,
)
from cftraj.bench.tables import Table, parse_table, write_table
from cftraj.bench.unseen import dataset_seeds, publish
from cftraj.config import parse_overrides
from cftraj.data.registry import get_dataset
from cftraj.evaluate import first_collisions, iter_batches, set_sample_fields
from cftraj.io import atomic_path
from cftraj.models import get_predictor
from cftraj.models.components.conflicts import (
    PAIRS,
    ConflictScorer,
    candidate_pairs,
    fit_scorer,
    pair_features,
    pair_labels,
)
from cftraj.progress import progress_bar

THRESHOLDS = (0.5, 0.3, 0.2, 0.1, 0.05)
PARTS = ("train", "val", "test")


def validate(scorer_file: Path, dirs: list[Path], at: list[float]) -> list[dict]:
    """Per validation dataset, the rows of :func:`seed_table`, labelled by variant."""
    committed = "" if ConflictScorer.load(scorer_file).pairs == "predicted" else " or committed"
    variants = [
        ("cv", "cv", {}),
        ("cs-lstm", "cs-lstm", {}),
        ("cf-lstm", "cf-lstm", {}),
        ("cf-lstm + joint + refine after 1 s", "cf-lstm", REFINE_AFTER_1S),
    ] + [
        (f"cf-lstm + joint + refine, conflicts p ≥ {t} kept{committed}", "cf-lstm",
         scored_variant(scorer_file, t)[1])
        for t in at
    ]  # fmt: skip
    predictors = []
    for label, model, settings in variants:
        predictor = get_predictor(model, pretrained=model != "cv")
        set_sample_fields(predictor, settings)
        predictors.append((label, predictor))
    per_dir = []
    for data_dir in dirs:
        rows = {}
        for label, predictor in predictors:
            rows[label] = averages(predictor, data_dir, "val")
            r = rows[label]
            print(f"{data_dir.name} {label}: pred-pred {r['pred_pred']:.2f} % (truth "
                  f"{r['gt']:.2f} %), recall {r['recall']:.2f}", flush=True)  # fmt: skip
        per_dir.append(rows)
    return per_dir


@dataclass(frozen=True)
class Pairs:
    """The candidate pairs of one dataset, and its rows that the recall counts."""

    x: torch.Tensor  # (P, D) features
    y: torch.Tensor  # (P,) bool, the pair's true futures collide
    pi: torch.Tensor  # (P,) the pair's rows, indices into the dataset's rows
    pj: torch.Tensor
    focal: torch.Tensor  # (R,) bool, the evaluated rows
    truly: torch.Tensor  # (R,) bool, the row's true future collides with another's


def gather(
    predictor, data_dir: Path, part: str, batch_size: int, pairs: str = "predicted"
) -> Pairs:
    """The candidate pairs of one dataset (every scenario of its ``part``)."""
    info = get_dataset("synthetic")
    geometry = info.collision
    xs, ys, pis, pjs, focal, truly = [], [], [], [], [], []
    offset = 0
    for split in info.splits:
        for one in PARTS if part == "all" else (part,):
            ws = info.load(data_dir, split, one)
            with progress_bar(f"{data_dir.name} {split} {one}", ws.num_windows) as advance:
                for batch in iter_batches(ws, batch_size):
                    with torch.no_grad():
                        mean = predictor.predict(batch).mean
                    pi, pj, first = candidate_pairs(batch, mean, geometry, pairs)
                    xs.append(pair_features(batch, pi, pj, first, geometry))
                    ys.append(pair_labels(batch, pi, pj, geometry))
                    pis.append(pi + offset)
                    pjs.append(pj + offset)
                    gt = first_collisions(batch, mean, geometry, ("gt",))["gt"]
                    focal.append(batch.focal)
                    truly.append(gt < mean.shape[1])
                    offset += batch.num_rows
                    advance(batch.num_windows)
    cat = torch.cat
    return Pairs(cat(xs), cat(ys), cat(pis), cat(pjs), cat(focal), cat(truly))


def best_recall(
    sets: list[Pairs], scores: list[torch.Tensor], budgets: list[float], n_thresholds: int = 400
) -> list[tuple[float, float, float]]:
    """For each budget ``b``: ``(recall, kept %, threshold)``, the most recall, pooled over
    ``sets``, that one threshold on ``scores`` (one per set's pairs; every score, or
    ``n_thresholds`` of their quantiles where there are more) reaches while the
    evaluated rows of the pairs it keeps are at most ``b`` times the truly colliding
    ones.  Recall: of the truly colliding evaluated rows, the share in a kept pair; the
    bound a refinement that keeps those pairs and separates the rest would reach."""
    pooled = torch.cat(scores).double()
    if pooled.numel() > n_thresholds:  # a grid of the scores' quantiles
        pooled = torch.quantile(pooled, torch.linspace(0, 1, n_thresholds, dtype=torch.float64))
    candidates = torch.cat([torch.unique(pooled), pooled.max()[None] + 1])
    truly = sum(int((p.truly & p.focal).sum()) for p in sets)
    rows = sum(int(p.focal.sum()) for p in sets)
    curve = []
    for t in candidates.tolist():
        hit = kept = 0
        for p, score in zip(sets, scores, strict=True):
            keep = torch.zeros_like(p.focal)
            k = score.double() >= t
            keep[p.pi[k]] = True
            keep[p.pj[k]] = True
            kept += int((keep & p.focal).sum())
            hit += int((keep & p.focal & p.truly).sum())
        curve.append((hit / max(truly, 1), 100 * kept / max(rows, 1), kept, t))
    out = []
    for b in budgets:
        ok = [c for c in curve if c[2] <= b * truly]
        best = max(ok, key=lambda c: (c[0], -c[1]))
        out.append((best[0], best[1], best[3]))
    return out


def cross_validate(sets: list[Pairs], names: list[str], pairs: str, seed: int) -> list[list[str]]:
    """Each dataset scored by a scorer fitted on the others; :func:`best_recall`'s rows
    at 1, 1.5 and 2 times the truly colliding rows."""
    scores = []
    for i, held in enumerate(sets):
        rest = [p for j, p in enumerate(sets) if j != i]
        scorer = fit_scorer(
            torch.cat([p.x for p in rest]), torch.cat([p.y for p in rest]), seed=seed, pairs=pairs
        )
        with torch.no_grad():
            scores.append(scorer(held.x.float()))
        print(f"scored {names[i]} with a scorer fitted on the others", flush=True)
    truth = 100 * sum(int((p.truly & p.focal).sum()) for p in sets)
    truth /= sum(int(p.focal.sum()) for p in sets)
    budgets = [1.0, 1.5, 2.0]
    return [
        [f"{b:g}×", f"{truth * b:.2f}", f"{kept:.2f}", f"{recall:.2f}"]
        for b, (recall, kept, _) in zip(budgets, best_recall(sets, scores, budgets), strict=True)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True, help="the scorer's safetensors file")
    ap.add_argument("--model", default="cf-lstm", help="packaged model whose futures it scores")
    ap.add_argument(
        "--sample",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a sampling setting of the model changed (as cftraj evaluate's)",
    )
    ap.add_argument("--part", default="train", choices=(*PARTS, "all"))
    ap.add_argument(
        "--pairs",
        default="predicted",
        choices=PAIRS,
        help="the pairs judged: those whose predicted futures collide, or those and the "
        "ones whose constant-velocity futures do (default predicted)",
    )
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--force", action="store_true", help="replace an existing --out")
    ap.add_argument(
        "--val-dir",
        nargs="*",
        type=Path,
        default=[],
        help="datasets whose validation parts compare the thresholds --at",
    )
    ap.add_argument("--at", nargs="+", type=float, default=[0.2, 0.3, 0.4, 0.5])
    ap.add_argument("--table-out", type=Path, default=None, help="the comparison's table")
    ap.add_argument(
        "--cross-validate",
        action="store_true",
        help="also score each --data-dir dataset with a scorer fitted on the others and "
        "print the most recall its kept pairs reach at 1, 1.5 and 2 times the truth's rate",
    )
    ap.add_argument("--cv-table-out", type=Path, default=None, help="that table's file")
    args = ap.parse_args()
    if args.cross_validate and len(args.data_dir) < 2:
        raise SystemExit("--cross-validate needs at least two --data-dir datasets")
    if args.out.exists() and not args.force:
        raise SystemExit(f"{args.out} exists; pass --force to replace it")
    torch.set_num_threads(args.threads)
    predictor = get_predictor(args.model, pretrained=True)
    set_sample_fields(predictor, parse_overrides(args.sample))
    sets = []
    for data_dir in args.data_dir:
        if not (data_dir / "manifest.json").is_file():
            raise SystemExit(f"{data_dir}: not a cftraj simulate folder (no manifest.json)")
        sets.append(gather(predictor, data_dir, args.part, args.batch_size, args.pairs))
        y = sets[-1].y
        print(f"{data_dir}: {len(y):,} candidate pairs, {int(y.sum()):,} of them truly "
              "colliding", flush=True)  # fmt: skip
    x, y = torch.cat([p.x for p in sets]), torch.cat([p.y for p in sets])
    scorer = fit_scorer(x, y, seed=args.seed, pairs=args.pairs)
    with torch.no_grad():
        p = scorer(x.float())
    print(f"fitted on {len(y):,} pairs, {int(y.sum()):,} truly colliding")
    print("| threshold | pairs kept | true conflicts kept |\n|---:|---:|---:|")
    for t in THRESHOLDS:
        kept = p >= t
        print(f"| {t} | {int(kept.sum()):,} | {int((kept & y).sum()):,} of {int(y.sum()):,} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(args.out) as tmp:
        scorer.save(tmp)
    print(f"wrote {args.out}")
    command = " ".join(
        ["python benchmarks/studies/conflict_scorer.py --data-dir",
         *(d.name for d in args.data_dir), "--out", args.out.name]
        + (["--part", args.part] if args.part != "train" else [])
        + (["--pairs", args.pairs] if args.pairs != "predicted" else [])
        + (["--val-dir", *(d.name for d in args.val_dir), "--at", *map(str, args.at)]
           if args.val_dir else [])
    )  # fmt: skip
    if args.cross_validate:
        names = [d.name for d in args.data_dir]
        cv_command = command + " --cross-validate"
        seeds = dataset_seeds(args.data_dir)
        cv_table = Table(
            columns=("kept rows at most", "that is, % of the rows", "kept rows %", "recall"),
            rows=tuple(map(tuple, cross_validate(sets, names, args.pairs, args.seed))),
            align="rrrr",
            about=f"{args.pairs} pairs of seeds {seeds} ({args.part} parts), each seed "
            "scored by a scorer fitted on the others; the truth's rate pooled",
            command=cv_command,
        )
        publish(cv_table, args.cv_table_out)
    if args.val_dir:
        table = seed_table(validate(args.out, args.val_dir, args.at))
        print(table)
        if args.table_out is not None:
            seeds = dataset_seeds(args.val_dir)
            about = f"mean ± std over the validation parts of seeds {seeds}, packaged weights"
            parsed = parse_table(table.splitlines())
            write_table(args.table_out, replace(parsed, about=about, command=command))
    print("$ " + command)


if __name__ == "__main__":
    main()
