"""Social pooling: turn neighbours' encodings in a grid into one vector per row.

All modules share one call, ``pool(hidden, batch, pairs) -> (N, out_dim)``, with
``hidden`` the ``(N, D)`` encodings of *all* rows (focal and neighbours alike) and
``pairs`` from :func:`~cftraj.models.components.grid.grid_pairs`, so a model swaps
pooling by config.  Rows with no neighbours get the output of an empty grid.  ``n_rows`` (default
``batch.num_rows``) lets a model pool for a subset of rows only: ``pairs.focal`` then
indexes that subset while ``pairs.neighbour`` still indexes ``hidden``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Literal

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.models.components.frames import last_position
from cftraj.models.components.grid import GridPairs, GridSpec

__all__ = [
    "NoPooling",
    "OccupiedSocialConvPooling",
    "PoolNetPooling",
    "Pooling",
    "PoolingKind",
    "SocialConvPooling",
    "SocialPooling",
    "build_pooling",
    "occupied_variant",
    "social_tensor",
    "window_pairs",
]

PoolingKind = Literal["social-conv", "social", "none"]


def social_tensor(hidden: Tensor, pairs: GridPairs, n_rows: int, n_cells: int) -> Tensor:
    """Scatter neighbours' encodings into each focal row's grid cells.

    Several neighbours in one cell are summed (as in S-LSTM; NGSIM's lane grid holds
    at most one vehicle per cell, so there it is a plain placement).

    Args:
        hidden: ``(N, D)`` encodings of all rows.
        pairs: ``P`` (focal, neighbour, cell) triples.
        n_rows: ``N``.
        n_cells: cells per grid; every ``pairs.cell`` must be below it.

    Returns:
        ``(N, n_cells, D)``, zero in empty cells.
    """
    d = hidden.shape[-1]
    flat = pairs.focal * n_cells + pairs.cell
    out = hidden.new_zeros(n_rows * n_cells, d)
    out = out.index_add(0, flat, hidden[pairs.neighbour])
    return out.view(n_rows, n_cells, d)


class Pooling(nn.Module, ABC):
    """Common interface; ``out_dim`` is the width of the pooled vector."""

    out_dim: int

    @abstractmethod
    def forward(
        self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs, n_rows: int | None = None
    ) -> Tensor:
        """``hidden`` ``(N, D)`` → ``(n_rows, out_dim)``."""


def _check_grid(grid: tuple[int, int]) -> tuple[int, int]:
    n_lon, n_lat = (int(g) for g in grid)
    if n_lon < 1 or n_lat < 1:
        raise ValueError(f"grid must be (n_lon, n_lat) >= 1, got {grid}")
    return n_lon, n_lat


class SocialConvPooling(Pooling):
    """Convolutional social pooling of CS-LSTM (Deo & Trivedi 2018).

    The social tensor ``(N, hidden_dim, n_lon, n_lat)`` goes through conv 3x3
    (``conv1`` channels) + LeakyReLU(0.1), conv 3x1 (``conv2`` channels) +
    LeakyReLU(0.1) and max-pool (2, 1) with padding (1, 0), then is flattened: on the
    13 x 3 grid that is ``16 x 5 x 1 = 80`` features.  Needs ``n_lon >= 5`` and
    ``n_lat >= 3``.
    """

    def __init__(
        self,
        hidden_dim: int = 128,
        grid: tuple[int, int] = (13, 3),
        conv1: int = 64,
        conv2: int = 16,
    ) -> None:
        super().__init__()
        self.n_lon, self.n_lat = _check_grid(grid)
        if self.n_lon < 5 or self.n_lat < 3:
            raise ValueError(f"social-conv pooling needs a grid of at least 5 x 3, got {grid}")
        self.hidden_dim = hidden_dim
        self.net = nn.Sequential(
            nn.Conv2d(hidden_dim, conv1, kernel_size=3),
            nn.LeakyReLU(0.1),
            nn.Conv2d(conv1, conv2, kernel_size=(3, 1)),
            nn.LeakyReLU(0.1),
            nn.MaxPool2d(kernel_size=(2, 1), padding=(1, 0)),
            nn.Flatten(),
        )
        lon_after_convs = self.n_lon - 4
        self.out_dim = conv2 * (lon_after_convs // 2 + 1) * (self.n_lat - 2)

    def forward(
        self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs, n_rows: int | None = None
    ) -> Tensor:
        """``hidden`` ``(N, hidden_dim)`` → ``(n_rows, out_dim)``."""
        n = batch.num_rows if n_rows is None else n_rows
        soc = social_tensor(hidden, pairs, n, self.n_lon * self.n_lat)  # (N, lat*lon, D)
        # cell = lat * n_lon + lon  ->  (N, n_lat, n_lon, D)  ->  (N, D, n_lon, n_lat)
        soc = soc.view(n, self.n_lat, self.n_lon, self.hidden_dim).permute(0, 3, 2, 1)
        return self.net(soc)


class SocialPooling(Pooling):
    """Social pooling of S-LSTM (Alahi et al. 2016).

    Hidden states of the neighbours in each cell are summed into ``(N, n_cells *
    hidden_dim)``, then embedded by Linear + ReLU into ``(N, out_dim)``.

    Two options shrink what that embedding can memorise; both default to the plain
    module.  ``cell_dim`` projects every encoding to ``cell_dim`` features (one
    Linear, shared by all cells) before it is summed into its cell: the embedding's
    per-cell weights are then factored through that one projection, ``n_cells *
    cell_dim * out_dim + hidden_dim * cell_dim`` weights instead of ``n_cells *
    hidden_dim * out_dim``.  ``dropout`` drops features of the flattened social tensor
    in training.  ``detach`` pools the encodings without letting the pooling's gradient
    reach them (the encoder is then trained by its own row's losses only);
    ``normalize`` pools each encoding layer-normalised (no learned scale), so its scale
    is not the pooling's to set.
    """

    def __init__(
        self,
        hidden_dim: int = 128,
        grid: tuple[int, int] = (4, 4),
        out_dim: int = 128,
        cell_dim: int | None = None,
        dropout: float = 0.0,
        detach: bool = False,
        normalize: bool = False,
    ) -> None:
        super().__init__()
        self.n_lon, self.n_lat = _check_grid(grid)
        if cell_dim is not None and cell_dim < 1:
            raise ValueError(f"cell_dim must be >= 1 or None, got {cell_dim}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout}")
        self.hidden_dim = hidden_dim
        self.out_dim = out_dim
        self.detach, self.normalize = detach, normalize
        self.cell_proj = None if cell_dim is None else nn.Linear(hidden_dim, cell_dim)
        width = hidden_dim if cell_dim is None else cell_dim
        self.drop = nn.Dropout(dropout)
        self.embed = nn.Linear(self.n_lon * self.n_lat * width, out_dim)
        self.act = nn.ReLU()

    def forward(
        self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs, n_rows: int | None = None
    ) -> Tensor:
        """``hidden`` ``(N, hidden_dim)`` → ``(n_rows, out_dim)``."""
        n = batch.num_rows if n_rows is None else n_rows
        if self.detach:
            hidden = hidden.detach()
        if self.normalize:
            hidden = nn.functional.layer_norm(hidden, hidden.shape[-1:])
        if self.cell_proj is not None:
            hidden = self.cell_proj(hidden)
        soc = social_tensor(hidden, pairs, n, self.n_lon * self.n_lat)
        return self.act(self.embed(self.drop(soc.reshape(n, -1))))


class NoPooling(Pooling):
    """No social context: ``(N, 0)``, so ablations concatenate it unchanged."""

    def __init__(self) -> None:
        super().__init__()
        self.out_dim = 0

    def forward(
        self,
        hidden: Tensor,
        batch: SceneBatch,
        pairs: GridPairs | None = None,
        n_rows: int | None = None,
    ) -> Tensor:
        """``hidden`` ``(N, D)`` → ``(n_rows, 0)``."""
        return hidden.new_zeros(batch.num_rows if n_rows is None else n_rows, 0)


def build_pooling(kind: PoolingKind, hidden_dim: int, grid: GridSpec, **options: Any) -> Pooling:
    """Pooling module by name.

    Args:
        kind: ``"social-conv"`` (:class:`SocialConvPooling`), ``"social"``
            (:class:`SocialPooling`) or ``"none"`` (:class:`NoPooling`).
        hidden_dim: width ``D`` of the encodings to pool.
        grid: the grid the pairs come from (its ``shape`` sizes the module).
        options: further constructor arguments (``conv1``/``conv2`` or ``out_dim``);
            an unknown one raises ``TypeError``.
    """
    if kind == "social-conv":
        return SocialConvPooling(hidden_dim, grid.shape, **options)
    if kind == "social":
        return SocialPooling(hidden_dim, grid.shape, **options)
    if kind == "none":
        return NoPooling(**options)
    raise ValueError(f"unknown pooling {kind!r}; expected 'social-conv', 'social' or 'none'")


class OccupiedSocialConvPooling(SocialConvPooling):
    """:class:`SocialConvPooling`, run only on rows with at least one neighbour.

    Same module, weights and output as :class:`SocialConvPooling` (it is a subclass, so
    checkpoints are interchangeable), two changes in how it computes:

    * Rows whose grid is empty all get the same vector (the network applied to an empty
      grid), so it is computed once instead of once per row.  On NGSIM's lane grid only
      each window's ego has a grid at all: with 5 neighbours per ego that skips 5 of every
      6 convolutions.
    * The social tensor is scattered longitudinal-cell-major, so its ``(R, D, n_lon,
      n_lat)`` view is already channels-last in memory: the convolutions read it without
      a transposing copy and take oneDNN's channels-last path (about twice as fast on CPU
      as the default layout for these shapes, measured by ``benchmarks/perf/train_throughput.py``'s
      profile).
    """

    def forward(
        self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs, n_rows: int | None = None
    ) -> Tensor:
        """``hidden`` ``(N, hidden_dim)`` → ``(n_rows, out_dim)``."""
        n, d = batch.num_rows if n_rows is None else n_rows, self.hidden_dim
        occupied = torch.zeros(n, dtype=torch.bool, device=hidden.device)
        occupied[pairs.focal] = True
        (rows,) = occupied.nonzero(as_tuple=True)
        compact = torch.cumsum(occupied, 0) - 1
        # cell = lat * n_lon + lon  ->  lon * n_lat + lat (longitudinal-major)
        cell = (pairs.cell % self.n_lon) * self.n_lat + pairs.cell // self.n_lon
        local = GridPairs(compact[pairs.focal], pairs.neighbour, cell)
        soc = social_tensor(hidden, local, len(rows), self.n_lon * self.n_lat)
        # (R, n_lon, n_lat, D) viewed as (R, D, n_lon, n_lat): channels-last, no copy.
        soc = soc.view(len(rows), self.n_lon, self.n_lat, d).permute(0, 3, 1, 2)
        pooled = self.net(soc)
        if len(rows) == n:
            return pooled
        empty = self.net(hidden.new_zeros(1, self.n_lon, self.n_lat, d).permute(0, 3, 1, 2))
        return empty.expand(n, -1).index_copy(0, rows, pooled)


def occupied_variant(pool: Pooling) -> Pooling:
    """``pool`` as an :class:`OccupiedSocialConvPooling` (fresh weights of the same
    shapes) if it is a :class:`SocialConvPooling`, else ``pool`` itself."""
    if not isinstance(pool, SocialConvPooling) or isinstance(pool, OccupiedSocialConvPooling):
        return pool
    conv1, conv2 = pool.net[0], pool.net[2]
    assert isinstance(conv1, torch.nn.Conv2d) and isinstance(conv2, torch.nn.Conv2d)
    return OccupiedSocialConvPooling(
        pool.hidden_dim, (pool.n_lon, pool.n_lat), conv1.out_channels, conv2.out_channels
    )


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

    def forward(
        self,
        hidden: Tensor,
        batch: SceneBatch,
        pairs: GridPairs | None = None,
        n_rows: int | None = None,
    ) -> Tensor:
        """``hidden`` ``(N, D)`` → ``(N, out_dim)`` (every row; ``pairs`` and ``n_rows``
        are not used)."""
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
