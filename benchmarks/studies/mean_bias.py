"""Where a trained model's mean departs from constant velocity, per scenario.

    python benchmarks/studies/mean_bias.py --run RUN_DIR --data-dir /tmp/synthetic [--part test]

For every row of every window of a synthetic split, the offset of the predicted mean
from the constant-velocity extrapolation at the last future step, in the row's
heading frame (along track, to the left), averaged over rows, next to the same offset
of the ground truth.  A model that has learned where vehicles brake shows predicted
offsets that follow the true ones scenario by scenario; a model that has learned one
average behaviour shows the same offset everywhere, or the wrong one.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.registry import get_dataset
from cftraj.models import load_predictor
from cftraj.models.components import RowFrame, cv_offsets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="trained run folder (cftraj train)")
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--part", default="test", choices=("train", "val", "test"))
    args = ap.parse_args()
    info = get_dataset(args.dataset)
    predictor = load_predictor(args.run)
    print(f"{args.run} on {args.dataset} {args.part}: offsets from CV at the last step (m)")
    print(f"{'split':<13} {'rows':>6} {'pred along':>11} {'true along':>11} {'pred left':>10}")
    for split in info.splits:
        ws = info.load(args.data_dir, split, args.part)
        batch = collate_windows(ws, np.arange(ws.num_windows))
        with torch.no_grad():
            mean = predictor.predict(batch).mean
        cv = batch.hist[:, -1][:, None] + cv_offsets(batch, batch.fut.shape[1])
        frame = RowFrame.of(batch, rotate=True)
        pred = frame.vectors_to_local(mean - cv)[:, -1]
        true = frame.vectors_to_local(batch.fut - cv)[:, -1]
        ok = batch.fut_valid[:, -1]
        print(
            f"{split:<13} {int(ok.sum()):>6} {pred[ok, 0].mean():>11.2f} "
            f"{true[ok, 0].mean():>11.2f} {pred[ok, 1].mean():>10.2f}"
        )


if __name__ == "__main__":
    main()
