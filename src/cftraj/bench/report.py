"""Result tables: mean ± std over seeds, best entry in bold, as markdown.

Every number comes from ``results.json`` entries (the ``cftraj evaluate`` schema plus
``variant`` and ``seed``); nothing is computed here but means, standard deviations
and the choice of the best entry.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

Entry = dict[str, Any]


def metric(entry: Entry, *path: str) -> float | None:
    """``entry["metrics"][path...]`` or None where absent/undefined."""
    node: Any = entry["metrics"]
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return None if node is None or (isinstance(node, float) and math.isnan(node)) else float(node)


def aggregate(
    entries: Sequence[Entry], *path: str, scale: float = 1.0
) -> dict[tuple[str, str], tuple[float, float, int]]:
    """``(variant, split) -> (mean, std, n_seeds)`` of one metric over seeds."""
    values: dict[tuple[str, str], list[float]] = {}
    for e in entries:
        v = metric(e, *path)
        if v is not None:
            values.setdefault((e["variant"], e["split"]), []).append(v * scale)
    return {
        k: (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, len(v))
        for k, v in values.items()
    }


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


def report_tables(entries: Sequence[Entry]) -> list[tuple[str, str]]:
    """``(title, markdown)`` of every table the data supports."""
    out: list[tuple[str, str]] = []
    splits, models = _splits(entries), _variants(entries)
    horizons = _horizons(entries)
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
    if horizons:
        last = horizons[-1]
        agg = aggregate(entries, "rmse", last)
        out.append(
            (
                f"RMSE (m) at {last} s",
                markdown_table(
                    splits, models, lambda r, c, a=agg: a.get((c, r)), row_title="split"
                ),
            )
        )
        avg_split = "average" if "average" in splits else splits[0]
        by_h = {h: aggregate(entries, "rmse", h) for h in horizons}
        out.append(
            (
                f"RMSE (m) by horizon ({avg_split})",
                markdown_table(
                    [f"{h} s" for h in horizons],
                    models,
                    lambda r, c: by_h[r[:-2]].get((c, avg_split)),
                    row_title="horizon",
                ),
            )
        )
    ade, fde = aggregate(entries, "ade"), aggregate(entries, "fde")
    out.append(
        ("ADE (m)", markdown_table(splits, models, lambda r, c: ade.get((c, r)), row_title="split"))
    )
    out.append(
        ("FDE (m)", markdown_table(splits, models, lambda r, c: fde.get((c, r)), row_title="split"))
    )
    min_ade = aggregate(entries, "min_ade")
    if min_ade:
        min_fde = aggregate(entries, "min_fde")
        k_models = [m for m in models if any(k[0] == m for k in min_ade)]
        out.append(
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
        )
    ablations = _variants(entries, ablation=True)
    if ablations:
        rows = [v for v in ("cf-lstm", *ablations) if v in _variants(entries, None)]
        avg_split = "average" if "average" in splits else splits[0]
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
                    _cell(a.get((r, avg_split)), 2 if "%" in name else 3)
                    for name, a in cols.items()
                )
                + " |"
            )
        out.append((f"Ablation ({avg_split})", "\n".join(lines)))
    return out


def summary_lines(entries: Sequence[Entry]) -> list[str]:
    """A one-screen summary: per model, average ADE, last-horizon RMSE and collision rates."""
    splits = _splits(entries)
    split = "average" if "average" in splits else splits[0]
    horizons = _horizons(entries)
    lines = [
        f"{'model':<28} {'ADE':>7} {'RMSE@' + horizons[-1] if horizons else 'RMSE':>9} "
        f"{'coll pp%':>9} {'coll pg%':>9}"
    ]
    ade = aggregate(entries, "ade")
    rmse = aggregate(entries, "rmse", horizons[-1]) if horizons else {}
    pp = aggregate(entries, "collision_rate", "pred_pred", scale=100)
    pg = aggregate(entries, "collision_rate", "pred_gt", scale=100)

    def fmt(a: dict, v: str, d: int) -> str:
        s = a.get((v, split))
        return f"{s[0]:.{d}f}" if s else "-"

    for v in _variants(entries, None):
        cells = f"{fmt(ade, v, 3):>7} {fmt(rmse, v, 3):>9} {fmt(pp, v, 2):>9} {fmt(pg, v, 2):>9}"
        lines.append(f"{v:<28} {cells}")
    return lines
