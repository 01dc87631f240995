"""Constant velocity: extrapolate the last observed displacement per step; and its
sampled variant, the spread of turns and speed changes drawn around it."""

from __future__ import annotations

import numpy as np
import torch

from cftraj.data.batch import SceneBatch
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.geometry import rotate
from cftraj.models.base import Prediction, Predictor, register_model
from cftraj.models.components import cv_offsets, normal_draws
from cftraj.sampling import SamplingConfig, SamplingSupport, configure


@register_model("cv")
class ConstantVelocity(Predictor):
    """``p[H-1] + k * (p[H-1] - p[H-2])`` for k = 1..F.

    An agent whose previous point is missing (it appeared at the current frame) is
    predicted standing still: there is no displacement to extrapolate.
    """

    @property
    def rows_independent(self) -> bool:
        return True

    def predict(self, batch: SceneBatch) -> Prediction:
        offsets = cv_offsets(batch, batch.fut.shape[1])
        return Prediction(mean=batch.hist[:, -1][:, None, :] + offsets)


#: Agents slower than this (m/s) at the last observed step give no direction or speed
#: ratio to fit the spreads on.
FIT_MIN_SPEED = 0.5


@register_model("cv-sampled")
class SampledConstantVelocity(Predictor):
    """Constant velocity with ``k`` samples: the last displacement rotated by an angle
    drawn from ``N(0, angle_std)`` and its length scaled by a factor drawn from
    ``N(1, speed_std)`` (clipped at 0), each sample extrapolated at constant velocity.

    The mean is plain constant velocity.  The spreads are config values; :meth:`fit`
    sets them from training windows by moment matching (never from the test part):
    ``angle_std`` is the root-mean-square angle between each focal agent's last observed
    displacement and its displacement from the last observed to the last future
    position, and ``speed_std`` the standard deviation of its mean future speed over its
    last observed speed, over the agents moving faster than :data:`FIT_MIN_SPEED`.

    Its sampling config (:class:`~cftraj.sampling.SamplingConfig`) gives the samples
    per agent, the seed of the draws (with the batch's first window), their coupling
    (``window``: a window's agents share them, so joint sample ``k`` turns and scales
    every agent alike), ``draws`` (``iid`` or ``sobol``:
    :func:`~cftraj.models.components.normal_draws`) and ``spread``, a factor on both
    spreads (``--sample-spread``), so a fitted pair can be widened or narrowed as one.

    Args:
        angle_std: radians (default 25 degrees).
        speed_std: relative.
        sampling: how it samples (default: 20 samples, its class's defaults).
    """

    sampling = SamplingConfig(samples=20)
    sampling_support = SamplingSupport(
        frozenset({"samples", "seed", "coupling", "draws", "spread"}),
        "cv-sampled always turns and scales constant velocity",
        min_samples=1,
    )

    def __init__(
        self,
        angle_std: float = 0.436,
        speed_std: float = 0.3,
        sampling: SamplingConfig | None = None,
    ) -> None:
        if angle_std < 0 or speed_std < 0:
            raise ValueError("angle_std and speed_std must be >= 0")
        self.angle_std, self.speed_std = angle_std, speed_std
        if sampling is not None:
            configure(self, sampling)

    def predict(self, batch: SceneBatch) -> Prediction:
        sc = self.sampling
        n_fut = batch.fut.shape[1]
        last = batch.hist[:, -1]
        offsets = cv_offsets(batch, n_fut)  # (N, F, 2)
        gen = torch.Generator(device=last.device)
        first = int(batch.window_index[0]) if batch.num_windows else 0
        gen.manual_seed(sc.seed * 1_000_003 + first)
        window = sc.coupling == "window"
        n = batch.num_windows if window else batch.num_rows
        if sc.draws == "iid":  # angles first, then speeds: the stream of earlier releases
            z = torch.stack(
                [torch.randn(n, sc.samples, generator=gen, device=last.device) for _ in range(2)],
                dim=-1,
            )
        else:
            z = normal_draws(n, sc.samples, gen, sc.draws, last.device)
        if window:
            z = z[batch.window]
        angle = z[..., 0] * (self.angle_std * sc.spread)
        scale = 1 + z[..., 1] * (self.speed_std * sc.spread)
        scale = scale.clamp_min(0).to(last.dtype)
        c, s = torch.cos(angle).to(last.dtype), torch.sin(angle).to(last.dtype)
        turned = rotate(offsets[:, None], c[..., None], s[..., None]) * scale[..., None, None]
        return Prediction(mean=last[:, None] + offsets, samples=last[:, None, None] + turned)

    def fit(self, windows: WindowSet) -> SampledConstantVelocity:
        """Set the spreads from ``windows`` (a split's training part); see the class."""
        h = windows.spec.n_hist
        rows = windows.focal
        pos, valid = windows.pos[rows], windows.valid[rows]
        step = pos[:, h - 1] - pos[:, h - 2]
        speed = np.linalg.norm(step, axis=-1) / windows.spec.dt
        ahead = pos[:, -1] - pos[:, h - 1]
        moving = valid.all(axis=1) & (speed > FIT_MIN_SPEED)
        if not moving.any():
            raise CftrajError("cv-sampled: no moving agent in the training windows to fit on")
        turn = np.arctan2(
            step[moving, 0] * ahead[moving, 1] - step[moving, 1] * ahead[moving, 0],
            (step[moving] * ahead[moving]).sum(-1),
        )
        ratio = np.linalg.norm(ahead[moving], axis=-1) / (
            speed[moving] * windows.spec.n_fut * windows.spec.dt
        )
        self.angle_std = float(np.sqrt(np.mean(turn**2)))
        self.speed_std = float(np.std(ratio))
        return self
