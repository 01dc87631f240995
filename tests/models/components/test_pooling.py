"""Social pooling: feature sizes, permutation invariance, hand-worked sums."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cftraj.models.components import (
    GridSpec,
    NoPooling,
    SocialConvPooling,
    SocialPooling,
    build_pooling,
    grid_pairs,
)
from cftraj.models.components.pooling import Pooling
from tests.models.components._batches import batch_from_rows, random_batch, two_point_history


def _lane_batch():
    last = np.zeros((7, 2))
    cells = torch.tensor([-1, 0, 5, 19 + 13, 38, -1, 12])  # window 0: 5 rows, window 1: 2
    return batch_from_rows(two_point_history(last, last), [5, 2], extras={"grid_cell": cells})


def test_social_conv_on_lane_grid_gives_80_features() -> None:
    torch.manual_seed(0)
    batch = _lane_batch()
    pool = build_pooling("social-conv", 16, GridSpec.lane())
    assert isinstance(pool, SocialConvPooling) and pool.out_dim == 80
    assert SocialConvPooling().out_dim == 80
    out = pool(torch.randn(7, 16), batch, grid_pairs(batch, GridSpec.lane()))
    assert out.shape == (7, 80)


def test_social_conv_sizes_other_grids() -> None:
    for grid in [(5, 3), (6, 4), (9, 5)]:
        pool = SocialConvPooling(4, grid, conv1=8, conv2=3)
        assert pool.net(torch.zeros(2, 4, *grid)).shape == (2, pool.out_dim)
    with pytest.raises(ValueError, match="at least 5 x 3"):
        SocialConvPooling(4, (4, 3))


def _permute_within_windows(batch, seed: int) -> torch.Tensor:
    """A row permutation that keeps rows grouped by window (new row k = old perm[k])."""
    g = torch.Generator().manual_seed(seed)
    key = batch.window.double() + torch.rand(batch.num_rows, generator=g, dtype=torch.float64)
    return torch.argsort(key)


@pytest.mark.parametrize("kind", ["social-conv", "social"])
def test_pooling_invariant_to_neighbour_order(kind: str) -> None:
    torch.manual_seed(0)
    spec = GridSpec.metric(13, 3, 2.0)
    batch = random_batch(seed=11, counts=[6, 9, 4])
    hidden = torch.randn(batch.num_rows, 8)
    pool = build_pooling(kind, 8, spec).eval()
    out = pool(hidden, batch, grid_pairs(batch, spec))
    assert grid_pairs(batch, spec).focal.numel() > 10

    perm = _permute_within_windows(batch, seed=1)
    assert not torch.equal(perm, torch.arange(batch.num_rows))
    shuffled = batch_from_rows(batch.hist[perm].numpy(), [6, 9, 4], batch.hist_valid[perm].numpy())
    out_perm = pool(hidden[perm], shuffled, grid_pairs(shuffled, spec))
    torch.testing.assert_close(out_perm, out[perm], rtol=1e-5, atol=1e-6)


def test_social_pooling_sums_cell_members() -> None:
    # 2 x 2 cells of 2 m around row 0 (heading +x): lon, lat in [-2, 2).
    last = np.array([[0.0, 0.0], [0.5, 0.5], [0.2, 0.8], [-0.5, 0.5]])
    prev = last - [1.0, 0.0]
    batch = batch_from_rows(two_point_history(last, prev), [4])
    spec = GridSpec.metric(2, 2, 2.0)
    hidden = torch.tensor([[0.0, 0, 0], [1, 2, 3], [10, 20, 30], [100, 0, 0]])
    pool = SocialPooling(3, spec.shape, out_dim=12)
    with torch.no_grad():  # identity embedding: the output is the flattened social tensor
        pool.embed.weight.copy_(torch.eye(12))
        pool.embed.bias.zero_()
    out = pool(hidden, batch, grid_pairs(batch, spec))
    # Rows 1 and 2 at lon >= 0, lat >= 0: cell (lon 1, lat 1) = 3; row 3 at lon < 0: cell 2.
    expected = torch.tensor([0, 0, 0, 0, 0, 0, 100, 0, 0, 11, 22, 33], dtype=torch.float32)
    torch.testing.assert_close(out[0], expected)


def test_build_pooling_none_and_errors() -> None:
    batch = _lane_batch()
    pool = build_pooling("none", 16, GridSpec.lane())
    assert isinstance(pool, NoPooling) and isinstance(pool, Pooling) and pool.out_dim == 0
    assert pool(torch.randn(7, 16), batch, grid_pairs(batch, GridSpec.lane())).shape == (7, 0)
    assert build_pooling("social", 16, GridSpec.lane(), out_dim=32).out_dim == 32
    with pytest.raises(ValueError, match="unknown pooling"):
        build_pooling("max", 16, GridSpec.lane())  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        build_pooling("social-conv", 16, GridSpec.lane(), conv3=4)


def test_social_pooling_cell_dim_factors_the_embedding() -> None:
    # With a bias-free projection P, pooling projected encodings through W' equals the
    # plain module whose per-cell weights are W'_cell @ P: the factorisation the
    # docstring states, built here by hand.
    torch.manual_seed(0)
    spec = GridSpec.metric(13, 3, 2.0)
    batch = random_batch(seed=11, counts=[6, 9, 4])
    pairs = grid_pairs(batch, spec)
    assert pairs.focal.numel() > 10
    d, c, out, cells = 6, 2, 9, 39
    small = SocialPooling(d, spec.shape, out_dim=out, cell_dim=c)
    plain = SocialPooling(d, spec.shape, out_dim=out)
    assert small.embed.in_features == cells * c and plain.embed.in_features == cells * d
    with torch.no_grad():
        small.cell_proj.bias.zero_()
        proj = small.cell_proj.weight  # (c, d)
        per_cell = small.embed.weight.view(out, cells, c)
        plain.embed.weight.copy_(torch.einsum("okc,cd->okd", per_cell, proj).reshape(out, -1))
        plain.embed.bias.copy_(small.embed.bias)
    hidden = torch.randn(batch.num_rows, d)
    torch.testing.assert_close(small(hidden, batch, pairs), plain(hidden, batch, pairs))
    n_weights = sum(p.numel() for p in small.parameters())
    assert n_weights == cells * c * out + out + d * c + c


def test_social_pooling_dropout_only_in_training() -> None:
    torch.manual_seed(0)
    spec = GridSpec.metric(13, 3, 2.0)
    batch = random_batch(seed=11, counts=[6, 9, 4])
    pairs = grid_pairs(batch, spec)
    hidden = torch.randn(batch.num_rows, 4)
    plain = SocialPooling(4, spec.shape, out_dim=8)
    dropped = SocialPooling(4, spec.shape, out_dim=8, dropout=0.5)
    dropped.load_state_dict(plain.state_dict())  # dropout adds no weights
    dropped.eval()
    torch.testing.assert_close(dropped(hidden, batch, pairs), plain(hidden, batch, pairs))
    dropped.train()
    assert not torch.allclose(dropped(hidden, batch, pairs), plain(hidden, batch, pairs))
    with pytest.raises(ValueError, match="dropout"):
        SocialPooling(4, spec.shape, dropout=1.0)
    with pytest.raises(ValueError, match="cell_dim"):
        SocialPooling(4, spec.shape, cell_dim=0)


def test_social_pooling_detach_and_normalize() -> None:
    torch.manual_seed(0)
    spec = GridSpec.metric(13, 3, 2.0)
    batch = random_batch(seed=11, counts=[6, 9, 4])
    pairs = grid_pairs(batch, spec)
    plain = SocialPooling(4, spec.shape, out_dim=8)
    hidden = torch.randn(batch.num_rows, 4, requires_grad=True)
    plain(hidden, batch, pairs).sum().backward()
    assert hidden.grad is not None and hidden.grad.abs().sum() > 0
    # Detached: the same output, and no gradient reaches the encodings.
    detached = SocialPooling(4, spec.shape, out_dim=8, detach=True)
    detached.load_state_dict(plain.state_dict())
    hidden2 = hidden.detach().clone().requires_grad_(True)
    out = detached(hidden2, batch, pairs)
    torch.testing.assert_close(out, plain(hidden2, batch, pairs))
    out.sum().backward()
    assert hidden2.grad is None
    assert detached.embed.weight.grad is not None
    # Normalised: each encoding is pooled as (h - mean(h)) / std(h), so scaling and
    # shifting an encoding changes nothing.
    normed = SocialPooling(4, spec.shape, out_dim=8, normalize=True)
    h = torch.randn(batch.num_rows, 4)
    torch.testing.assert_close(
        normed(h, batch, pairs), normed(3.0 * h + 0.5, batch, pairs), rtol=1e-4, atol=1e-5
    )
    ref = (h - h.mean(1, keepdim=True)) / torch.sqrt(h.var(1, unbiased=False, keepdim=True) + 1e-5)
    plain_n = SocialPooling(4, spec.shape, out_dim=8)
    plain_n.load_state_dict(normed.state_dict())
    torch.testing.assert_close(normed(h, batch, pairs), plain_n(ref, batch, pairs))
