"""Streaming metrics: several updates (or merged replicas) equal one pass of the pure function."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torchmetrics.utilities.data import dim_zero_sum

from cftraj.metrics import (
    ADE,
    FDE,
    CollisionRate,
    GaussianNLL,
    MinADE,
    MinFDE,
    RMSEPerStep,
    ade,
    fde,
    masked_mean_nll,
    min_ade,
    min_fde,
    rmse_per_step,
)

N_STEPS = 6
BATCH_SIZES = (5, 1, 8, 3)


def _batches(seed: int, k: int | None = None):
    """Float32 batches of different sizes with random masks (some agents fully invalid)."""
    gen = torch.Generator().manual_seed(seed)
    out = []
    for n in BATCH_SIZES:
        gt = torch.randn(n, N_STEPS, 2, generator=gen) * 3
        shape = (n, N_STEPS, 2) if k is None else (n, k, N_STEPS, 2)
        noise = torch.randn(shape, generator=gen)
        pred = (gt if k is None else gt[:, None]) + noise
        mask = torch.rand(n, N_STEPS, generator=gen) < 0.7
        mask[0, :] = False
        out.append((pred, gt, mask))
    return out


def _concat(batches):
    return [torch.cat(parts) for parts in zip(*batches, strict=True)]


def _as64(x: torch.Tensor) -> torch.Tensor:
    return x.to(torch.float64)


@pytest.mark.parametrize(
    ("metric_cls", "fn", "k"),
    [(ADE, ade, None), (FDE, fde, None), (MinADE, min_ade, 3), (MinFDE, min_fde, 3)],
)
def test_accumulated_equals_one_shot(metric_cls, fn, k):
    batches = _batches(0, k)
    metric = metric_cls()
    for pred, gt, mask in batches:
        metric.update(pred, gt, mask)
    pred, gt, mask = _concat(batches)
    expected = fn(_as64(pred), _as64(gt), mask)
    assert metric.compute().item() == pytest.approx(expected.item(), rel=1e-6)
    # Batches of different sizes must be weighted by agents, not averaged per batch.
    per_batch = np.nanmean([fn(*b).item() for b in batches])
    assert abs(per_batch - expected.item()) > 1e-3


def test_rmse_per_step_accumulates():
    batches = _batches(1)
    metric = RMSEPerStep(N_STEPS)
    for pred, gt, mask in batches:
        metric.update(pred, gt, mask)
    pred, gt, mask = _concat(batches)
    expected = rmse_per_step(_as64(pred), _as64(gt), mask)
    torch.testing.assert_close(metric.compute(), expected, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match=r"\(5, 6, 2\)"):
        RMSEPerStep(4).update(*batches[0])


def test_gaussian_nll_accumulates():
    gen = torch.Generator().manual_seed(2)
    metric = GaussianNLL()
    parts = []
    for n in BATCH_SIZES:
        mu = torch.randn(n, N_STEPS, 2, generator=gen)
        sigma = torch.rand(n, N_STEPS, 2, generator=gen) + 0.1
        rho = torch.rand(n, N_STEPS, 1, generator=gen) * 1.8 - 0.9
        params = torch.cat([mu, sigma, rho], -1)
        target = mu + torch.randn(n, N_STEPS, 2, generator=gen) * sigma
        mask = torch.rand(n, N_STEPS, generator=gen) < 0.7
        metric.update(params, target, mask)
        parts.append((params, target, mask))
    params, target, mask = _concat(parts)
    expected = masked_mean_nll(_as64(params), _as64(target), mask)
    assert metric.compute().item() == pytest.approx(expected.item(), rel=1e-6)


def test_collision_rate_accumulates():
    gen = torch.Generator().manual_seed(3)
    metric = CollisionRate()
    n_colliding = n_focal = 0
    for n in BATCH_SIZES:
        colliding = torch.rand(2, n, generator=gen) < 0.3
        focal = torch.rand(2, n, generator=gen) < 0.6
        metric.update(colliding, focal)
        n_colliding += int((colliding & focal).sum())
        n_focal += int(focal.sum())
    assert metric.compute().item() == pytest.approx(n_colliding / n_focal)


def test_merged_replicas_equal_single_pass():
    # merge_state applies each state's dist_reduce_fx, as a multi-process sync would.
    batches = _batches(4)
    replicas = [ADE(), ADE()]
    single = ADE()
    rmse_replicas = [RMSEPerStep(N_STEPS), RMSEPerStep(N_STEPS)]
    rmse_single = RMSEPerStep(N_STEPS)
    for i, (pred, gt, mask) in enumerate(batches):
        replicas[i % 2].update(pred, gt, mask)
        single.update(pred, gt, mask)
        rmse_replicas[i % 2].update(pred, gt, mask)
        rmse_single.update(pred, gt, mask)
    replicas[0].merge_state(replicas[1])
    rmse_replicas[0].merge_state(rmse_replicas[1])
    torch.testing.assert_close(replicas[0].compute(), single.compute())
    torch.testing.assert_close(rmse_replicas[0].compute(), rmse_single.compute())


@pytest.mark.parametrize(
    "metric", [ADE(), FDE(), MinADE(), MinFDE(), GaussianNLL(), CollisionRate(), RMSEPerStep(3)]
)
def test_every_state_is_summed_across_processes(metric):
    # torchmetrics keeps each state's dist_reduce_fx here (private, but the only handle).
    assert metric._reductions
    assert all(fx is dim_zero_sum for fx in metric._reductions.values())


def test_empty_is_nan_and_reset_clears():
    metric = ADE()
    pred = torch.zeros(2, N_STEPS, 2)
    metric.update(pred, pred, torch.zeros(2, N_STEPS, dtype=torch.bool))
    assert math.isnan(metric.compute().item())
    metric.reset()
    metric.update(pred, pred + torch.tensor([3.0, 4.0]))
    assert metric.compute().item() == pytest.approx(5.0)
