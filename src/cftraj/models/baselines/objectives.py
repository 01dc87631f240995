"""Training objectives the baselines share beyond the family's Gaussian NLL."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["masked_mean_sq_error"]


def masked_mean_sq_error(pred: Tensor, gt: Tensor, mask: Tensor) -> Tensor:
    """Mean squared distance over valid steps.

    Args:
        pred: ``(N, F, 2)`` metres.
        gt: ``(N, F, 2)`` metres.
        mask: ``(N, F)`` bool.

    Returns:
        Scalar, square metres (0 if nothing is valid).
    """
    sq = torch.where(mask, (pred - gt).square().sum(-1), 0.0)
    return sq.sum() / mask.sum().clamp_min(1)
