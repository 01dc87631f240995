"""The trainer: effective config, losses fall, safe export, reload, resume and errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

from cftraj.cli import main
from cftraj.config import ConfigError
from cftraj.data.registry import DatasetInfo
from cftraj.errors import CftrajError
from cftraj.evaluate import evaluate_windows
from cftraj.models import build_model, load_predictor
from cftraj.train.config import effective_config
from cftraj.train.run import train
from tests._logs import val_losses
from tests._trainer import with_callback


def test_vlstm_trains_exports_and_reloads(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = train(
        "v-lstm",
        "toy",
        tmp_path,
        tmp_path / "run",
        overrides={
            "train": {"max_epochs": 8, "val_every_steps": None, "lr": 3e-3, "batch_size": 8}
        },
        progress=False,
    )
    losses = val_losses(run)
    assert len(losses) == 8 and min(losses[1:]) < losses[0]
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["model"] == "v-lstm" and cfg["train"]["lr"] == 3e-3
    meta = json.loads((run / "run.json").read_text())
    assert meta["seed"] == 0 and len(meta["data_fingerprint"]) == 64
    assert "torch" in meta["versions"]
    predictor = load_predictor(run)
    test_ws = toy_dataset.load(tmp_path, "main", "test")
    kw = {"horizons": toy_dataset.horizons, "geometry": toy_dataset.collision}
    n, m = evaluate_windows(predictor, test_ws, **kw)
    untrained = build_model("v-lstm", {}, predictor.context)
    _, m0 = evaluate_windows(untrained, test_ws, **kw)  # type: ignore[arg-type]
    assert n > 0 and m["nll"] is not None and m["ade"] < m0["ade"]
    # A finished run is not trained again.
    assert (
        train(
            "v-lstm",
            "toy",
            tmp_path,
            run,
            overrides={
                "train": {"max_epochs": 8, "val_every_steps": None, "lr": 3e-3, "batch_size": 8}
            },
            progress=False,
        )
        == run
    )


def test_same_seed_same_weights(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    kw = {
        "overrides": {"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 16}},
        "progress": False,
    }
    a = load_predictor(train("v-lstm", "toy", tmp_path, tmp_path / "a", **kw))
    b = load_predictor(train("v-lstm", "toy", tmp_path, tmp_path / "b", **kw))
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k


@pytest.mark.parametrize("max_steps", [-1, 100_000])
def test_resume_gives_the_uninterrupted_weights(
    tmp_path: Path, toy_dataset: DatasetInfo, max_steps: int
) -> None:
    """Killed at an epoch's end, with or without a step budget (Lightning alone would
    count the epoch twice with one: cftraj.train.module.finish_saved_epoch)."""
    train_cfg = {"max_epochs": 3, "val_every_steps": None, "batch_size": 16}
    kw = {
        "overrides": {"train": {**train_cfg, "max_steps": max_steps}},
        "progress": False,
    }
    full = load_predictor(train("v-lstm", "toy", tmp_path, tmp_path / "full", **kw))

    class StopAfterOneEpoch(Exception):
        pass

    import lightning.pytorch as pl

    class Kill(pl.Callback):
        def on_train_epoch_end(self, trainer, pl_module):  # noqa: ANN001, ANN201
            if trainer.current_epoch == 1:
                raise StopAfterOneEpoch  # after last.ckpt of epoch 1 was written

    with with_callback(Kill()), pytest.raises(StopAfterOneEpoch):
        train("v-lstm", "toy", tmp_path, tmp_path / "killed", **kw)
    assert not (tmp_path / "killed" / "model.safetensors").exists()
    resumed = load_predictor(train("v-lstm", "toy", tmp_path, tmp_path / "killed", **kw))
    for (k, a), b in zip(full.state_dict().items(), resumed.state_dict().values(), strict=True):
        assert torch.equal(a, b), k


def test_last_checkpoint_is_the_last_epoch(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    """A run resumes from its last epoch even when that epoch was not its best one."""
    from unittest import mock

    from cftraj.train.common import safe_load_checkpoint
    from cftraj.train.module import LitModel

    def rising(self, batch, batch_idx):  # noqa: ANN001, ANN202
        self.log("val_loss", float(self.current_epoch), batch_size=1)  # epoch 0 is best

    kw = {
        "overrides": {
            "train": {"max_epochs": 3, "val_every_steps": None, "batch_size": 16, "monitor": "loss"}
        },
        "progress": False,
    }
    with mock.patch.object(LitModel, "validation_step", rising):
        run = train("v-lstm", "toy", tmp_path, tmp_path / "run", **kw)
    assert safe_load_checkpoint(run / "checkpoints" / "best.ckpt")["epoch"] == 0
    assert safe_load_checkpoint(run / "checkpoints" / "last.ckpt")["epoch"] == 2
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["best.ckpt", "last.ckpt"]


def test_config_errors(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    with pytest.raises(ConfigError, match="unknown key 'lrr'; did you mean 'lr'"):
        effective_config("v-lstm", overrides={"train": {"lrr": 1.0}})
    with pytest.raises(ConfigError, match="expected an integer"):
        effective_config("v-lstm", overrides={"train": {"max_epochs": "many"}})
    with pytest.raises(ConfigError, match="model v-lstm: unknown key 'hiden_dim'"):
        train(
            "v-lstm",
            "toy",
            tmp_path,
            tmp_path / "r",
            overrides={"model": {"hiden_dim": 3}},
            progress=False,
        )
    kw = {
        "overrides": {"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 16}},
        "progress": False,
    }
    train("v-lstm", "toy", tmp_path, tmp_path / "r2", **kw)
    (tmp_path / "r2" / "model.safetensors").unlink()
    with pytest.raises(CftrajError, match="holds a different run"):
        train(
            "v-lstm",
            "toy",
            tmp_path,
            tmp_path / "r2",
            overrides={"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 8}},
            progress=False,
        )


def test_cli_train_and_evaluate_checkpoint(
    tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "v-lstm",
                "--dataset",
                "toy",
                "--data-dir",
                str(tmp_path),
                "--out",
                str(run),
                "--max-epochs",
                "1",
                "--set",
                "train.batch_size=16",
            ]
        )
        == 0
    )
    out = tmp_path / "results" / "r.json"
    args = ["evaluate", "--checkpoint", str(run), "--dataset", "toy", "--data-dir"]
    # An output inside what the command reads is refused: the data, the run folder.
    for inside in (tmp_path / "r.json", run / "model.safetensors"):
        assert main([*args, str(tmp_path), "--out", str(inside)]) == 2
        assert "which the command reads" in capsys.readouterr().err
    (tmp_path / "data").mkdir()  # the toy dataset reads no files
    assert main([*args, str(tmp_path / "data"), "--out", str(out)]) == 0
    (res,) = json.loads(out.read_text())
    assert res["model"] == "v-lstm" and "nll" in res["metrics"]
    assert (
        main(["evaluate", "--model", "v-lstm", "--dataset", "toy", "--data-dir", str(tmp_path)])
        == 2
    )
    assert "pass --checkpoint" in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "v-lstm",
                "--dataset",
                "toy",
                "--data-dir",
                str(tmp_path),
                "--out",
                str(tmp_path / "x"),
                "--set",
                "nope",
            ]
        )
        == 2
    )


def test_ctrl_c_during_fit_reaches_the_cli_as_an_interrupt(
    tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    """Lightning 2.6 turns Ctrl-C into sys.exit(1) (and ignores SIGINT from then on):
    train() raises KeyboardInterrupt instead, the handler restored, and the CLI says so."""
    import signal

    import lightning.pytorch as pl

    class CtrlC(pl.Callback):
        def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):  # noqa: ANN001, ANN201
            if trainer.global_step == 2:
                raise KeyboardInterrupt

    before = signal.getsignal(signal.SIGINT)
    out = tmp_path / "run"
    argv = ["train", "v-lstm", "--dataset", "toy", "--data-dir", str(tmp_path), "--out", str(out)]
    with with_callback(CtrlC()):
        assert main([*argv, "--max-epochs", "1", "--set", "train.batch_size=16"]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == "cftraj: interrupted"
    assert signal.getsignal(signal.SIGINT) is before
    assert not (out / "model.safetensors").exists()


def test_resume_takes_another_spelling_of_the_same_data(
    tmp_path: Path, toy_dataset: DatasetInfo, monkeypatch: pytest.MonkeyPatch
) -> None:
    kw = {
        "overrides": {"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 16}},
        "progress": False,
    }
    data = tmp_path / "data"
    data.mkdir()
    run = train("v-lstm", "toy", data, tmp_path / "run", **kw)
    assert yaml.safe_load((run / "config.yaml").read_text())["data_dir"] == str(data.resolve())
    (run / "model.safetensors").unlink()  # unfinished: the same command resumes it
    monkeypatch.chdir(tmp_path)
    assert train("v-lstm", "toy", Path("data"), Path("run"), **kw) == Path("run")
    assert (run / "model.safetensors").is_file()
    (run / "model.safetensors").unlink()
    with pytest.raises(CftrajError, match="holds a different run"):
        train("v-lstm", "toy", Path("elsewhere"), Path("run"), **kw)


def test_an_unfinished_run_resumes_with_a_new_budget(
    tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    def run(max_steps: int) -> Path:
        train_cfg = {"max_steps": max_steps, "val_every_steps": 4, "batch_size": 16}
        return train(
            "v-lstm",
            "toy",
            tmp_path,
            tmp_path / "r",
            overrides={"train": train_cfg},
            progress=False,
        )

    first = run(4)
    assert json.loads((first / "run.json").read_text())["steps"] == 4
    (first / "model.safetensors").unlink()  # unfinished: give it more steps
    run(8)
    assert "resuming with a new budget (max_steps 4 -> 8)" in capsys.readouterr().out
    assert json.loads((first / "run.json").read_text())["steps"] == 8
    assert yaml.safe_load((first / "config.yaml").read_text())["train"]["max_steps"] == 8


def test_a_second_training_into_a_held_run_folder_is_refused(
    toy_dataset: DatasetInfo, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cftraj.io import folder_lock

    run = tmp_path / "run"
    with folder_lock(run, "a training run"):
        with pytest.raises(CftrajError, match="already writing a training run here"):
            train("v-lstm", "toy", tmp_path, run, overrides={"train": {"max_epochs": 1}})
        assert main(["train", "v-lstm", "--dataset", "toy", "--data-dir", str(tmp_path),
                     "--out", str(run)]) != 0  # fmt: skip
        assert "already writing a training run" in capsys.readouterr().err
    # A start that fails leaves no run folder behind (nor its lock).
    with pytest.raises(CftrajError, match="unknown split"):
        train("v-lstm", "toy", tmp_path, tmp_path / "bad", split="nope")
    assert not (tmp_path / "bad").exists()


def test_a_finished_run_of_another_model_or_split_is_refused_not_skipped(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    kw = {
        "overrides": {"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 16}},
        "progress": False,
    }
    weights = (vlstm_run / "model.safetensors").read_bytes()
    with pytest.raises(CftrajError, match=r"holds a different run \(v-lstm model.*model"):
        train("cs-lstm", "toy", tmp_path, vlstm_run, **kw)
    with pytest.raises(CftrajError, match="differs in data_dir"):
        train("v-lstm", "toy", tmp_path / "other", vlstm_run, **kw)
    assert (vlstm_run / "model.safetensors").read_bytes() == weights
    # The same run, finished: nothing to do (a new budget is no new run).
    capsys.readouterr()
    assert train("v-lstm", "toy", tmp_path, vlstm_run, **kw) == vlstm_run
    assert "already trained" in capsys.readouterr().out
    more = {**kw, "overrides": {"train": {**kw["overrides"]["train"], "max_epochs": 3}}}
    train("v-lstm", "toy", tmp_path, vlstm_run, **more)
    assert "resuming" not in capsys.readouterr().out
