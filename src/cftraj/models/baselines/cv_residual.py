"""Predicting corrections to constant velocity instead of whole futures (an option).

With ``cv_residual`` a model's decoded means are offsets from the constant-velocity
extrapolation (:class:`~cftraj.models.cv.ConstantVelocity`) rather than from the last
observed position: the network starts from a prior that is already hard to beat on
pedestrians (CV's ETH/UCY ADE, 0.52 m, is lower than most published LSTM baselines')
and only has to learn how agents deviate from it.  Sigmas and correlations are
unchanged, so likelihoods stay those of the same Gaussians.
"""

from __future__ import annotations

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.models.components import last_position
from cftraj.models.cv import ConstantVelocity
from cftraj.models.learned import ModelOutput

__all__ = ["cv_offsets", "shift_by_cv"]


def cv_offsets(batch: SceneBatch) -> Tensor:
    """``(N, F, 2)`` constant-velocity future relative to each row's last position
    (metres); zero for rows without a previous observed point."""
    cv = ConstantVelocity().predict(batch).mean
    return cv - last_position(batch)[:, None, :]


def shift_by_cv(out: ModelOutput, batch: SceneBatch) -> ModelOutput:
    """``out`` with the CV offsets added to ``mean``, the Gaussians' means and every
    sample; ``aux`` untouched."""
    offset = cv_offsets(batch)

    def shift_gaussian(g: Tensor) -> Tensor:
        return torch.cat([g[..., :2] + offset.to(g.dtype), g[..., 2:]], dim=-1)

    return ModelOutput(
        mean=None if out.mean is None else out.mean + offset,
        gaussian=None if out.gaussian is None else shift_gaussian(out.gaussian),
        samples=None if out.samples is None else out.samples + offset[:, None],
        aux=out.aux,
    )
