"""Every packaged model on fresh synthetic seeds: mean ± std of its ratios to constant
velocity.

    python benchmarks/studies/unseen_seeds.py --seeds 22 23 24 --data-root /tmp/unseen \
        [--clips 3300] [--models cs-lstm,cf-lstm] [--cache /tmp/unseen/cache.json] \
        [--tables-out docs/results/tables/unseen --name seeds-22-24]

Simulates each seed's dataset into ``DATA_ROOT/syn_sS`` where it is not there yet
(``cftraj simulate --clips N --seed S``; seed 0 is the packaged models' training data
and is refused), evaluates constant velocity and every packaged trajectory model on
every scenario of its test part, and prints per model, as mean ± std over the seeds:
the average RMSE at 5 s over constant velocity's, each scenario's ADE over constant
velocity's and the worst scenario's.  Models that sample (S-GAN) get a second row,
their best-of-K minADE over constant velocity's ADE.  ``--cache`` keeps every
evaluation (keyed by the data and the weights), so a later call with more seeds
evaluates only those.  ``--runs LABEL=RUN_DIR`` adds the model trained in a run folder
(``cftraj train --out RUN_DIR``) as a row of its own, for a retrained model beside the
packaged one.  ``--part val`` evaluates the validation parts instead, to choose a
setting among runs without looking at any test part.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import torch

from cftraj.bench.tables import Table
from cftraj.bench.unseen import SPLITS, EvaluationCache, publish, ratio_cells
from cftraj.models import get_predictor, load_predictor, missing_extra
from cftraj.models.pretrained import available_pretrained
from cftraj.progress import progress_bar


def dataset(root: Path, seed: int, clips: int) -> Path:
    """``root/syn_sS``, simulated first where it holds no dataset."""
    out = root / f"syn_s{seed}"
    if not (out / "manifest.json").is_file():
        cmd = [sys.executable, "-m", "cftraj", "simulate", "--out", str(out), "--clips",
               str(clips), "--seed", str(seed), "--workers", "2"]  # fmt: skip
        print(f"simulating seed {seed}: {' '.join(cmd[2:])}", flush=True)
        subprocess.run(cmd, check=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", nargs="+", type=int, required=True)
    ap.add_argument("--data-root", type=Path, required=True)
    ap.add_argument("--clips", type=int, default=3300)
    packaged = [m for m in available_pretrained() if m != "teacher" and not missing_extra(m)]
    ap.add_argument("--models", default=",".join(packaged))
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--tables-out", type=Path, default=None)
    ap.add_argument("--name", default="unseen-seeds")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--part", choices=("test", "val"), default="test")
    ap.add_argument(
        "--runs",
        nargs="*",
        default=[],
        metavar="LABEL=RUN_DIR",
        help="run folders evaluated beside the packaged models, one row each",
    )
    args = ap.parse_args()
    runs = []
    for item in args.runs:
        label, sep, folder = item.partition("=")
        if not sep or not label or not (Path(folder) / "model.json").is_file():
            raise SystemExit(f"--runs {item!r}: expected LABEL=RUN_DIR, a cftraj train folder")
        runs.append((label, Path(folder)))
    if 0 in args.seeds:
        raise SystemExit("seed 0 is the packaged models' training data; choose other seeds")
    torch.set_num_threads(args.threads)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    data = [dataset(args.data_root, s, args.clips) for s in args.seeds]
    cache = EvaluationCache(args.cache)
    predictors = [(name, get_predictor(name, pretrained=True)) for name in models]
    predictors += [(label, load_predictor(folder)) for label, folder in runs]
    with progress_bar("evaluations", total=(len(predictors) + 1) * len(data)) as advance:
        cv = []
        for d in data:
            cv.append(cache.metrics(get_predictor("cv"), d, args.part))
            advance(1)
        rows = []
        for name, predictor in predictors:
            got = []
            for d in data:
                got.append(cache.metrics(predictor, d, args.part))
                advance(1)
            rows.append((name, *ratio_cells(got, cv)))
            if all("min_ade" in g for g in got):
                rows.append(
                    (f"{name} (best of K: minADE)", "–", *ratio_cells(got, cv, "min_ade")[1:])
                )
    seeds = " ".join(str(s) for s in args.seeds)
    command = (
        f"python benchmarks/studies/unseen_seeds.py --seeds {seeds} --data-root DIR "
        f"--clips {args.clips}"
    )
    if models != packaged:
        command += f" --models {','.join(models)}"
    if args.part != "test":
        command += f" --part {args.part}"
    if runs:
        command += " --runs " + " ".join(f"'{label}=RUN_DIR'" for label, _ in runs)
    what = "packaged models and runs" if runs else "packaged models"
    part_name = "validation" if args.part == "val" else "test"
    table = Table(
        ("model", "RMSE 5 s ÷ CV", *(f"ADE ÷ CV: {s}" for s in SPLITS), "worst ADE ÷ CV"),
        "lrrrrrr",
        tuple(rows),
        about=f"{what} on the {part_name} parts of seeds {', '.join(map(str, args.seeds))} "
        f"({args.clips:,} clips each), mean ± std over the seeds",
        command=command,
    )
    publish(table, None if args.tables_out is None else args.tables_out / f"{args.name}.json")


if __name__ == "__main__":
    main()
