"""Reading what a training run logged (Lightning's CSV logger, ``logs/version_*/``)."""

from __future__ import annotations

import csv
from pathlib import Path


def metric_rows(run: Path) -> list[dict[str, str]]:
    """Every row of the run's latest ``metrics.csv``."""
    with open(sorted((run / "logs").glob("version_*/metrics.csv"))[-1]) as fh:
        return list(csv.DictReader(fh))


def logged(run: Path, key: str) -> list[float]:
    """The values logged under ``key``, in order (rows without it skipped)."""
    return [float(r[key]) for r in metric_rows(run) if r.get(key)]


def val_losses(run: Path) -> list[float]:
    return logged(run, "val_loss")
