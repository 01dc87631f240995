"""What a trained encoder-pooling-decoder model's encodings hold, and what its pooling adds.

    python benchmarks/studies/encoder_probe.py --run RUN [RUN ...] --data-dir /tmp/synthetic \
        [--test-dir /tmp/syn_s1] [--scenario local] [--windows 1500]

For each run (a ``cftraj train`` folder, or ``src/cftraj/pretrained/NAME``) of the
``SocialLSTM`` family (V-LSTM, S-LSTM, CS-LSTM, CF-LSTM):

* the size of its encodings of one scenario's training rows: the mean ``|h|`` and how
  many units barely vary over the rows (standard deviation under 0.02), a collapsed
  encoder showing small, constant encodings;
* a linear probe: ridge regression from the encoding to the lateral offset of the true
  last future position from constant velocity (the row's heading frame), fitted on the
  training rows and scored (R²) on them and on the validation rows: how much of where a
  vehicle turns the encoding carries, whatever the decoder makes of it;
* the test ADE of every scenario (of ``--test-dir``, default ``--data-dir``) with the
  grid as the data has it and with every grid left empty (no neighbours pooled): what
  the pooling adds, or costs, per scenario.
"""

from __future__ import annotations

import argparse
from unittest.mock import patch

import numpy as np
import torch

import cftraj.models.social as social
from cftraj.data.batch import SceneBatch, collate_windows
from cftraj.data.registry import get_dataset
from cftraj.metrics import ade
from cftraj.models import load_predictor
from cftraj.models.components import RowFrame, cv_offsets
from cftraj.models.components.grid import GridPairs

#: Encodings whose standard deviation over rows is below this count as constant.
FLAT_UNIT = 0.02


def rows(info, data_dir: str, scenario: str, part: str, n: int | None) -> SceneBatch:
    ws = info.load(data_dir, scenario, part)
    count = ws.num_windows if n is None else min(ws.num_windows, n)
    return collate_windows(ws, np.arange(count))


def lateral_target(batch: SceneBatch) -> tuple[torch.Tensor, torch.Tensor]:
    """Lateral offset (m) of the true last position from constant velocity, and the
    rows where it is valid."""
    cv = batch.hist[:, -1][:, None] + cv_offsets(batch, batch.fut.shape[1])
    offset = RowFrame.of(batch, rotate=True).vectors_to_local(batch.fut - cv)[:, -1, 1]
    return offset, batch.fut_valid[:, -1]


def probe_r2(train: tuple[np.ndarray, np.ndarray], val: tuple[np.ndarray, np.ndarray]):
    """Ridge (λ = 0.1) from features to target on ``train``; R² on both."""
    (xa, ya), (xb, yb) = train, val
    xa1, xb1 = np.c_[xa, np.ones(len(xa))], np.c_[xb, np.ones(len(xb))]
    w = np.linalg.solve(xa1.T @ xa1 + 0.1 * np.eye(xa1.shape[1]), xa1.T @ ya)
    return tuple(1 - ((x @ w - y) ** 2).mean() / y.var() for x, y in ((xa1, ya), (xb1, yb)))


def focal_ade(mean: torch.Tensor, batch: SceneBatch) -> float:
    """ADE over the focal rows, as ``cftraj evaluate`` reports it."""
    f = batch.focal
    return float(ade(mean[f], batch.fut[f], batch.fut_valid[f]))


def empty_grid():
    """Context in which every grid holds no neighbours (every row pooled alone)."""
    original = social.grid_pairs

    def empty(batch, spec):
        p = original(batch, spec)
        return GridPairs(p.focal[:0], p.neighbour[:0], p.cell[:0])

    return patch.object(social, "grid_pairs", empty)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", nargs="+", required=True)
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--test-dir", default=None, help="data whose test part is scored")
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--scenario", default="local", help="the split the encodings are read on")
    ap.add_argument("--windows", type=int, default=1500, help="windows of each part read")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    info = get_dataset(args.dataset)
    train = rows(info, args.data_dir, args.scenario, "train", args.windows)
    val = rows(info, args.data_dir, args.scenario, "val", args.windows)
    test_dir = args.test_dir or args.data_dir
    tests = {s: rows(info, test_dir, s, "test", None) for s in info.splits}
    print(f"encodings of {args.scenario} (train: {train.num_rows} rows, val: {val.num_rows})")
    targets = [lateral_target(batch) for batch in (train, val)]
    for run in args.run:
        model = load_predictor(run)
        with torch.no_grad():
            feats = []
            for batch, (target, ok) in zip((train, val), targets, strict=True):
                hidden = model.encode(batch)[0]
                feats.append((hidden[ok].numpy(), target[ok].numpy()))
            h = torch.from_numpy(feats[0][0])
            r2_train, r2_val = probe_r2(feats[0], feats[1])
            line = [
                f"{run}:",
                f"  |h| {h.abs().mean():.3f}, units with std < {FLAT_UNIT}: "
                f"{int((h.std(0) < FLAT_UNIT).sum())}/{h.shape[1]}; lateral probe R² "
                f"train {r2_train:.2f}, val {r2_val:.2f}",
            ]
            for scenario, batch in tests.items():
                with_grid = focal_ade(model.predict(batch).mean, batch)
                with empty_grid():
                    alone = focal_ade(model.predict(batch).mean, batch)
                line.append(
                    f"  test {scenario:<12} ADE {with_grid:.3f} m, every grid empty {alone:.3f} m"
                )
        print("\n".join(line), flush=True)


if __name__ == "__main__":
    main()
