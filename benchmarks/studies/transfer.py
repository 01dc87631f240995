"""What transfers: the packaged models (trained on the synthetic benchmark) on another
kind of data, against constant velocity there.

    python benchmarks/studies/transfer.py --dataset ethucy --data-dir ../shared/data/ethucy \
        [--models cs-lstm,cf-lstm] [--tables-out docs/results/tables/transfer --name ethucy]

Evaluates constant velocity and every packaged trajectory model as packaged (no
training) on every split of the dataset's test part, and prints per model the average
ADE, FDE and NLL over the splits, the ADE over constant velocity's on average and in
the split where it is worst, and the first horizon's RMSE over constant velocity's.
``--tables-out`` writes the table as the docs' table file ``NAME.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from cftraj.bench.tables import Table
from cftraj.bench.unseen import publish
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits
from cftraj.models import get_predictor, missing_extra
from cftraj.models.pretrained import available_pretrained
from cftraj.progress import progress_bar
from cftraj.results import with_averages


def metrics(name: str, dataset: str, data_dir: Path) -> dict[str, dict]:
    """Split (and ``average``) → metrics of model ``name`` (packaged, or ``cv``)."""
    info = get_dataset(dataset)
    predictor = get_predictor(name, pretrained=name != "cv")
    splits = list(info.splits_in(data_dir))
    entries = with_averages(evaluate_splits(predictor, info, data_dir, splits))
    return {e["split"]: e["metrics"] for e in entries}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--data-dir", required=True, type=Path)
    packaged = [m for m in available_pretrained() if m != "teacher" and not missing_extra(m)]
    ap.add_argument("--models", default=",".join(packaged))
    ap.add_argument("--tables-out", type=Path, default=None)
    ap.add_argument("--name", default=None, help="table file NAME.json (default: the dataset)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    results = {}
    with progress_bar("models", total=len(models) + 1) as advance:
        for name in ["cv", *models]:
            results[name] = metrics(name, args.dataset, args.data_dir)
            advance(1)
    cv = results["cv"]
    splits = [s for s in cv if s != "average"]
    first = min(cv["average"]["rmse"], key=float)
    rows = []
    for name, by in results.items():
        avg = by["average"]
        worst = max(splits, key=lambda s: by[s]["ade"] / cv[s]["ade"])
        nll = avg.get("nll")
        rows.append(
            (
                name,
                f"{avg['ade']:.3f}",
                f"{avg['fde']:.3f}",
                "–" if nll is None else f"{nll:.2f}",
                f"{avg['ade'] / cv['average']['ade']:.2f}",
                f"{by[worst]['ade'] / cv[worst]['ade']:.2f} ({worst})",
                f"{avg['rmse'][first] / cv['average']['rmse'][first]:.2f}",
            )
        )
    command = f"python benchmarks/studies/transfer.py --dataset {args.dataset} --data-dir DIR"
    if models != packaged:
        command += f" --models {','.join(models)}"
    table = Table(
        ("model", "ADE (m)", "FDE (m)", "NLL", "ADE ÷ CV", "worst split's ADE ÷ CV",
         f"RMSE at {float(first):g} s ÷ CV"),
        "lrrrrrr",
        tuple(rows),
        about=f"packaged models (trained on the synthetic benchmark) on {args.dataset}'s "
        f"splits {', '.join(splits)}, test parts, averages over the splits",
        command=command,
    )  # fmt: skip
    name = f"{args.name or args.dataset}.json"
    publish(table, None if args.tables_out is None else args.tables_out / name)


if __name__ == "__main__":
    main()
