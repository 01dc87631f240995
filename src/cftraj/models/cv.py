"""Constant velocity: extrapolate the last observed displacement per step."""

from __future__ import annotations

import torch

from cftraj.data.batch import SceneBatch
from cftraj.models.base import Prediction, Predictor, register_predictor


@register_predictor("cv")
class ConstantVelocity(Predictor):
    """``p[H-1] + k * (p[H-1] - p[H-2])`` for k = 1..F.

    An agent whose previous point is missing (it appeared at the current frame) is
    predicted standing still: there is no displacement to extrapolate.
    """

    def predict(self, batch: SceneBatch) -> Prediction:
        last = batch.hist[:, -1]
        if batch.hist.shape[1] >= 2:
            both = batch.hist_valid[:, -1] & batch.hist_valid[:, -2]
            step = torch.where(both[:, None], last - batch.hist[:, -2], torch.zeros_like(last))
        else:
            step = torch.zeros_like(last)
        k = torch.arange(1, batch.fut.shape[1] + 1, dtype=last.dtype, device=last.device)
        return Prediction(mean=last[:, None, :] + k[None, :, None] * step[:, None, :])
