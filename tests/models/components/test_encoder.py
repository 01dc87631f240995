"""History encoder shapes and missing leading steps."""

from __future__ import annotations

import torch

from cftraj.models.components import HistoryEncoder, relative_history
from tests.models.components._batches import random_batch


def test_output_shape_and_empty() -> None:
    torch.manual_seed(0)
    enc = HistoryEncoder(hidden_dim=16)
    assert enc(torch.randn(5, 8, 3)).shape == (5, 16)
    assert enc(torch.zeros(0, 8, 3)).shape == (0, 16)


def test_zero_flag_leading_steps() -> None:
    torch.manual_seed(0)
    batch = random_batch(seed=3, counts=[5, 6], n_hist=6)
    late = ~batch.hist_valid[:, 0]
    assert late.any() and (~late).any()
    enc = HistoryEncoder(embed_dim=8, hidden_dim=16)
    rel = relative_history(batch)
    assert torch.all(rel[late, :-1] == 0)
    out = enc(rel)
    assert torch.isfinite(out).all()

    # Whatever sits in the invalid slots of the raw history does not reach the encoder.
    batch.hist[late, :-1] = 1e4
    torch.testing.assert_close(enc(relative_history(batch)), out)

    out.square().sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in enc.parameters() if p.grad is not None)
