"""GAIL-GRU and PS-GAIL: rollout predictions, saving, the losses of a short training
moving the expected way, and ``cftraj train`` / ``evaluate`` from the command line
(synthetic and NGSIM formats) with resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("imitation")
pytest.importorskip("sb3_contrib")

from cftraj.cli import main  # noqa: E402
from cftraj.data.batch import collate_windows  # noqa: E402
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model, load_model  # noqa: E402
from cftraj.models.learned import ModelContext, save_model  # noqa: E402
from cftraj.train.gail import GAILSession  # noqa: E402
from tests.env._scenes import lane_windows  # noqa: E402
from tests.models.baselines.test_train_from_cli import ngsim_dir, synthetic_dir  # noqa: E402, F401

CONTEXT = ModelContext(WindowSpec(0.2, 6, 10))
#: Small networks and batches: these check behaviour, not driving skill.
SMALL = {
    "n_scenes": 8,
    "n_steps": 32,
    "demo_batch_size": 128,
    "ppo_batch_size": 128,
    "gru_dim": 16,
    "hidden_dim": 16,
    "disc_hidden": 32,
    "demo_windows": 40,
}


@pytest.mark.parametrize("name", ["gail-gru", "ps-gail"])
def test_rollouts_predict_every_row(name: str) -> None:
    ws = lane_windows(3)
    model = build_model(name, {**SMALL, "eval_samples": 3}, CONTEXT)
    batch = collate_windows(ws, np.arange(3))
    # A row without its previous point has no speed to start from: constant velocity.
    batch.hist_valid[0, -2] = False
    pred = model.predict(batch)
    assert pred.mean.shape == batch.fut.shape and pred.samples.shape == (12, 3, 10, 2)
    assert torch.isfinite(pred.samples).all()
    assert torch.allclose(pred.mean[0], batch.hist[0, -1].expand(10, 2))
    # The mean rollout is reproducible; samples differ from it.
    assert torch.equal(model.predict(batch).mean, pred.mean)
    assert not torch.allclose(pred.samples[1:, 0], pred.mean[1:])
    # Rolled out from the last observed position at the recorded speed (8 to 15 m/s).
    first = (pred.mean[1:, 0] - batch.hist[1:, -1]).norm(dim=-1)
    assert ((first > 1.0) & (first < 4.0)).all()


def test_gail_gru_controls_one_vehicle_per_scene() -> None:
    with pytest.raises(ValueError, match="agents_per_scene must be 1"):
        build_model("gail-gru", {**SMALL, "agents_per_scene": 2}, CONTEXT)


def test_saved_and_loaded_through_the_registry(tmp_path: Path) -> None:
    model = build_model("ps-gail", SMALL, CONTEXT)
    save_model(model, tmp_path)
    loaded = load_model(tmp_path)
    batch = collate_windows(lane_windows(2), np.arange(2))
    assert torch.equal(loaded.predict(batch).mean, model.predict(batch).mean)


def test_short_training_moves_both_losses_the_expected_way() -> None:
    """On a tiny data set: the discriminator's loss falls while it learns to tell the
    policy from the expert; then, against that discriminator, the policy's loss (minus
    its mean reward) falls as it learns to look like the expert."""
    torch.manual_seed(0)
    ws = lane_windows(40)
    config = {
        **SMALL,
        "n_scenes": 32,
        "n_steps": 20,
        "demo_batch_size": 256,
        "ppo_batch_size": 320,
        "ppo_lr": 1e-2,
        "disc_lr": 3e-3,
        "disc_updates": 10,
        "steer_log_std_init": -1.0,  # as wide as the acceleration's, to see both narrow
    }
    model = build_model("gail-gru", config, CONTEXT)
    session = GAILSession(model, ws, seed=0)
    session.train_policy()
    disc = [session.train_discriminator()["disc_loss"] for _ in range(3)]
    assert disc[-1] < disc[0] - 0.02
    log_std = model.policy.log_std.detach().clone()
    policy = [session.train_policy()["policy_loss"] for _ in range(12)]
    assert np.mean(policy[-3:]) < np.mean(policy[:3]) - 0.05
    assert (model.policy.log_std < log_std).all()  # the expert's actions are narrow


def _train(name: str, dataset: str, data_dir: Path, out: Path, steps: int) -> dict:
    small = {**SMALL, "n_scenes": 4, "agents_per_scene": 1 if name == "gail-gru" else 2}
    small |= {"val_windows": 4, "eval_samples": 2}
    sets = [x for k, v in small.items() for x in ("--set", f"model.{k}={v}")]
    args = ["--threads", "1", "train", name, "--dataset", dataset, "--data-dir", str(data_dir)]
    args += ["--out", str(out), "--max-steps", str(steps), "--val-every-steps", "1", *sets]
    assert main(args) == 0
    assert (out / "model.safetensors").is_file()
    return json.loads((out / "run.json").read_text())


@pytest.mark.parametrize("name", ["gail-gru", "ps-gail"])
def test_trains_and_evaluates_from_the_cli_on_ngsim(
    name: str,
    ngsim_dir: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    run = _train(name, "ngsim", ngsim_dir, tmp_path / "run", 1)
    assert run["steps"] == 1 and run["monitor"] == "val_ade"
    out = tmp_path / "eval.json"
    args = ["evaluate", "--checkpoint", str(tmp_path / "run"), "--dataset", "ngsim"]
    assert main([*args, "--data-dir", str(ngsim_dir), "--out", str(out)]) == 0
    metrics = json.loads(out.read_text())[0]["metrics"]
    assert {"rmse", "ade", "fde", "collision_rate", "min_ade", "joint_min_ade"} <= set(metrics)


@pytest.mark.parametrize("name", ["gail-gru", "ps-gail"])
def test_trains_from_the_cli_on_synthetic_and_resumes(
    name: str,
    synthetic_dir: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    run_dir = tmp_path / "run"
    _train(name, "synthetic", synthetic_dir, run_dir, 1)
    # An interrupted run: its exported weights gone, its checkpoint left.
    (run_dir / "model.safetensors").unlink()
    run = _train(name, "synthetic", synthetic_dir, run_dir, 2)
    assert run["steps"] == 2
    with open(run_dir / "logs" / "version_1" / "metrics.csv") as fh:
        steps = [int(r["step"]) for r in csv.DictReader(fh)]
    assert steps == [1]  # the second attempt ran only the round the first had not


def test_too_many_driven_vehicles_per_scene_is_refused_by_name() -> None:
    from cftraj.errors import CftrajError

    model = build_model("ps-gail", {**SMALL, "agents_per_scene": 5}, CONTEXT)
    with pytest.raises(CftrajError, match="agents_per_scene"):
        GAILSession(model, lane_windows(4), seed=0)


def test_steering_starts_narrower_than_acceleration() -> None:
    model = build_model("gail-gru", {**SMALL, "log_std_init": -1.0}, CONTEXT)
    assert model.policy.log_std.tolist() == [-1.0, -4.5]
    model = build_model("ps-gail", {**SMALL, "steer_log_std_init": -2.0}, CONTEXT)
    assert model.policy.log_std.tolist() == [-2.5, -2.0]


@pytest.mark.parametrize("terminate", [True, False])
def test_terminate_reaches_the_training_environment(terminate: bool) -> None:
    model = build_model("ps-gail", {**SMALL, "terminate": terminate}, CONTEXT)
    session = GAILSession(model, lane_windows(40), seed=0)
    assert session.venv.terminate is terminate
