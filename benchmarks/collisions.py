"""The flagship's collisions against CS-LSTM's, per training seed and over seeds.

    python benchmarks/collisions.py --data-dir /tmp/syn_s1 /tmp/syn_s2 \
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
* ``cf-lstm + joint + refine after 2 s``: the same with the first 2 s kept as
  predicted (collisions that near are the history's).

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
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits
from cftraj.io import atomic_path, write_json_atomic
from cftraj.models import get_predictor, load_predictor
from cftraj.results import with_averages
from cftraj.sampling import update

#: The flagship's test-time joint selection (configs/cf-lstm.yaml).
JOINT = {"joint_samples": 20, "joint_collision_weight": 2.0, "joint_spread": 0.25}
#: The test-time joint refinement (cftraj.models.components.refine), chosen on the
#: validation windows of seed 21 (docs/collisions.md); and with its first 2 s kept.
REFINE = {"refine_steps": 200, "refine_weight": 1.0, "refine_after": 0.0}
REFINE_AFTER_2S = {**REFINE, "refine_after": 2.0}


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
    Variant("cf-lstm + joint + refine after 2 s", "cf-lstm", REFINE_AFTER_2S),
)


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


def cache_key(variant: Variant, predictor: object, manifest_sha: str) -> str:
    """What an evaluation depends on: the data, the variant's settings and the weights."""
    digest = hashlib.sha256()
    if isinstance(predictor, torch.nn.Module):
        for name, tensor in predictor.state_dict().items():
            digest.update(name.encode())
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    settings = json.dumps(variant.overrides, sort_keys=True)
    return f"{manifest_sha}|{variant.model}|{settings}|{digest.hexdigest()}"


def averages(predictor: object, data_dir: Path, part: str = "test") -> dict[str, float]:
    info = get_dataset("synthetic")
    entries = evaluate_splits(predictor, info, data_dir, list(info.splits), part=part)
    ade = {e["split"]: e["metrics"]["ade"] for e in entries}
    m = next(e for e in with_averages(entries) if e["split"] == "average")["metrics"]
    samples = m.get("collision_rate_samples", {}).get("pred_pred")
    return {
        "pred_pred": 100 * m["collision_rate"]["pred_pred"],
        "pred_gt": 100 * m["collision_rate"]["pred_gt"],
        "gt": 100 * m["collision_rate"]["gt"],
        "recall": m["collision_recall"]["pred_pred"] or 0.0,
        "false": 100 * m["collision_false_rate"]["pred_pred"],
        "samples": float("nan") if samples is None else 100 * samples,
        "ade": m["ade"],
        "ade_by_split": ade,  # type: ignore[dict-item]
        "rmse5": m["rmse"]["5.0"],
    }


HEAD = (
    "| model | pred-pred % | × truth | pred-gt % | recall | false % | samples % | ADE (m) "
    "| worst ADE × CV | RMSE 5 s (m) | × CS-LSTM |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def _worst_over_cv(row: dict, cv: dict) -> float:
    """The largest ratio over the scenarios of the row's ADE to constant velocity's."""
    return max(row["ade_by_split"][s] / cv["ade_by_split"][s] for s in cv["ade_by_split"])


def _num(value: float) -> str:
    """A rate with two decimals, or a dash where there is none (no samples)."""
    return "–" if math.isnan(value) else f"{value:.2f}"


def table(rows: dict[str, dict[str, float]]) -> str:
    ref, cv = rows["cs-lstm"], rows["cv"]
    lines = [HEAD]
    for label, r in rows.items():
        lines.append(
            f"| {label} | {r['pred_pred']:.2f} | {r['pred_pred'] / r['gt']:.1f} | "
            f"{r['pred_gt']:.2f} | {r['recall']:.2f} | {r['false']:.2f} | {_num(r['samples'])} | "
            f"{r['ade']:.3f} | {_worst_over_cv(r, cv):.3f} | {r['rmse5']:.3f} | "
            f"{r['rmse5'] / ref['rmse5']:.3f} |"
        )
    return "\n".join(lines)


def _mean_std(values: list[float], digits: int) -> str:
    if any(math.isnan(v) for v in values):
        return "–"  # no samples to count
    t = torch.tensor(values, dtype=torch.float64)
    std = t.std().item() if len(values) > 1 else 0.0
    return f"{t.mean().item():.{digits}f} ± {std:.{digits}f}"


def seed_table(per_run: list[dict[str, dict[str, float]]]) -> str:
    """Each variant's mean ± std (sample std) over several evaluations (training seeds
    or datasets); every ratio is taken within one evaluation before averaging."""
    lines = [HEAD]
    for label in per_run[0]:
        col = {
            k: [rows[label][k] for rows in per_run]
            for k in ("pred_pred", "pred_gt", "recall", "false", "samples", "ade", "rmse5")
        }
        ratio = {
            "truth": [rows[label]["pred_pred"] / rows[label]["gt"] for rows in per_run],
            "worst": [_worst_over_cv(rows[label], rows["cv"]) for rows in per_run],
            "rmse5": [rows[label]["rmse5"] / rows["cs-lstm"]["rmse5"] for rows in per_run],
        }
        lines.append(
            f"| {label} | {_mean_std(col['pred_pred'], 2)} | {_mean_std(ratio['truth'], 1)} "
            f"| {_mean_std(col['pred_gt'], 2)} | {_mean_std(col['recall'], 2)} "
            f"| {_mean_std(col['false'], 2)} | {_mean_std(col['samples'], 2)} "
            f"| {_mean_std(col['ade'], 3)} | {_mean_std(ratio['worst'], 3)} "
            f"| {_mean_std(col['rmse5'], 3)} | {_mean_std(ratio['rmse5'], 3)} |"
        )
    return "\n".join(lines)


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
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--part", choices=("test", "val"), default="test")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    for source in args.runs:
        for model in ("cs-lstm", "cf-lstm"):
            if source != PACKAGED and not (Path(source) / model).is_dir():
                raise SystemExit(f"{source}: no run folder {model}/ (see --help)")
    cache = (
        json.loads(args.cache.read_text()) if args.cache is not None and args.cache.is_file()
        else {}
    )  # fmt: skip
    datasets = []
    for data_dir in args.data_dir:
        manifest_path = data_dir / "manifest.json"
        manifest = json.loads(manifest_path.read_text())
        manifest_sha = hashlib.sha256(manifest_path.read_bytes()).hexdigest()
        rows_by_source = {}
        for source in args.runs:
            rows = {}
            for variant in VARIANTS:
                predictor = load(variant, source)
                key = cache_key(variant, predictor, manifest_sha) + f"|{args.part}"
                t0 = time.perf_counter()
                if key not in cache:
                    cache[key] = averages(predictor, data_dir, args.part)
                    if args.cache is not None:
                        write_json_atomic(args.cache, cache)
                rows[variant.label] = cache[key]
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
    command = "python benchmarks/collisions.py " + " ".join(
        ["--data-dir", *(d.name for d in args.data_dir), "--runs", *args.runs, "--part",
         args.part]
    )  # fmt: skip
    results = {"part": args.part, "runs": args.runs, "datasets": datasets, "command": command}
    text = render(results)
    print(text)
    if args.out is not None:
        with atomic_path(args.out) as tmp:
            tmp.write_text(text)
        write_json_atomic(args.out.with_suffix(".json"), results)


def render(results: dict) -> str:
    """The markdown of a results file this script wrote (its ``.json``): one table per
    dataset and source, the mean ± std over sources and over datasets, the command."""
    part, runs, datasets = results["part"], results["runs"], results["datasets"]
    parts = []
    for d in datasets:
        for source in runs:
            head = (
                f"Seed {d['seed']}, {d['clips']:,} clips (`{d['data_dir']}`, {part} part), "
                f"weights `{source}`, average of the four scenarios:"
            )
            parts.append(head + "\n\n" + table(d["rows"][source]))
        if len(runs) > 1:
            head = (
                f"Seed {d['seed']} (`{d['data_dir']}`), mean ± std over the {len(runs)} "
                f"sources {', '.join(f'`{s}`' for s in runs)}:"
            )
            parts.append(head + "\n\n" + seed_table([d["rows"][s] for s in runs]))
    if len(datasets) > 1:
        seeds = ", ".join(str(d["seed"]) for d in datasets)
        for source in runs:
            parts.append(
                f"Mean ± std over the datasets of seeds {seeds} ({part} parts), weights "
                f"`{source}`:\n\n" + seed_table([d["rows"][source] for d in datasets])
            )
    parts.append(f"Reproduce: `{results['command']}`")
    return "\n\n".join(parts) + "\n"


if __name__ == "__main__":
    main()
