"""Point losses on predicted means, added to the Gaussian NLL where a model asks."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["masked_mean_distance", "masked_mean_sq_error"]


def masked_mean_sq_error(pred: Tensor, gt: Tensor, mask: Tensor) -> Tensor:
    """Mean squared distance over valid steps (its minimiser is the conditional mean).

    Args:
        pred: ``(N, F, 2)`` metres.
        gt: ``(N, F, 2)`` metres.
        mask: ``(N, F)`` bool.

    Returns:
        Scalar, square metres (0 if nothing is valid).
    """
    sq = torch.where(mask, (pred - gt).square().sum(-1), 0.0)
    return sq.sum() / mask.sum().clamp_min(1)


def masked_mean_distance(pred: Tensor, gt: Tensor, mask: Tensor) -> Tensor:
    """Mean Euclidean distance over valid steps: the ADE as a loss (its minimiser is
    the spatial median, the point ADE rewards).  The gradient at a distance of exactly
    zero is zero, not NaN.

    Args:
        pred: ``(N, F, 2)`` metres.
        gt: ``(N, F, 2)`` metres.
        mask: ``(N, F)`` bool.

    Returns:
        Scalar, metres (0 if nothing is valid).
    """
    diff = torch.where(mask[..., None], pred - gt, 0.0)
    dist = torch.linalg.vector_norm(diff, dim=-1)
    return dist.sum() / mask.sum().clamp_min(1)
