"""A conditional VAE trajectory predictor: CF-LSTM's backbone with a latent, no teacher.

The :class:`~cftraj.models.social.SocialLSTM` encoder and pooling give each row's
context ``c``; a latent ``z`` (``z_dim``) enters the decoder as ``[c, z]``:

* posterior ``q(z | c, future) = N(mu_q, diag(var_q))``: an LSTM over the true future
  (relative to the last observed position) and a linear map of ``[c, f]``;
* prior ``p(z | c)``: a learned Gaussian from ``c`` (``prior: learned``, default) or
  ``N(0, I)`` (``prior: standard``);
* decoder: the family's LSTM decoder of bivariate Gaussians on ``[c, z]``, its means
  offsets from the constant-velocity extrapolation where ``residual`` (the family's
  default) is set.

Training minimises ``reconstruction + beta * KL(q || p)`` per row, with ``z`` drawn
from the posterior by reparameterisation; the reconstruction is the Gaussian NLL
(``recon: nll``) or the squared error of the means (``recon: l2``).  With
``prior_ade_weight`` > 0 the prediction that is evaluated, the decode of the prior mean,
is trained too: its ADE, times that weight, is added to the loss.  Without it nothing
trains that decode directly: the decoder only ever sees posterior latents, and the
prior's mean is pulled towards their average by the KL, which is not the latent of the
best deterministic future (docs/baselines.md, "The VAE's mean").  In eval mode
``forward`` decodes the prior mean for ``mean``/``gaussian`` and the sampling config's
``samples`` prior draws for ``samples`` (their means; the draws follow its ``draws``,
``coupling`` and ``spread``, applied to the latent's standard normal draws:
:meth:`VAE.latent_draws`); it never reads the future, and neither
does the validation loss, which is the reconstruction loss of that prediction.

Checkpoints and early stopping follow the validation ADE of the prior-mean prediction,
not that loss: the decoder learns its sigmas from posterior latents, so the NLL at the
prior mean grows while its ADE improves (on ETH/UCY more than tenfold in five epochs), and
selecting on it kept the first epoch every time.

This is the student without its teacher-matching term, so it isolates what a latent
alone buys.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.losses.gmm import kl_diag_gaussians
from cftraj.losses.point import masked_mean_distance, masked_mean_sq_error, window_weights
from cftraj.metrics.nll import masked_mean_nll
from cftraj.models.base import register_model
from cftraj.models.components import (
    HistoryEncoder,
    LSTMDecoder,
    last_position,
    normal_draws,
)
from cftraj.models.learned import ModelContext, ModelOutput
from cftraj.models.social import SocialLSTM, SocialLSTMConfig
from cftraj.sampling import SamplingConfig, SamplingSupport

__all__ = ["VAE", "VAEConfig"]

#: Bounds of the latent log-variances: keeps ``exp`` finite and the KL well conditioned.
LOGVAR_MIN, LOGVAR_MAX = -10.0, 5.0


@dataclass
class VAEConfig(SocialLSTMConfig):
    """CVAE hyperparameters (the encoder/pooling/decoder ones are inherited).

    Attributes:
        z_dim: latent width.
        future_dim: hidden size of the posterior's LSTM over the future.
        prior: ``learned`` (``p(z | context)``) or ``standard`` (``N(0, I)``).
        beta: weight of the KL term.
        recon: ``nll`` (bivariate Gaussian NLL) or ``l2`` (squared error of the means).
        prior_ade_weight: weight of the ADE of the prior-mean decode (the evaluated
            mean) in the training loss; 0 leaves it out.
    """

    z_dim: int = 16
    future_dim: int = 64
    prior: Literal["learned", "standard"] = "learned"
    beta: float = 1.0
    recon: Literal["nll", "l2"] = "nll"
    prior_ade_weight: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.z_dim < 1 or self.future_dim < 1 or self.beta < 0:
            raise ValueError("z_dim and future_dim must be >= 1 and beta >= 0")
        if self.prior_ade_weight < 0:
            raise ValueError(f"prior_ade_weight must be >= 0, got {self.prior_ade_weight}")


def _gaussian(params: Tensor) -> tuple[Tensor, Tensor]:
    mu, logvar = params.chunk(2, dim=-1)
    return mu, logvar.clamp(LOGVAR_MIN, LOGVAR_MAX).exp()


@register_model("vae")
class VAE(SocialLSTM):
    """Conditional VAE on the encoder–pooling–decoder backbone."""

    Config = VAEConfig
    config: VAEConfig
    #: See the module docstring: the prior-mean NLL is no measure of progress.
    monitor = "ade"
    #: Its samples are decodes of prior draws: their shape and mean are the decoder's.
    sampling = SamplingConfig(samples=20)
    sampling_support = SamplingSupport(
        frozenset(SocialLSTM.sampling_support.options - {"shape", "mean"}),
        "vae samples its latent, not its Gaussians",
        min_samples=1,
    )

    def __init__(self, config: VAEConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        self.future_encoder = HistoryEncoder(3, config.embed_dim, config.future_dim)
        self.posterior = nn.Linear(self.context_dim + config.future_dim, 2 * config.z_dim)
        if config.prior == "learned":
            self.prior_net = nn.Sequential(
                nn.Linear(self.context_dim, self.context_dim),
                nn.LeakyReLU(0.1),
                nn.Linear(self.context_dim, 2 * config.z_dim),
            )
        # The decoder also reads z, so it replaces the parent's.
        self.decoder = LSTMDecoder(
            self.context_dim + config.z_dim, config.decoder_dim, context.n_fut
        )

    def prior(self, context: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and variance ``(N, z_dim)`` of ``p(z | context)``."""
        if self.config.prior == "standard":
            zeros = context.new_zeros(context.shape[0], self.config.z_dim)
            return zeros, torch.ones_like(zeros)
        return _gaussian(self.prior_net(context))

    def posterior_of(self, batch: SceneBatch, context: Tensor) -> tuple[Tensor, Tensor]:
        """Mean and variance ``(N, z_dim)`` of ``q(z | context, future)`` (training only)."""
        valid = batch.fut_valid
        rel = self.row_frame(batch).vectors_to_local(batch.fut - last_position(batch)[:, None, :])
        rel = torch.where(valid[..., None], rel, 0.0)
        feat = self.future_encoder(torch.cat([rel, valid[..., None].to(rel.dtype)], dim=-1))
        return _gaussian(self.posterior(torch.cat([context, feat], dim=-1)))

    def decode_z(self, batch: SceneBatch, context: Tensor, z: Tensor) -> Tensor:
        """Absolute Gaussians from ``context`` ``(N, C)`` and ``z`` ``(N, S, z_dim)``:
        ``(N, S, F, 5)``."""
        n, s = z.shape[:2]
        inputs = torch.cat([context[:, None].expand(-1, s, -1), z], dim=-1).reshape(n * s, -1)
        n_fut = batch.fut.shape[1]
        return self.to_scene(batch, self.decoder(inputs, n_fut).view(n, s, n_fut, 5))

    def _forward(self, batch: SceneBatch) -> ModelOutput:
        _, social, context = self.encode(batch)
        mu_p, var_p = self.prior(context)
        aux = {"social": social, "context": context, "mu_p": mu_p, "var_p": var_p}
        if self.training:
            mu_q, var_q = self.posterior_of(batch, context)
            z = (mu_q + var_q.sqrt() * torch.randn_like(mu_q))[:, None]
            if self.config.prior_ade_weight > 0:  # one decoder pass for both latents
                z = torch.cat([z, mu_p[:, None]], dim=1)
            decoded = self.decode_z(batch, context, z)
            gaussian = decoded[:, 0]
            aux.update(mu_q=mu_q, var_q=var_q)
            if self.config.prior_ade_weight > 0:
                aux["prior_mean"] = decoded[:, 1, :, :2]
            return ModelOutput(mean=gaussian[..., :2], gaussian=gaussian, aux=aux)
        gen = torch.Generator(device=context.device)
        first = int(batch.window_index[0]) if batch.num_windows else 0
        gen.manual_seed(self.sampling.seed * 1_000_003 + first)
        eps = self.latent_draws(batch, gen).to(mu_p)
        z = torch.cat([mu_p[:, None], mu_p[:, None] + var_p.sqrt()[:, None] * eps], 1)
        decoded = self.decode_z(batch, context, z)  # (N, 1 + K, F, 5)
        gaussian = decoded[:, 0]
        return ModelOutput(
            mean=gaussian[..., :2], gaussian=gaussian, samples=decoded[:, 1:, :, :2], aux=aux
        )

    def latent_draws(self, batch: SceneBatch, gen: torch.Generator) -> Tensor:
        """The ``(N, K, z_dim)`` standard normal draws of the evaluation samples' latents
        under the sampling config's ``draws``, ``coupling`` (``window``: a window's agents
        share each draw, so joint sample ``k`` puts every agent at the same quantile of
        its prior) and ``spread`` (a factor on the draws)."""
        sc = self.sampling
        window = sc.coupling == "window"
        n = batch.num_windows if window else batch.num_rows
        eps = normal_draws(n, sc.samples, gen, sc.draws, gen.device, dim=self.config.z_dim)
        if window:
            eps = eps[batch.window]
        return eps * sc.spread

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        assert out.gaussian is not None and out.mean is not None
        mask = batch.fut_valid
        rows = self.row_weights(batch, mask)
        if self.config.recon == "nll":
            recon = masked_mean_nll(self.nll_params(out.gaussian), batch.fut, mask, rows)
        else:
            recon = masked_mean_sq_error(out.mean, batch.fut, mask, rows)
        losses = {"recon": recon.detach()}
        recon = recon + self.point_losses(out.mean, batch.fut, mask, losses, rows)
        if "mu_q" in out.aux:
            kl = kl_diag_gaussians(
                out.aux["mu_q"], out.aux["var_q"], out.aux["mu_p"], out.aux["var_p"]
            )
            # The ELBO of a row is the sum of its F steps' NLL plus its KL; the
            # reconstruction here is a mean over steps, so the KL is divided by F too.
            if rows is None:
                kl = kl.mean()
            else:  # ``balance: windows``: the mean of the windows' means
                each = window_weights(torch.ones_like(mask[:, :1]), batch.window, batch.num_windows)
                kl = (kl * each).sum() / batch.num_windows
            kl = kl / batch.fut.shape[1]
            losses["kl"] = kl.detach()
            losses["loss"] = recon + self.config.beta * kl
            if "prior_mean" in out.aux:
                prior_dist = masked_mean_distance(out.aux["prior_mean"], batch.fut, mask, rows)
                losses["prior_dist"] = prior_dist.detach()
                losses["loss"] = losses["loss"] + self.config.prior_ade_weight * prior_dist
        else:
            losses["loss"] = recon
        losses["loss"] = losses["loss"] + self.collision_losses(batch, out, losses)
        losses["loss"] = losses["loss"] + self.nce_loss(batch, out, losses)
        return losses
