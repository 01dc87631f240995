"""The flagship's collisions against CS-LSTM's, per training seed and over seeds.

    python benchmarks/studies/collisions.py --data-dir /tmp/syn_s1 /tmp/syn_s2 \
        [--runs packaged /tmp/seed1 /tmp/seed2] [--out /tmp/collisions.md] \
        [--cache /tmp/collisions-cache.json]

Evaluates, on every split of each dataset's test part (``--part val``: its validation
part, to choose settings), constant velocity and CS-LSTM and CF-LSTM of each ``--runs``
source, each as trained, and test-time variants of the same weights, which say what each
part of the flagship contributes:

* ``cs-lstm + joint``: CS-LSTM with the flagship's test-time joint selection (20
  coherent joint samples, 2 nats per colliding agent, spread 0.25);
* ``cs-lstm + refine``: CS-LSTM with the test-time joint refinement (``REFINE``);
* ``cf-lstm (paper)``: CF-LSTM without either, the paper's prediction (its mean);
* ``cf-lstm + refine``: CF-LSTM with the refinement instead of the selection;
* ``cf-lstm``: as packaged (the selection);
* ``cf-lstm + joint + refine``: the selection, then the refinement;
* ``cf-lstm + joint + refine after 1 s``: the same with the first second kept as
  predicted (collisions that near are the history's);
* ``cf-lstm + joint + refine after 1 s, samples too``: that, and each of the 20 joint
  samples for best-of-K refined as well (``samples %``);
* ``gail-gru``, ``ps-gail``: the packaged imitation policies, rolled out (for the
  ``packaged`` source only);
* with ``--scorer FILE ...`` (conflict scorers, ``benchmarks/studies/conflict_scorer.py``):
  ``cf-lstm + joint + refine, scored conflicts kept (p ≥ P)``, the selection, then the
  refinement, leaving the pairs the scorer gives at least ``--scorer-at`` P as predicted;
  a scorer of the ``predicted+cv`` pairs gives ``..., scored conflicts kept or
  committed``: the pairs it keeps whose predicted futures do not collide are predicted
  at constant velocity.

A source is ``packaged`` (the packaged weights, the default) or a folder holding the run
folders ``cs-lstm/`` and ``cf-lstm/`` of one training seed.

Prints, and writes with ``--out``, one markdown table per dataset and source:
prediction-vs-prediction and prediction-vs-ground-truth collision rates with the ground
truth's own rate and the ratio to it, the pred-pred collision recall of the truly
colliding rows and the false collisions (pooled over the four scenarios' rows), the
joint samples' collision rate, ADE, the worst scenario's ADE over constant velocity's,
and RMSE at 5 s with its ratio to CS-LSTM's; the rates are averages of the four
scenarios.  With several datasets (seeds), a last table per source gives each
variant's mean ± std over them.  With several sources, a last table per
dataset gives each variant's mean ± std over them, the ratios taken seed by seed.
``--cache`` keeps every evaluation, keyed by the data's manifest, the variant and a
digest of the weights, so that a later call with more sources evaluates only those.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import torch

from cftraj.bench.collisions_page import (
    REFINE,
    REFINE_AFTER_1S,
    averages,
    render,
    scored_variant,
    seed_table,
)
from cftraj.bench.tables import parse_table, write_table
from cftraj.bench.unseen import JsonCache, weights_digest
from cftraj.io import atomic_path, write_json_atomic
from cftraj.models import get_predictor, load_predictor
from cftraj.sampling import update

#: The flagship's test-time joint selection (configs/cf-lstm.yaml).
JOINT = {"joint_samples": 20, "joint_collision_weight": 2.0, "joint_spread": 0.25}
#: That refinement of the mean and of each joint sample (``samples %``).
REFINE_SAMPLES = {**REFINE_AFTER_1S, "refine_samples": True}


@dataclass(frozen=True)
class Variant:
    label: str
    model: str
    overrides: dict[str, object] = field(default_factory=dict)


VARIANTS = (
    Variant("cv", "cv"),
    Variant("cs-lstm", "cs-lstm"),
    Variant("cs-lstm + joint", "cs-lstm", JOINT),
    Variant("cs-lstm + refine", "cs-lstm", REFINE),
    Variant("cf-lstm (paper)", "cf-lstm", {"joint_samples": 0}),
    Variant("cf-lstm + refine", "cf-lstm", {"joint_samples": 0, **REFINE}),
    Variant("cf-lstm", "cf-lstm"),
    Variant("cf-lstm + joint + refine", "cf-lstm", REFINE),
    Variant("cf-lstm + joint + refine after 1 s", "cf-lstm", REFINE_AFTER_1S),
    Variant("cf-lstm + joint + refine after 1 s, samples too", "cf-lstm", REFINE_SAMPLES),
    # Policies rolled out in the driving environment (docs/gail.md); packaged weights only.
    Variant("gail-gru", "gail-gru"),
    Variant("ps-gail", "ps-gail"),
)
#: The models whose weights a run-folder source does not hold.
PACKAGED_ONLY = ("gail-gru", "ps-gail")


PACKAGED = "packaged"


def load(variant: Variant, source: str) -> object:
    if variant.model == "cv":
        return get_predictor("cv")
    if source == PACKAGED:
        predictor = get_predictor(variant.model, pretrained=True)
    else:
        predictor = load_predictor(Path(source) / variant.model)
    update(predictor, **variant.overrides)
    return predictor


def scored(path: Path, at: float) -> Variant:
    """The selection, then the refinement sparing the conflicts the scorer at ``path``
    judges real (probability at least ``at``), committing those of its ``predicted+cv``
    pairs that the prediction does not hold."""
    label, settings = scored_variant(path, at)
    return Variant(label, "cf-lstm", settings)


def cache_key(variant: Variant, predictor: object, manifest_sha: str) -> str:
    """What an evaluation depends on: the data, the variant's settings and the weights
    (a conflict scorer's by its file's digest, not its path)."""
    overrides = dict(variant.overrides)
    if overrides.get("refine_keep"):
        digest = hashlib.sha256(Path(str(overrides["refine_keep"])).read_bytes()).hexdigest()
        overrides["refine_keep"] = digest[:16]
    settings = json.dumps(overrides, sort_keys=True)
    return f"{manifest_sha}|{variant.model}|{settings}|{weights_digest(predictor)}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", nargs="+", required=True, type=Path)
    ap.add_argument(
        "--runs",
        nargs="+",
        default=[PACKAGED],
        help=f"sources: {PACKAGED!r} or folders holding cs-lstm/ and cf-lstm/ runs",
    )
    ap.add_argument("--out", type=Path, default=None, help="markdown file written")
    ap.add_argument("--cache", type=Path, default=None, help="JSON of evaluations kept")
    ap.add_argument(
        "--table-out",
        type=Path,
        default=None,
        help="table file (docs/results/tables/...) of the first source's mean ± std over "
        "the datasets",
    )
    ap.add_argument(
        "--scorer",
        type=Path,
        nargs="+",
        default=[],
        help="conflict scorer files: each adds the variant that keeps its conflicts",
    )
    ap.add_argument(
        "--scorer-at",
        type=float,
        nargs="+",
        default=[0.4],
        help="each scorer's probability from which a conflict is kept (one for all, or "
        "one per scorer; 0.4)",
    )
    ap.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="LABEL",
        help="evaluate only these variants (their labels, e.g. cf-lstm; cv, cs-lstm and "
        "the --scorer variants are always evaluated)",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--part", choices=("test", "val"), default="test")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for source in args.runs:
        for model in ("cs-lstm", "cf-lstm"):
            if source != PACKAGED and not (Path(source) / model).is_dir():
                raise SystemExit(f"{source}: no run folder {model}/ (see --help)")
    labels = [v.label for v in VARIANTS]
    unknown = sorted(set(args.only or ()) - set(labels))
    if unknown:
        raise SystemExit(f"--only: no variant {', '.join(unknown)} (known: {', '.join(labels)})")
    # cv and CS-LSTM always: the tables' ratios are to them.
    only = None if args.only is None else {*args.only, "cv", "cs-lstm"}
    variants = [v for v in VARIANTS if only is None or v.label in only]
    at = args.scorer_at * len(args.scorer) if len(args.scorer_at) == 1 else args.scorer_at
    if len(at) != len(args.scorer):
        raise SystemExit(f"--scorer-at: give one threshold or one per scorer ({len(args.scorer)})")
    for scorer, threshold in zip(args.scorer, at, strict=True):
        if not scorer.is_file():
            raise SystemExit(f"{scorer}: no such conflict scorer file")
        tail = sum(v.model in PACKAGED_ONLY for v in variants)
        variants.insert(len(variants) - tail, scored(scorer, threshold))
    cache = JsonCache(args.cache)
    datasets = []
    for data_dir in args.data_dir:
        manifest_path = data_dir / "manifest.json"
        manifest = json.loads(manifest_path.read_text())
        manifest_sha = hashlib.sha256(manifest_path.read_bytes()).hexdigest()
        rows_by_source = {}
        for source in args.runs:
            rows = {}
            for variant in variants:
                if source != PACKAGED and variant.model in PACKAGED_ONLY:
                    continue
                predictor = load(variant, source)
                key = cache_key(variant, predictor, manifest_sha) + f"|{args.part}"
                t0 = time.perf_counter()
                rows[variant.label] = cache.get(
                    key, lambda p=predictor, d=data_dir: averages(p, d, args.part)
                )
                print(f"{data_dir} {source} {variant.label}: {rows[variant.label]} "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
            rows_by_source[source] = rows
        datasets.append(
            {
                "data_dir": data_dir.name,
                "seed": manifest["seed"],
                "clips": manifest["generator"]["clips"],
                "rows": rows_by_source,
            }
        )
    command = "python benchmarks/studies/collisions.py " + " ".join(
        ["--data-dir", *(d.name for d in args.data_dir), "--runs", *args.runs, "--part",
         args.part]
        + ([] if args.only is None else ["--only", *(repr(x) if " " in x else x
                                                     for x in args.only)])
        + ([] if not args.scorer else ["--scorer", *(f.name for f in args.scorer),
                                       "--scorer-at", *map(str, args.scorer_at)])
    )  # fmt: skip
    results = {"part": args.part, "runs": args.runs, "datasets": datasets, "command": command}
    text = render(results)
    print(text)
    if args.out is not None:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text)
        write_json_atomic(args.out.with_suffix(".json"), results)
    if args.table_out is not None:
        rows = [d["rows"][args.runs[0]] for d in datasets]
        seeds = ", ".join(str(d["seed"]) for d in datasets)
        about = f"mean ± std over seeds {seeds}, {args.part} parts, weights {args.runs[0]}"
        write_table(args.table_out, replace(parse_table(seed_table(rows).splitlines()),
                                            about=about, command=command))  # fmt: skip


if __name__ == "__main__":
    main()
