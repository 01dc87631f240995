"""Multi-process training (DDP over gloo on CPU) and how its metrics reduce."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import lightning.pytorch as pl
import pytest

from cftraj.data.registry import DatasetInfo
from cftraj.models import load_model
from cftraj.train.common import safe_load_checkpoint
from cftraj.train.module import EpochSeededSampler, LitModel, ShardSampler, WindowDataModule
from tests._logs import metric_rows

LAUNCH = Path(__file__).with_name("_ddp_launch.py")


def test_shards_cover_every_window_once() -> None:
    for n in (0, 1, 7, 10):
        shards = [list(ShardSampler(n, r, 3)) for r in range(3)]
        assert sorted(i for s in shards for i in s) == list(range(n))
        assert [len(ShardSampler(n, r, 3)) for r in range(3)] == [len(s) for s in shards]


def test_epoch_sampler_splits_one_permutation_evenly() -> None:
    single = list(EpochSeededSampler(11, seed=3))
    parts = [list(EpochSeededSampler(11, seed=3, rank=r, world=2)) for r in range(2)]
    assert len(parts[0]) == len(parts[1]) == 5
    assert set(parts[0]).isdisjoint(parts[1])
    assert sorted(parts[0] + parts[1]) == sorted(single[:10])
    with pytest.raises(ValueError, match="rank"):
        EpochSeededSampler(4, 0, rank=2, world=2)


@pytest.mark.slow
def test_two_processes_metrics_agree_with_one(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = tmp_path / "ddp"
    argv = [sys.executable, str(LAUNCH), "train", "v-lstm", "--dataset", "toy"]
    argv += ["--data-dir", str(tmp_path), "--out", str(run), "--max-epochs", "2"]
    argv += ["--set", "train.batch_size=8", "--set", "model.hidden_dim=32"]
    argv += ["--set", "train.val_every_steps=null"]  # once per epoch, not the packaged steps
    argv += ["--accelerator", "cpu", "--devices", "2", "--strategy", "ddp"]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = metric_rows(run)
    val = [r for r in rows if r.get("val_ade")]
    assert [int(r["epoch"]) for r in val] == [0, 1]
    # Each process trained on half of the windows: half the steps of one process.
    n_train = toy_dataset.load(tmp_path, "main", "train").num_windows
    steps_per_epoch = -(-(n_train // 2) // 8)
    assert int(val[-1]["step"]) == 2 * steps_per_epoch - 1

    # The same weights validated in one process give the same ADE/FDE: the metric
    # states were summed over both processes, each window counted exactly once.
    model = load_model(run)
    state = safe_load_checkpoint(run / "checkpoints" / "last.ckpt")["state_dict"]
    lit = LitModel(model, lr=1e-3)
    lit.load_state_dict(state)
    dm = WindowDataModule(toy_dataset, tmp_path, "main", batch_size=8)
    trainer = pl.Trainer(
        accelerator="cpu",
        devices=1,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (single,) = trainer.validate(lit, datamodule=dm, verbose=False)
    assert single["val_ade"] == pytest.approx(float(val[-1]["val_ade"]), rel=1e-5)
    assert single["val_fde"] == pytest.approx(float(val[-1]["val_fde"]), rel=1e-5)
