"""How wide a trained Gaussian model's prediction is at the horizon, by the agent's
last observed speed: what its samples' spread is made of.

    python benchmarks/studies/spread_by_speed.py --run /tmp/eth_cf_s2/cf-lstm/zara1 \
        [--dataset ethucy] [--data-dir ../shared/data/ethucy] [--split zara1] [--part test]

Predicts every row of the split's windows with the run's network (no joint selection,
so the means are the network's own) and prints, over the evaluated rows (agents present
in every frame of the window, as the metrics count them), per band of last observed
speed: the rows, the mean length of the predicted mean's displacement to the horizon
``|d|``, the mean horizon spread ``sqrt(sigma_x^2 + sigma_y^2)``, and the mean distance
from the predicted mean to the true position at the horizon (the spread's target: for
a calibrated Gaussian the two are alike).  A Gaussian sample moves a row
by about its spread whatever its speed; ``--sample-shape polar`` moves it by at most
about its ``|d|`` (docs/baselines.md, *Polar draws*).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from cftraj.data.registry import get_dataset
from cftraj.evaluate import iter_batches
from cftraj.models import load_predictor
from cftraj.sampling import update

BANDS = ((0.0, 0.1), (0.1, 0.5), (0.5, 1.0), (1.0, float("inf")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="a trained run folder")
    ap.add_argument("--dataset", default="ethucy")
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--split", default=None, help="default: the run folder's name")
    ap.add_argument("--part", choices=("train", "val", "test"), default="test")
    ap.add_argument("--batch-size", type=int, default=256)
    args = ap.parse_args()
    torch.set_num_threads(1)
    info = get_dataset(args.dataset)
    predictor = load_predictor(args.run)
    if "shape" not in predictor.sampling_support.options:
        raise SystemExit(f"{args.run}: not a model of Gaussians")
    update(predictor, joint_samples=0, samples=0)
    split = args.split or args.run.name
    windows = info.load(args.data_dir, split, args.part)
    speed, length, spread, error = [], [], [], []
    for batch in iter_batches(windows, args.batch_size):
        rows = batch.focal
        g = predictor.predict(batch).gaussian[rows, -1]
        hist = batch.hist[rows]
        last = hist[:, -1]
        speed.append((last - hist[:, -2]).norm(dim=-1) / batch.dt)
        length.append((g[:, :2] - last).norm(dim=-1))
        spread.append(torch.sqrt(g[:, 2] ** 2 + g[:, 3] ** 2))
        error.append((g[:, :2] - batch.fut[rows, -1]).norm(dim=-1))
    speed, length, spread, error = (torch.cat(x) for x in (speed, length, spread, error))
    print(f"{args.run} on {info.name}/{split}, {args.part}")
    print(
        "| last speed (m/s) | rows | mean \\|d\\| (m) | mean horizon spread (m) "
        "| mean horizon error (m) |"
    )
    print("|---|---:|---:|---:|---:|")
    for lo, hi in BANDS:
        band = (speed >= lo) & (speed < hi)
        if band.any():
            print(
                f"| {lo:g}-{hi:g} | {int(band.sum())} | {float(length[band].mean()):.2f} | "
                f"{float(spread[band].mean()):.2f} | {float(error[band].mean()):.2f} |"
            )


if __name__ == "__main__":
    main()
