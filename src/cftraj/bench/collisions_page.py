"""The collision study's page (``benchmarks/studies/collisions.py``): its results file
rendered as markdown, one table per dataset and weights, then the means over them.

``docs/results/collisions-*.md`` are rendered from the ``.json`` beside them by
:func:`render` (``benchmarks/release/render_docs.py``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: The test-time joint refinement (cftraj.models.components.refine), chosen on the
#: validation windows of seed 21 (docs/collisions.md); and with its first second kept,
#: the most recall there at most twice the truth's collisions.
REFINE = {"refine_steps": 1000, "refine_weight": 1.0, "refine_after": 0.0}
REFINE_AFTER_1S = {**REFINE, "refine_after": 1.0}


def scored_variant(scorer: Path, at: float) -> tuple[str, dict[str, object]]:
    """The label and the flagship's sampling settings of the refinement that spares the
    conflicts the scorer at ``scorer`` gives at least ``at`` (``refine_keep``), and, for
    a scorer of the ``predicted+cv`` pairs, commits those the prediction does not hold."""
    from cftraj.models.components.conflicts import ConflictScorer

    label = "cf-lstm + joint + refine, scored conflicts kept"
    if ConflictScorer.load(scorer).pairs != "predicted":
        label += " or committed"
    return f"{label} (p ≥ {at:g})", {**REFINE, "refine_keep": str(scorer), "refine_keep_at": at}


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
    t = np.asarray(values, dtype=np.float64)
    std = float(t.std(ddof=1)) if len(values) > 1 else 0.0
    return f"{float(t.mean()):.{digits}f} ± {std:.{digits}f}"


def seed_table(per_run: list[dict[str, dict[str, float]]]) -> str:
    """Each variant's mean ± std (sample std) over several evaluations (training seeds
    or datasets) that all have it; every ratio is taken within one evaluation before
    averaging."""
    lines = [HEAD]
    for label in [k for k in per_run[0] if all(k in rows for rows in per_run)]:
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


def render(results: dict) -> str:
    """The markdown of a results file ``benchmarks/studies/collisions.py`` wrote (its
    ``.json``): one table per dataset and source, the mean ± std over sources and over
    datasets, the command."""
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


def averages(predictor: object, data_dir: Path, part: str = "test") -> dict[str, float]:
    """One row of the study's tables: ``predictor`` on every split of the synthetic
    dataset at ``data_dir``'s ``part``, the average entry's collision rates (per cent),
    recall, false collisions, samples' rate, ADE (and each split's) and RMSE at 5 s."""
    from cftraj.data.registry import get_dataset
    from cftraj.evaluate import evaluate_splits
    from cftraj.results import with_averages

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
