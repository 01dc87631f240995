"""The benchmark report: results.json, provenance.json, the markdown tables and figures.

Every number comes from ``results.json`` entries (the ``cftraj evaluate`` schema plus
``variant`` and ``seed``); nothing is computed here but means, standard deviations
and the choice of the best entry (:mod:`cftraj.results`).  The runner supplies what
has to be loaded (the panels' predictors and scenes, the data digests).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cftraj.io import atomic_path, write_json_atomic
from cftraj.provenance import versions
from cftraj.results import Entry, aggregate, with_averages

if TYPE_CHECKING:
    from cftraj.bench.runner import Benchmark
    from cftraj.data.windows import WindowSet
    from cftraj.models.base import Predictor


def _cell(stat: tuple[float, float, int] | None, digits: int) -> str:
    if stat is None:
        return "–"
    mean, std, n = stat
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if n > 1 else f"{mean:.{digits}f}"


def markdown_table(
    rows: Sequence[str],
    cols: Sequence[str],
    value: Callable[[str, str], tuple[float, float, int] | None],
    *,
    row_title: str,
    digits: int = 3,
    best: str | None = "min",
    extra: dict[str, Callable[[str], str]] | None = None,
) -> str:
    """Rows × columns; in each row the best mean (``min`` or ``max``) is bold."""
    extra = extra or {}
    head = [row_title, *cols, *extra]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|",
    ]
    for r in rows:
        stats = [value(r, c) for c in cols]
        means = [s[0] for s in stats if s is not None]
        target = None
        if best and means:
            target = min(means) if best == "min" else max(means)
        cells = []
        for s in stats:
            text = _cell(s, digits)
            if s is not None and target is not None and np.isclose(s[0], target) and len(means) > 1:
                text = f"**{text}**"
            cells.append(text)
        cells += [fn(r) for fn in extra.values()]
        lines.append("| " + " | ".join([r, *cells]) + " |")
    return "\n".join(lines)


def _splits(entries: Sequence[Entry]) -> list[str]:
    seen: list[str] = []
    for e in entries:
        if e["split"] not in seen and e["split"] != "average":
            seen.append(e["split"])
    if any(e["split"] == "average" for e in entries):
        seen.append("average")
    return seen


def _variants(entries: Sequence[Entry], ablation: bool | None = False) -> list[str]:
    seen: list[str] = []
    for e in entries:
        if (ablation is None or e.get("ablation", False) == ablation) and e["variant"] not in seen:
            seen.append(e["variant"])
    return seen


def _horizons(entries: Sequence[Entry]) -> list[str]:
    hs = {h for e in entries for h in e["metrics"].get("rmse", {})}
    return sorted(hs, key=float)


@dataclass(frozen=True)
class _Scope:
    """What the report's tables range over.

    Attributes:
        entries: the results entries, the ``average`` split's included.
        splits: the splits in order of first appearance, ``average`` last.
        models: the main (not ablation) variants in order of first appearance.
        horizons: the RMSE horizons (seconds, as the entries spell them), nearest first.
    """

    entries: Sequence[Entry]
    splits: list[str]
    models: list[str]
    horizons: list[str]

    def avg_split(self) -> str:
        """The split a table with one split shows: the average where there is one."""
        return "average" if "average" in self.splits else self.splits[0]


def _collision_tables(scope: _Scope) -> list[tuple[str, str]]:
    """Collision rates (%) per split, prediction vs prediction and vs ground-truth
    neighbours, each beside the ground truth's own rate as the reference."""
    entries, splits, models = scope.entries, scope.splits, scope.models
    out: list[tuple[str, str]] = []
    gt = aggregate(entries, "collision_rate", "gt", scale=100)

    def gt_ref(split: str) -> str:
        vals = [v for (var, s), v in gt.items() if s == split]
        return _cell(vals[0], 2) if vals else "–"

    for kind, title in (
        ("pred_pred", "Collision rate (%), prediction vs prediction"),
        ("pred_gt", "Collision rate (%), prediction vs ground-truth neighbours"),
    ):
        agg = aggregate(entries, "collision_rate", kind, scale=100)
        out.append(
            (
                title,
                markdown_table(
                    splits,
                    models,
                    lambda r, c, a=agg: a.get((c, r)),
                    row_title="split",
                    digits=2,
                    extra={"ground truth (reference)": gt_ref},
                ),
            )
        )
    if any("collision_recall" in e["metrics"] for e in entries):
        out.append(_collision_recall_table(scope))
    return out


def _collision_recall_table(scope: _Scope) -> tuple[str, str]:
    """Of the trajectories whose true future collides, the fraction whose prediction
    collides too (recall), and the predicted collisions the truth does not have (false,
    % of all trajectories), pred-pred and pred-gt; the average pools its splits'
    trajectories."""
    split = scope.avg_split()
    cols = {
        "recall pred-pred": ("collision_recall", "pred_pred", 1.0),
        "recall pred-gt": ("collision_recall", "pred_gt", 1.0),
        "false pred-pred (%)": ("collision_false_rate", "pred_pred", 100.0),
        "false pred-gt (%)": ("collision_false_rate", "pred_gt", 100.0),
    }
    aggs = {c: aggregate(scope.entries, key, kind, scale=s) for c, (key, kind, s) in cols.items()}
    table = markdown_table(
        scope.models,
        list(cols),
        lambda r, c: aggs[c].get((r, split)),
        row_title="model",
        digits=2,
        best=None,  # recall is better high, false collisions low
    )
    return f"Collision recall and false collisions ({split})", table


def _rmse_tables(scope: _Scope) -> list[tuple[str, str]]:
    """RMSE (m) per split at the last horizon, and by horizon on one split; none where
    the entries have no RMSE."""
    entries, splits, models, horizons = scope.entries, scope.splits, scope.models, scope.horizons
    if not horizons:
        return []
    last = horizons[-1]
    agg = aggregate(entries, "rmse", last)
    avg_split = scope.avg_split()
    by_h = {h: aggregate(entries, "rmse", h) for h in horizons}
    return [
        (
            f"RMSE (m) at {last} s",
            markdown_table(splits, models, lambda r, c, a=agg: a.get((c, r)), row_title="split"),
        ),
        (
            f"RMSE (m) by horizon ({avg_split})",
            markdown_table(
                [f"{h} s" for h in horizons],
                models,
                lambda r, c: by_h[r[:-2]].get((c, avg_split)),
                row_title="horizon",
            ),
        ),
    ]


def _displacement_tables(scope: _Scope) -> list[tuple[str, str]]:
    """ADE and FDE (m) per split."""
    entries, splits, models = scope.entries, scope.splits, scope.models
    ade, fde = aggregate(entries, "ade"), aggregate(entries, "fde")
    return [
        (
            "ADE (m)",
            markdown_table(splits, models, lambda r, c: ade.get((c, r)), row_title="split"),
        ),
        (
            "FDE (m)",
            markdown_table(splits, models, lambda r, c: fde.get((c, r)), row_title="split"),
        ),
    ]


def _best_of_k_tables(scope: _Scope) -> list[tuple[str, str]]:
    """minADE and minFDE (m) per split, the best sample chosen per agent, for the models
    that sample; none where no model does."""
    entries, splits, models = scope.entries, scope.splits, scope.models
    min_ade = aggregate(entries, "min_ade")
    if not min_ade:
        return []
    min_fde = aggregate(entries, "min_fde")
    k_models = [m for m in models if any(k[0] == m for k in min_ade)]
    return [
        (
            "Best-of-k minADE / minFDE (m), best sample chosen per agent",
            markdown_table(
                splits,
                [f"{m} minADE" for m in k_models] + [f"{m} minFDE" for m in k_models],
                lambda r, c: (min_ade if c.endswith("minADE") else min_fde).get(
                    (c.rsplit(" ", 1)[0], r)
                ),
                row_title="split",
                best=None,
            ),
        )
    ]


def _joint_best_of_k_tables(scope: _Scope) -> list[tuple[str, str]]:
    """Joint best-of-k (one sample for the whole window) and the samples' pred-pred
    collision rates, one row per model and metric, one column per split; none where no
    model has joint samples."""
    entries, splits, models = scope.entries, scope.splits, scope.models
    joint_ade = aggregate(entries, "joint_min_ade")
    if not joint_ade:
        return []
    joint_fde = aggregate(entries, "joint_min_fde")
    samples = aggregate(entries, "collision_rate_samples", "pred_pred", scale=100)
    best = aggregate(entries, "collision_rate_joint_best", "pred_pred", scale=100)
    k_models = [m for m in models if any(k[0] == m for k in joint_ade)]
    columns = {
        "joint minADE": joint_ade,
        "joint minFDE": joint_fde,
        "coll. samples (%)": samples,
        "coll. joint best (%)": best,
    }
    return [
        (
            "Best-of-k, one sample per window (joint), and the joint samples' "
            "pred-pred collision rate",
            markdown_table(
                [f"{m}: {c}" for m in k_models for c in columns],
                splits,
                lambda r, c: columns[r.split(": ", 1)[1]].get((r.split(": ", 1)[0], c)),
                row_title="model: metric",
                best=None,
            ),
        )
    ]


def _ablation_tables(scope: _Scope) -> list[tuple[str, str]]:
    """The ablations beside cf-lstm on one split: ADE, last-horizon RMSE and collision
    rates, nothing bold; none where there are no ablations."""
    entries, horizons = scope.entries, scope.horizons
    ablations = _variants(entries, ablation=True)
    if not ablations:
        return []
    rows = [v for v in ("cf-lstm", *ablations) if v in _variants(entries, None)]
    avg_split = scope.avg_split()
    cols = {
        "ADE (m)": aggregate(entries, "ade"),
        **(
            {f"RMSE@{horizons[-1]}s (m)": aggregate(entries, "rmse", horizons[-1])}
            if horizons
            else {}
        ),
        "coll. pred-pred (%)": aggregate(entries, "collision_rate", "pred_pred", scale=100),
        "coll. pred-gt (%)": aggregate(entries, "collision_rate", "pred_gt", scale=100),
    }
    lines = ["| variant | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for r in rows:
        lines.append(
            f"| {r} | "
            + " | ".join(
                _cell(a.get((r, avg_split)), 2 if "%" in name else 3) for name, a in cols.items()
            )
            + " |"
        )
    return [(f"Ablation ({avg_split})", "\n".join(lines))]


def report_tables(entries: Sequence[Entry]) -> list[tuple[str, str]]:
    """``(title, markdown)`` of every table the data supports."""
    scope = _Scope(entries, _splits(entries), _variants(entries), _horizons(entries))
    return [
        *_collision_tables(scope),
        *_rmse_tables(scope),
        *_displacement_tables(scope),
        *_best_of_k_tables(scope),
        *_joint_best_of_k_tables(scope),
        *_ablation_tables(scope),
    ]


def summary_lines(entries: Sequence[Entry]) -> list[str]:
    """A one-screen summary: per model, average ADE, last-horizon RMSE and collision
    rates; and for the models that sample, the best of their K samples per agent
    (minADE), so that a generative model's one random sample is not all it shows."""
    splits = _splits(entries)
    split = "average" if "average" in splits else splits[0]
    horizons = _horizons(entries)
    lines = [
        f"{'model':<28} {'ADE':>7} {'RMSE@' + horizons[-1] if horizons else 'RMSE':>9} "
        f"{'coll pp%':>9} {'coll pg%':>9} {'minADE (K)':>12}"
    ]
    ade = aggregate(entries, "ade")
    rmse = aggregate(entries, "rmse", horizons[-1]) if horizons else {}
    pp = aggregate(entries, "collision_rate", "pred_pred", scale=100)
    pg = aggregate(entries, "collision_rate", "pred_gt", scale=100)
    min_ade, k = aggregate(entries, "min_ade"), aggregate(entries, "k")

    def fmt(a: dict, v: str, d: int) -> str:
        s = a.get((v, split))
        return f"{s[0]:.{d}f}" if s else "-"

    for v in _variants(entries, None):
        best = f"{fmt(min_ade, v, 3)} ({fmt(k, v, 0)})" if (v, split) in min_ade else "-"
        cells = f"{fmt(ade, v, 3):>7} {fmt(rmse, v, 3):>9} {fmt(pp, v, 2):>9} {fmt(pg, v, 2):>9}"
        lines.append(f"{v:<28} {cells} {best:>12}")
    return lines


def write_report(bench: Benchmark, entries: list[Entry], command: str, elapsed_s: float) -> Path:
    """results.json, provenance.json, report.md and figures/ in the benchmark folder;
    returns report.md."""
    from cftraj.train.logs import read_curves
    from cftraj.viz.curves import plot_learning_curves
    from cftraj.viz.figures import plot_horizon_curves, plot_trajectory_panels

    entries = with_averages(entries)
    write_json_atomic(bench.out / "results.json", entries)
    data = bench.data_digests()
    write_json_atomic(
        bench.out / "provenance.json",
        {
            "command": command,
            "seeds": list(bench.seeds),
            "budget": asdict(bench.budget),
            "versions": versions(),
            "data_dir": str(bench.data_dir),
            **data,
        },
    )
    figs = bench.out / "figures"
    plot_horizon_curves(entries, figs / "horizons.png")
    runs = {label: read_curves(run) for label, run in bench.trained_runs().items()}
    if runs:
        plot_learning_curves(runs, figs / "curves.png")
    scenes, predictors = bench.panel_scenes(), bench.panel_predictors()
    plot_trajectory_panels(scenes, predictors, bench.info.collision, figs / "trajectories.png")
    views = write_views(bench, scenes, predictors, bench.out / "views")  # after the panels

    lines = [
        f"# cftraj benchmark: {bench.dataset}",
        "",
        f"Command: `{command}`",
        "",
        f"Seeds: {', '.join(map(str, bench.seeds))}; training budget: {bench.budget}; "
        f"wall time {elapsed_s / 60:.1f} min (this invocation; the units' own times, "
        f"training and evaluation, sum to {unit_seconds(entries) / 60:.1f} min, resumed "
        f"units included); versions: {versions()}.",
        "",
        "Data: "
        + "; ".join(f"{k.replace('_', ' ')} `{v}`" for k, v in data.items())
        + " (also in provenance.json).",
        "",
        "Values are mean ± std over seeds where there is more than one; the best entry of "
        "each row is bold. Collision rates are % of evaluated trajectories; RMSE/ADE/FDE in "
        "metres. Best-of-k picks the best sample per agent.",
        "",
    ]
    for title, table in report_tables(entries):
        lines += [f"## {title}", "", table, ""]
    lines += [
        "## Figures",
        "",
        "![collision rate and RMSE by horizon](figures/horizons.png)",
        "",
        "![trajectory panels](figures/trajectories.png)",
        "",
        *view_lines(views, bench.out),
        *(
            [
                "![learning curves: validation ADE by step and by training time, training "
                "loss](figures/curves.png)",
                "",
            ]
            if runs
            else []
        ),
    ]
    path = bench.out / "report.md"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path


#: Windows per scene view of the report: those with the most predicted collisions.
VIEW_WINDOWS = 3


def write_views(
    bench: Benchmark,
    scenes: dict[str, WindowSet],
    predictors: dict[str, Predictor],
    folder: Path,
) -> dict[str, Path]:
    """One scene viewer page per split drawn in the panels (``folder/SPLIT.html``): its
    test windows with the most predicted collisions under the first panel model, every
    panel model overlaid with 10 samples each (set on ``predictors`` here)."""
    from cftraj.viz.scene_view import draw_samples, scene_page, telling_windows
    from cftraj.viz.view_page import write_page

    draw_samples(predictors, 10)
    first = next(iter(predictors.values()))
    out = {}
    for split, ws in scenes.items():
        if ws.num_windows == 0:
            continue
        windows = telling_windows(first, ws, bench.info.collision, count=VIEW_WINDOWS)
        source = f"{bench.dataset}/{split} (test part) from {bench.data_dir}"
        data = scene_page(ws, windows, predictors, bench.info.collision,
                          title=f"cftraj: {split}", source=source)  # fmt: skip
        out[split] = write_page(data, folder / f"{split}.html")
    return out


def view_lines(views: dict[str, Path], root: Path) -> list[str]:
    """The report's links to its scene views."""
    if not views:
        return []
    links = ", ".join(f"[{s}]({p.relative_to(root).as_posix()})" for s, p in views.items())
    return [
        "## Scene views",
        "",
        f"Interactive pages (open in a browser; nothing is fetched) of the {VIEW_WINDOWS} "
        f"test windows with the most predicted collisions per scenario, every panel model "
        f"overlaid, with their uncertainty and samples: {links}.",
        "",
    ]


def unit_seconds(entries: Sequence[Entry]) -> float:
    """Seconds the units took, each counted once (its entries share the number)."""
    per_unit = {
        e.get("unit", (e["variant"], e["seed"], e["seconds"])): e["seconds"]
        for e in entries
        if "seconds" in e
    }
    return float(sum(per_unit.values()))
