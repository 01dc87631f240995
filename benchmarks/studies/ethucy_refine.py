"""The flagship's test-time joint refinement on ETH/UCY, over training seeds.

    python benchmarks/studies/ethucy_refine.py --runs /tmp/eth_cf /tmp/eth_cf_s1 /tmp/eth_cf_s2 \
        [--data-dir ../shared/data/ethucy] [--out /tmp/eth_refine.json] \
        [--table-out docs/results/tables/collisions/NAME.json] [--model cf-lstm] \
        [--cache /tmp/eth_refine_cache.json]

Each ``--runs`` folder is one training seed's ``benchmarks/studies/ethucy_baselines.py``
output (``RUN/cf-lstm/SCENE``, the five leave-one-out splits).  Every variant below is
evaluated on each split's held-out scene (``test``) and on the validation windows of its
training scenes (``val``), the 20 samples for best-of-K drawn as packaged:

* ``cv``: constant velocity;
* ``mean``: the network's own mean (no test-time selection);
* ``joint``: as packaged, the joint selection (docs/collisions.md);
* ``mean + refine``: the mean refined apart (``REFINE``: the settings chosen on the
  synthetic benchmark's validation windows, not tuned here), the samples too;
* ``joint + refine``: the selection, then the refinement, the samples too.

The variant named by validation is the one with the fewest pred-pred collisions whose
validation ADE is no worse than constant velocity's.  Prints, and writes with
``--table-out``, the test parts' five-scene averages as mean ± std over the seeds:
ADE / FDE, pred-pred collisions and their ratio to the ground truth's own (taken seed by
seed), the pred-pred recall and false collisions (pooled over the five scenes' rows),
the joint samples' pred-pred collisions and minADE; ``--out`` keeps every number, and
``--cache`` every evaluation (keyed by the weights), so that a later call with more runs
evaluates only those.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import torch

from cftraj.bench.ethucy_runs import trained_predictor
from cftraj.bench.tables import Table
from cftraj.bench.unseen import JsonCache, mean_std, publish
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits
from cftraj.io import write_json_atomic
from cftraj.results import average_results
from cftraj.sampling import update

#: The refinement as chosen on seed 21's synthetic validation windows (docs/collisions.md),
#: the joint samples refined too.
REFINE = {"refine_steps": 1000, "refine_after": 1.0, "refine_samples": True}
VARIANTS: dict[str, dict[str, object] | None] = {
    "cv": None,
    "mean": {"joint_samples": 0},
    "joint": {},
    "mean + refine": {"joint_samples": 0, **REFINE},
    "joint + refine": REFINE,
}


def evaluate(args: argparse.Namespace, run: Path, variant: str, part: str) -> dict:
    """Five-scene averages (:func:`~cftraj.results.average_results`) of one variant."""
    info = get_dataset("ethucy")
    overrides = VARIANTS[variant]
    entries = []
    for scene in info.splits:
        predictor = trained_predictor("cv" if overrides is None else args.model, scene, [run])
        if overrides:
            update(predictor, **overrides)
        entries += evaluate_splits(predictor, info, args.data_dir, [scene], part=part)
    return average_results(entries)["metrics"]


def run_digest(args: argparse.Namespace, run: Path) -> str:
    """SHA-256 of the five splits' weights of one training seed's runs."""
    digest = hashlib.sha256()
    for scene in get_dataset("ethucy").splits:
        digest.update((run / args.model / scene / "model.safetensors").read_bytes())
    return digest.hexdigest()


def cache_key(args: argparse.Namespace, weights: str, variant: str, part: str) -> str:
    """What an evaluation depends on: the five splits' weights (none for constant
    velocity), the variant, the part and the data."""
    settings = json.dumps(VARIANTS[variant], sort_keys=True)
    weights = hashlib.sha256().hexdigest() if VARIANTS[variant] is None else weights
    return f"{weights}|{args.model}|{settings}|{part}|{args.data_dir.resolve()}"


def summary(m: dict) -> dict[str, float | None]:
    rates = m["collision_rate"]
    samples = m.get("collision_rate_samples", {}).get("pred_pred")
    return {
        "ade": m["ade"],
        "fde": m["fde"],
        "pred_pred": 100 * rates["pred_pred"],
        "gt": 100 * rates["gt"],
        "recall": m["collision_recall"]["pred_pred"],
        "false": 100 * m["collision_false_rate"]["pred_pred"],
        "samples": None if samples is None else 100 * samples,
        "min_ade": m.get("min_ade"),
    }


def table(results: dict[str, dict[str, dict]], chosen: list[str], command: str) -> Table:
    """Test parts, mean ± std over the seeds (``results[run][variant]``)."""
    runs = list(results)
    rows = []
    for variant in VARIANTS:
        got = [results[r][variant]["test"] for r in runs]

        def cell(key: str, scale: float = 1.0, digits: int = 3, got: list = got) -> str:
            if any(g[key] is None for g in got):
                return "–"
            return mean_std([scale * g[key] for g in got], digits)

        named = sum(c == variant for c in chosen)
        rows.append((
            variant + (f" (chosen on val, {named} of {len(runs)})" if named else ""),
            cell("ade"),
            cell("fde"),
            cell("pred_pred", digits=2),
            mean_std([g["pred_pred"] / g["gt"] for g in got], 1),
            cell("recall", digits=2),
            cell("false", digits=2),
            cell("samples", digits=2),
            cell("min_ade"),
        ))  # fmt: skip
    seeds = ", ".join(r.name for r in map(Path, runs))
    return Table(
        ("variant", "ADE (m)", "FDE (m)", "pred-pred %", "× truth", "recall", "false %",
         "samples %", "minADE (m)"),
        "lrrrrrrrr",
        tuple(rows),
        about=f"ETH/UCY test scenes, five-scene averages, mean ± std over the runs {seeds}",
        command=command,
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--runs", type=Path, nargs="+", required=True)
    ap.add_argument("--model", default="cf-lstm")
    ap.add_argument("--out", type=Path, default=None, help="JSON of every number")
    ap.add_argument("--table-out", type=Path, default=None, help="the docs' table file")
    ap.add_argument("--cache", type=Path, default=None, help="JSON of evaluations kept")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    for run in args.runs:
        if not (run / args.model).is_dir():
            sys.exit(f"{run}: no {args.model}/ run folders (see --help)")
    torch.set_num_threads(args.threads)
    cache = JsonCache(args.cache)
    results: dict[str, dict[str, dict]] = {}
    chosen = []
    for run in args.runs:
        per = results.setdefault(str(run), {})
        weights = run_digest(args, run)
        for variant in VARIANTS:
            for part in ("val", "test"):
                t0 = time.perf_counter()
                per.setdefault(variant, {})[part] = cache.get(
                    cache_key(args, weights, variant, part),
                    lambda r=run, v=variant, p=part: summary(evaluate(args, r, v, p)),
                )
                print(f"{run} {variant} {part}: {per[variant][part]} "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
        bound = per["cv"]["val"]["ade"]
        allowed = [v for v in VARIANTS if v != "cv" and per[v]["val"]["ade"] <= bound]
        chosen.append(min(allowed, key=lambda v: per[v]["val"]["pred_pred"], default="none"))
        print(f"{run}: chosen on validation {chosen[-1]} (CV's val ADE {bound:.3f})")
    command = "python benchmarks/studies/ethucy_refine.py --runs " + " ".join(
        str(r) for r in args.runs
    )
    if args.out is not None:
        write_json_atomic(args.out, {"command": command, "chosen": chosen, "results": results})
    publish(table(results, chosen, command), args.table_out)


if __name__ == "__main__":
    main()
