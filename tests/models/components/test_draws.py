"""Standard normal draws for K samples: independent or a shifted Sobol set."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.stats import norm

from cftraj.models.components import normal_draws


def test_each_sobol_draw_is_standard_normal() -> None:
    z = normal_draws(40_000, 8, torch.Generator().manual_seed(0), "sobol")
    assert z.shape == (40_000, 8, 2) and z.dtype == torch.float32
    for j in range(8):  # the j-th draw of a row, over rows: N(0, I)
        x = z[:, j].numpy()
        np.testing.assert_allclose(x.mean(0), 0.0, atol=0.025)
        np.testing.assert_allclose(np.cov(x.T), np.eye(2), atol=0.03)
        # and Gaussian, not only of unit variance: its quartiles
        np.testing.assert_allclose(
            np.quantile(x[:, 0], [0.25, 0.75]), norm.ppf([0.25, 0.75]), atol=0.03
        )


def test_a_rows_sobol_draws_are_stratified() -> None:
    k = 16
    z = normal_draws(500, k, torch.Generator().manual_seed(1), "sobol")
    u = np.sort(norm.cdf(z.numpy()), axis=1)  # (rows, k, 2) back to uniforms
    gaps = np.diff(np.concatenate([u, u[:, :1] + 1.0], axis=1), axis=1)  # circular gaps
    assert gaps.max() <= 2.0 / k + 1e-6  # one point in every 1/k of each axis, shifted
    iid = np.sort(norm.cdf(normal_draws(500, k, torch.Generator().manual_seed(1)).numpy()), axis=1)
    iid_gaps = np.diff(np.concatenate([iid, iid[:, :1] + 1.0], axis=1), axis=1)
    assert iid_gaps.max(axis=1).mean() > 2.5 / k  # independent draws leave holes


def test_sobol_draws_cover_better_for_best_of_k() -> None:
    gen = torch.Generator().manual_seed(2)
    target = torch.randn(20_000, 1, 2, generator=gen)
    best = {
        kind: (normal_draws(20_000, 20, gen, kind) - target).norm(dim=-1).min(1).values.mean()
        for kind in ("iid", "sobol")
    }
    assert best["sobol"] < 0.93 * best["iid"]


def test_draws_of_any_width() -> None:
    z = normal_draws(3000, 16, torch.Generator().manual_seed(4), "sobol", dim=7)
    assert z.shape == (3000, 16, 7)
    np.testing.assert_allclose(np.cov(z[:, 5].numpy().T), np.eye(7), atol=0.08)
    u = np.sort(norm.cdf(z.numpy()), axis=1)
    gaps = np.diff(np.concatenate([u, u[:, :1] + 1.0], axis=1), axis=1)
    assert gaps.max() <= 2.0 / 16 + 1e-6  # stratified on every axis
    assert normal_draws(2, 3, dim=7).shape == (2, 3, 7)


def test_unknown_draws_are_refused() -> None:
    with pytest.raises(ValueError, match="iid, sobol"):
        normal_draws(2, 3, kind="halton")
