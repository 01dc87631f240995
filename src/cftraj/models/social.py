"""Encoder–pooling–decoder predictors: V-LSTM, and the core CF-LSTM and S-/CS-LSTM share.

One LSTM encoder (shared by focal agents and neighbours) reads every row's relative
history; a pooling module (social-conv as in CS-LSTM, social as in S-LSTM, or none)
summarises the neighbours on a grid around each row; an LSTM decoder turns
``[own dynamics, pooled social features]`` into a bivariate Gaussian per future step.
Which pooling is a config value, so an ablation is a config change.

All rows of a batch are predicted (collision metrics need every agent's prediction);
the loss is the bivariate Gaussian NLL over rows and valid future steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.metrics.nll import masked_mean_nll
from cftraj.models.components import (
    GridSpec,
    HistoryEncoder,
    LSTMDecoder,
    build_pooling,
    gaussian_to_absolute,
    grid_pairs,
    relative_history,
)
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput, register_model


@dataclass
class SocialLSTMConfig:
    """Hyperparameters of the encoder–pooling–decoder family.

    Attributes:
        embed_dim: input embedding width.
        hidden_dim: encoder LSTM hidden size (128 as in the method).
        dyn_dim: embedding of a row's own encoding before the decoder.
        decoder_dim: decoder LSTM hidden size (128).
        pooling: ``social-conv`` (CS-LSTM), ``social`` (S-LSTM) or ``none`` (V-LSTM).
        grid: overrides the dataset's neighbour grid (GridSpec keyword arguments).
        residual: the decoder's means are offsets from the constant-velocity
            extrapolation of the last observed step rather than from the last position.
            The target then starts at the right scale (vehicles cover 150 m in 5 s), so
            short CPU trainings learn the interaction-driven deviations instead of
            spending epochs on the drift; ``false`` gives the plain parameterisation.
    """

    embed_dim: int = 32
    hidden_dim: int = 128
    dyn_dim: int = 32
    decoder_dim: int = 128
    pooling: Literal["social-conv", "social", "none"] = "social-conv"
    grid: dict[str, Any] | None = None
    residual: bool = True


class SocialLSTM(LearnedPredictor):
    """The shared encoder–pooling–decoder; subclasses fix the registry name and defaults."""

    Config = SocialLSTMConfig

    def __init__(self, config: SocialLSTMConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        grid_kwargs = config.grid if config.grid is not None else context.grid
        self.grid = GridSpec(**grid_kwargs) if grid_kwargs else GridSpec.metric(13, 3, 4.6)
        self.encoder = HistoryEncoder(3, config.embed_dim, config.hidden_dim)
        self.pool = build_pooling(config.pooling, config.hidden_dim, self.grid)
        self.dyn = nn.Sequential(nn.Linear(config.hidden_dim, config.dyn_dim), nn.LeakyReLU(0.1))
        self.context_dim = config.dyn_dim + self.pool.out_dim
        self.decoder = LSTMDecoder(self.context_dim, config.decoder_dim, context.n_fut)

    def encode(self, batch: SceneBatch) -> tuple[Tensor, Tensor, Tensor]:
        """Per-row encoding ``(N, hidden)``, pooled social features ``(N, pool_dim)`` and the
        decoder context ``(N, context_dim)``."""
        hidden = self.encoder(relative_history(batch))
        pairs = grid_pairs(batch, self.grid)
        social = self.pool(hidden, batch, pairs)
        context = _cat(self.dyn(hidden), social)
        return hidden, social, context

    def decode(self, batch: SceneBatch, context: Tensor) -> ModelOutput:
        """Absolute bivariate Gaussians ``(N, F, 5)`` from the decoder context."""
        rel = self.decoder(context, batch.fut.shape[1])
        if self.config.residual:
            rel = torch.cat([rel[..., :2] + cv_offsets(batch, rel.shape[1]), rel[..., 2:]], -1)
        gaussian = gaussian_to_absolute(rel, batch)
        return ModelOutput(mean=gaussian[..., :2], gaussian=gaussian)

    def forward(self, batch: SceneBatch) -> ModelOutput:
        hidden, social, context = self.encode(batch)
        out = self.decode(batch, context)
        out.aux.update({"hidden": hidden, "social": social, "context": context})
        return out

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        assert out.gaussian is not None
        nll = masked_mean_nll(out.gaussian, batch.fut, batch.fut_valid)
        return {"loss": nll, "nll": nll.detach()}


def cv_offsets(batch: SceneBatch, n_fut: int) -> Tensor:
    """``(N, F, 2)`` constant-velocity offsets from the last observed position, metres
    (zero for an agent whose previous point is missing)."""
    last = batch.hist[:, -1]
    if batch.hist.shape[1] < 2:
        return torch.zeros(batch.num_rows, n_fut, 2, dtype=last.dtype, device=last.device)
    both = batch.hist_valid[:, -1] & batch.hist_valid[:, -2]
    step = torch.where(both[:, None], last - batch.hist[:, -2], 0.0)
    k = torch.arange(1, n_fut + 1, dtype=step.dtype, device=step.device)
    return k[None, :, None] * step[:, None, :]


def _cat(a: Tensor, b: Tensor) -> Tensor:
    return a if b.shape[-1] == 0 else torch.cat([a, b], dim=-1)


@dataclass
class VanillaLSTMConfig(SocialLSTMConfig):
    """V-LSTM has no pooling."""

    pooling: Literal["none"] = "none"


@register_model("v-lstm")
class VanillaLSTM(SocialLSTM):
    """V-LSTM: encoder–decoder on each agent's own history only."""

    Config = VanillaLSTMConfig
