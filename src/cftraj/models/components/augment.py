"""Random rotations and reflections of whole windows, the augmentations every model shares.

Every model here works on positions relative to each row's last observed point, so a
translation changes nothing; a rotation does (the encoders see the scene's axes).
Rotating each window by a random angle during training teaches the network that walking
east and walking north are the same problem, which ETH/UCY's five small scenes (each
with its own dominant directions) cannot teach on their own.

A model rotates its input batch, predicts, and rotates its predictions back with
:func:`rotate_output`: the loss is then computed against the original targets, which
for L2 and Gaussian NLL is exactly the loss on the rotated window (both are invariant
under rotating prediction and target together).

A reflection (:func:`with_random_mirror`) is the symmetry a rotation cannot give, and
the one the heading-aligned frames leave: in its own heading frame a walker veering
left around a group is the mirror image of one veering right, and the five scenes'
layouts make one side more common than the other.  The same argument makes the loss on
the original targets of the reflected-back predictions the loss on the reflected
window.  Rows that carry road-relative extras (NGSIM's lane-grid cells and lane-change
labels) cannot be reflected without swapping their lanes, so those batches are refused.

A speed change (:func:`with_random_speed`) scales every row's motion about its own
last observed position by one random factor per window: the window's agents all walk
``s`` times as fast (and as far) from where they now stand, as if the scene had been
recorded at another frame rate.  The five ETH/UCY scenes walk at different speeds, so
a model trained on four meets speeds at test that it rarely saw; scaling teaches it
that a faster walker's spread grows with its motion.  A prediction maps back exactly
(offsets from the last position divided by ``s``, a Gaussian's sigmas too).  The
Gaussian NLL of the mapped-back prediction on the original target is that on the
scaled window less ``2 log s`` per point, a constant, so its gradients are the scaled
window's; a point loss (the ADE) is the scaled window's divided by ``s``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.models.components.frames import last_position, rotate_gaussian, rotate_points
from cftraj.models.learned import ModelOutput

__all__ = [
    "AugmentConfig",
    "augment_batch",
    "augmented_forward",
    "mirror_batch",
    "mirror_output",
    "random_angles",
    "random_speed_factors",
    "rotate_batch",
    "rotate_gaussian",
    "rotate_output",
    "rotate_points",
    "scale_motion_batch",
    "scale_motion_output",
    "with_augmentation",
    "with_random_mirror",
    "with_random_rotation",
    "with_random_speed",
]

#: Extras whose values are tied to the road's left and right (lane grid, lane changes).
SIDED_EXTRAS = ("grid_cell", "lat_maneuver")


@dataclass
class AugmentConfig:
    """The augmentation fields every model's config carries.

    Attributes:
        augment_rotation: rotate each training window by a random angle about the
            origin (models reading heading-aligned frames are invariant to it).
        augment_mirror: reflect each training window with probability 1/2
            (:func:`with_random_mirror`; not for lane-grid data).
        augment_speed: the largest speed factor of :func:`with_random_speed` (each
            training window's factor log-uniform in ``[1 / m, m]``); 1 is off.
    """

    augment_rotation: bool = False
    augment_mirror: bool = False
    augment_speed: float = 1.0

    def __post_init__(self) -> None:
        if not self.augment_speed >= 1.0:
            raise ValueError(f"augment_speed must be >= 1 (1 is off), got {self.augment_speed}")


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


def _y_sign(flip: Tensor, batch: SceneBatch, like: Tensor) -> Tensor:
    """``(N, 1.., 2)`` factors ``(1, -1)`` for the rows of flipped windows, ``(1, 1)``
    for the others, broadcasting against ``like`` ``(N, ..., 2)``."""
    y = torch.where(flip[batch.window], -1.0, 1.0).to(like.dtype)
    sign = torch.stack([torch.ones_like(y), y], dim=-1)
    return sign.reshape((like.shape[0],) + (1,) * (like.ndim - 2) + (2,))


def mirror_batch(batch: SceneBatch, flip: Tensor) -> SceneBatch:
    """The batch with every window ``b`` where ``flip[b]`` reflected across the x axis
    (``y -> -y``); ``flip`` is ``(B,)`` bool.

    Raises:
        ValueError: the batch carries road-relative extras (:data:`SIDED_EXTRAS`).
    """
    sided = [k for k in SIDED_EXTRAS if k in batch.extras]
    if sided:
        raise ValueError(
            f"cannot mirror windows with extras {sided}: a reflection would swap their "
            "lanes left and right; set model.augment_mirror=false for lane-grid data"
        )
    sign = _y_sign(flip, batch, batch.hist)
    return replace(
        batch, hist=batch.hist * sign, hist_vel=batch.hist_vel * sign, fut=batch.fut * sign
    )


def mirror_output(out: ModelOutput, batch: SceneBatch, flip: Tensor) -> ModelOutput:
    """Reflect a model's absolute predictions for the windows where ``flip`` (``(B,)``).

    Means and samples get ``y -> -y``; a bivariate Gaussian's ``mu_y`` and correlation
    ``rho`` change sign (the sigmas do not); ``aux`` is left as it is.
    """

    def points(x: Tensor | None) -> Tensor | None:
        return None if x is None else x * _y_sign(flip, batch, x)

    gaussian = out.gaussian
    if gaussian is not None:
        sign = _y_sign(flip, batch, gaussian[..., :2])
        rho = gaussian[..., 4:] * sign[..., 1:]
        gaussian = torch.cat([gaussian[..., :2] * sign, gaussian[..., 2:4], rho], dim=-1)
    return ModelOutput(
        mean=points(out.mean), gaussian=gaussian, samples=points(out.samples), aux=out.aux
    )


def with_random_mirror(
    predict: Callable[[SceneBatch], ModelOutput], batch: SceneBatch
) -> ModelOutput:
    """``predict`` on a copy of ``batch`` with each window reflected with probability
    1/2, predictions reflected back."""
    flip = torch.rand(batch.num_windows, device=batch.hist.device) < 0.5
    return mirror_output(predict(mirror_batch(batch, flip)), batch, flip)


def random_speed_factors(
    batch: SceneBatch, largest: float, generator: torch.Generator | None = None
) -> Tensor:
    """``(B,)`` factors log-uniform in ``[1 / largest, largest]``, one per window."""
    u = torch.rand(batch.num_windows, generator=generator, device=batch.hist.device)
    return torch.exp((2.0 * u - 1.0) * math.log(largest)).to(batch.hist.dtype)


def _scale_about(x: Tensor, last: Tensor, factor: Tensor) -> Tensor:
    """``last + factor * (x - last)``; ``x`` ``(N, ..., 2)``, ``last`` ``(N, 2)``,
    ``factor`` ``(N,)``."""
    shape = (x.shape[0],) + (1,) * (x.ndim - 2) + (2,)
    last = last.reshape(shape)
    return last + factor.reshape(shape[:-1] + (1,)) * (x - last)


def scale_motion_batch(batch: SceneBatch, factors: Tensor) -> SceneBatch:
    """The batch with every row of window ``b`` moving ``factors[b]`` times as fast:
    its observed and future positions scaled about its last observed one (invalid
    steps keep their zeros), its velocities by the factor; ``factors`` is ``(B,)``."""
    f = factors[batch.window]
    last = last_position(batch)
    hist = torch.where(batch.hist_valid[..., None], _scale_about(batch.hist, last, f), batch.hist)
    fut = torch.where(batch.fut_valid[..., None], _scale_about(batch.fut, last, f), batch.fut)
    return replace(batch, hist=hist, hist_vel=batch.hist_vel * f[:, None, None], fut=fut)


def scale_motion_output(out: ModelOutput, batch: SceneBatch, factors: Tensor) -> ModelOutput:
    """Predictions made on :func:`scale_motion_batch` (``batch`` is the unscaled one)
    mapped back: offsets from each row's last observed position, and a Gaussian's
    sigmas, divided by its window's factor (``rho`` unchanged); ``aux`` as it is."""
    inv = 1.0 / factors[batch.window]
    last = last_position(batch)

    def points(x: Tensor | None) -> Tensor | None:
        return None if x is None else _scale_about(x, last, inv)

    gaussian = out.gaussian
    if gaussian is not None:
        sig = gaussian[..., 2:4] * inv.reshape((-1,) + (1,) * (gaussian.ndim - 1))
        gaussian = torch.cat([points(gaussian[..., :2]), sig, gaussian[..., 4:]], dim=-1)
    return ModelOutput(
        mean=points(out.mean), gaussian=gaussian, samples=points(out.samples), aux=out.aux
    )


def with_random_speed(
    predict: Callable[[SceneBatch], ModelOutput], batch: SceneBatch, largest: float
) -> ModelOutput:
    """``predict`` on a copy of ``batch`` whose windows each move a random factor
    (:func:`random_speed_factors`) as fast, predictions mapped back."""
    factors = random_speed_factors(batch, largest)
    return scale_motion_output(predict(scale_motion_batch(batch, factors)), batch, factors)


def with_augmentation(
    predict: Callable[[SceneBatch], ModelOutput],
    batch: SceneBatch,
    *,
    rotation: bool = False,
    mirror: bool = False,
    speed: float = 1.0,
) -> ModelOutput:
    """``predict`` on ``batch`` under the chosen random augmentations (a reflection
    after a rotation: a reflection across a random axis when both are on; the speed
    change, which commutes with both, innermost)."""
    if speed > 1.0:
        predict = partial(with_random_speed, predict, largest=speed)
    if mirror:
        predict = partial(with_random_mirror, predict)
    if rotation:
        return with_random_rotation(predict, batch)
    return predict(batch)


def augmented_forward(
    forward: Callable[[SceneBatch], ModelOutput],
    batch: SceneBatch,
    config: AugmentConfig,
    training: bool,
) -> ModelOutput:
    """``forward(batch)``, under ``config``'s augmentations while ``training``; predictions
    come back in the original window's axes, so losses use the original targets."""
    if not training:
        return forward(batch)
    return with_augmentation(
        forward,
        batch,
        rotation=config.augment_rotation,
        mirror=config.augment_mirror,
        speed=config.augment_speed,
    )


def augment_batch(batch: SceneBatch, config: AugmentConfig) -> SceneBatch:
    """``batch`` under ``config``'s augmentations, for training steps that never map a
    prediction back (an adversarial step judges the transformed window as a whole):
    a speed change per window, a rotation by a random angle per window, then a
    reflection of half the windows."""
    if config.augment_speed > 1.0:
        batch = scale_motion_batch(batch, random_speed_factors(batch, config.augment_speed))
    if config.augment_rotation:
        batch = rotate_batch(batch, random_angles(batch))
    if config.augment_mirror:
        batch = mirror_batch(batch, torch.rand(batch.num_windows, device=batch.hist.device) < 0.5)
    return batch
