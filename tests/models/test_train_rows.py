"""``train_rows``: pooling and decoding a subset of rows gives those rows' full outputs."""

from __future__ import annotations

import pytest
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.learned import ModelContext
from tests.models.components._batches import random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(7, 5, 2.0))


@pytest.mark.parametrize("name", ["v-lstm", "s-lstm", "cs-lstm", "cf-lstm"])
@pytest.mark.parametrize("rows", ["ego", "focal"])
def test_subset_rows_match_the_full_computation(name: str, rows: str) -> None:
    batch = random_batch(4, [4, 1, 3, 5])
    torch.manual_seed(0)
    cfg = {"hidden_dim": 16, "frame": "heading", "matching": "none"} if name == "cf-lstm" else {}
    full = build_model(name, {"hidden_dim": 16, **cfg}, CTX)
    part = build_model(name, {"hidden_dim": 16, **cfg, "train_rows": rows}, CTX)
    part.load_state_dict(full.state_dict())
    full.train()
    part.train()
    a, b = full(batch), part(batch)
    idx = part.loss_rows(batch)  # type: ignore[attr-defined]
    want = batch.window_ptr[:-1] if rows == "ego" else batch.focal.nonzero(as_tuple=True)[0]
    torch.testing.assert_close(idx, want)
    assert 0 < len(idx) < batch.num_rows
    torch.testing.assert_close(b.gaussian[idx], a.gaussian[idx])
    decoded = b.aux["decoded"]
    assert decoded.sum() == len(idx) and decoded[idx].all()
    # The loss is the NLL over the decoded rows only.
    la = full.loss(batch, a)["nll"]  # type: ignore[attr-defined]
    lb = part.loss(batch, b)["nll"]  # type: ignore[attr-defined]
    assert torch.isfinite(lb) and not torch.isclose(la, lb)
    # Prediction (eval mode) covers every row whatever train_rows says.
    full.eval()
    part.eval()
    torch.testing.assert_close(part.predict(batch).mean, full.predict(batch).mean)
