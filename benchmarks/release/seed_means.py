"""Variants of a model over training seeds: the mean ± std of their evaluations.

    python benchmarks/release/seed_means.py --variant gmm=s0.json,s1.json,s2.json \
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

from cftraj.results import aggregate, metric

#: (column, metrics path, scale, decimals)
COLUMNS = (
    ("ADE (m)", ("ade",), 1.0, 3),
    ("RMSE 5 s (m)", ("rmse", "5.0"), 1.0, 3),
    ("pred-pred %", ("collision_rate", "pred_pred"), 100.0, 2),
    ("pred-gt %", ("collision_rate", "pred_gt"), 100.0, 2),
)


def average_entry(path: Path) -> dict:
    """The ``average`` entry of one ``--split all`` evaluation, each column's metric in it."""
    if not path.is_file():
        raise SystemExit(f"{path}: no such evaluation (cftraj evaluate --out)")
    entries = json.loads(path.read_text())
    if not isinstance(entries, list):
        raise SystemExit(f"{path}: one split only; evaluate with --split all")
    entry = next((e for e in entries if e.get("split") == "average"), None)
    if entry is None:
        raise SystemExit(f"{path}: no 'average' entry (evaluate with --split all)")
    for _name, keys, _scale, _decimals in COLUMNS:
        if metric(entry, *keys) is None:
            raise SystemExit(f"{path}: no {'/'.join(keys)} in its average entry")
    return entry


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
        entries = [{**average_entry(p), "variant": label} for p in paths]
        cells = []
        for _name, keys, scale, decimals in COLUMNS:
            # The benchmark's own mean ± std over seeds (sample std; 0 for one seed).
            mean, std, _n = aggregate(entries, *keys, scale=scale)[(label, "average")]
            cells.append(f"{mean:.{decimals}f} ± {std:.{decimals}f}")
        lines.append(f"| {label} | {len(paths)} | {' | '.join(cells)} |")
        for p, e in zip(paths, entries, strict=True):
            cells = " | ".join(f"{metric(e, *c[1]) * c[2]:.{c[3]}f}" for c in COLUMNS)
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
