"""The counts behind collision recall and the false-collision rate, against numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cftraj.metrics import CollisionConfusion, collision_confusion


def test_counts_match_numpy_on_random_flags() -> None:
    rng = np.random.default_rng(0)
    pred, true, focal = (rng.random((3, 7, 11)) < p for p in (0.3, 0.2, 0.8))
    got = [int(x) for x in collision_confusion(*(torch.as_tensor(a) for a in (pred, true, focal)))]
    t = true & focal
    assert got == [focal.sum(), t.sum(), (pred & t).sum(), (pred & focal & ~true).sum()]


def test_the_streaming_metric_adds_batches_exactly() -> None:
    rng = np.random.default_rng(1)
    m = CollisionConfusion()
    all_pred, all_true = [], []
    for _ in range(4):
        pred, true = (torch.as_tensor(rng.random(50) < p) for p in (0.3, 0.1))
        m.update(pred, true)
        all_pred.append(pred)
        all_true.append(true)
    pred, true = torch.cat(all_pred), torch.cat(all_true)
    out = m.compute()
    assert float(out["recall"]) == pytest.approx(float((pred & true).sum() / true.sum()))
    assert float(out["false_rate"]) == pytest.approx(float((pred & ~true).sum() / 200))
    assert m.counts()["agents"] == 200
    empty = CollisionConfusion()
    empty.update(torch.ones(3, dtype=torch.bool), torch.zeros(3, dtype=torch.bool))
    assert torch.isnan(empty.compute()["recall"])  # no true collision: undefined


def test_refuses_what_is_not_two_flags_of_one_shape() -> None:
    with pytest.raises(ValueError, match="predicted must be a bool tensor"):
        collision_confusion(torch.zeros(3), torch.zeros(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="must have one shape"):
        collision_confusion(torch.zeros(3, dtype=torch.bool), torch.zeros(4, dtype=torch.bool))
