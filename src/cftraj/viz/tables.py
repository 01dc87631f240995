"""Readable terminal tables of evaluation results."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rich.console import Console
from rich.table import Table


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.2f}" if pct else f"{v:.3f}"


def results_table(entries: Sequence[dict[str, Any]]) -> Table:
    """One row per entry: ADE/FDE, RMSE per horizon, NLL, best-of-k per agent and joint
    (one sample per window) with the joint samples' collision rate, collision rates (%),
    and the pred-pred collisions' recall of the true ones and false rate (%)."""
    horizons = sorted({h for e in entries for h in e["metrics"].get("rmse", {})}, key=float)
    has_nll = any("nll" in e["metrics"] for e in entries)
    has_k = any("min_ade" in e["metrics"] for e in entries)
    table = Table(title="cftraj evaluation (metres; collision rates in %)")
    for col in ("model", "dataset", "split", "n"):
        table.add_column(col, justify="left" if col != "n" else "right")
    for col in ("ADE", "FDE", *[f"RMSE@{h}s" for h in horizons]):
        table.add_column(col, justify="right")
    if has_nll:
        table.add_column("NLL", justify="right")
    if has_k:
        table.add_column("minADE/minFDE", justify="right")
        table.add_column("joint min", justify="right")
        table.add_column("coll samples", justify="right")
    for col in ("coll pred-pred", "coll pred-gt", "coll gt", "recall", "false"):
        table.add_column(col, justify="right")
    for e in entries:
        m = e["metrics"]
        row = [e["model"], e["dataset"], e["split"], str(e["n_trajectories"])]
        row += [_fmt(m.get("ade")), _fmt(m.get("fde"))]
        row += [_fmt(m.get("rmse", {}).get(h)) for h in horizons]
        if has_nll:
            row.append(_fmt(m.get("nll")))
        if has_k:
            row.append(
                f"{_fmt(m.get('min_ade'))}/{_fmt(m.get('min_fde'))}" if "min_ade" in m else "-"
            )
            row.append(
                f"{_fmt(m.get('joint_min_ade'))}/{_fmt(m.get('joint_min_fde'))}"
                if "joint_min_ade" in m
                else "-"
            )
            row.append(_fmt(m.get("collision_rate_samples", {}).get("pred_pred"), pct=True))
        cr = m.get("collision_rate", {})
        row += [_fmt(cr.get(k), pct=True) for k in ("pred_pred", "pred_gt", "gt")]
        row.append(_fmt(m.get("collision_recall", {}).get("pred_pred")))
        row.append(_fmt(m.get("collision_false_rate", {}).get("pred_pred"), pct=True))
        table.add_row(*row)
    return table


def print_results(entries: Sequence[dict[str, Any]], console: Console | None = None) -> None:
    if console is None:
        # Piped output gets a fixed wide layout instead of rich's 80-column default.
        console = Console() if sys.stdout.isatty() else Console(width=160)
    console.print(results_table(entries))
