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
from cftraj.models.components import RHO_SCALE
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


def rotate_points(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate ``(N, ..., 2)`` vectors counter-clockwise about the origin.

    Args:
        x: ``(N, ..., 2)`` metres (or m/s).
        cos, sin: ``(N,)`` of each row's angle.
    """
    shape = (x.shape[0],) + (1,) * (x.ndim - 2)
    c, s = cos.reshape(shape).to(x.dtype), sin.reshape(shape).to(x.dtype)
    px, py = x[..., 0], x[..., 1]
    return torch.stack([c * px - s * py, s * px + c * py], dim=-1)


def rotate_gaussian(params: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
    """Rotate bivariate Gaussians: means ``R mu`` and covariances ``R Sigma R^T``.

    Args:
        params: ``(N, ..., 5)`` = ``(mu_x, mu_y, sigma_x, sigma_y, rho)``, metres.
        cos, sin: ``(N,)`` of each row's angle.

    Returns:
        Same shape; ``|rho|`` is kept below :data:`RHO_SCALE` against rounding.
    """
    shape = (params.shape[0],) + (1,) * (params.ndim - 2)
    c, s = cos.reshape(shape).to(params.dtype), sin.reshape(shape).to(params.dtype)
    mu = rotate_points(params[..., :2], cos, sin)
    sx, sy, rho = params[..., 2], params[..., 3], params[..., 4]
    vxx, vyy, vxy = sx.square(), sy.square(), rho * sx * sy
    nxx = c * c * vxx - 2 * c * s * vxy + s * s * vyy
    nyy = s * s * vxx + 2 * c * s * vxy + c * c * vyy
    nxy = c * s * (vxx - vyy) + (c * c - s * s) * vxy
    # The eigenvalues are unchanged, so the new variances stay >= min(sx, sy)^2 > 0.
    nsx, nsy = nxx.clamp_min(0).sqrt(), nyy.clamp_min(0).sqrt()
    nrho = (nxy / (nsx * nsy)).clamp(-RHO_SCALE, RHO_SCALE)
    return torch.cat([mu, torch.stack([nsx, nsy, nrho], dim=-1)], dim=-1)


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
