"""Negative log-likelihood of positions under a bivariate Gaussian.

Parameters are ``(mu_x, mu_y, sigma_x, sigma_y, rho)``: the mean in metres, the standard
deviations in metres (> 0, not log-sigmas, not variances) and the correlation in (-1, 1).
NLL is in nats per position and includes the ``log(2 * pi)`` constant, so it is a proper
negative log density (of a density in 1/m^2): it can be negative for sharp predictions.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from cftraj.metrics._checks import mask_or_all, shape_str

__all__ = ["bivariate_gaussian_nll", "masked_mean_nll", "masked_nll_sum"]

# |rho| -> 1 makes the density degenerate (1 - rho^2 -> 0); this keeps the log finite while
# being representable next to 1 in float32 (spacing there is about 6e-8).
RHO_LIMIT = 1.0 - 1e-6

_LOG_2PI = math.log(2.0 * math.pi)


def _check_params(params: Tensor, target: Tensor) -> None:
    if params.ndim < 1 or params.shape[-1] != 5:
        raise ValueError(
            f"params must have shape (..., 5) = (mu_x, mu_y, sigma_x, sigma_y, rho), "
            f"got {shape_str(params)}"
        )
    if target.ndim < 1 or target.shape[-1] != 2:
        raise ValueError(f"target must have shape (..., 2), got {shape_str(target)}")
    if params.shape[:-1] != target.shape[:-1]:
        raise ValueError(
            f"params (..., 5) and target (..., 2) must share leading dims, "
            f"got params {shape_str(params)} and target {shape_str(target)}"
        )
    if not (params.is_floating_point() and target.is_floating_point()):
        raise ValueError(
            f"params and target must be floating, got {params.dtype} and {target.dtype}"
        )


def bivariate_gaussian_nll(params: Tensor, target: Tensor) -> Tensor:
    """Negative log density of ``target`` under ``N(mu, Sigma)``.

    ``-log p = log(2 pi) + log sx + log sy + 0.5 log(1 - rho^2)
    + [(zx - rho zy)^2 / (1 - rho^2) + zy^2] / 2`` with ``z = (target - mu) / sigma``.

    The quadratic form is written as a sum of squares (equal to the textbook
    ``zx^2 + zy^2 - 2 rho zx zy`` over ``1 - rho^2``) so it cannot go negative by
    cancellation when ``|rho|`` is near 1, and ``1 - rho^2`` is taken as
    ``(1 - rho)(1 + rho)`` for the same reason. ``rho`` is clamped to
    ``[-RHO_LIMIT, RHO_LIMIT]``; gradients stay finite for sigmas down to ~1e-4 m.
    Sigmas must be positive: the result is not clamped, so a non-positive sigma gives
    NaN/inf rather than a silently wrong number.

    Args:
        params: ``(..., 5)`` = ``(mu_x, mu_y, sigma_x, sigma_y, rho)``; metres, metres, unitless.
        target: ``(..., 2)`` true positions, metres.

    Returns:
        ``(...)`` NLL, nats.
    """
    _check_params(params, target)
    mu_x, mu_y, sigma_x, sigma_y, rho = params.unbind(-1)
    rho = rho.clamp(-RHO_LIMIT, RHO_LIMIT)
    zx = (target[..., 0] - mu_x) / sigma_x
    zy = (target[..., 1] - mu_y) / sigma_y
    one_minus_rho2 = (1.0 - rho) * (1.0 + rho)
    log_det_half = (
        torch.log(sigma_x) + torch.log(sigma_y) + 0.5 * (torch.log1p(-rho) + torch.log1p(rho))
    )
    quad = ((zx - rho * zy).square() / one_minus_rho2 + zy.square()) / 2.0
    return _LOG_2PI + log_det_half + quad


def masked_nll_sum(
    params: Tensor, target: Tensor, mask: Tensor | None = None, weight: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Sum of :func:`bivariate_gaussian_nll` over valid elements, and how many there were.

    Args:
        params: ``(..., 5)`` Gaussian parameters as in :func:`bivariate_gaussian_nll`.
        target: ``(..., 2)`` true positions, metres.
        mask: ``(...)`` bool, ``True`` where ``target`` is valid; ``None`` means all valid.
        weight: optional non-negative weights, one per leading index (``(N,)`` for
            ``(N, F, 5)`` params): the sum and the count are then weighted sums.

    Returns:
        ``total`` scalar (nats, dtype of ``params``) and ``count`` scalar (int64, or
        the weighted count in ``params``' dtype).
    """
    _check_params(params, target)
    mask = mask_or_all("mask", mask, params.shape[:-1], params)
    # Padding may hold sigma = 0 or NaN; masking only the output would still let NaN
    # gradients through (0 * inf), so invalid inputs are replaced by a harmless N(0, I).
    safe = params.new_tensor([0.0, 0.0, 1.0, 1.0, 0.0])
    params = torch.where(mask[..., None], params, safe)
    target = torch.where(mask[..., None], target, 0.0)
    nll = torch.where(mask, bivariate_gaussian_nll(params, target), 0.0)
    if weight is None:
        return nll.sum(), mask.sum()
    w = weight.reshape(weight.shape + (1,) * (mask.ndim - weight.ndim)).to(nll.dtype)
    return (nll * w).sum(), (mask * w).sum()


def masked_mean_nll(
    params: Tensor, target: Tensor, mask: Tensor | None = None, weight: Tensor | None = None
) -> Tensor:
    """(Weighted) mean of :func:`bivariate_gaussian_nll` over valid elements.

    Shapes as in :func:`masked_nll_sum`. Returns a scalar, nats; NaN if nothing is valid.
    """
    total, count = masked_nll_sum(params, target, mask, weight)
    return total / count
