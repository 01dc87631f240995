"""The results page's tables of the packaged models on a dataset of another seed.

    python benchmarks/release/seed_tables.py --evals s1 [--models cv v-lstm ...] \
        [--best-of s-gan] [--tables-out docs/results/tables/results --name seed-1]

Reads ``EVALS/MODEL.json``, each written by ``cftraj evaluate --model MODEL [--pretrained]
--dataset synthetic --data-dir DIR --split all --out EVALS/MODEL.json``, and prints in
markdown, one column per model and one row per scenario and their average: the ADE, the
RMSE at 5 s, the two collision rates between predictions and with the ground-truth
neighbours (%), the lowest of each row in bold, then each model against constant
velocity (``cv`` must be among them): its average RMSE at 5 s divided by CV's, and the
scenarios where its ADE is at most CV's; last, each model's average RMSE at 1 to 5 s.
A model named by ``--best-of`` (S-GAN, whose point prediction is one random sample) is
held to its best-of-K ``min_ade`` instead, which must be below CV's ADE.

With ``--tables-out``, the first five tables are also written there as results tables
(``NAME-ade.json``, ``-rmse-5s``, ``-pred-pred``, ``-pred-gt``, ``-against-cv``;
:mod:`cftraj.bench.tables`), which ``benchmarks/release/render_docs.py`` renders into
``docs/results.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cftraj.bench.tables import Table, parse_table, write_table

MODELS = ("cv", "v-lstm", "s-lstm", "cs-lstm", "vae", "s-gan", "cf-lstm")
SCENARIOS = ("highway", "local", "intersection", "aggressive", "average")


def load(evals: Path, models: list[str]) -> dict[str, dict[str, dict]]:
    """``{model: {split: metrics}}`` of the evaluations, each checked for every scenario."""
    out: dict[str, dict[str, dict]] = {}
    for model in models:
        path = evals / f"{model}.json"
        if not path.is_file():
            raise SystemExit(f"{path}: no evaluation of {model} (run cftraj evaluate --out)")
        entries = json.loads(path.read_text())
        if not isinstance(entries, list):
            raise SystemExit(f"{path}: one split only; evaluate with --split all")
        by_split = {e["split"]: e["metrics"] for e in entries}
        missing = [s for s in SCENARIOS if s not in by_split]
        if missing:
            raise SystemExit(f"{path}: no {', '.join(missing)} in the evaluation")
        out[model] = by_split
    return out


def table(results: dict[str, dict[str, dict]], value, digits: int) -> str:
    """One row per scenario, one column per model, the lowest of a row in bold."""
    models = list(results)
    lines = [
        "| scenario | " + " | ".join(models) + " |",
        "|---|" + "---:|" * len(models),
    ]
    for split in SCENARIOS:
        cells = [value(results[m][split]) for m in models]
        low = min(cells)
        text = [f"{c:.{digits}f}" for c in cells]
        text = [f"**{t}**" if c == low else t for c, t in zip(cells, text, strict=True)]
        lines.append(f"| {split} | " + " | ".join(text) + " |")
    return "\n".join(lines)


def against_cv(results: dict[str, dict[str, dict]], best_of: set[str]) -> str:
    cv = results["cv"]
    lines = ["| model | RMSE@5 s ÷ CV | scenarios with ADE ≤ CV's |", "|---|---:|---|"]
    for model, splits in results.items():
        if model == "cv":
            continue
        ratio = splits["average"]["rmse"]["5.0"] / cv["average"]["rmse"]["5.0"]
        scenarios = SCENARIOS[:-1]
        if model in best_of:
            held = [s for s in scenarios if splits[s]["min_ade"] < cv[s]["ade"]]
            verdict = "minADE < CV's ADE: " + (", ".join(held) or "none")
        else:
            held = [s for s in scenarios if splits[s]["ade"] <= cv[s]["ade"]]
            verdict = "all four" if len(held) == len(scenarios) else ", ".join(held) or "none"
        lines.append(f"| {model} | {ratio:.3f} | {verdict} |")
    return "\n".join(lines)


def horizons(results: dict[str, dict[str, dict]]) -> str:
    """Each model's average RMSE at every horizon (the Table III column)."""
    lines = ["| model | RMSE 1 / 2 / 3 / 4 / 5 s |", "|---|---|"]
    for model, splits in results.items():
        rmse = splits["average"]["rmse"]
        values = " / ".join(f"{rmse[h]:.2f}" for h in ("1.0", "2.0", "3.0", "4.0", "5.0"))
        lines.append(f"| {model} | {values} |")
    return "\n".join(lines)


def sections(results: dict[str, dict[str, dict]], best_of: set[str]) -> list[tuple[str, str, str]]:
    """``(file name's suffix, caption, markdown table)`` of every table, in order."""

    def pct(kind: str):
        return lambda m: 100 * m["collision_rate"][kind]

    return [
        ("ade", "ADE (m):", table(results, lambda m: m["ade"], 3)),
        ("rmse-5s", "RMSE at 5 s (m):", table(results, lambda m: m["rmse"]["5.0"], 3)),
        ("pred-pred", "Collision rate (%), prediction vs prediction:",
         table(results, pct("pred_pred"), 2)),
        ("pred-gt", "Collision rate (%), prediction vs ground-truth neighbours:",
         table(results, pct("pred_gt"), 2)),
        ("against-cv", "Against constant velocity:", against_cv(results, best_of)),
        ("", "Average RMSE at 1 / 2 / 3 / 4 / 5 s (m):", horizons(results)),
    ]  # fmt: skip


def render(results: dict[str, dict[str, dict]], best_of: set[str]) -> str:
    parts = [f"{caption}\n\n{text}" for _, caption, text in sections(results, best_of)]
    return "\n\n".join(parts) + "\n"


def write_tables(
    results: dict[str, dict[str, dict]], best_of: set[str], out: Path, name: str, command: str
) -> list[Path]:
    """The tables with a file name's suffix written as ``out/NAME-SUFFIX.json``."""
    paths = []
    for suffix, caption, text in sections(results, best_of):
        if not suffix:
            continue
        parsed = parse_table(text.split("\n"))
        table_ = Table(parsed.columns, parsed.align, parsed.rows, caption.rstrip(":"), command)
        paths.append(out / f"{name}-{suffix}.json")
        write_table(paths[-1], table_)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--evals", required=True, type=Path, help="folder of MODEL.json files")
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--best-of", nargs="*", default=["s-gan"])
    ap.add_argument("--tables-out", type=Path, default=None, help="folder of table files")
    ap.add_argument("--name", default=None, help="the table files' prefix, e.g. seed-1")
    args = ap.parse_args()
    if "cv" not in args.models:
        raise SystemExit("--models must include cv: every model is compared with it")
    if args.tables_out is not None and not args.name:
        raise SystemExit("--tables-out needs --name (the files' prefix, e.g. seed-1)")
    results = load(args.evals, args.models)
    print(render(results, set(args.best_of)), end="")
    if args.tables_out is not None:
        command = f"python benchmarks/release/seed_tables.py --evals {args.evals}"
        for path in write_tables(results, set(args.best_of), args.tables_out, args.name, command):
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
