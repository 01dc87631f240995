"""The small-data protocol: train with the packaged defaults on a small, noisy dataset
and compare with constant velocity on its held-out vehicles.

    python benchmarks/studies/small_data.py --source syn_s21 --out /tmp/small \
        [--clips 3300] [--noise-std 0.3] [--noise-corr 0.5] [--seed 0] \
        [--models cs-lstm,cf-lstm] [--threads 1] [--table-out FILE.json]

1. Writes ``OUT/data``: ``--clips`` clips of the simulated dataset ``--source`` (in
   proportion from every scenario and part), every position and velocity as a tracker
   with ``--noise-std`` metres of error correlated over ``--noise-corr`` seconds would
   record them (:mod:`cftraj.data.small_data`, :mod:`cftraj.data.noise`).
2. Trains each of ``--models`` on it with its packaged defaults
   (``cftraj train MODEL --dataset synthetic --data-dir OUT/data --out OUT/MODEL``;
   CF-LSTM's teacher first, ``OUT/teacher``); a run already there is kept.
3. Evaluates each, the packaged weights of the same model (trained on the clean
   default dataset, applied here zero-shot) and constant velocity on the test part's
   vehicles, and prints the average RMSE at 5 s over constant velocity's and each
   scenario's ADE over constant velocity's.

Every step is kept in ``OUT`` (the evaluations in ``OUT/cache.json``), so a second call
with more models trains only those.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import torch

from cftraj.bench.tables import Table
from cftraj.bench.unseen import SPLITS, EvaluationCache, publish, ratio_cells
from cftraj.data.noise import TrackerNoise
from cftraj.data.registry import get_dataset
from cftraj.data.small_data import derive_small
from cftraj.models import get_predictor, load_predictor


def train(args: argparse.Namespace, model: str, *extra: str) -> Path:
    """``OUT/MODEL``, trained with the packaged defaults where no run is there."""
    run = args.out / model
    if not (run / "model.safetensors").is_file():
        cmd = [sys.executable, "-m", "cftraj", "--threads", str(args.threads), "train", model,
               "--dataset", "synthetic", "--data-dir", str(args.out / "data"), "--out",
               str(run), "--seed", str(args.seed), *extra]  # fmt: skip
        print("$ " + " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True)
    return run


def steps(run: Path) -> str:
    """The optimiser steps a run took and its best validation's (``run.json``)."""
    info = json.loads((run / "run.json").read_text())
    return f"{info['steps']:,} steps, best at {info['best_step']:,}"


def one(got: dict, cv: list[dict]) -> tuple[str, ...]:
    """:func:`~cftraj.bench.unseen.ratio_cells` of one dataset: the ratios alone."""
    return tuple(cell.split(" ± ")[0] for cell in ratio_cells([got], cv))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=Path, required=True, help="a cftraj simulate folder")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--clips", type=int, default=3300)
    ap.add_argument("--noise-std", type=float, default=0.3, help="metres (default 0.3)")
    ap.add_argument("--noise-corr", type=float, default=0.5, help="seconds (default 0.5)")
    ap.add_argument("--seed", type=int, default=0, help="of the subset, the noise, training")
    ap.add_argument("--models", default="cs-lstm,cf-lstm")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--table-out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    noise = TrackerNoise(args.noise_std, args.noise_corr)
    data = args.out / "data"
    if not (data / "manifest.json").is_file():
        args.out.mkdir(parents=True, exist_ok=True)
        derive_small(args.source, data, args.clips, noise, seed=args.seed)
    manifest = json.loads((data / "manifest.json").read_text())
    if manifest["derived"]["tracker_noise"] != {"std": noise.std, "corr_time": noise.corr_time}:
        sys.exit(f"{data}: made with other noise ({manifest['derived']['tracker_noise']})")
    cache = EvaluationCache(args.out / "cache.json")
    cv = [cache.metrics(get_predictor("cv"), data)]
    rows = []
    for model in [m.strip() for m in args.models.split(",") if m.strip()]:
        extra = ("--teacher", str(train(args, "teacher"))) if model == "cf-lstm" else ()
        run = train(args, model, *extra)
        rows.append((f"{model}, trained here ({steps(run)})",
                     *one(cache.metrics(load_predictor(run), data), cv)))  # fmt: skip
        packaged = get_predictor(model, pretrained=True)
        rows.append((f"{model}, packaged (zero-shot)",
                     *one(cache.metrics(packaged, data), cv)))  # fmt: skip
    d = manifest["derived"]
    info = get_dataset("synthetic")
    parts = {part: info.load(data, "all", part) for part in ("train", "test")}
    sizes = "; ".join(
        f"{part}: {ws.num_windows:,} clips, {ws.num_focal:,} trajectories"
        for part, ws in parts.items()
    )
    about = (
        f"{d['clips']} clips of {Path(d['from']).name} (seed {manifest['seed']}), tracker "
        f"noise {noise.std:g} m over {noise.corr_time:g} s, subset and training seed "
        f"{args.seed} ({sizes}); test part; constant velocity's RMSE at 5 s "
        f"{cv[0]['rmse5']:.3f} m"
    )
    command = (
        f"python benchmarks/studies/small_data.py --source {args.source.name} --out OUT "
        f"--clips {args.clips} --noise-std {noise.std:g} --noise-corr {noise.corr_time:g} "
        f"--seed {args.seed} --models {args.models}"
    )
    columns = ("model", "RMSE 5 s ÷ CV", *(f"{s} ADE ÷ CV" for s in SPLITS), "worst ÷ CV")
    publish(Table(columns, "l" + "r" * (len(columns) - 1), tuple(rows), about, command),
            args.table_out)  # fmt: skip


if __name__ == "__main__":
    main()
