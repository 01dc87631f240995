"""Bivariate Gaussian NLL against scipy, and its numerical behaviour at the extremes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal

from cftraj.metrics import bivariate_gaussian_nll, masked_mean_nll, masked_nll_sum
from cftraj.metrics.nll import RHO_LIMIT


def _scipy_nll(p: np.ndarray, x: np.ndarray) -> float:
    mx, my, sx, sy, rho = p
    cov = [[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]]
    return -float(multivariate_normal(mean=[mx, my], cov=cov).logpdf(x))


def _random_params(rng: np.random.Generator, n: int, rho_max: float = 0.95) -> np.ndarray:
    return np.stack(
        [
            rng.normal(size=n) * 2,
            rng.normal(size=n) * 2,
            rng.uniform(0.05, 3.0, size=n),
            rng.uniform(0.05, 3.0, size=n),
            rng.uniform(-rho_max, rho_max, size=n),
        ],
        axis=-1,
    )


@pytest.mark.parametrize("rho_max", [0.95, 0.9999])
def test_matches_scipy_logpdf(rho_max):
    rng = np.random.default_rng(7)
    params = _random_params(rng, 200, rho_max)
    target = params[:, :2] + rng.normal(size=(200, 2)) * params[:, 2:4]
    expected = [_scipy_nll(p, x) for p, x in zip(params, target, strict=True)]
    got = bivariate_gaussian_nll(torch.from_numpy(params), torch.from_numpy(target))
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-9, atol=1e-9)


def test_hand_worked_standard_normal():
    # N(0, I) at (1, 0): log(2 pi) + 1/2.
    params = torch.tensor([0.0, 0.0, 1.0, 1.0, 0.0], dtype=torch.float64)
    target = torch.tensor([1.0, 0.0], dtype=torch.float64)
    assert bivariate_gaussian_nll(params, target).item() == pytest.approx(
        math.log(2 * math.pi) + 0.5
    )


def test_leading_dims_are_kept():
    rng = np.random.default_rng(1)
    params = torch.from_numpy(_random_params(rng, 24).reshape(2, 3, 4, 5))
    target = torch.from_numpy(rng.normal(size=(2, 3, 4, 2)))
    got = bivariate_gaussian_nll(params, target)
    assert got.shape == (2, 3, 4)
    flat = bivariate_gaussian_nll(params.reshape(-1, 5), target.reshape(-1, 2))
    torch.testing.assert_close(got.reshape(-1), flat)


def test_rho_is_clamped():
    target = torch.tensor([0.3, -0.2])
    at_limit = bivariate_gaussian_nll(torch.tensor([0.0, 0.0, 1.0, 1.0, RHO_LIMIT]), target)
    beyond = bivariate_gaussian_nll(torch.tensor([0.0, 0.0, 1.0, 1.0, 1.0]), target)
    assert torch.isfinite(beyond)
    torch.testing.assert_close(beyond, at_limit)


@pytest.mark.parametrize("rho", [-1.0, -(1 - 1e-7), 0.0, 1 - 1e-7, 1.0])
@pytest.mark.parametrize("offset", [0.0, 1e-3, 10.0])
def test_gradients_finite_at_extremes_float32(rho, offset):
    params = torch.tensor([[0.0, 0.0, 1e-4, 1e-4, rho], [1.0, -2.0, 1e-4, 5.0, rho]])
    params.requires_grad_(True)
    target = params.detach()[:, :2] + torch.tensor([offset, -offset])
    nll = bivariate_gaussian_nll(params, target)
    assert torch.isfinite(nll).all()
    nll.sum().backward()
    assert params.grad is not None
    assert torch.isfinite(params.grad).all()


def test_masked_mean_ignores_padding_and_its_gradient():
    rng = np.random.default_rng(3)
    params = torch.from_numpy(_random_params(rng, 6).reshape(2, 3, 5))
    target = torch.from_numpy(rng.normal(size=(2, 3, 2)))
    mask = torch.tensor([[True, False, True], [False, True, True]])
    # Padding typical of a collate: zero sigmas and NaN targets.
    params = params.clone()
    params[~mask] = 0.0
    target = target.clone()
    target[~mask] = math.nan
    params.requires_grad_(True)

    got = masked_mean_nll(params, target, mask)
    valid_params = params.detach()[mask].numpy()
    valid_target = target[mask].numpy()
    expected = np.mean([_scipy_nll(p, x) for p, x in zip(valid_params, valid_target, strict=True)])
    assert got.item() == pytest.approx(expected, rel=1e-10)
    got.backward()
    assert params.grad is not None
    assert torch.isfinite(params.grad).all()
    assert (params.grad[~mask] == 0).all()

    total, count = masked_nll_sum(params.detach(), target, mask)
    assert count.item() == 4
    assert total.item() == pytest.approx(4 * expected, rel=1e-10)


def test_masked_mean_none_and_empty():
    rng = np.random.default_rng(4)
    params = torch.from_numpy(_random_params(rng, 5))
    target = torch.from_numpy(rng.normal(size=(5, 2)))
    expected = bivariate_gaussian_nll(params, target).mean()
    torch.testing.assert_close(masked_mean_nll(params, target), expected)
    assert torch.isnan(masked_mean_nll(params, target, torch.zeros(5, dtype=torch.bool)))


def test_shape_errors():
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        bivariate_gaussian_nll(torch.ones(4, 4), torch.zeros(4, 2))
    with pytest.raises(ValueError, match=r"\(4, 5\).*\(3, 2\)"):
        bivariate_gaussian_nll(torch.ones(4, 5), torch.zeros(3, 2))
    with pytest.raises(ValueError, match=r"\(4,\).*\(3,\)"):
        masked_mean_nll(torch.ones(4, 5), torch.zeros(4, 2), torch.ones(3, dtype=torch.bool))
