"""MATF GAN (Zhao et al. 2019): Multi-Agent Tensor Fusion with adversarial training.

Every row's history is encoded by the shared
:class:`~cftraj.models.components.HistoryEncoder` in its own frame.  The encodings of a
window's agents are then placed on one spatial tensor at their positions (the agent
encodings keep their spatial layout), next to a scene channel, and fused by a small
convolutional encoder–decoder with a skip connection (:class:`TensorFusion`, MATF's
U-Net-like fusion).  Each agent's fused vector is read back from its cell and added to
its own encoding (a residual, so an agent off the tensor keeps its own); an LSTM
decoder turns ``[fused encoding, noise]`` into a track of positions, offsets from the
constant-velocity extrapolation where ``residual`` is set.

The tensor is the window's in the frame of its first row (the ego): on data with a
metric grid, ``tensor_lon x tensor_lat`` square cells of ``tensor_cell`` metres
centred on the ego (:func:`~cftraj.models.components.grid_pairs` places the others);
on lane-grid data (NGSIM), the 13 x 3 lane grid of the prepared windows.  There is no
scene image here: the scene channel is empty (zeros) on metric grids and marks the
lanes (ones) on the lane grid, whose cells are all lane cells.

The discriminator repeats the structure on whole tracks: an encoder over each row's
observed and future positions, its own tensor fusion over the window (so it judges the
agents' futures jointly), and an MLP to one logit per row; it scores the focal rows.
Training alternates the steps of :func:`cftraj.train.adversarial.adversarial_step`
with MATF's generator loss, the L2 error of a sample plus the adversarial loss
(``k: 1``: the variety loss of one sample is its L2 error).  In eval mode ``forward``
returns the sampling config's ``samples`` samples per row and ``mean`` = sample 0, its
noise seeded by its ``seed`` and the batch's first window.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.models.base import register_model
from cftraj.models.components import (
    AugmentConfig,
    FrameConfig,
    FramedModel,
    GridPairs,
    GridSpec,
    HistoryEncoder,
    grid_pairs,
    social_tensor,
)
from cftraj.models.components.decoder import constant_input_lstm
from cftraj.models.learned import (
    AdversarialPredictor,
    ModelContext,
    check_adversarial_config,
)

__all__ = ["MATFConfig", "MATFGAN", "TensorFusion", "window_placement"]


@dataclass
class MATFConfig(FrameConfig, AugmentConfig):
    """MATF GAN hyperparameters.

    Attributes:
        embed_dim: per-step embedding of the encoders.
        encoder_dim: encoder LSTM size (an agent's channels on the tensor).
        fusion_dim: channels of the fusion convolutions.
        decoder_dim: decoder LSTM size.
        noise_dim: Gaussian noise entries fed to the decoder with the encoding.
        tensor_lon, tensor_lat: cells of the spatial tensor along and across the ego's
            heading on metric-grid data (lane-grid data use the 13 x 3 lane grid).
        tensor_cell: side of a cell, metres (``None``: the dataset grid's cell size).
        disc_dim: the discriminator's encoder size.
        k: samples per row in the generator's L2 (variety) loss; 1 is MATF's L2 loss.
        l2_weight, adv_weight: weights of the L2 and adversarial losses.
        d_steps, g_steps: discriminator and generator steps per batch.
        d_lr_scale: discriminator learning rate = trainer lr x this.
        g_clip: max gradient norm of the generator (0: no clipping).
        real_label: target of real tracks for the discriminator.
        residual, frame, pos_scale, augment_rotation, augment_mirror, augment_speed: the
            shared ones.
    """

    embed_dim: int = 16
    encoder_dim: int = 32
    fusion_dim: int = 32
    decoder_dim: int = 64
    noise_dim: int = 16
    tensor_lon: int = 32
    tensor_lat: int = 32
    tensor_cell: float | None = None
    disc_dim: int = 32
    k: int = 1
    l2_weight: float = 1.0
    adv_weight: float = 1.0
    d_steps: int = 1
    g_steps: int = 1
    d_lr_scale: float = 1.0
    g_clip: float = 1.5
    real_label: float = 0.9

    def __post_init__(self) -> None:
        super().__post_init__()
        check_adversarial_config(self)
        if self.noise_dim < 0 or min(self.tensor_lon, self.tensor_lat) < 1:
            raise ValueError("noise_dim must be >= 0 and the tensor at least 1 x 1 cells")
        if self.tensor_cell is not None and not self.tensor_cell > 0:
            raise ValueError(f"tensor_cell must be positive metres, got {self.tensor_cell}")


def window_placement(batch: SceneBatch, spec: GridSpec) -> GridPairs:
    """Where each row of a window sits on the window's tensor: ``(window, row, cell)``.

    The tensor is ``spec``'s grid around each window's first row (the ego), which sits
    in the centre cell; the other rows in the ego's grid (:func:`grid_pairs`) in their
    cells; rows outside it, or not observed at the last step, are not placed.

    Returns:
        :class:`~cftraj.models.components.GridPairs` whose ``focal`` is the window
        (``0..B-1``), ``neighbour`` the row and ``cell`` its flattened cell
        ``lat * n_lon + lon``.
    """
    pairs = grid_pairs(batch, spec)
    ego = batch.window_ptr[:-1]
    of_ego = pairs.focal == ego[batch.window[pairs.focal]]
    centre = (spec.n_lat // 2) * spec.n_lon + spec.n_lon // 2
    seen = batch.hist_valid[ego, -1]
    windows = torch.arange(batch.num_windows, device=ego.device)[seen]
    return GridPairs(
        torch.cat([windows, batch.window[pairs.neighbour[of_ego]]]),
        torch.cat([ego[seen], pairs.neighbour[of_ego]]),
        torch.cat([torch.full_like(windows, centre), pairs.cell[of_ego]]),
    )


class TensorFusion(nn.Module):
    """MATF's fusion of a spatial tensor: a convolutional encoder–decoder, one
    stride-2 level with a skip connection, same output size as input.

    Args:
        in_ch: channels in (agent channels plus the scene channel).
        ch: channels of the hidden convolutions.
        out_ch: channels out (an agent's encoding width).
    """

    def __init__(self, in_ch: int, ch: int, out_ch: int) -> None:
        super().__init__()
        act = nn.LeakyReLU(0.2)
        self.inner = nn.Sequential(nn.Conv2d(in_ch, ch, 3, padding=1), act)
        self.down = nn.Sequential(
            nn.Conv2d(ch, ch, 3, stride=2, padding=1), act, nn.Conv2d(ch, ch, 3, padding=1), act
        )
        self.out = nn.Conv2d(2 * ch, out_ch, 3, padding=1)

    def forward(self, x: Tensor) -> Tensor:
        """``(B, in_ch, H, W)`` → ``(B, out_ch, H, W)``."""
        skip = self.inner(x)
        low = F.interpolate(self.down(skip), size=skip.shape[-2:], mode="nearest")
        return self.out(torch.cat([skip, low], dim=1))


class _FusedEncoder(nn.Module):
    """Encoder + tensor fusion: each row's encoding plus its fused slice ``(N, D)``."""

    def __init__(self, embed_dim: int, hidden_dim: int, fusion_dim: int) -> None:
        super().__init__()
        self.encoder = HistoryEncoder(3, embed_dim, hidden_dim)
        self.fusion = TensorFusion(hidden_dim + 1, fusion_dim, hidden_dim)

    def forward(
        self, x: Tensor, batch: SceneBatch, place: GridPairs, shape: tuple[int, int], road: float
    ) -> Tensor:
        hidden = self.encoder(x)  # (N, D)
        n_lon, n_lat = shape
        b, d = batch.num_windows, hidden.shape[-1]
        grid = social_tensor(hidden, place, b, n_lon * n_lat)  # (B, cells, D)
        grid = grid.transpose(1, 2).reshape(b, d, n_lat, n_lon)
        scene = grid.new_full((b, 1, n_lat, n_lon), road)
        fused = self.fusion(torch.cat([grid, scene], dim=1)).flatten(2)  # (B, D, cells)
        out = torch.zeros_like(hidden)
        out = out.index_copy(0, place.neighbour, fused[place.focal, :, place.cell])
        return hidden + out


@register_model("matf-gan")
class MATFGAN(FramedModel, AdversarialPredictor):
    """MATF GAN: agents' encodings fused on a spatial tensor; noise; an LSTM decoder;
    a discriminator with its own fusion, trained in alternation."""

    Config = MATFConfig
    config: MATFConfig

    def __init__(self, config: MATFConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        c = config
        self.generator_encoder = _FusedEncoder(c.embed_dim, c.encoder_dim, c.fusion_dim)
        self.dec_lstm = nn.LSTM(c.encoder_dim + c.noise_dim, c.decoder_dim, batch_first=True)
        self.dec_out = nn.Linear(c.decoder_dim, 2)
        self.discriminator = nn.ModuleDict(
            {
                "encoder": _FusedEncoder(c.embed_dim, c.disc_dim, c.fusion_dim),
                "classifier": nn.Sequential(
                    nn.Linear(c.disc_dim, c.disc_dim), nn.LeakyReLU(0.2), nn.Linear(c.disc_dim, 1)
                ),
            }
        )

    def tensor_spec(self) -> GridSpec:
        """The spatial tensor's grid: the lane grid on lane-grid data, else metric."""
        grid = self.context.grid
        if grid is not None and grid.kind == "lane":
            return GridSpec.lane()
        c = self.config
        cell = c.tensor_cell if c.tensor_cell is not None else getattr(grid, "cell_size", None)
        if cell is None:
            raise ValueError("matf-gan needs tensor_cell (metres) where the dataset has no grid")
        return GridSpec.metric(c.tensor_lon, c.tensor_lat, float(cell))

    def _fused(self, net: _FusedEncoder, x: Tensor, batch: SceneBatch) -> Tensor:
        spec = self.tensor_spec()
        road = 1.0 if spec.kind == "lane" else 0.0
        return net(x, batch, window_placement(batch, spec), spec.shape, road)

    # -- generator --------------------------------------------------------------------
    def generate(
        self, batch: SceneBatch, k: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """``(N, k, F, 2)`` sampled futures, absolute metres."""
        frame = self.row_frame(batch)
        context = self._fused(self.generator_encoder, frame.history(batch), batch)
        n, n_fut = batch.num_rows, batch.fut.shape[1]
        z = torch.randn(n, k, self.config.noise_dim, generator=generator, device=context.device)
        x = torch.cat([context[:, None].expand(-1, k, -1), z.to(context.dtype)], dim=-1)
        rel = self.dec_out(constant_input_lstm(self.dec_lstm, x.reshape(n * k, -1), n_fut))
        rel = rel.view(n, k, n_fut, 2)
        if self.config.residual:
            rel = rel + self.local_cv_offsets(batch, frame, n_fut)[:, None]
        return frame.points_to_scene(rel)

    # -- adversarial losses (the step is cftraj.train.adversarial) ---------------------
    def _scores(self, batch: SceneBatch, future: Tensor) -> Tensor:
        """Discriminator logits of the focal rows, every row following ``future``."""
        frame = self.row_frame(batch)
        track = torch.cat([batch.hist, future], dim=1)
        valid = torch.cat([batch.hist_valid, batch.fut_valid], dim=1)
        rel = torch.where(valid[..., None], track - batch.hist[:, -1:], 0.0)
        x = torch.cat([frame.vectors_to_local(rel), valid[..., None].to(rel.dtype)], dim=-1)
        disc = self.discriminator
        fused = self._fused(disc["encoder"], x, batch)  # type: ignore[arg-type]
        return disc["classifier"](fused[batch.focal])[:, 0]
