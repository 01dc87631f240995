"""cv_residual: the same network, its means shifted by the constant-velocity future."""

from __future__ import annotations

import pytest
import torch

from cftraj.models.baselines.cv_residual import cv_offsets
from cftraj.models.learned import ModelContext, build_model
from tests.models.components._batches import batch_from_rows, random_batch

CTX = ModelContext(4, 3, 0.4, grid={"kind": "metric", "n_lon": 5, "n_lat": 5, "cell_size": 2.0})


def test_cv_offsets_by_hand() -> None:
    hist = [[[0.0, 0.0], [1.0, 0.5]], [[9.0, 9.0], [2.0, 2.0]]]
    batch = batch_from_rows(hist, [2], hist_valid=[[True, True], [False, True]], n_fut=3)
    want = torch.tensor([[[1.0, 0.5], [2.0, 1.0], [3.0, 1.5]], [[0.0, 0.0]] * 3])
    torch.testing.assert_close(cv_offsets(batch), want)


@pytest.mark.parametrize("name", ["s-lstm", "cs-lstm", "vae"])
def test_same_weights_predict_cv_plus_the_same_correction(name: str) -> None:
    batch = random_batch(0, [3, 2])
    torch.manual_seed(0)
    plain = build_model(name, {"hidden_dim": 16}, CTX)
    shifted = build_model(name, {"hidden_dim": 16, "cv_residual": True}, CTX)
    shifted.load_state_dict(plain.state_dict())
    a, b = plain.predict(batch), shifted.predict(batch)  # type: ignore[attr-defined]
    offset = cv_offsets(batch)
    torch.testing.assert_close(b.mean, a.mean + offset)
    torch.testing.assert_close(b.gaussian[..., :2], a.gaussian[..., :2] + offset)
    torch.testing.assert_close(b.gaussian[..., 2:], a.gaussian[..., 2:])
    if a.samples is not None:
        torch.testing.assert_close(b.samples, a.samples + offset[:, None])
