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
batch (:meth:`SGAN.adversarial_step`); the generator minimises the adversarial loss
plus the variety loss (:func:`variety_loss`, the L2 error of the best of ``k`` samples,
per agent).  In eval mode ``forward`` returns ``eval_samples`` samples per row and
``mean`` = sample 0 (a random sample, for the point metrics); the noise then comes from
a generator seeded by ``eval_seed`` and the batch's first window, so evaluation is
reproducible.

It is not a :class:`~cftraj.models.social.SocialLSTM` subclass: its decoder is
autoregressive over displacements and driven by noise rather than a Gaussian head over
a fixed context, and it trains adversarially; it reuses the shared encoder and the
pooling interface.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.models.baselines.augment import random_angles, rotate_batch
from cftraj.models.components import (
    GridPairs,
    HistoryEncoder,
    NoPooling,
    Pooling,
    RowFrame,
    last_position,
)
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput, register_model
from cftraj.models.social import cv_offsets

__all__ = [
    "PoolNetPooling",
    "SGAN",
    "SGANConfig",
    "TrajectoryDiscriminator",
    "step_displacements",
    "variety_loss",
    "window_pairs",
]


@dataclass
class SGANConfig:
    """S-GAN hyperparameters (defaults follow the Social-GAN release's scripts).

    Attributes:
        embed_dim: embedding of displacements and of relative positions.
        encoder_dim: generator encoder LSTM size.
        decoder_dim: generator decoder LSTM size (its initial hidden state holds the
            noise).
        noise_dim: Gaussian noise entries.
        noise_mix: ``agent`` (independent noise per row) or ``window`` (one draw per
            window, shared by its rows).
        pooling: ``pool-net`` (the paper's S-GAN-P) or ``none`` (S-GAN without
            pooling).
        pool_hidden_dim: pool-net MLP hidden width (512 in Social-GAN).
        bottleneck_dim: pooled vector width.
        mlp_dim: hidden width of the context MLP and the discriminator's classifier.
        disc_dim: discriminator encoder LSTM size.
        k: samples per row in the variety loss (best of k).
        eval_samples: samples per row returned in eval mode (K).
        l2_weight, adv_weight: weights of the variety and adversarial losses.
        d_steps, g_steps: discriminator and generator steps per batch.
        d_lr_scale: discriminator learning rate = trainer lr x this.
        g_clip: max gradient norm of the generator (0: no clipping).
        real_label: target of real tracks for the discriminator (one-sided label
            smoothing).
        augment_rotation: rotate each training window by a random angle.
        eval_seed: seed of the evaluation noise.
        residual: generated tracks are offsets from the constant-velocity extrapolation
            (as the encoder-decoder family's ``residual``); ``false`` is the original.
        frame: ``heading`` reads and writes displacements in each row's heading frame;
            ``scene`` keeps the scene's axes (the original).
        pos_scale: metres per network unit; ``None`` takes the dataset's.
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
    eval_samples: int = 20
    l2_weight: float = 1.0
    adv_weight: float = 1.0
    d_steps: int = 2
    g_steps: int = 1
    d_lr_scale: float = 1.0
    g_clip: float = 1.5
    real_label: float = 0.9
    augment_rotation: bool = False
    eval_seed: int = 0
    residual: bool = False
    frame: Literal["scene", "heading"] = "scene"
    pos_scale: float | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.noise_dim < self.decoder_dim:
            raise ValueError(
                f"noise_dim must be in [0, decoder_dim={self.decoder_dim}), got {self.noise_dim}"
            )
        if self.k < 1 or self.eval_samples < 1 or self.d_steps < 0 or self.g_steps < 1:
            raise ValueError("k and eval_samples must be >= 1, d_steps >= 0, g_steps >= 1")
        if min(self.l2_weight, self.adv_weight, self.g_clip, self.d_lr_scale) < 0:
            raise ValueError("loss weights, g_clip and d_lr_scale must be >= 0")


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


def window_pairs(batch: SceneBatch) -> tuple[Tensor, Tensor]:
    """Every ordered pair of rows of the same window, each row with itself included.

    Returns:
        ``focal`` and ``other`` ``(P,)`` int64 rows, ``P = sum_b A_b^2``, sorted by
        focal row.
    """
    ptr = batch.window_ptr
    counts = ptr[1:] - ptr[:-1]
    sizes = counts * counts
    pair_window = torch.repeat_interleave(torch.arange(len(counts), device=ptr.device), sizes)
    starts = torch.cumsum(sizes, 0) - sizes
    local = torch.arange(int(sizes.sum()), device=ptr.device) - starts[pair_window]
    a = counts[pair_window]
    base = ptr[:-1][pair_window]
    return base + local // a, base + local % a


class PoolNetPooling(Pooling):
    """Social-GAN's pool-net: for row ``i``, ``max_j MLP([embed(p_j - p_i), h_j])``.

    ``j`` runs over every row of ``i``'s window, ``i`` itself included (so a lone agent
    still gets a vector), at the last observed positions ``p``; the max is taken per
    feature.  The MLP is Linear(embed + D, ``hidden``) + LeakyReLU + Linear(``hidden``,
    ``out_dim``) + LeakyReLU.  Ignores the grid ``pairs``: pool-net has no grid.

    The relative-position embedding is linear and feeds the first linear layer
    directly, so that layer is evaluated per row and only *combined* per pair:
    ``W [A (p_j - p_i) + a; h_j] = M p_j - M p_i + W_h h_j + const`` with ``M = W_e A``.
    This computes exactly the same numbers with an ``(N, hidden)`` matrix product
    instead of a ``(P, hidden)`` one (``P`` = pairs, up to thousands per window).

    Args:
        hidden_dim: width ``D`` of the encodings.
        embed_dim: relative-position embedding width.
        mlp_dim: MLP hidden width.
        out_dim: pooled width (the bottleneck).
    """

    def __init__(
        self, hidden_dim: int, embed_dim: int = 16, mlp_dim: int = 512, out_dim: int = 32
    ) -> None:
        super().__init__()
        self.hidden_dim, self.embed_dim, self.out_dim = hidden_dim, embed_dim, out_dim
        self.pos_embed = nn.Linear(2, embed_dim)
        self.pre = nn.Linear(embed_dim + hidden_dim, mlp_dim)
        self.post = nn.Linear(mlp_dim, out_dim)
        self.act = nn.LeakyReLU(0.2)

    def forward(self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs | None = None) -> Tensor:
        """``hidden`` ``(N, D)`` → ``(N, out_dim)``."""
        i, j = window_pairs(batch)
        # Positions relative to each window's first row keep the products small where
        # scene coordinates are large (hundreds of metres on a highway).
        pos = last_position(batch)
        pos = pos - pos[batch.window_ptr[batch.window]]
        w_e, w_h = self.pre.weight[:, : self.embed_dim], self.pre.weight[:, self.embed_dim :]
        m = w_e @ self.pos_embed.weight  # (mlp, 2)
        const = w_e @ self.pos_embed.bias + self.pre.bias
        from_pos = pos @ m.T  # (N, mlp)
        own = from_pos + hidden @ w_h.T + const  # the j side: M p_j + W_h h_j + const
        pre = own[j] - from_pos[i]  # (P, mlp)
        per_pair = self.act(self.post(self.act(pre)))  # (P, out)
        out = per_pair.new_full((batch.num_rows, self.out_dim), float("-inf"))
        index = i[:, None].expand(-1, self.out_dim)
        return out.scatter_reduce(0, index, per_pair, reduce="amax", include_self=True)

    def reference(self, hidden: Tensor, batch: SceneBatch) -> Tensor:
        """The same pooling computed literally, pair by pair (for tests)."""
        i, j = window_pairs(batch)
        pos = last_position(batch)
        feat = torch.cat([self.pos_embed(pos[j] - pos[i]), hidden[j]], dim=-1)
        per_pair = self.act(self.post(self.act(self.pre(feat))))
        out = per_pair.new_full((batch.num_rows, self.out_dim), float("-inf"))
        index = i[:, None].expand(-1, self.out_dim)
        return out.scatter_reduce(0, index, per_pair, reduce="amax", include_self=True)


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


def variety_loss(samples: Tensor, gt: Tensor, mask: Tensor) -> Tensor:
    """Social-GAN's variety loss: the squared error of each agent's best sample.

    For each agent, the mean over valid steps of the squared distance, minimised over
    the ``K`` samples; then the mean over agents with at least one valid step.

    Args:
        samples: ``(N, K, F, 2)`` metres.
        gt: ``(N, F, 2)`` metres.
        mask: ``(N, F)`` bool.

    Returns:
        Scalar, square metres (0 if no agent has a valid step).
    """
    sq = (samples - gt[:, None]).square().sum(-1)  # (N, K, F)
    sq = torch.where(mask[:, None], sq, 0.0)
    count = mask.sum(-1)
    per_sample = sq.sum(-1) / count[:, None].clamp_min(1)
    best = per_sample.min(dim=1).values
    valid = count > 0
    return torch.where(valid, best, 0.0).sum() / valid.sum().clamp_min(1)


@register_model("s-gan")
class SGAN(LearnedPredictor):
    """Social GAN: generator (encoder, pool-net, noise, decoder) and discriminator."""

    Config = SGANConfig
    config: SGANConfig
    adversarial = True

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
    def generator_parameters(self) -> Iterator[nn.Parameter]:
        return (p for n, p in self.named_parameters() if not n.startswith("discriminator."))

    def row_frame(self, batch: SceneBatch) -> RowFrame:
        """The local frame the generator reads and writes in (``frame``, ``pos_scale``)."""
        scale = self.context.pos_scale if self.config.pos_scale is None else self.config.pos_scale
        return RowFrame.of(batch, rotate=self.config.frame == "heading", scale=scale)

    def encode(self, batch: SceneBatch) -> tuple[Tensor, Tensor]:
        """Decoder context ``(N, decoder_dim - noise_dim)`` and the last observed
        displacements ``(N, 2)``."""
        steps = step_displacements(batch.hist, batch.hist_valid)
        local = self.row_frame(batch).vectors_to_local(steps[..., :2])
        steps = torch.cat([local, steps[..., 2:]], dim=-1)
        hidden = self.encoder(steps)
        pooled = self.pool(hidden, batch, None)  # type: ignore[arg-type]
        feat = hidden if pooled.shape[-1] == 0 else torch.cat([hidden, pooled], dim=-1)
        return self.context_mlp(feat), steps[:, -1, :2]

    def noise(self, batch: SceneBatch, k: int, generator: torch.Generator | None) -> Tensor:
        """``(N, k, noise_dim)`` standard Gaussian noise (shared within a window if
        ``noise_mix`` is ``window``)."""
        dev, dim = batch.hist.device, self.config.noise_dim
        if self.config.noise_mix == "window":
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
            rel = rel + frame.vectors_to_local(cv_offsets(batch, n_fut))[:, None]
        return frame.points_to_scene(rel)

    def forward(self, batch: SceneBatch) -> ModelOutput:
        if self.training:
            samples = self.generate(batch, self.config.k)
        else:
            gen = torch.Generator(device=batch.hist.device)
            first = int(batch.window_index[0]) if batch.num_windows else 0
            gen.manual_seed(self.config.eval_seed * 1_000_003 + first)
            samples = self.generate(batch, self.config.eval_samples, gen)
        return ModelOutput(mean=samples[:, 0], samples=samples)

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """The variety loss of ``out.samples`` (validation monitors it)."""
        assert out.samples is not None
        variety = variety_loss(out.samples, batch.fut, batch.fut_valid)
        return {"loss": variety, "variety": variety.detach()}

    # -- adversarial training ---------------------------------------------------------
    def _scores(self, batch: SceneBatch, future: Tensor) -> Tensor:
        """Discriminator logits of the focal rows' tracks with ``future`` ``(N, F, 2)``."""
        rows = batch.focal
        track = torch.cat([batch.hist[rows], future[rows]], dim=1)
        valid = torch.cat([batch.hist_valid[rows], batch.fut_valid[rows]], dim=1)
        return self.discriminator(track, valid)

    def discriminator_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor:
        """BCE of real tracks (target ``real_label``) and generated ones (target 0)."""
        real = self._scores(batch, batch.fut)
        fake = self._scores(batch, fake_future)
        return F.binary_cross_entropy_with_logits(
            real, torch.full_like(real, self.config.real_label)
        ) + F.binary_cross_entropy_with_logits(fake, torch.zeros_like(fake))

    def generator_adv_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor:
        """BCE of generated tracks against the target 1 (fool the discriminator)."""
        fake = self._scores(batch, fake_future)
        return F.binary_cross_entropy_with_logits(fake, torch.ones_like(fake))

    def configure_adversarial_optimizers(self, lr: float) -> list[torch.optim.Optimizer]:
        """``[generator Adam, discriminator Adam]`` (the order adversarial_step expects)."""
        return [
            torch.optim.Adam(list(self.generator_parameters()), lr=lr),
            torch.optim.Adam(self.discriminator.parameters(), lr=lr * self.config.d_lr_scale),
        ]

    def adversarial_step(
        self, batch: SceneBatch, optimizers: Any, manual_backward: Callable[[Tensor], None]
    ) -> dict[str, Tensor]:
        """``d_steps`` discriminator steps, then ``g_steps`` generator steps on ``batch``.

        The generator runs once for the discriminator steps and the first generator
        step: its weights do not change in between, so its ``k`` samples (detached)
        are the discriminator's fakes, one sample per step, and the same samples, with
        their graph, give the generator's loss against the updated discriminator.

        Returns the losses to log; ``loss`` is the generator's variety loss, the number
        validation monitors.
        """
        cfg = self.config
        opt_g, opt_d = optimizers
        if cfg.augment_rotation:
            batch = rotate_batch(batch, random_angles(batch))
        has_focal = bool(batch.focal.any())
        logs: dict[str, Tensor] = {}
        samples = self.generate(batch, cfg.k)
        for step in range(cfg.d_steps if has_focal else 0):
            d_loss = self.discriminator_loss(batch, samples[:, step % cfg.k].detach())
            opt_d.zero_grad()
            manual_backward(d_loss)
            opt_d.step()
            logs["d_loss"] = d_loss.detach()
        for step in range(cfg.g_steps):
            if step > 0:
                samples = self.generate(batch, cfg.k)
            variety = variety_loss(samples, batch.fut, batch.fut_valid)
            g_loss = cfg.l2_weight * variety
            if has_focal and cfg.adv_weight > 0:
                adv = self.generator_adv_loss(batch, samples[:, 0])
                g_loss = g_loss + cfg.adv_weight * adv
                logs["g_adv"] = adv.detach()
            opt_g.zero_grad()
            manual_backward(g_loss)
            if cfg.g_clip > 0:
                nn.utils.clip_grad_norm_(list(self.generator_parameters()), cfg.g_clip)
            opt_g.step()
            logs.update(loss=variety.detach(), g_loss=g_loss.detach())
        return logs
