"""Why NLL-trained means lag: per scenario, the 5-s error of the means, the predicted
spread and the NLL's pull on the means, beside constant velocity and an ADE-trained run.

    python benchmarks/studies/nll_means.py --nll RUN_NLL --ade RUN_ADE --data-dir /tmp/synthetic
        [--part train]

Each run folder's best checkpoint (``checkpoints/best.ckpt``) is read, so runs stopped
before they exported their weights can be compared too.  For every focal row valid at
the last future step: the distance of the predicted mean from the truth at 5 s, the
geometric mean spread ``sqrt(sigma_x sigma_y)`` there (median over rows), and the pull
``|e| / sigma^2`` a Gaussian likelihood exerts on that mean (mean over rows).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from cftraj.config import from_dict
from cftraj.data.batch import collate_windows
from cftraj.data.registry import get_dataset
from cftraj.models import build_model
from cftraj.models.components import cv_offsets
from cftraj.models.learned import LearnedPredictor, ModelContext
from cftraj.train.common import safe_load_checkpoint


def best_model(run: Path) -> tuple[LearnedPredictor, int]:
    ckpt = safe_load_checkpoint(run / "checkpoints" / "best.ckpt")
    hp = ckpt["hyper_parameters"]
    model = build_model(hp["model"], hp["config"], from_dict(ModelContext, hp["context"]))
    state = {k[len("model.") :]: v for k, v in ckpt["state_dict"].items() if k.startswith("model.")}
    model.load_state_dict(state)
    assert isinstance(model, LearnedPredictor)
    return model.eval(), int(ckpt["global_step"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nll", required=True, type=Path, help="run trained on the NLL alone")
    ap.add_argument("--ade", required=True, type=Path, help="run with ADE-trained means")
    ap.add_argument("--data-dir", required=True, type=Path)
    ap.add_argument("--part", default="train", choices=("train", "val", "test"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    info = get_dataset("synthetic")
    ws = info.load(args.data_dir, "all", args.part)
    batch = collate_windows(ws, np.arange(ws.num_windows))
    rows = batch.focal & batch.fut_valid[:, -1]
    scenario = batch.extras["scenario"]
    cv = batch.hist[:, -1] + cv_offsets(batch, batch.fut.shape[1])[:, -1]
    e_cv = (cv - batch.fut[:, -1]).norm(dim=-1)
    print(f"5 s, {args.part} windows: " + " | ".join(info.splits))
    print("constant velocity, mean error (m): " + " | ".join(
        f"{e_cv[rows & (scenario == k)].mean():.2f}" for k in range(len(info.splits))
    ))  # fmt: skip
    for label, run in (("NLL-trained", args.nll), ("ADE-trained means", args.ade)):
        model, step = best_model(run)
        with torch.no_grad():
            g = model.predict(batch).gaussian
        assert g is not None
        err = (g[:, -1, :2] - batch.fut[:, -1]).norm(dim=-1)
        sigma = (g[:, -1, 2] * g[:, -1, 3]).sqrt()
        cells = []
        for k in range(len(info.splits)):
            sel = rows & (scenario == k)
            pull = (err[sel] / sigma[sel].square()).mean()
            cells.append(f"{err[sel].mean():.2f} / {sigma[sel].median():.2f} / {pull:.3f}")
        print(f"{label} (step {step}), error / sigma (m) / pull (1/m): " + " | ".join(cells))


if __name__ == "__main__":
    main()
