"""Variants of a model over training seeds: the mean ± std of their evaluations.

    python benchmarks/seed_means.py --variant gmm=s0.json,s1.json,s2.json \
        --variant none=n0.json,n1.json,n2.json

Each file is written by ``cftraj evaluate --checkpoint RUN --dataset synthetic --data-dir
DIR --split all --out FILE``, one per training seed of the variant, all on the same
dataset.  Prints in markdown, per variant, the mean ± std (sample std, over the files)
of the scenarios' average ADE, RMSE at 5 s and the two collision rates (prediction vs
prediction, prediction vs ground-truth neighbours; %), then each file's values.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: (column, metrics path, scale, decimals)
COLUMNS = (
    ("ADE (m)", ("ade",), 1.0, 3),
    ("RMSE 5 s (m)", ("rmse", "5.0"), 1.0, 3),
    ("pred-pred %", ("collision_rate", "pred_pred"), 100.0, 2),
    ("pred-gt %", ("collision_rate", "pred_gt"), 100.0, 2),
)


def average_metrics(path: Path) -> dict:
    """The ``average`` entry's metrics of one ``--split all`` evaluation."""
    if not path.is_file():
        raise SystemExit(f"{path}: no such evaluation (cftraj evaluate --out)")
    entries = json.loads(path.read_text())
    if not isinstance(entries, list):
        raise SystemExit(f"{path}: one split only; evaluate with --split all")
    for e in entries:
        if e.get("split") == "average":
            return e["metrics"]
    raise SystemExit(f"{path}: no 'average' entry (evaluate with --split all)")


def values(metrics: dict) -> list[float]:
    """The row of one evaluation, in ``COLUMNS`` order."""
    row = []
    for _name, keys, scale, _decimals in COLUMNS:
        node = metrics
        for key in keys:
            node = node[key]
        row.append(float(node) * scale)
    return row


def parse_variant(text: str) -> tuple[str, list[Path]]:
    label, sep, files = text.partition("=")
    paths = [Path(f) for f in files.split(",") if f]
    if not sep or not label or not paths:
        raise SystemExit(f"--variant {text!r}: expected LABEL=FILE[,FILE...]")
    return label, paths


def markdown(variants: list[tuple[str, list[Path]]]) -> str:
    cols = " | ".join(c[0] for c in COLUMNS)
    lines = [f"| variant | seeds | {cols} |", "|---|---:|" + "---:|" * len(COLUMNS)]
    per_file = []
    for label, paths in variants:
        rows = np.array([values(average_metrics(p)) for p in paths])
        mean = rows.mean(0)
        std = rows.std(0, ddof=1) if len(rows) > 1 else np.zeros(len(COLUMNS))
        cells = " | ".join(
            f"{m:.{c[3]}f} ± {s:.{c[3]}f}" for m, s, c in zip(mean, std, COLUMNS, strict=True)
        )
        lines.append(f"| {label} | {len(rows)} | {cells} |")
        for p, r in zip(paths, rows, strict=True):
            cells = " | ".join(f"{v:.{c[3]}f}" for v, c in zip(r, COLUMNS, strict=True))
            per_file.append(f"| {label} | {p} | {cells} |")
    lines += ["", f"| variant | file | {cols} |", "|---|---|" + "---:|" * len(COLUMNS)]
    return "\n".join(lines + per_file) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", required=True, help="LABEL=FILE[,FILE...]")
    args = ap.parse_args()
    print(markdown([parse_variant(v) for v in args.variant]), end="")


if __name__ == "__main__":
    main()
