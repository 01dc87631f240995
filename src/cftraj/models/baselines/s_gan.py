"""S-GAN (Gupta et al. 2018): pool-net pooling, noise, variety loss and a discriminator.

Generator: an LSTM encoder of each row's step displacements (the shared
:class:`~cftraj.models.components.HistoryEncoder`), Social-GAN's pool-net
(:class:`PoolNetPooling`: a max over an MLP of every other agent's relative position
and encoding), an MLP from ``[encoding, pooled]`` to the decoder's initial hidden state
less ``noise_dim`` entries, which are Gaussian noise, and an LSTM decoder that emits
one displacement per step and reads its own last displacement back.
Discriminator: an LSTM over the whole (observed + future) track's displacements and an
MLP to one logit, LeakyReLU throughout (with ReLU the original's discriminator often
stops learning: dead units give it no gradient).

Training alternates ``d_steps`` discriminator and ``g_steps`` generator Adam steps per
batch (:func:`cftraj.train.adversarial.adversarial_step`); the generator minimises the
adversarial loss plus the variety loss (:func:`cftraj.losses.variety_loss`, the L2
error of the best of ``k`` samples, per agent).  In eval mode ``forward`` returns the
sampling config's ``samples`` samples per row and ``mean`` = sample 0 (a random sample,
for the point metrics); the noise then comes from a generator seeded by its ``seed``
and the batch's first window, so evaluation is reproducible.

It is not a :class:`~cftraj.models.social.SocialLSTM` subclass: its decoder is
autoregressive over displacements and driven by noise rather than a Gaussian head over
a fixed context, and it trains adversarially; it reuses the shared encoder, frames,
augmentations and pool-net pooling from :mod:`cftraj.models.components`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.models.base import register_model
from cftraj.models.components import (
    AugmentConfig,
    FrameConfig,
    FramedModel,
    HistoryEncoder,
    NoPooling,
    Pooling,
    PoolNetPooling,
    choose_joint,
)
from cftraj.models.learned import (
    AdversarialPredictor,
    ModelContext,
    ModelOutput,
    check_adversarial_config,
)
from cftraj.sampling import SamplingSupport

__all__ = [
    "SGAN",
    "SGANConfig",
    "TrajectoryDiscriminator",
    "step_displacements",
]


@dataclass
class SGANConfig(FrameConfig, AugmentConfig):
    """S-GAN hyperparameters (defaults follow the Social-GAN release's scripts).

    Attributes:
        embed_dim: embedding of displacements and of relative positions.
        encoder_dim: generator encoder LSTM size.
        decoder_dim: generator decoder LSTM size (its initial hidden state holds the
            noise).
        noise_dim: Gaussian noise entries.
        noise_mix: in training, ``agent`` (independent noise per row) or ``window``
            (one draw per window, shared by its rows); at prediction the sampling
            config's ``coupling`` says (which follows ``noise_mix`` unless set).
        pooling: ``pool-net`` (the paper's S-GAN-P) or ``none`` (S-GAN without
            pooling).
        pool_hidden_dim: pool-net MLP hidden width (512 in Social-GAN).
        bottleneck_dim: pooled vector width.
        mlp_dim: hidden width of the context MLP and the discriminator's classifier.
        disc_dim: discriminator encoder LSTM size.
        k: samples per row in the variety loss (best of k).
        l2_weight, adv_weight: weights of the variety and adversarial losses.
        d_steps, g_steps: discriminator and generator steps per batch.
        d_lr_scale: discriminator learning rate = trainer lr x this.
        g_clip: max gradient norm of the generator (0: no clipping).
        real_label: target of real tracks for the discriminator (one-sided label
            smoothing).
        residual: generated tracks are offsets from the constant-velocity extrapolation
            (:class:`~cftraj.models.components.FrameConfig`, the default, as in the
            packaged configuration); ``false`` is the original.  ``frame`` (``scene``
            is the original), ``pos_scale`` and the augmentations are the shared ones.
    """

    embed_dim: int = 16
    encoder_dim: int = 32
    decoder_dim: int = 32
    noise_dim: int = 8
    noise_mix: Literal["agent", "window"] = "agent"
    pooling: Literal["pool-net", "none"] = "pool-net"
    pool_hidden_dim: int = 512
    bottleneck_dim: int = 32
    mlp_dim: int = 64
    disc_dim: int = 64
    k: int = 20
    l2_weight: float = 1.0
    adv_weight: float = 1.0
    d_steps: int = 2
    g_steps: int = 1
    d_lr_scale: float = 1.0
    g_clip: float = 1.5
    real_label: float = 0.9
    residual: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 <= self.noise_dim < self.decoder_dim:
            raise ValueError(
                f"noise_dim must be in [0, decoder_dim={self.decoder_dim}), got {self.noise_dim}"
            )
        check_adversarial_config(self)


def step_displacements(pos: Tensor, valid: Tensor) -> Tensor:
    """Per-step displacements with a validity flag, the input of S-GAN's LSTMs.

    Args:
        pos: ``(N, T, 2)`` positions, metres.
        valid: ``(N, T)`` bool.

    Returns:
        ``(N, T, 3)``: ``(dx, dy, flag)``, ``dx, dy = pos[t] - pos[t - 1]`` (metres)
        where both steps are valid and 0 elsewhere (always 0 at ``t = 0``); the flag
        is ``valid[t]``.
    """
    step = torch.zeros_like(pos)
    both = valid[:, 1:] & valid[:, :-1]
    step[:, 1:] = torch.where(both[..., None], pos[:, 1:] - pos[:, :-1], 0.0)
    return torch.cat([step, valid[..., None].to(pos.dtype)], dim=-1)


class TrajectoryDiscriminator(nn.Module):
    """Scores whole tracks (observed + future) as real or generated.

    An LSTM over the track's step displacements (:func:`step_displacements`), then
    Linear + LeakyReLU(0.2) + Linear to one logit.
    """

    def __init__(self, embed_dim: int = 16, hidden_dim: int = 64, mlp_dim: int = 64) -> None:
        super().__init__()
        self.encoder = HistoryEncoder(3, embed_dim, hidden_dim)
        self.classifier = nn.Sequential(
            nn.Linear(hidden_dim, mlp_dim), nn.LeakyReLU(0.2), nn.Linear(mlp_dim, 1)
        )

    def forward(self, track: Tensor, valid: Tensor) -> Tensor:
        """``track`` ``(R, T, 2)`` metres, ``valid`` ``(R, T)`` → ``(R,)`` logits."""
        return self.classifier(self.encoder(step_displacements(track, valid)))[:, 0]


@register_model("s-gan")
class SGAN(FramedModel, AdversarialPredictor):
    """Social GAN: generator (encoder, pool-net, noise, decoder) and discriminator."""

    Config = SGANConfig
    config: SGANConfig
    sampling_support = SamplingSupport(
        frozenset({"samples", "seed", "coupling", "joint_samples"}),
        "s-gan draws its noise from its own prior; of the draws' settings only the "
        "coupling (its noise_mix) applies",
        min_samples=1,
    )

    @classmethod
    def sampling_defaults(cls, config: SGANConfig) -> dict[str, Any]:
        """Its samples share noise within a window as its training did."""
        return {"coupling": config.noise_mix}

    def __init__(self, config: SGANConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        c = config
        self.encoder = HistoryEncoder(3, c.embed_dim, c.encoder_dim)
        self.pool: Pooling = (
            PoolNetPooling(c.encoder_dim, c.embed_dim, c.pool_hidden_dim, c.bottleneck_dim)
            if c.pooling == "pool-net"
            else NoPooling()
        )
        self.context_mlp = nn.Sequential(
            nn.Linear(c.encoder_dim + self.pool.out_dim, c.mlp_dim),
            nn.LeakyReLU(0.2),
            nn.Linear(c.mlp_dim, c.decoder_dim - c.noise_dim),
            nn.LeakyReLU(0.2),
        )
        self.dec_embed = nn.Linear(2, c.embed_dim)
        self.dec_cell = nn.LSTMCell(c.embed_dim, c.decoder_dim)
        self.dec_out = nn.Linear(c.decoder_dim, 2)
        self.discriminator = TrajectoryDiscriminator(c.embed_dim, c.disc_dim, c.mlp_dim)

    # -- generator --------------------------------------------------------------------
    def encode(self, batch: SceneBatch) -> tuple[Tensor, Tensor]:
        """Decoder context ``(N, decoder_dim - noise_dim)`` and the last observed
        displacements ``(N, 2)``."""
        steps = step_displacements(batch.hist, batch.hist_valid)
        local = self.row_frame(batch).vectors_to_local(steps[..., :2])
        steps = torch.cat([local, steps[..., 2:]], dim=-1)
        hidden = self.encoder(steps)
        pooled = self.pool(hidden, batch)
        feat = hidden if pooled.shape[-1] == 0 else torch.cat([hidden, pooled], dim=-1)
        return self.context_mlp(feat), steps[:, -1, :2]

    def noise(self, batch: SceneBatch, k: int, generator: torch.Generator | None) -> Tensor:
        """``(N, k, noise_dim)`` standard Gaussian noise (shared within a window if
        ``noise_mix`` in training, the sampling config's ``coupling`` at prediction, is
        ``window``)."""
        dev, dim = batch.hist.device, self.config.noise_dim
        mix = self.config.noise_mix if self.training else self.sampling.coupling
        if mix == "window":
            z = torch.randn(batch.num_windows, k, dim, generator=generator, device=dev)
            return z[batch.window]
        return torch.randn(batch.num_rows, k, dim, generator=generator, device=dev)

    def generate(
        self, batch: SceneBatch, k: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """``(N, k, F, 2)`` sampled futures, absolute metres."""
        context, last_step = self.encode(batch)
        n, n_fut = batch.num_rows, batch.fut.shape[1]
        z = self.noise(batch, k, generator).to(context.dtype)
        h = torch.cat([context[:, None].expand(-1, k, -1), z], dim=-1).reshape(n * k, -1)
        c = torch.zeros_like(h)
        x = self.dec_embed(last_step.repeat_interleave(k, dim=0))
        pos = h.new_zeros(n * k, 2)
        out = []
        for _ in range(n_fut):
            h, c = self.dec_cell(x, (h, c))
            step = self.dec_out(h)
            pos = pos + step
            out.append(pos)
            x = self.dec_embed(step)
        rel = torch.stack(out, dim=1).view(n, k, n_fut, 2)
        frame = self.row_frame(batch)
        if self.config.residual:
            rel = rel + self.local_cv_offsets(batch, frame, n_fut)[:, None]
        return frame.points_to_scene(rel)

    def refine(self, batch: SceneBatch, out: ModelOutput) -> ModelOutput:
        """With the sampling config's ``joint_samples`` > 0, the mean is the window's joint
        sample (sample ``k`` of all its agents) in which the fewest agents collide, the
        first such on ties, instead of sample 0 (:func:`~cftraj.models.components.
        choose_joint`; all samples are equally likely, so only the collisions count)."""
        if self.sampling.joint_samples == 0 or out.samples is None:
            return out
        if self.context.collision is None:
            raise ValueError("joint selection needs the dataset's collision geometry")
        index = choose_joint(batch, out.samples, None, self.context.collision, 1.0)
        rows = torch.arange(batch.num_rows, device=index.device)
        mean = out.samples[rows, index[batch.window]]
        return ModelOutput(mean=mean, samples=out.samples, aux={**out.aux, "joint_index": index})

    # -- adversarial losses (the step is cftraj.train.adversarial) ---------------------
    def _scores(self, batch: SceneBatch, future: Tensor) -> Tensor:
        """Discriminator logits of the focal rows' tracks with ``future`` ``(N, F, 2)``."""
        rows = batch.focal
        track = torch.cat([batch.hist[rows], future[rows]], dim=1)
        valid = torch.cat([batch.hist_valid[rows], batch.fut_valid[rows]], dim=1)
        return self.discriminator(track, valid)
