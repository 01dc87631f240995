"""Budgets in steps and time, step-based validation, early stopping, learning-rate schedules."""

from __future__ import annotations

import json
import math
from pathlib import Path
from unittest import mock

import pytest
import torch

from cftraj.config import ConfigError
from cftraj.data.registry import DatasetInfo
from cftraj.models import load_predictor
from cftraj.train.config import effective_config, parse_duration
from cftraj.train.run import train
from cftraj.train.schedule import (
    PlateauDecay,
    cosine_factor,
    last_third_improvement,
    warmup_factor,
)
from tests._logs import logged, metric_rows
from tests._trainer import with_callback

# The toy training set has 12 scenes of windows: 8 batches of 16 per epoch.
KW = {"progress": False}


def _train(tmp_path: Path, name: str, **cfg: object) -> Path:
    overrides = {"train": {"batch_size": 16, "lr": 3e-3, **cfg}}
    return train("v-lstm", "toy", tmp_path, tmp_path / name, overrides=overrides, **KW)


def test_cosine_schedule_by_hand() -> None:
    assert warmup_factor(0, 4) == 0.25 and warmup_factor(3, 4) == 1.0 and warmup_factor(9, 0) == 1
    # 4 warm-up steps, then steps 4..14 go from 1 to 0.1 along half a cosine.
    assert cosine_factor(0, 15, 4, 0.1) == 0.25
    assert cosine_factor(4, 15, 4, 0.1) == pytest.approx(1.0)
    assert cosine_factor(9, 15, 4, 0.1) == pytest.approx(0.1 + 0.9 * 0.5)  # half-way
    assert cosine_factor(14, 15, 4, 0.1) == pytest.approx(0.1)
    assert cosine_factor(99, 15, 4, 0.1) == pytest.approx(0.1)  # held after the budget


def test_plateau_cuts_after_patience_validations() -> None:
    cut = PlateauDecay("val_loss", factor=0.5, patience=2)
    trainer = mock.Mock(sanity_checking=False)
    scales = []
    for value in (3.0, 2.0, 2.5, 2.1, 1.0, 1.5, 1.6, 1.7, 1.8):
        trainer.callback_metrics = {"val_loss": torch.tensor(value)}
        cut.on_validation_end(trainer, None)
        scales.append(cut.scale)
    assert scales == [1, 1, 1, 0.5, 0.5, 0.5, 0.25, 0.25, 0.125]
    again = PlateauDecay("val_loss", 0.5, 2)
    again.load_state_dict(cut.state_dict())
    assert (again.best, again.bad, again.scale) == (cut.best, cut.bad, cut.scale)


def test_learning_rate_at_given_steps_of_a_run(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = _train(tmp_path, "cos", max_steps=30, warmup_steps=3, min_lr_ratio=0.1)
    rows = [r for r in metric_rows(run) if r.get("lr")]
    assert rows, "no learning rate logged"
    for r in rows:
        # Lightning logs after the optimiser step, so the rate is that of the next step.
        step = int(r["step"])
        want = 3e-3 * cosine_factor(step + 1, 30, 3, 0.1)
        assert float(r["lr"]) == pytest.approx(want, rel=1e-6), step
    assert json.loads((run / "run.json").read_text())["steps"] == 30


def test_cosine_steps_anneal_then_hold_and_survive_a_resume(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    import lightning.pytorch as pl

    # The cosine over 25 steps, then its floor: a run of 20 steps extended to 40 keeps
    # the schedule it had (without cosine_steps it would be recomputed over 40).
    cfg = {"warmup_steps": 2, "min_lr_ratio": 0.1, "cosine_steps": 25, "max_epochs": 50}
    seen: dict[int, float] = {}

    class Rate(pl.Callback):
        def on_train_batch_start(self, trainer, *args):  # noqa: ANN001, ANN002, ANN201
            seen[trainer.global_step] = trainer.optimizers[0].param_groups[0]["lr"]

    with with_callback(Rate()):
        first = _train(tmp_path, "hold", max_steps=20, **cfg)
        (first / "model.safetensors").unlink()  # extending a finished run
        run = _train(tmp_path, "hold", max_steps=40, **cfg)
    assert sorted(seen) == list(range(40))
    for step, lr in seen.items():
        assert lr == pytest.approx(3e-3 * cosine_factor(step, 25, 2, 0.1), rel=1e-6), step
    assert seen[39] == pytest.approx(3e-4)  # held at the floor past step 25
    assert json.loads((run / "run.json").read_text())["steps"] == 40
    # The resumed part logs its rate too.
    assert [float(r["lr"]) for r in metric_rows(run) if r.get("lr")]
    with pytest.raises(ConfigError, match="cosine_steps"):
        effective_config("v-lstm", overrides={"train": {"cosine_steps": 0}})


def test_adversarial_schedule_counts_optimiser_steps(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    import lightning.pytorch as pl

    # S-GAN takes d_steps + g_steps = 3 optimiser steps per batch: a budget of 30 steps
    # is 10 batches, and its cosine over those 30 steps ends at its floor (it once
    # advanced once per batch, so that the rate ended at 0.86 of its peak).
    seen: list[tuple[int, float]] = []

    class Rate(pl.Callback):
        def on_train_batch_start(self, trainer, *args):  # noqa: ANN001, ANN002, ANN201
            seen.append((trainer.global_step, trainer.optimizers[0].param_groups[0]["lr"]))

    overrides = {
        "model": {"pool_hidden_dim": 16, "k": 2, "eval_samples": 2},
        "train": {"batch_size": 16, "lr": 3e-3, "max_steps": 30, "max_epochs": 50,
                  "warmup_steps": 3, "min_lr_ratio": 0.1},
    }  # fmt: skip
    with with_callback(Rate()):
        run = train("s-gan", "toy", tmp_path, tmp_path / "gan", overrides=overrides, **KW)
    assert [step for step, _ in seen] == list(range(0, 30, 3))
    for step, lr in seen:
        assert lr == pytest.approx(3e-3 * cosine_factor(step, 30, 3, 0.1), rel=1e-6), step
    checkpoint = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)
    rates = [s["_last_lr"][0] for s in checkpoint["lr_schedulers"]]
    assert rates == pytest.approx([3e-4, 3e-4])  # both optimisers at the floor


def test_warm_up_is_at_most_a_tenth_of_the_budget(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = _train(tmp_path, "short", max_steps=20, warmup_steps=100, min_lr_ratio=0.1)
    first = next(r for r in metric_rows(run) if r.get("lr"))
    assert float(first["lr"]) == pytest.approx(
        3e-3 * cosine_factor(int(first["step"]) + 1, 20, 2, 0.1)
    )


def test_step_and_time_budgets(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = _train(tmp_path, "steps", max_steps=11, max_epochs=50, patience=50)
    meta = json.loads((run / "run.json").read_text())
    assert meta["steps"] == 11 and meta["train_seconds"] > 0
    assert logged(run, "time_s") == sorted(logged(run, "time_s"))
    assert parse_duration("00:01:30:00") == 5400 and parse_duration("90") == 90
    assert parse_duration("02:00") == 120
    for bad in ("soon", "1:2:3:4:5", "-5", "0"):
        with pytest.raises(ValueError):
            parse_duration(bad)
    with pytest.raises(ConfigError, match="max_time"):
        effective_config("v-lstm", overrides={"train": {"max_time": "soon"}})
    # A time budget that runs out stops training before the epochs do.
    run = _train(tmp_path, "time", max_time="1", max_epochs=10_000, patience=10_000)
    assert json.loads((run / "run.json").read_text())["epochs"] < 10_000


def test_early_stopping_counts_validations(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    from cftraj.train.module import LitModel

    def rising(self, batch, batch_idx):  # noqa: ANN001, ANN202
        self.log("val_loss", float(self.global_step), batch_size=1)  # the first is best

    with mock.patch.object(LitModel, "validation_step", rising):
        run = _train(tmp_path, "es", val_every_steps=3, patience=2, max_epochs=50, monitor="loss")
    val = logged(run, "val_loss")
    # Validations at steps 3, 6, 9: the first is best, two more without improvement.
    assert val == [3.0, 6.0, 9.0]
    meta = json.loads((run / "run.json").read_text())
    assert meta["steps"] == 9 and meta["best_step"] == 3


@pytest.mark.parametrize("ema_decay", [0.0, 0.9])
def test_mid_epoch_resume_gives_the_uninterrupted_weights(
    tmp_path: Path, toy_dataset: DatasetInfo, ema_decay: float
) -> None:
    import lightning.pytorch as pl

    cfg = {"max_steps": 20, "val_every_steps": 5, "max_epochs": 50, "patience": 50}
    cfg["ema_decay"] = ema_decay
    full = load_predictor(_train(tmp_path, "full", **cfg))

    class Killed(Exception):
        pass

    class Kill(pl.Callback):
        def on_validation_end(self, trainer, pl_module):  # noqa: ANN001, ANN201
            if trainer.global_step == 10:  # mid-epoch (8 batches per epoch)
                raise Killed

    # After the checkpoint callbacks, so last.ckpt of step 10 exists.
    with with_callback(Kill()), pytest.raises(Killed):
        _train(tmp_path, "killed", **cfg)
    resumed = load_predictor(_train(tmp_path, "killed", **cfg))
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    assert not math.isnan(logged(tmp_path / "killed", "val_loss")[-1])


def test_last_third_improvement_by_hand() -> None:
    assert last_third_improvement([5.0, 4.0]) is None
    # Best before the last third 4.0, best in it 3.0: 25 % better.
    assert last_third_improvement([5.0, 4.0, 4.5, 4.2, 3.0, 3.5]) == pytest.approx(0.25)
    assert last_third_improvement([5.0, 4.0, 4.5, 4.2, 4.1, 4.3]) == 0.0


def test_last_third_rule_stops_a_plateaued_run(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    from cftraj.train.module import LitModel

    values = iter([10.0, 8.0, 7.0, 6.95, 6.94, 6.99, 6.93] + [6.0] * 50)

    def plateau(self, batch, batch_idx):  # noqa: ANN001, ANN202
        if batch_idx == 0:
            self.log("val_loss", next(values), batch_size=1)

    with mock.patch.object(LitModel, "validation_step", plateau):
        run = _train(
            tmp_path, "third", val_every_steps=2, max_epochs=50, stop="last-third", monitor="loss"
        )
    # After 6 validations the last third (6.94, 6.99) beat 6.95 by 0.1 %: stop.
    assert logged(run, "val_loss") == pytest.approx([10.0, 8.0, 7.0, 6.95, 6.94, 6.99])
    assert json.loads((run / "run.json").read_text())["steps"] == 12


def test_ema_weights_are_validated_and_exported(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    plain = load_predictor(_train(tmp_path, "plain", max_steps=16, ema_decay=0.0))
    ema = _train(tmp_path, "ema", max_steps=16, ema_decay=0.9)
    averaged = load_predictor(ema)
    # Same data and seed: only the averaging differs, and it moves every weight.
    diffs = [
        float((a - b).abs().max())
        for a, b in zip(plain.state_dict().values(), averaged.state_dict().values(), strict=True)
    ]
    assert min(diffs) > 0
    from cftraj.train.common import safe_load_checkpoint

    ckpt = safe_load_checkpoint(ema / "checkpoints" / "last.ckpt")
    assert "current_model_state" in ckpt and "averaging_state" in ckpt


def test_the_step_budget_is_the_tighter_of_steps_and_epochs() -> None:
    from cftraj.train.config import TrainConfig
    from cftraj.train.schedule import step_budget

    assert step_budget(TrainConfig(max_epochs=3, batch_size=10), 95) == 30
    assert step_budget(TrainConfig(max_epochs=3, max_steps=7, batch_size=10), 95) == 7
    assert step_budget(TrainConfig(max_epochs=3, max_steps=700, batch_size=10), 95) == 30
    assert step_budget(TrainConfig(max_epochs=2, batch_size=10, limit_train_batches=0.5), 95) == 10
    assert step_budget(TrainConfig(max_epochs=2, batch_size=10), 95, world=2) == 10


def test_the_weight_average_warms_up() -> None:
    from cftraj.train.schedule import warmed_ema

    avg = warmed_ema(0.998)
    a, x = torch.tensor([0.0]), torch.tensor([1.0])
    # After 0 averaged steps the new weights count 9/10; late, only 1 - 0.998.
    assert float(avg(a, x, torch.tensor(0))) == pytest.approx(0.9)
    assert float(avg(a, x, torch.tensor(10_000))) == pytest.approx(0.002)
    w = torch.tensor([0.0])
    for n in range(120):  # a short run: the average ends near the last weights
        w = avg(w, torch.tensor([1.0]), torch.tensor(n))
    assert float(w) > 0.99


def test_max_time_takes_seconds_from_a_config_file() -> None:
    from cftraj.config import from_dict
    from cftraj.train.config import TrainConfig

    assert from_dict(TrainConfig, {"max_time": 2400}).max_time_s == 2400.0
    assert from_dict(TrainConfig, {"max_time": "00:00:40:00"}).max_time_s == 2400.0


def test_the_monitor_picks_the_kept_checkpoint(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    from cftraj.train.module import LitModel

    losses = iter([3.0, 1.0, 2.0, 4.0])
    ades = iter([3.0, 2.0, 1.0, 4.0])

    def two_metrics(self, batch, batch_idx):  # noqa: ANN001, ANN202
        if batch_idx == 0:
            self.log("val_loss", next(losses), batch_size=1)
            self.log("val_ade", next(ades), batch_size=1)

    with mock.patch.object(LitModel, "validation_step", two_metrics):
        run = _train(tmp_path, "ade", val_every_steps=2, max_steps=8, monitor="ade")
    meta = json.loads((run / "run.json").read_text())
    # The ADE's best (the third validation, step 6), not the loss's (step 4).
    assert meta["monitor"] == "val_ade" and meta["best_step"] == 6


@pytest.mark.parametrize("limit", [0.0, -1.0, math.inf, math.nan])
def test_a_training_budget_of_no_batches_is_refused(limit: float) -> None:
    from cftraj.train.config import TrainConfig

    with pytest.raises(ValueError, match="limit_train_batches must be above 0"):
        TrainConfig(limit_train_batches=limit)


def test_benchmark_refuses_no_training_batches_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cftraj.cli import main

    out = tmp_path / "bm"
    argv = ["benchmark", "--dataset", "synthetic", "--data-dir", str(tmp_path), "--models",
            "cv", "--limit-train-batches", "0", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    assert "--limit-train-batches must be above 0" in capsys.readouterr().err
    assert not out.exists()
