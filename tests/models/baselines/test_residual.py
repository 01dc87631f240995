"""``residual`` (the family's flag): the same network, its means shifted by CV's future."""

from __future__ import annotations

import pytest
import torch

from cftraj.models.learned import ModelContext, build_model
from cftraj.models.social import cv_offsets
from tests.models.components._batches import random_batch

CTX = ModelContext(4, 3, 0.4, grid={"kind": "metric", "n_lon": 5, "n_lat": 5, "cell_size": 2.0})


@pytest.mark.parametrize("name", ["s-lstm", "cs-lstm", "vae"])
def test_residual_adds_the_constant_velocity_future(name: str) -> None:
    batch = random_batch(0, [3, 2])
    torch.manual_seed(0)
    plain = build_model(name, {"hidden_dim": 16, "residual": False}, CTX)
    shifted = build_model(name, {"hidden_dim": 16, "residual": True}, CTX)
    shifted.load_state_dict(plain.state_dict())
    a, b = plain.predict(batch), shifted.predict(batch)  # type: ignore[attr-defined]
    offset = cv_offsets(batch, 3)
    assert offset.abs().sum() > 0
    torch.testing.assert_close(b.mean, a.mean + offset)
    torch.testing.assert_close(b.gaussian[..., :2], a.gaussian[..., :2] + offset)
    torch.testing.assert_close(b.gaussian[..., 2:], a.gaussian[..., 2:])
    if a.samples is not None:
        torch.testing.assert_close(b.samples, a.samples + offset[:, None])
