"""Result entries: their average over splits and their statistics over seeds.

An entry is a dict in the ``cftraj evaluate`` schema (``model``, ``dataset``, ``split``,
``n_trajectories``, ``metrics``), and in a benchmark also ``variant``, ``seed`` and
``ablation``.  Everything here is arithmetic on entries: no model, no data.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from cftraj.data.registry import DATASETS

Entry = dict[str, Any]

__all__ = [
    "Entry",
    "aggregate",
    "average_results",
    "collision_rates_of_counts",
    "metric",
    "with_averages",
]


def collision_rates_of_counts(counts: dict[str, dict[str, int]]) -> dict[str, dict[str, Any]]:
    """``collision_recall`` and ``collision_false_rate`` per kind of prediction from the
    ``collision_counts`` behind them (``agents``, ``true``, ``caught``, ``false``): the
    recall None where no agent truly collides, the false rate None where none was
    scored."""
    recall = {k: c["caught"] / c["true"] if c["true"] else None for k, c in counts.items()}
    false = {k: c["false"] / c["agents"] if c["agents"] else None for k, c in counts.items()}
    return {"collision_recall": recall, "collision_false_rate": false}


def average_results(entries: Sequence[dict[str, Any]], split: str = "average") -> dict[str, Any]:
    """Unweighted mean over splits of every metric (the ETH/UCY convention: the average
    of the five scenes' numbers), but the collision recall and false-collision rate,
    which pool the splits' trajectories (their ``collision_counts`` summed);
    ``n_trajectories`` is the total."""

    def mean_of(values: list[Any]) -> Any:
        if all(isinstance(v, dict) for v in values):
            keys = set.intersection(*(set(v) for v in values))
            return {k: mean_of([v[k] for v in values]) for k in sorted(keys)}
        nums = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if len({str(v) for v in values}) == 1:
            return values[0]
        if len(nums) != len(values):
            return None
        return float(np.mean(nums))

    first = entries[0]
    metrics = mean_of([e["metrics"] for e in entries])
    if all("collision_counts" in e["metrics"] for e in entries):
        # Recall and false rate pool the splits' trajectories: a split without a true
        # collision (the highway) has no recall to average.
        counts = [e["metrics"]["collision_counts"] for e in entries]
        pooled = {
            kind: {key: int(sum(c[kind][key] for c in counts)) for key in counts[0][kind]}
            for kind in counts[0]
        }
        metrics.update(collision_rates_of_counts(pooled), collision_counts=pooled)
    return {
        "model": first["model"],
        "dataset": first["dataset"],
        "split": split,
        "n_trajectories": int(sum(e["n_trajectories"] for e in entries)),
        "metrics": metrics,
    }


def _enters_average(entry: Entry) -> bool:
    info = DATASETS.get(entry.get("dataset", ""))
    return info is None or bool(info.averaged([entry]))


def with_averages(entries: list[Entry]) -> list[Entry]:
    """``entries`` and an ``average`` entry per (variant, seed) over its splits, where a
    group has more than one split that enters the average (a pooled split, such as
    NGSIM's ``all-locations``, does not).  Entries without ``variant``/``seed`` (one
    ``cftraj evaluate``) form one group, and its average gets no such keys."""
    groups: dict[tuple[Any, Any], list[Entry]] = {}
    for e in entries:
        if e["split"] != "average" and _enters_average(e):
            groups.setdefault((e.get("variant"), e.get("seed")), []).append(e)
    out = list(entries)
    for group in groups.values():
        if len(group) > 1:
            avg = average_results(group)
            avg.update({k: group[0][k] for k in ("variant", "seed", "ablation") if k in group[0]})
            out.append(avg)
    return out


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
