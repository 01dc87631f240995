"""Random rotation of whole windows, the data augmentation the baselines share.

Every model here works on positions relative to each row's last observed point, so a
translation changes nothing; a rotation does (the encoders see the scene's axes).
Rotating each window by a random angle during training teaches the network that walking
east and walking north are the same problem, which ETH/UCY's five small scenes (each
with its own dominant directions) cannot teach on their own.

A model rotates its input batch, predicts, and rotates its predictions back with
:func:`rotate_output`: the loss is then computed against the original targets, which
for L2 and Gaussian NLL is exactly the loss on the rotated window (both are invariant
under rotating prediction and target together).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.models.components import rotate_gaussian, rotate_points
from cftraj.models.learned import ModelOutput

__all__ = [
    "random_angles",
    "rotate_batch",
    "rotate_gaussian",
    "rotate_output",
    "rotate_points",
    "with_random_rotation",
]


def random_angles(batch: SceneBatch, generator: torch.Generator | None = None) -> Tensor:
    """``(B,)`` angles in radians, uniform in ``[0, 2 pi)``, one per window."""
    u = torch.rand(batch.num_windows, generator=generator, device=batch.hist.device)
    return u * (2.0 * math.pi)


def _row_cos_sin(batch: SceneBatch, angles: Tensor) -> tuple[Tensor, Tensor]:
    a = angles[batch.window]
    return torch.cos(a), torch.sin(a)


def rotate_batch(batch: SceneBatch, angles: Tensor) -> SceneBatch:
    """The batch with every window ``b`` rotated by ``angles[b]`` about the origin.

    Positions, velocities and targets rotate; masks, extras (grid cells, maneuver
    labels are relative to the road or the agent and do not change) and the rest are
    shared with the input.
    """
    cos, sin = _row_cos_sin(batch, angles)
    return replace(
        batch,
        hist=rotate_points(batch.hist, cos, sin),
        hist_vel=rotate_points(batch.hist_vel, cos, sin),
        fut=rotate_points(batch.fut, cos, sin),
    )


def rotate_output(out: ModelOutput, batch: SceneBatch, angles: Tensor) -> ModelOutput:
    """Rotate a model's absolute predictions by ``angles`` (``(B,)``, per window).

    ``mean``, ``gaussian`` and ``samples`` rotate; ``aux`` is left as it is.
    """
    cos, sin = _row_cos_sin(batch, angles)
    return ModelOutput(
        mean=None if out.mean is None else rotate_points(out.mean, cos, sin),
        gaussian=None if out.gaussian is None else rotate_gaussian(out.gaussian, cos, sin),
        samples=None if out.samples is None else rotate_points(out.samples, cos, sin),
        aux=out.aux,
    )


def with_random_rotation(
    predict: Callable[[SceneBatch], ModelOutput], batch: SceneBatch
) -> ModelOutput:
    """``predict`` on a randomly rotated copy of ``batch``, predictions rotated back."""
    angles = random_angles(batch)
    out = predict(rotate_batch(batch, angles))
    return rotate_output(out, batch, -angles)
