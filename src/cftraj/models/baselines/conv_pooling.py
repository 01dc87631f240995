"""Convolutional social pooling computed only where a grid is occupied.

Same module, weights and output as :class:`~cftraj.models.components.SocialConvPooling`
(it is a subclass, so checkpoints are interchangeable), two changes in how it computes:

* Rows whose grid is empty all get the same vector (the network applied to an empty
  grid), so it is computed once instead of once per row.  On NGSIM's lane grid only
  each window's ego has a grid at all: with 5 neighbours per ego that skips 5 of every
  6 convolutions.
* The social tensor is scattered longitudinal-cell-major, so its ``(R, D, n_lon,
  n_lat)`` view is already channels-last in memory: the convolutions read it without
  a transposing copy and take oneDNN's channels-last path (about twice as fast on CPU
  as the default layout for these shapes, measured by ``benchmarks/train_throughput.py``'s
  profile).
"""

from __future__ import annotations

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.models.components import GridPairs, Pooling, SocialConvPooling, social_tensor

__all__ = ["OccupiedSocialConvPooling", "occupied_variant"]


class OccupiedSocialConvPooling(SocialConvPooling):
    """:class:`SocialConvPooling`, run only on rows with at least one neighbour."""

    def forward(self, hidden: Tensor, batch: SceneBatch, pairs: GridPairs) -> Tensor:
        """``hidden`` ``(N, hidden_dim)`` → ``(N, out_dim)``."""
        n, d = batch.num_rows, self.hidden_dim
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
