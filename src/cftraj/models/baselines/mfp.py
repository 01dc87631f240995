"""MFP (Tang & Salakhutdinov 2019): discrete latent modes, an interactive attentional
recurrent decoder, trained by EM over the modes.

Each row's history is read by the shared :class:`~cftraj.models.components.HistoryEncoder`
in its own frame; a dynamic attention over the other agents of its window (their
positions and velocities relative to it, in its frame, and their encodings) summarises
the interactions at the last observed step.  From ``[encoding, attention]`` come the
prior over ``num_modes`` discrete modes, ``p(z | history)``, and one initial state per
mode.  Each mode has its own GRU (:class:`ModeGRU`, the modes' recurrences batched);
at every future step it attends again to where the other agents were one step before,
relative to where this agent was, and emits a bivariate Gaussian
(:class:`~cftraj.models.components.GaussianHead`, shared by the modes).

The interaction is what makes the decoder "interactive": at prediction the positions
the attention reads are the model's own: each row rolls out all its modes against the
other rows' most probable mode, so the most probable modes of a window form one
consistent joint rollout.  While training they are the same rollout
(``teacher_forcing: false``, the configuration's default), or the ground truth one step
before (teacher forcing, ``teacher_forcing: true``: each mode's likelihood of a row is
then exact, but training never sees the errors the rollout compounds; on unseen data
it was the less accurate, docs/baselines.md).

Training is EM: the E-step takes the posterior over modes ``p(z | history, future)``
under the current weights (detached), the M-step ascends the expected complete-data
log-likelihood ``sum_z post(z) [log p(z | history) + log p(future | history, z)]``.
Validation monitors the marginal NLL, ``-log sum_z p(z) p(future | z)`` per valid step.

Predictions: ``mean``/``gaussian`` are the most probable mode's; ``samples`` are the
``num_modes`` modes' means, most probable first (so joint sample 0 is that rollout).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.metrics.nll import bivariate_gaussian_nll
from cftraj.models.base import register_model
from cftraj.models.components import (
    AugmentConfig,
    FrameConfig,
    FramedModel,
    GaussianHead,
    HistoryEncoder,
    augmented_forward,
    cv_offsets,
    rotate_points,
)
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput

__all__ = [
    "MFP",
    "MFPConfig",
    "ModeGRU",
    "NeighbourAttention",
    "mfp_em_terms",
    "mode_weighted_ade",
]


@dataclass
class MFPConfig(FrameConfig, AugmentConfig):
    """MFP hyperparameters.

    Attributes:
        embed_dim: per-step embedding of the encoder.
        encoder_dim: encoder LSTM size (each row's encoding).
        decoder_dim: hidden size of each mode's GRU.
        att_dim: width of the attention's keys, values and output.
        num_modes: discrete latent modes per agent (K).
        teacher_forcing: while training, the decoder's attention reads the true
            positions one step before (else its own rollout, as at prediction).
        ade_weight: weight of the modes' mean Euclidean distance to the true future,
            each mode's weighted by its posterior responsibility (the E-step's, detached):
            the M-step then fits each mode's means by their distance as well as by the
            likelihood.
        nll_trains_means: the EM objective's likelihood reaches the modes' means.  With
            ``false`` it sees them detached and trains the spreads, the correlations and
            the modes' prior; only ``ade_weight`` trains the means.  A likelihood pulls
            a mean by its error over the variance, so variances grown to explain the
            few large errors leave the many predictable agents' means with little
            gradient (docs/training.md; the same choice as the LSTM family's).
        residual, frame, pos_scale: see :class:`~cftraj.models.components.FrameConfig`.
        augment_rotation, augment_mirror, augment_speed: see
            :class:`~cftraj.models.components.AugmentConfig`.
    """

    embed_dim: int = 32
    encoder_dim: int = 64
    decoder_dim: int = 64
    att_dim: int = 32
    num_modes: int = 3
    teacher_forcing: bool = True
    ade_weight: float = 0.0
    nll_trains_means: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.num_modes < 1:
            raise ValueError(f"num_modes must be >= 1, got {self.num_modes}")
        if self.ade_weight < 0:
            raise ValueError(f"ade_weight must be >= 0, got {self.ade_weight}")
        if not self.nll_trains_means and self.ade_weight == 0:
            raise ValueError(
                "with nll_trains_means false nothing trains the means: set ade_weight > 0"
            )
        if min(self.embed_dim, self.encoder_dim, self.decoder_dim, self.att_dim) < 1:
            raise ValueError("embed_dim, encoder_dim, decoder_dim and att_dim must be >= 1")


class NeighbourAttention(nn.Module):
    """Scaled dot-product attention of each row over the other rows of its window.

    A pair's features are ``relu(W_r rel + W_o other_j)``: the first layer is split into
    the relative part (per pair) and the other row's part (per row), which is exact and
    avoids copying every encoding to every pair.  Keys and values are linear maps of it.

    Args:
        query_dim: width of the querying state.
        rel_dim: width of a pair's relative features.
        other_dim: width of the attended row's own features (its encoding).
        att_dim: width of keys, values and the output.
    """

    def __init__(self, query_dim: int, rel_dim: int, other_dim: int, att_dim: int) -> None:
        super().__init__()
        self.query = nn.Linear(query_dim, att_dim)
        self.rel = nn.Linear(rel_dim, att_dim)
        self.other = nn.Linear(other_dim, att_dim, bias=False)
        self.key = nn.Linear(att_dim, att_dim)
        self.value = nn.Linear(att_dim, att_dim)
        self.att_dim = att_dim

    def forward(self, query: Tensor, rel: Tensor, other: Tensor, mask: Tensor) -> Tensor:
        """Attend.

        Args:
            query: ``(B, A, M, query_dim)``: row ``a`` of window ``b`` in ``M`` versions
                (its modes).
            rel: ``(B, A, M, A, rel_dim)``: each other row relative to each version.
            other: ``(B, A, other_dim)``: the attended rows' own features.
            mask: ``(B, A, M, A)`` bool, the pairs that may be attended to.

        Returns:
            ``(B, A, M, att_dim)``, zero where a row has nothing to attend to.
        """
        feat = torch.relu(self.rel(rel) + self.other(other)[:, None, None])
        score = (self.key(feat) * self.query(query)[..., None, :]).sum(-1)
        score = score / math.sqrt(self.att_dim)
        # Masked entries get no weight; a row with none left sums to zero.
        weight = torch.softmax(score.masked_fill(~mask, -1e9), dim=-1) * mask
        return (weight[..., None] * self.value(feat)).sum(-2)


class ModeGRU(nn.Module):
    """``K`` independent GRU cells (one per mode) stepped together with batched matmuls.

    Same equations as ``K`` separate ``nn.GRUCell``s (PyTorch's gate order r, z, n).

    Args:
        modes: ``K``.
        in_dim: input width.
        hidden_dim: state width.
    """

    def __init__(self, modes: int, in_dim: int, hidden_dim: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(hidden_dim)
        self.weight_ih = nn.Parameter(torch.empty(modes, in_dim, 3 * hidden_dim))
        self.weight_hh = nn.Parameter(torch.empty(modes, hidden_dim, 3 * hidden_dim))
        self.bias_ih = nn.Parameter(torch.empty(modes, 1, 3 * hidden_dim))
        self.bias_hh = nn.Parameter(torch.empty(modes, 1, 3 * hidden_dim))
        for p in self.parameters():
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: Tensor, h: Tensor) -> Tensor:
        """``x`` ``(N, K, in_dim)``, ``h`` ``(N, K, hidden)`` → the next ``h``."""
        xk, hk = x.transpose(0, 1), h.transpose(0, 1)  # (K, N, .)
        gi = torch.baddbmm(self.bias_ih, xk, self.weight_ih)
        gh = torch.baddbmm(self.bias_hh, hk, self.weight_hh)
        ir, iz, in_ = gi.chunk(3, dim=-1)
        hr, hz, hn = gh.chunk(3, dim=-1)
        r = torch.sigmoid(ir + hr)
        z = torch.sigmoid(iz + hz)
        n = torch.tanh(in_ + r * hn)
        return ((1 - z) * n + z * hk).transpose(0, 1)


def mfp_em_terms(
    log_prior: Tensor, mode_gaussian: Tensor, target: Tensor, mask: Tensor
) -> tuple[Tensor, Tensor]:
    """MFP's EM objective and the marginal NLL, per valid future step.

    Args:
        log_prior: ``(N, K)`` ``log p(z | history)``.
        mode_gaussian: ``(N, K, F, 5)`` each mode's bivariate Gaussians, metres.
        target: ``(N, F, 2)`` true future, metres.
        mask: ``(N, F)`` bool, valid steps.

    Returns:
        ``(em, nll)`` scalars: ``em = -sum_rows sum_z post(z) [log p(z) + log p(y | z)]``
        with the posterior ``post`` detached (the E-step), and
        ``nll = -sum_rows log sum_z p(z) p(y | z)``, both divided by the number of
        valid steps; rows without a valid step are left out.
    """
    em, marginal, _ = _em_terms(_mode_joint(log_prior, mode_gaussian, target, mask), mask)
    return em, marginal


def _em_terms(joint: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`mfp_em_terms` from the modes' ``joint`` ``(N, K)``, with the E-step's
    posterior ``(N, K)`` (detached) as well."""
    post = torch.softmax(joint, dim=-1).detach()
    rows = mask.any(-1)
    steps = mask.sum().clamp_min(1)
    em = -((post * joint).sum(-1) * rows).sum() / steps
    marginal = -(torch.logsumexp(joint, dim=-1) * rows).sum() / steps
    return em, marginal, post


def _mode_joint(log_prior: Tensor, mode_gaussian: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """``(N, K)`` ``log p(z) + log p(y | z)`` over the valid steps."""
    nll = bivariate_gaussian_nll(mode_gaussian, target[:, None].expand_as(mode_gaussian[..., :2]))
    return log_prior - torch.where(mask[:, None], nll, 0.0).sum(-1)


def mode_weighted_ade(
    log_prior: Tensor,
    mode_gaussian: Tensor,
    target: Tensor,
    mask: Tensor,
    post: Tensor | None = None,
) -> Tensor:
    """``sum_z post(z) ADE_z`` averaged over the rows with a valid step: each mode's mean
    Euclidean distance to the true future over the valid steps, weighted by the mode's
    posterior responsibility (detached, from the full Gaussians), as a scalar.  ``post``
    is that posterior where the caller has it already (the EM terms' E-step)."""
    if post is None:
        post = torch.softmax(_mode_joint(log_prior, mode_gaussian, target, mask), -1).detach()
    dist = (mode_gaussian[..., :2] - target[:, None]).norm(dim=-1)  # (N, K, F)
    count = mask.sum(-1)  # (N,)
    per_mode = torch.where(mask[:, None], dist, 0.0).sum(-1) / count.clamp_min(1)[:, None]
    rows = count > 0
    return ((post * per_mode).sum(-1) * rows).sum() / rows.sum().clamp_min(1)


def _local(v: Tensor, cos: Tensor, sin: Tensor, scale: float) -> Tensor:
    """Scene vectors ``(B, A, ..., 2)`` → the frame of row ``(b, a)`` (its ``cos``,
    ``sin`` ``(B, A)``), in units of ``scale`` metres."""
    b, a = cos.shape
    flat = v.reshape(b * a, *v.shape[2:])
    out = rotate_points(flat, cos.reshape(-1), -sin.reshape(-1)) / scale
    return out.reshape(v.shape)


@register_model("mfp")
class MFP(FramedModel, LearnedPredictor):
    """Multiple Futures Prediction: K latent modes per agent, interactive GRU decoders."""

    Config = MFPConfig
    config: MFPConfig
    monitor = "nll"

    def __init__(self, config: MFPConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        c = config
        self.encoder = HistoryEncoder(3, c.embed_dim, c.encoder_dim)
        self.past_attention = NeighbourAttention(c.encoder_dim, 4, c.encoder_dim, c.att_dim)
        summary = c.encoder_dim + c.att_dim
        self.mode_head = nn.Sequential(
            nn.Linear(summary, c.att_dim), nn.ReLU(), nn.Linear(c.att_dim, c.num_modes)
        )
        self.init_state = nn.Linear(summary, c.num_modes * c.decoder_dim)
        self.step_attention = NeighbourAttention(c.decoder_dim, 2, c.encoder_dim, c.att_dim)
        self.cell = ModeGRU(c.num_modes, c.att_dim + 2, c.decoder_dim)
        self.head = GaussianHead(c.decoder_dim)

    def forward(self, batch: SceneBatch) -> ModelOutput:
        """:meth:`_forward`, under the config's augmentations while training."""
        return augmented_forward(self._forward, batch, self.config, self.training)

    def _forward(self, batch: SceneBatch) -> ModelOutput:
        cfg = self.config
        k, n_fut, n = cfg.num_modes, batch.fut.shape[1], batch.num_rows
        frame = self.row_frame(batch)
        hidden = self.encoder(frame.history(batch))  # (N, E)
        win, slot = batch.window, batch.slot()
        cos, sin = batch.padded(frame.cos), batch.padded(frame.sin)
        real = batch.agent_mask()  # (B, A)
        a = real.shape[1]
        others = ~torch.eye(a, dtype=torch.bool, device=real.device)
        enc = batch.padded(hidden)

        def pair_mask(ok: Tensor) -> Tensor:  # (N,) rows that may be attended to
            okp = batch.padded(ok, False)
            return real[:, :, None, None] & okp[:, None, None, :] & others[None, :, None, :]

        def relative(own: Tensor, theirs: Tensor) -> Tensor:
            """``own`` (N, M, C), ``theirs`` (N, C) scene, C = 2 (positions) or 4 (and
            per-step velocities) → (B, A, M, A, C) in each row's frame."""
            diff = batch.padded(theirs)[:, None, None] - batch.padded(own)[:, :, :, None]
            parts = diff.split(2, dim=-1)
            return torch.cat([_local(p, cos, sin, self.pos_scale) for p in parts], dim=-1)

        # Interactions at the last observed step: positions and per-step velocities.
        origin = batch.hist[:, -1]
        state = torch.cat([origin, batch.hist_vel[:, -1] * batch.dt], dim=-1)  # (N, 4)
        past = self.past_attention(
            enc[:, :, None],
            relative(state[:, None], state),
            enc,
            pair_mask(batch.hist_valid[:, -1]),
        )[win, slot, 0]
        summary = torch.cat([hidden, past], dim=-1)
        log_prior = torch.log_softmax(self.mode_head(summary), dim=-1)  # (N, K)
        h = torch.tanh(self.init_state(summary)).view(n, k, cfg.decoder_dim)

        cv = cv_offsets(batch, n_fut)
        cv_local = frame.vectors_to_local(cv) if cfg.residual else None
        forced = self.training and cfg.teacher_forcing
        best = log_prior.argmax(-1)
        rows = torch.arange(n, device=origin.device)
        own, theirs, ok = origin[:, None].expand(n, k, 2), origin, batch.hist_valid[:, -1]
        steps = []
        for t in range(n_fut):
            att = self.step_attention(batch.padded(h), relative(own, theirs), enc, pair_mask(ok))[
                win, slot
            ]
            h = self.cell(torch.cat([att, frame.vectors_to_local(own - origin[:, None])], -1), h)
            local = self.head(h)  # (N, K, 5), means relative to the last observed position
            if cv_local is not None:
                local = torch.cat([local[..., :2] + cv_local[:, None, t], local[..., 2:]], -1)
            step = frame.gaussian_to_scene(local)
            steps.append(step)
            if forced:
                ok = batch.fut_valid[:, t]
                theirs = torch.where(ok[:, None], batch.fut[:, t], origin + cv[:, t])
                own = theirs[:, None].expand(n, k, 2)
            else:
                own = step[..., :2]
                theirs, ok = own[rows, best], torch.ones_like(ok)
        gaussians = torch.stack(steps, dim=2)  # (N, K, F, 5)
        order = log_prior.argsort(dim=-1, descending=True)
        samples = gaussians[rows[:, None], order, :, :2]
        return ModelOutput(
            mean=gaussians[rows, best, :, :2],
            gaussian=gaussians[rows, best],
            samples=samples,
            # The target as this forward saw it: under augmentation the loss is taken
            # in the transformed window, where the mode Gaussians live.
            aux={"log_prior": log_prior, "mode_gaussian": gaussians, "target": batch.fut},
        )

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """The EM objective (minimised) and the marginal NLL (monitored), per step."""
        log_prior, gaussians, target = (
            out.aux["log_prior"],
            out.aux["mode_gaussian"],
            out.aux["target"],
        )
        mask = batch.fut_valid
        seen = gaussians
        if not self.config.nll_trains_means:
            seen = torch.cat([gaussians[..., :2].detach(), gaussians[..., 2:]], dim=-1)
        # One likelihood of every mode serves the EM terms and the weighted ADE: detaching
        # the means changes no value, so its posterior is the full Gaussians' too.
        em, nll, post = _em_terms(_mode_joint(log_prior, seen, target, mask), mask)
        losses = {"nll": nll.detach()}
        if self.config.ade_weight > 0:
            ade = mode_weighted_ade(log_prior, gaussians, target, mask, post)
            losses["mode_ade"] = ade.detach()
            em = em + self.config.ade_weight * ade
        losses["loss"] = em
        return losses
