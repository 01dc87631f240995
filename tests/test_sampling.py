"""The sampling config beside the predictor: validated, set by replacement, refused by
name where a predictor does not read a setting, and mapped from the model-config keys
it once was."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from cftraj.config import ConfigError
from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry, DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model, create_predictor, load_predictor
from cftraj.models.components import sample_collisions
from cftraj.models.learned import ModelContext
from cftraj.sampling import SamplingConfig, split_old_keys, update
from cftraj.train.config import effective_config
from tests.models.components._batches import batch_from_rows

CTX = ModelContext(
    WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 3, 2.0), collision=CollisionGeometry()
)
DISCS = CollisionGeometry()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"samples": -1}, "samples and joint_samples must be from 0 to 10,000"),
        ({"joint_samples": -2}, "samples and joint_samples must be from 0 to 10,000"),
        ({"spread": 0.0}, "spread must be > 0"),
        ({"joint_spread": 0.0}, "joint_spread must be > 0"),
        ({"joint_collision_weight": -1.0}, "joint_collision_weight >= 0"),
        ({"coupling": "scene"}, "coupling must be agent or window"),
        ({"draws": "halton"}, "draws must be iid or sobol"),
        ({"shape": "curved"}, "shape must be gaussian or polar or polar-window"),
        ({"mean": "median"}, "mean must be selected or network"),
        ({"refine_samples": True}, "refine_samples needs refine_steps > 0"),
    ],
)
def test_a_bad_setting_is_refused_when_it_is_made(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        SamplingConfig(**changes)
    model = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    with pytest.raises(ValueError, match=message):
        update(model, **changes)
    assert model.sampling == SamplingConfig()  # unchanged by the refused replacement


def test_update_replaces_the_config_and_leaves_the_class_default() -> None:
    a = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    b = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    old = a.sampling
    new = update(a, samples=5, coupling="window")
    assert a.sampling is new and new == SamplingConfig(samples=5, coupling="window")
    assert old == SamplingConfig() and b.sampling == SamplingConfig()
    with pytest.raises(TypeError):
        update(a, sampels=3)  # a typo is no setting


def test_settings_a_predictor_does_not_read_are_refused_by_name() -> None:
    with pytest.raises(ConfigError, match="sample vae: sample.shape set for vae.*latent"):
        build_model("vae", {"hidden_dim": 8}, CTX, {"shape": "polar"})
    with pytest.raises(ConfigError, match="sample.samples must be at least 1 for s-gan"):
        build_model("s-gan", {"pool_hidden_dim": 8}, CTX, {"samples": 0})
    with pytest.raises(ConfigError, match="sample mfp: sample.samples set for mfp"):
        build_model("mfp", {"encoder_dim": 8, "decoder_dim": 8}, CTX, {"samples": 3})
    with pytest.raises(ConfigError, match="sample teacher: teacher predicts no trajectories"):
        build_model("teacher", {}, CTX, {"samples": 3})
    with pytest.raises(ConfigError, match="sample v-lstm: unknown key 'sampels'"):
        build_model("v-lstm", {"hidden_dim": 8}, CTX, {"sampels": 3})
    with pytest.raises(ValueError, match="sample.draws set for cv, which does not read it"):
        update(create_predictor("cv"), draws="sobol")
    # The class defaults hold whatever the settings: an s-gan samples 20 by default.
    assert build_model("s-gan", {"pool_hidden_dim": 8}, CTX).sampling.samples == 20


def test_old_model_config_keys_map_to_the_sampling_config() -> None:
    old = {
        "hidden_dim": 8,
        "eval_samples": 4,
        "eval_spread": 0.5,
        "eval_coupling": "window",
        "eval_draws": "sobol",
        "eval_shape": "polar",
        "eval_mean": "network",
        "joint_seed": 3,
        "joint_samples": 6,
        "joint_collision_weight": 2.0,
        "joint_spread": 0.25,
    }
    model, sample = split_old_keys(old)
    assert model == {"hidden_dim": 8}
    assert SamplingConfig(**sample) == SamplingConfig(4, 0.5, "window", "sobol", "polar",
                                                      "network", 3, 6, 2.0, 0.25)  # fmt: skip
    assert build_model("v-lstm", old, CTX).sampling == SamplingConfig(**sample)
    # The VAE drew with eval_seed, S-GAN selected with joint_select.
    assert split_old_keys({"eval_seed": 7, "joint_seed": 0})[1] == {"seed": 7}
    assert split_old_keys({"joint_select": True, "noise_mix": "window"}) == (
        {"noise_mix": "window"},
        {"joint_samples": 1},
    )
    # S-GAN's sample coupling follows its training noise unless set.
    gan = build_model("s-gan", {"pool_hidden_dim": 8, "noise_mix": "window"}, CTX)
    assert gan.sampling.coupling == "window"
    gan = build_model("s-gan", {"pool_hidden_dim": 8, "noise_mix": "window"}, CTX,
                      {"coupling": "agent"})  # fmt: skip
    assert gan.sampling.coupling == "agent"


def test_the_yaml_sample_section_and_old_keys_in_files_and_overrides(tmp_path: Path) -> None:
    cfg = effective_config("cf-lstm")
    assert cfg["sample"] == {
        "joint_samples": 20,
        "joint_collision_weight": 2.0,
        "joint_spread": 0.25,
        "samples": 20,
    }
    assert not set(cfg["model"]) & {"joint_samples", "eval_samples"}
    user = tmp_path / "user.yaml"
    user.write_text(yaml.safe_dump({"model": {"eval_samples": 5, "joint_spread": 0.5}}))
    cfg = effective_config("cf-lstm", user, {"model": {"joint_samples": 0}})
    assert cfg["sample"] == {
        "joint_samples": 0,
        "joint_collision_weight": 2.0,
        "joint_spread": 0.5,
        "samples": 5,
    }
    cfg = effective_config("cf-lstm", None, {"sample": {"samples": 3}})
    assert cfg["sample"]["samples"] == 3
    with pytest.raises(ConfigError, match="keys start with model., sample. or train."):
        effective_config("cf-lstm", None, {"samples": 3})


def test_a_saved_model_holds_its_sampling_and_reloads_it(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    from cftraj.models.learned import save_model

    model = build_model("v-lstm", {"hidden_dim": 8}, CTX, {"samples": 3, "draws": "sobol"})
    save_model(model, tmp_path / "run")
    meta = json.loads((tmp_path / "run" / "model.json").read_text())
    assert meta["sampling"]["samples"] == 3 and "eval_samples" not in meta["config"]
    assert load_predictor(tmp_path / "run").sampling == model.sampling
    # A model.json of the time before: its sampling in the config, under the old names.
    del meta["sampling"]
    meta["config"] |= {"eval_samples": 3, "eval_draws": "sobol"}
    (tmp_path / "run" / "model.json").write_text(json.dumps(meta))
    assert load_predictor(tmp_path / "run").sampling == model.sampling
    meta["sampling"] = {"samples": "many"}
    (tmp_path / "run" / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match="model.json sampling.samples: expected an integer"):
        load_predictor(tmp_path / "run")


def test_an_old_run_folder_resumes_with_its_sampling_mapped(
    tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    """A config.yaml written before the sample section compares equal to the same run
    described today (so a resume is not refused as another run's)."""
    from cftraj.train.folder import as_today

    today = {
        "model": "cs-lstm",
        "data_dir": str(tmp_path),
        "model_config": {"hidden_dim": 16},
        "sample": {"samples": 2, "joint_samples": 3},
        "train": {"max_steps": 2},
    }
    before = {
        **{k: v for k, v in today.items() if k != "sample"},
        "model_config": {"hidden_dim": 16, "eval_samples": 2, "joint_samples": 3},
    }
    assert as_today(before) == as_today(today)


def test_refine_samples_separates_a_predictor_s_joint_samples() -> None:
    # Two walkers head-on, 0.1 m apart sideways: the samples of a (random-weight)
    # V-LSTM around constant velocity collide (some of them); refined, none does.
    hist = np.stack(
        [np.stack([np.arange(4) * 0.4 - 2.0, np.full(4, -0.05)], 1),
         np.stack([2.0 - np.arange(4) * 0.4, np.full(4, 0.05)], 1)]
    )  # fmt: skip
    batch = batch_from_rows(hist, [2], n_fut=3)
    batch = dataclasses.replace(batch, hist_vel=torch.full_like(batch.hist, 0.0))
    model = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    model.eval()
    update(model, samples=6, spread=0.05)
    drawn = model.predict(batch).samples
    assert drawn is not None and sample_collisions(batch, drawn, DISCS).any()
    update(model, refine_steps=100, refine_samples=True)
    refined = model.predict(batch).samples
    assert refined is not None and not sample_collisions(batch, refined, DISCS).any()


def test_refine_keep_leaves_a_scored_conflict_as_predicted(tmp_path: Path) -> None:
    # The same head-on pair, its mean predictions colliding: refined apart without a
    # scorer; left exactly as predicted by one that judges every conflict real.
    from cftraj.models.components.conflicts import ConflictScorer

    hist = np.stack(
        [np.stack([np.arange(4) * 0.4 - 2.0, np.full(4, -0.05)], 1),
         np.stack([2.0 - np.arange(4) * 0.4, np.full(4, 0.05)], 1)]
    )  # fmt: skip
    batch = batch_from_rows(hist, [2], n_fut=3)
    model = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    model.eval()
    mean = model.predict(batch).mean
    assert sample_collisions(batch, mean[:, None], DISCS).all()
    update(model, refine_steps=100)
    assert not sample_collisions(batch, model.predict(batch).mean[:, None], DISCS).any()
    scorer = ConflictScorer(hidden=2)
    with torch.no_grad():
        for param in scorer.parameters():
            param.zero_()
        scorer.net[2].bias.fill_(5.0)  # every conflict real
    scorer.save(tmp_path / "scorer.safetensors")
    update(model, refine_keep=str(tmp_path / "scorer.safetensors"), refine_keep_at=0.5)
    torch.testing.assert_close(model.predict(batch).mean, mean)


def test_refine_keep_commits_a_conflict_the_history_brings_to_constant_velocity(
    tmp_path: Path,
) -> None:
    # A head-on pair whose constant-velocity futures collide and whose predictions (a
    # V-LSTM's, random weights) are pulled short of each other: a scorer of the
    # predicted+cv pairs that judges every conflict real predicts both at constant
    # velocity, colliding; with none, they stay as predicted.
    from cftraj.models.components.conflicts import ConflictScorer, constant_velocity

    hist = np.stack(
        [np.stack([np.arange(4) * 0.4 - 2.4, np.full(4, -0.05)], 1),
         np.stack([2.4 - np.arange(4) * 0.4, np.full(4, 0.05)], 1)]
    )  # fmt: skip
    batch = batch_from_rows(hist, [2], n_fut=4)
    vel = torch.tensor([[1.0, 0.0], [-1.0, 0.0]])[:, None].expand(-1, 4, -1)
    batch = dataclasses.replace(batch, hist_vel=vel.contiguous())
    model = build_model("v-lstm", {"hidden_dim": 8}, CTX)
    model.eval()
    mean = model.predict(batch).mean
    # Pulled back towards the last positions: the predictions do not meet.
    mean = batch.hist[:, -1:] + 0.1 * (mean - batch.hist[:, -1:])
    cv = constant_velocity(batch)
    assert sample_collisions(batch, cv[:, None], DISCS).all()
    scorer = ConflictScorer(hidden=2, pairs="predicted+cv")
    with torch.no_grad():
        for param in scorer.parameters():
            param.zero_()
        scorer.net[2].bias.fill_(5.0)  # every conflict real
    scorer.save(tmp_path / "scorer.safetensors")
    update(model, refine_steps=100, refine_keep=str(tmp_path / "scorer.safetensors"))
    out = model.refine(batch, _output(mean))
    torch.testing.assert_close(out.mean, cv)
    torch.testing.assert_close(out.gaussian[..., :2], cv)
    assert sample_collisions(batch, out.mean[:, None], DISCS).all()
    update(model, refine_keep="")
    torch.testing.assert_close(model.refine(batch, _output(mean)).mean, mean)


def _output(mean: torch.Tensor):
    """A model output of means ``mean`` with unit spreads."""
    from cftraj.models.learned import ModelOutput

    spread = torch.ones_like(mean)
    gaussian = torch.cat([mean, spread, torch.zeros_like(mean[..., :1])], dim=-1)
    return ModelOutput(mean=mean, gaussian=gaussian)


def test_refine_keep_is_checked_as_a_setting(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="refine_keep needs refine_steps > 0"):
        SamplingConfig(refine_keep=str(tmp_path))
    with pytest.raises(ValueError, match="no conflict scorer file .*missing"):
        SamplingConfig(refine_steps=10, refine_keep=str(tmp_path / "missing"))
    with pytest.raises(ValueError, match="refine_keep_at must be in"):
        SamplingConfig(refine_keep_at=0.0)
