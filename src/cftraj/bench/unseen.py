"""Models on the test parts of synthetic datasets they never saw, as ratios to constant
velocity's, kept in a cache (``benchmarks/studies/unseen_seeds.py``,
``benchmarks/studies/gail_plateau.py``).

An evaluation is keyed by the data's manifest, the model's name and a digest of its
weights, so a cache file can be shared by studies and grown call by call.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cftraj.bench.tables import Table, write_table
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits
from cftraj.io import write_json_atomic
from cftraj.results import with_averages

__all__ = [
    "SPLITS",
    "EvaluationCache",
    "JsonCache",
    "dataset_seeds",
    "mean_std",
    "publish",
    "ratio_cells",
    "weights_digest",
]

#: The synthetic benchmark's scenarios, in the order tables show them.
SPLITS = ("highway", "local", "intersection", "aggressive")


def dataset_seeds(data_dirs: list[Path]) -> str:
    """``"1, 2, 21"``: the seeds of synthetic dataset folders, from their manifests."""
    from cftraj.data.synthetic_format import read_manifest

    return ", ".join(str(read_manifest(d)["seed"]) for d in data_dirs)


def mean_std(values: list[float], digits: int = 3) -> str:
    """``mean ± std`` (sample std; 0 for one value)."""
    t = np.asarray(values, dtype=np.float64)
    std = float(t.std(ddof=1)) if len(t) > 1 else 0.0
    return f"{float(t.mean()):.{digits}f} ± {std:.{digits}f}"


def weights_digest(predictor: object) -> str:
    """SHA-256 of a model's weights (names and bytes, in ``state_dict`` order); of
    nothing for a predictor without weights (constant velocity)."""
    digest = hashlib.sha256()
    if isinstance(predictor, torch.nn.Module):
        for name, tensor in predictor.state_dict().items():
            digest.update(name.encode())
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


class JsonCache:
    """Results by key, kept in the JSON file ``path`` (None: in memory only) and written
    after each new one, so that an interrupted study resumes where it stopped."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self.entries: dict[str, Any] = (
            json.loads(path.read_text()) if path is not None and path.is_file() else {}
        )

    def get(self, key: str, compute: Callable[[], Any]) -> Any:
        """The result kept under ``key``, computed (and kept) where there is none."""
        if key not in self.entries:
            self.entries[key] = compute()
            if self.path is not None:
                write_json_atomic(self.path, self.entries)
        return self.entries[key]


class EvaluationCache(JsonCache):
    """Evaluations on synthetic datasets, of their test parts or, to choose settings,
    their validation parts; kept in ``path`` (None: in memory)."""

    def metrics(self, predictor: Any, data_dir: Path, part: str = "test") -> dict[str, Any]:
        """``rmse5`` (average of the scenarios), each scenario's ``ade`` and, for a
        model that samples, its ``min_ade`` over its samples, on ``part`` (``test`` or
        ``val``)."""
        manifest = hashlib.sha256((data_dir / "manifest.json").read_bytes()).hexdigest()
        key = f"{manifest}|{getattr(predictor, 'name', '')}|{weights_digest(predictor)}"
        if part != "test":  # the test parts' keys as they always were
            key += f"|{part}"

        def evaluate() -> dict[str, Any]:
            info = get_dataset("synthetic")
            entries = with_averages(
                evaluate_splits(predictor, info, data_dir, list(SPLITS), part=part)
            )
            by = {e["split"]: e["metrics"] for e in entries}
            got: dict[str, Any] = {
                "rmse5": by["average"]["rmse"]["5.0"],
                "ade": {s: by[s]["ade"] for s in SPLITS},
            }
            if all("min_ade" in by[s] for s in SPLITS):
                got["min_ade"] = {s: by[s]["min_ade"] for s in SPLITS}
            return got

        result: dict[str, Any] = self.get(key, evaluate)
        return result


def ratio_cells(got: list[dict], cv: list[dict], ade: str = "ade") -> tuple[str, ...]:
    """Over datasets (the lists' items, matched): RMSE at 5 s over constant velocity's,
    each scenario's ``ade`` (or ``min_ade``) over CV's ADE, and the worst scenario's,
    each as mean ± std."""
    rmse = [g["rmse5"] / c["rmse5"] for g, c in zip(got, cv, strict=True)]
    by = {s: [g[ade][s] / c["ade"][s] for g, c in zip(got, cv, strict=True)] for s in SPLITS}
    worst = [max(by[s][i] for s in SPLITS) for i in range(len(got))]
    return (mean_std(rmse), *(mean_std(by[s]) for s in SPLITS), mean_std(worst))


def publish(table: Table, path: Path | None) -> None:
    """Print a study's table and the command that reproduces it; write it as the docs'
    table file ``path`` when given."""
    print(table.markdown())
    print(f"\nReproduce: {table.command}")
    if path is not None:
        write_table(path, table)
