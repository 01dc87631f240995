"""Point losses on predicted means against numpy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cftraj.config import ConfigError
from cftraj.data.grid import GridSpec
from cftraj.data.windows import WindowSpec
from cftraj.losses import (
    kl_diag_gaussians,
    masked_mean_distance,
    masked_mean_sq_error,
    window_weights,
)
from cftraj.metrics.nll import masked_mean_nll
from cftraj.models import build_model
from cftraj.models.learned import ModelContext
from tests.models.components._batches import random_batch


def _case() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    pred = torch.randn(5, 4, 2, generator=gen)
    gt = torch.randn(5, 4, 2, generator=gen)
    mask = torch.rand(5, 4, generator=gen) > 0.3
    return pred, gt, mask


def test_mean_distance_and_squared_error_match_numpy() -> None:
    pred, gt, mask = _case()
    p, g, m = pred.numpy(), gt.numpy(), mask.numpy()
    d = np.sqrt(((p - g) ** 2).sum(-1))
    assert masked_mean_distance(pred, gt, mask).item() == pytest.approx(d[m].mean(), rel=1e-6)
    assert masked_mean_sq_error(pred, gt, mask).item() == pytest.approx((d**2)[m].mean(), rel=1e-6)


def test_mean_distance_hand_worked_and_empty_mask() -> None:
    pred = torch.tensor([[[3.0, 4.0], [0.0, 0.0]]])
    gt = torch.zeros(1, 2, 2)
    both = torch.tensor([[True, True]])
    assert masked_mean_distance(pred, gt, both).item() == pytest.approx(2.5)
    assert masked_mean_distance(pred, gt, torch.zeros(1, 2, dtype=torch.bool)).item() == 0.0


def test_mean_distance_gradient_is_finite_at_zero_distance_and_outside_the_mask() -> None:
    pred = torch.tensor([[[1.0, 1.0], [5.0, float("inf")]]], requires_grad=True)
    gt = torch.tensor([[[1.0, 1.0], [0.0, 0.0]]])
    mask = torch.tensor([[True, False]])
    loss = masked_mean_distance(pred, gt, mask)
    (grad,) = torch.autograd.grad(loss, pred)
    assert loss.item() == 0.0
    assert torch.equal(grad, torch.zeros_like(grad))


CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 3, 2.0))


@pytest.mark.parametrize(
    ("name", "cfg"),
    [
        ("v-lstm", {}),
        ("s-lstm", {}),
        ("cs-lstm", {}),
        ("cs-lstm", {"use_maneuvers": True}),
        ("cf-lstm", {"hidden_dim": 16, "matching": "none"}),
        ("vae", {}),
    ],
)
def test_family_adds_weighted_point_losses_to_its_loss(name: str, cfg: dict) -> None:
    torch.manual_seed(0)
    batch = random_batch(4, [3, 2])
    plain = build_model(name, cfg, CTX)
    weighted = build_model(name, {**cfg, "mse_weight": 0.5, "ade_weight": 2.0}, CTX)
    weighted.load_state_dict(plain.state_dict())
    torch.manual_seed(1)  # the same posterior draw for the VAE in both passes
    base = plain.loss(batch, plain(batch))
    torch.manual_seed(1)
    out = weighted(batch)
    losses = weighted.loss(batch, out)
    assert out.mean is not None
    dist = (out.mean - batch.fut).norm(dim=-1)[batch.fut_valid]
    torch.testing.assert_close(losses["dist"], dist.mean())
    torch.testing.assert_close(losses["mse"], dist.square().mean())
    torch.testing.assert_close(
        losses["loss"], base["loss"] + 0.5 * dist.square().mean() + 2.0 * dist.mean()
    )


def test_negative_point_weights_are_refused() -> None:
    with pytest.raises(ConfigError, match="ade_weight must be >= 0"):
        build_model("v-lstm", {"ade_weight": -1.0}, CTX)


def test_window_weights_hand_worked() -> None:
    # Windows 0, 0, 1 with 2 + 1 and 3 valid steps; an empty window 2 is fine too.
    mask = torch.tensor([[True, True, False], [False, True, False], [True, True, True]])
    w = window_weights(mask, torch.tensor([0, 0, 1]), 3)
    torch.testing.assert_close(w, torch.tensor([1 / 3, 1 / 3, 1 / 3]))
    w = window_weights(mask, torch.tensor([0, 1, 1]), 2)
    torch.testing.assert_close(w, torch.tensor([1 / 2, 1 / 4, 1 / 4]))


def test_window_balanced_losses_are_the_mean_of_the_windows_means() -> None:
    pred, gt, mask = _case()
    window = torch.tensor([0, 0, 1, 1, 1])
    w = window_weights(mask, window, 2)
    params = torch.cat([pred, torch.full_like(pred, 0.7), torch.zeros(5, 4, 1)], dim=-1)
    d = np.sqrt(((pred - gt) ** 2).sum(-1).numpy())
    m = mask.numpy()
    for fn, per_window in (
        (masked_mean_distance, [d[:2][m[:2]].mean(), d[2:][m[2:]].mean()]),
        (masked_mean_sq_error, [(d[:2] ** 2)[m[:2]].mean(), (d[2:] ** 2)[m[2:]].mean()]),
    ):
        assert fn(pred, gt, mask, w).item() == pytest.approx(np.mean(per_window), rel=1e-6)
        assert fn(pred, gt, mask, torch.ones(5)).item() == pytest.approx(
            fn(pred, gt, mask).item(), rel=1e-6
        )
    halves = [masked_mean_nll(params[s], gt[s], mask[s]) for s in (slice(0, 2), slice(2, 5))]
    torch.testing.assert_close(masked_mean_nll(params, gt, mask, w), torch.stack(halves).mean())


@pytest.mark.parametrize("name", ["v-lstm", "cs-lstm", "vae"])
def test_balance_windows_averages_the_windows_losses(name: str) -> None:
    torch.manual_seed(0)
    batch = random_batch(5, [4, 1])
    batch.fut_valid[0, 1:] = False  # windows of unequal valid counts: 10 and 3 steps
    plain = build_model(name, {"ade_weight": 2.0}, CTX)
    balanced = build_model(name, {"ade_weight": 2.0, "balance": "windows"}, CTX)
    balanced.load_state_dict(plain.state_dict())
    torch.manual_seed(1)
    out = balanced(batch)
    losses = balanced.loss(batch, out)
    assert out.gaussian is not None and out.mean is not None
    recon = "recon" if name == "vae" else "nll"
    per_window = []
    for lo, hi in ((0, 4), (4, 5)):
        s = slice(lo, hi)
        nll = masked_mean_nll(out.gaussian[s], batch.fut[s], batch.fut_valid[s])
        dist = (out.mean[s] - batch.fut[s]).norm(dim=-1)[batch.fut_valid[s]].mean()
        per_window.append((nll, dist))
    torch.testing.assert_close(losses[recon], (per_window[0][0] + per_window[1][0]) / 2)
    torch.testing.assert_close(losses["dist"], (per_window[0][1] + per_window[1][1]) / 2)
    if name == "vae":
        kl = kl_diag_gaussians(out.aux["mu_q"], out.aux["var_q"], out.aux["mu_p"], out.aux["var_p"])
        torch.testing.assert_close(losses["kl"], (kl[:4].mean() + kl[4]) / 2 / 3)
    torch.manual_seed(1)
    rows = plain.loss(batch, plain(batch))
    assert not torch.isclose(rows[recon], losses[recon])  # the two weightings differ here
