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
    RowFrame,
    build_pooling,
    grid_pairs,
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
        frame: ``heading`` reads histories and writes predictions in each row's
            heading-aligned frame (rotation-invariant: a left turn is one pattern in
            every direction); ``scene`` keeps the scene's axes (models saved before
            this option existed).
        pos_scale: metres per network unit; ``None`` takes the dataset's
            (``ModelContext.pos_scale``).
    """

    embed_dim: int = 32
    hidden_dim: int = 128
    dyn_dim: int = 32
    decoder_dim: int = 128
    pooling: Literal["social-conv", "social", "none"] = "social-conv"
    grid: dict[str, Any] | None = None
    residual: bool = True
    frame: Literal["scene", "heading"] = "scene"
    pos_scale: float | None = None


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

    @property
    def pos_scale(self) -> float:
        scale = self.config.pos_scale
        return self.context.pos_scale if scale is None else float(scale)

    def row_frame(self, batch: SceneBatch) -> RowFrame:
        """The local frame the networks read and write in (see ``frame``, ``pos_scale``)."""
        return RowFrame.of(batch, rotate=self.config.frame == "heading", scale=self.pos_scale)

    def to_scene(self, batch: SceneBatch, rel: Tensor, frame: RowFrame | None = None) -> Tensor:
        """Decoder Gaussians ``(N, ..., F, 5)`` in the local frame → absolute scene
        metres, with the constant-velocity offsets added if ``residual``."""
        frame = self.row_frame(batch) if frame is None else frame
        if self.config.residual:
            n_fut = rel.shape[-2]
            cv = frame.vectors_to_local(cv_offsets(batch, n_fut))
            cv = cv.reshape(cv.shape[0], *([1] * (rel.ndim - 3)), n_fut, 2)
            rel = torch.cat([rel[..., :2] + cv, rel[..., 2:]], dim=-1)
        return frame.gaussian_to_scene(rel)

    def encode(self, batch: SceneBatch) -> tuple[Tensor, Tensor, Tensor]:
        """Per-row encoding ``(N, hidden)``, pooled social features ``(N, pool_dim)`` and the
        decoder context ``(N, context_dim)``."""
        hidden = self.encoder(self.row_frame(batch).history(batch))
        pairs = grid_pairs(batch, self.grid)
        social = self.pool(hidden, batch, pairs)
        context = _cat(self.dyn(hidden), social)
        return hidden, social, context

    def decode(self, batch: SceneBatch, context: Tensor) -> ModelOutput:
        """Absolute bivariate Gaussians ``(N, F, 5)`` from the decoder context."""
        gaussian = self.to_scene(batch, self.decoder(context, batch.fut.shape[1]))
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
