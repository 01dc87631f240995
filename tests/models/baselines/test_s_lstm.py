"""S-LSTM: social pooling by default, trains on toy, exports and reloads."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cftraj.config import ConfigError
from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.components import SocialPooling
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.models.baselines._helpers import assert_round_trip, short_run, toy_batch
from tests.models.components._batches import random_batch

GRID = GridSpec.metric(4, 4, 2.0)


def test_uses_social_pooling_only() -> None:
    model = build_model("s-lstm", {}, ModelContext(WindowSpec(0.4, 4, 3), grid=GRID))
    assert isinstance(model.pool, SocialPooling)
    with pytest.raises(ConfigError, match="pooling"):
        build_model(
            "s-lstm", {"pooling": "social-conv"}, ModelContext(WindowSpec(0.4, 4, 3), grid=GRID)
        )


def test_rotation_augmentation_only_in_training() -> None:
    torch.manual_seed(0)
    model = build_model(
        "s-lstm", {"augment_rotation": True}, ModelContext(WindowSpec(0.4, 4, 3), grid=GRID)
    )
    batch = random_batch(0, [3, 2])
    model.eval()
    a, b = model(batch).mean, model(batch).mean
    torch.testing.assert_close(a, b)
    model.train()
    assert not torch.allclose(model(batch).mean, a, atol=1e-4)


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    run = short_run("s-lstm", tmp_path, {"hidden_dim": 32, "decoder_dim": 32})
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)


def test_pool_options_reach_the_pooling() -> None:
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=GRID)
    options = {"pool_cell_dim": 8, "pool_dropout": 0.25, "pool_detach": True, "pool_norm": True}
    model = build_model("s-lstm", options, ctx)
    assert model.pool.cell_proj is not None and model.pool.cell_proj.out_features == 8
    assert model.pool.embed.in_features == 16 * 8 and model.pool.drop.p == 0.25
    assert model.pool.detach and model.pool.normalize
    plain = build_model("s-lstm", {}, ctx)
    assert plain.pool.cell_proj is None and plain.pool.embed.in_features == 16 * 128
    assert not plain.pool.detach and not plain.pool.normalize and plain.pool.drop.p == 0
    with pytest.raises(ConfigError, match="pool_cell_dim"):
        build_model("s-lstm", {"pool_cell_dim": 0}, ctx)
    with pytest.raises(ConfigError, match="pool_dropout"):
        build_model("s-lstm", {"pool_dropout": 1.5}, ctx)
