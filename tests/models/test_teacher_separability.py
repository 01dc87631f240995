"""The statistics of ``benchmarks/studies/teacher_separability.py``, on hand-worked numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cftraj.metrics.collisions import colliding_agents
from tests._benchmarks import load_benchmark


@pytest.fixture(scope="module")
def sep():
    return load_benchmark("teacher_separability")


def test_mutual_information_by_hand(sep) -> None:
    y = np.array([0, 0, 1, 1] * 5, dtype=bool)
    assert sep.mutual_information(y.astype(int), y) == pytest.approx(math.log(2))
    assert sep.mutual_information(np.array([0, 1, 0, 1] * 5), y) == pytest.approx(0.0, abs=1e-12)
    # A = {0, 0, 1, 2}, Y = {0, 1, 1, 1}: I = H(Y) - H(Y | A) = H(1/4) - 1/2 * log 2.
    a, y = np.array([0, 0, 1, 2]), np.array([0, 1, 1, 1])
    h = -(0.25 * math.log(0.25) + 0.75 * math.log(0.75))
    assert sep.mutual_information(a, y) == pytest.approx(h - 0.5 * math.log(2))
    assert sep.entropy(y) == pytest.approx(h)


def test_roc_auc_counts_pairs(sep) -> None:
    rng = np.random.default_rng(0)
    score = rng.integers(0, 5, 40).astype(float)  # many ties
    y = rng.random(40) < 0.4
    pairs = [(p > n) + 0.5 * (p == n) for p in score[y] for n in score[~y]]
    assert sep.roc_auc(score, y) == pytest.approx(np.mean(pairs))
    assert sep.roc_auc(score, np.zeros(40, dtype=bool)) is None


def test_logistic_regression_stationarity_and_accuracy(sep) -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(400, 2))
    y = x[:, 0] - 0.5 * x[:, 1] + 0.3 * rng.normal(size=400) > 0
    model = sep.fit_logistic(x, y, l2=1e-2)
    theta, mean, std = model
    p = sep.predict_logistic(model, x)
    z = (x - mean) / std
    # Gradient of the penalised mean log-loss vanishes at the fit (intercept unpenalised).
    grad = np.concatenate([[np.mean(p - y)], z.T @ (p - y) / len(y) + 1e-2 * theta[1:]])
    assert np.abs(grad).max() < 1e-8
    assert ((p >= 0.5) == y).mean() > 0.9
    assert sep.balanced_accuracy(np.array([1, 1, 0, 0], bool), np.array([1, 0, 0, 0], bool)) == (
        pytest.approx((1.0 + 2 / 3) / 2)
    )


def test_near_miss_pairs_agree_with_collisions_and_apply_the_gap(sep) -> None:
    g = torch.Generator().manual_seed(0)
    fut = torch.randn(4, 5, 6, 2, generator=g).cumsum(2)
    valid = torch.rand(4, 5, 6, generator=g) > 0.2
    pairs = sep.near_miss_pairs(fut, valid, torch.zeros(4, 5, 2), threshold=1.0, min_gap=0.0)
    assert torch.equal(pairs, pairs.transpose(1, 2)) and not pairs.diagonal(0, 1, 2).any()
    # Second way: per-agent disc collisions with radius threshold / 2.
    assert torch.equal(pairs.any(-1), colliding_agents(fut, valid, radius=0.5))
    # Two agents crossing 0.4 m apart; they were hypot(3.4, 3) = 4.53 m apart at the
    # last observation.
    t = torch.linspace(0, 1, 5)[:, None]
    a = torch.cat([t * 4 - 2, torch.zeros_like(t)], 1)
    b = torch.cat([torch.zeros_like(t) + 0.4, t * 4 - 2], 1)
    fut2, ok = torch.stack([a, b])[None], torch.ones(1, 2, 5, dtype=torch.bool)
    last = torch.tensor([[[-3.0, 0.0], [0.4, -3.0]]])
    assert sep.near_miss_pairs(fut2, ok, last, 0.5, min_gap=4.5)[0, 0, 1]
    assert not sep.near_miss_pairs(fut2, ok, last, 0.5, min_gap=4.6)[0, 0, 1]
    assert not sep.near_miss_pairs(fut2, ok, last, 0.3, min_gap=0.0)[0, 0, 1]
