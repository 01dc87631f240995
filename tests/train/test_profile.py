"""``cftraj train --profile``: the phases of a run, grouped from Lightning's hook timings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cftraj.bench.training import packaged_train_argv
from cftraj.data.registry import DatasetInfo
from cftraj.errors import CftrajError
from cftraj.train.profile import PHASES, phases
from cftraj.train.run import train

CKPT = "[Callback]ModelCheckpoint{'monitor': 'val_ade', 'mode': 'min'}"
STOP = "[Callback]EarlyStopping{'monitor': 'val_ade', 'mode': 'min'}"


def test_phases_by_hand() -> None:
    durations = {
        "run_training_epoch": [30.0],  # the enclosing loop: not a phase of its own
        "run_training_batch": [9.0, 9.0],
        "[_TrainingEpochLoop].train_dataloader_next": [0.5, 0.25],
        "[_EvaluationLoop].val_next": [0.125],
        "[Strategy]SingleDeviceStrategy.batch_to_device": [0.0625, 0.0625],
        "[LightningModule]LitModel.transfer_batch_to_device": [0.0625],  # inside the above
        # The optimiser step's 8 s hold the closure's forward (3 s) and backward (4 s).
        "[LightningModule]LitModel.optimizer_step": [4.0, 4.0],
        "[Strategy]SingleDeviceStrategy.training_step": [1.5, 1.5],
        "[Strategy]SingleDeviceStrategy.backward": [2.0, 2.0],
        "[LightningModule]LitModel.configure_gradient_clipping": [0.25],  # inside the step
        "[LightningModule]LitModel.optimizer_zero_grad": [0.125],
        "[LightningModule]LitModel.lr_scheduler_step": [0.125],
        "[Callback]WeightAveraging.on_train_batch_end": [0.5, 0.5],
        "[Callback]WeightAveraging.on_validation_epoch_start": [0.25],
        "[Strategy]SingleDeviceStrategy.validation_step": [2.0, 1.0],
        f"{STOP}.on_validation_end": [0.5],
        "[LightningModule]LitModel.on_validation_start": [0.25],
        f"{CKPT}.on_validation_end": [1.5],
        "save_checkpoint": [1.0],  # inside the checkpoint callback
        "[Callback]WallClock.on_train_batch_end": [0.75],
    }
    got = phases(durations, setup_s=5.0, fit_s=20.0, export_s=0.5)
    assert list(got) == list(PHASES)
    want = {
        "setup": 5.0,
        "data": 0.5 + 0.25 + 0.125 + 0.125,
        "forward": 3.0,
        "backward": 4.0,
        "optimiser": 8.0 - 3.0 - 4.0 + 0.125 + 0.125,
        "weight average": 1.25,
        "validation": 3.0 + 0.5 + 0.25,
        "checkpointing": 1.5,
        "export": 0.5,
    }
    want["loop and hooks"] = 20.0 - sum(v for k, v in want.items() if k not in ("setup", "export"))
    assert got == pytest.approx(want)
    assert math.fsum(got.values()) == pytest.approx(25.5)


def test_a_profiled_run_accounts_for_its_wall_time(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    overrides = {"train": {"batch_size": 16, "max_steps": 12, "val_every_steps": 4}}
    run = train("v-lstm", "toy", tmp_path, tmp_path / "run", overrides=overrides,
                progress=False, profile=True)  # fmt: skip
    report = json.loads((run / "profile.json").read_text())
    info = json.loads((run / "run.json").read_text())
    assert report["steps"] == info["steps"] == 12
    assert report["validations"] == 3
    got = report["phases_s"]
    assert set(got) == set(PHASES)
    assert math.fsum(got.values()) == pytest.approx(report["wall_s"])
    # Every timed phase ran; the loop's remainder is what the hooks did not time.
    assert all(got[p] > 0 for p in PHASES if p != "loop and hooks")
    assert report["actions"]["[Strategy]SingleDeviceStrategy.training_step"]["calls"] == 12
    # Without --profile no file is written.
    plain = train("v-lstm", "toy", tmp_path, tmp_path / "plain", overrides=overrides,
                  progress=False)  # fmt: skip
    assert not (plain / "profile.json").exists()


def test_profile_refuses_a_model_lightning_does_not_train(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    with pytest.raises(CftrajError, match="--profile times Lightning runs; gail-gru"):
        train("gail-gru", "toy", tmp_path, tmp_path / "run", progress=False, profile=True)


def test_the_profile_script_runs_the_packaged_command() -> None:
    from tests._benchmarks import load_benchmark

    script = load_benchmark("train_profile")
    argv = packaged_train_argv("cs-lstm", Path("/d"), Path("/r"), None)
    assert argv[:7] == ["cs-lstm", "--dataset", "synthetic", "--data-dir", "/d", "--split", "all"]
    assert argv[argv.index("--out") + 1] == "/r" and "--set" in argv
    with pytest.raises(CftrajError, match="--teacher"):
        packaged_train_argv("cf-lstm", Path("/d"), Path("/r"), None)
    argv = packaged_train_argv("cf-lstm", Path("/d"), Path("/r"), Path("/t"))
    assert argv[argv.index("--teacher") + 1] == "/t"
    rep = {"wall_s": 10.0, "steps": 4, "validations": 1,
           "phases_s": {p: 10.0 / len(PHASES) for p in PHASES}}  # fmt: skip
    rows = script.table({"cs-lstm": rep}, "cpu").rows
    assert rows[PHASES.index("forward")][1:] == ("1.0", "10.0 %", "250.0")
    assert rows[-2][1:] == ("10.0", "100.0 %", "2500.0") and rows[-1][1] == "4, 1"
