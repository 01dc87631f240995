"""Neighbour occupancy grids: which other rows of a window fall in which cell.

Two layouts share one output, a list of ``P`` (focal row, neighbour row, cell) pairs
that the pooling modules scatter into a ``(N, cells, D)`` social tensor:

* ``metric``: ``n_lon x n_lat`` square cells of ``cell_size`` metres centred on every
  row's last observed position, in a frame aligned with its heading (direction of its
  last observed displacement, +x if it did not move).  ``lon`` runs along the heading,
  ``lat`` to its left (a right-handed frame); index 0 is the farthest-behind row and
  the farthest-right column.  Every row gets a grid: predictions are made for all rows.
* ``lane``: the NGSIM 13 x 3 lane grid, whose cell of each neighbour row relative to
  its window's ego (the window's first row) is precomputed by the dataset adapter in
  ``batch.extras["grid_cell"]`` (``-1`` for the ego and for rows outside the grid).
  Only the ego gets a grid.

Cells are flattened as ``cell = lat * n_lon + lon`` in both layouts, so
``lon = cell % n_lon`` and ``lat = cell // n_lon``.

A metric grid of a window with many agents (:data:`SPARSE_AGENTS`) looks only at the
pairs a uniform grid finds within the grid's reach (:mod:`cftraj.metrics.pairs`), with the
same arithmetic pair by pair: the same pairs, in the same order, at a cost linear in the
agents at a fixed density.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.data.grid import LANE_GRID_CELL_KEY, LANE_GRID_SHAPE, GridKind, GridSpec
from cftraj.geometry import to_frame
from cftraj.metrics.pairs import near_pairs
from cftraj.models.components.frames import last_heading, last_position

__all__ = [
    "LANE_GRID_CELL_KEY",
    "LANE_GRID_SHAPE",
    "GridKind",
    "GridPairs",
    "GridSpec",
    "grid_pairs",
]


class GridPairs(NamedTuple):
    """``P`` (focal, neighbour, cell) triples, sorted by focal then neighbour row.

    Attributes:
        focal: ``(P,)`` int64 row whose grid it is.
        neighbour: ``(P,)`` int64 other row of the same window inside that grid.
        cell: ``(P,)`` int64 flattened cell ``lat * n_lon + lon`` of the neighbour.
    """

    focal: Tensor
    neighbour: Tensor
    cell: Tensor


def grid_pairs(batch: SceneBatch, spec: GridSpec) -> GridPairs:
    """Every (row, other row of its window, cell) with the other row inside the grid.

    Occupancy is taken at the last observed step; rows not valid there are neither
    focal nor neighbour.  No row is its own neighbour; rows of different windows are
    never paired.

    Returns:
        :class:`GridPairs` of ``(P,)`` int64 tensors.
    """
    if spec.kind == "metric":
        return _metric_pairs(batch, spec)
    return _lane_pairs(batch)


#: From this many agents in a batch's largest window, metric grids are found with the
#: grid-bounded pair search (the same pairs; ``benchmarks/perf/scene_scaling.py``).
SPARSE_AGENTS = 256


def _metric_cells(offset: Tensor, head: Tensor, spec: GridSpec) -> tuple[Tensor, Tensor, Tensor]:
    """Cell indices ``(i_lon, i_lat)`` of offsets (neighbour minus focal) in the focal
    rows' frames (``head`` its heading's cosine and sine), and whether each is inside."""
    assert spec.cell_size is not None  # checked by GridSpec
    local = to_frame(offset, head[..., 0], head[..., 1])
    lon, lat = local[..., 0], local[..., 1]
    i_lon = torch.floor(lon / spec.cell_size + spec.n_lon / 2)
    i_lat = torch.floor(lat / spec.cell_size + spec.n_lat / 2)
    inside = (i_lon >= 0) & (i_lon < spec.n_lon) & (i_lat >= 0) & (i_lat < spec.n_lat)
    return i_lon, i_lat, inside


def _sparse_metric_pairs(batch: SceneBatch, spec: GridSpec) -> GridPairs | None:
    """:func:`_metric_pairs` from the pairs within the grid's reach; None where the
    pair search cannot be used."""
    assert spec.cell_size is not None
    present = batch.hist_valid[:, -1]
    pos, head = last_position(batch), last_heading(batch)
    (rows,) = present.nonzero(as_tuple=True)
    # A cell's farthest corner from the centre bounds the grid's reach.
    reach = spec.cell_size * math.hypot(spec.n_lon, spec.n_lat) / 2 * (1 + 1e-3) + 1e-6
    parts = near_pairs(pos[rows], batch.window[rows], None, None, reach)  # rows vs rows
    if parts is None:
        return None
    found: list[tuple[Tensor, Tensor, Tensor]] = []
    for p, q in parts:
        i, j = rows[p], rows[q]
        keep = i != j
        i, j = i[keep], j[keep]
        i_lon, i_lat, inside = _metric_cells(pos[j] - pos[i], head[i], spec)
        found.append(
            (i[inside], j[inside], i_lat[inside].long() * spec.n_lon + i_lon[inside].long())
        )
    empty = torch.zeros(0, dtype=torch.int64, device=pos.device)
    focal, neighbour, cell = (
        torch.cat([f[k] for f in found]) if found else empty for k in range(3)
    )
    order = torch.argsort(focal * batch.num_rows + neighbour)  # the dense pairs' order
    return GridPairs(focal[order], neighbour[order], cell[order])


def _metric_pairs(batch: SceneBatch, spec: GridSpec) -> GridPairs:
    assert spec.cell_size is not None  # checked by GridSpec
    if batch.num_rows and batch.max_agents >= SPARSE_AGENTS:
        sparse = _sparse_metric_pairs(batch, spec)
        if sparse is not None:
            return sparse
    present = batch.padded(batch.hist_valid[:, -1], False)  # (B, A)
    pos = batch.padded(last_position(batch))  # (B, A, 2)
    head = batch.padded(last_heading(batch))  # (B, A, 2)
    # offset[b, i, j] = position of j relative to i, then in i's (lon, lat) frame.
    offset = pos[:, None, :, :] - pos[:, :, None, :]  # (B, A, A, 2)
    i_lon, i_lat, inside = _metric_cells(offset, head[:, :, None], spec)
    a = present.shape[1]
    not_self = ~torch.eye(a, dtype=torch.bool, device=present.device)
    keep = inside & present[:, :, None] & present[:, None, :] & not_self
    b, i, j = keep.nonzero(as_tuple=True)
    start = batch.window_ptr[b]
    cell = i_lat[b, i, j].long() * spec.n_lon + i_lon[b, i, j].long()
    return GridPairs(start + i, start + j, cell)


def _lane_pairs(batch: SceneBatch) -> GridPairs:
    # Cells are given per row relative to its window's ego, so no pairwise work is needed.
    if LANE_GRID_CELL_KEY not in batch.extras:
        raise KeyError(
            f"lane grid needs batch.extras[{LANE_GRID_CELL_KEY!r}] (the NGSIM cell of "
            f"each row); extras present: {sorted(batch.extras)}"
        )
    cells = batch.extras[LANE_GRID_CELL_KEY]
    n_cells = LANE_GRID_SHAPE[0] * LANE_GRID_SHAPE[1]
    if cells.shape != (batch.num_rows,) or cells.is_floating_point():
        raise ValueError(
            f"extras[{LANE_GRID_CELL_KEY!r}] must be an integer (N={batch.num_rows},) "
            f"tensor, got {cells.dtype} {tuple(cells.shape)}"
        )
    cells = cells.long()
    if cells.numel() and (cells.min() < -1 or cells.max() >= n_cells):
        raise ValueError(
            f"extras[{LANE_GRID_CELL_KEY!r}] must be in -1..{n_cells - 1}, got "
            f"{int(cells.min())}..{int(cells.max())}"
        )
    ego = batch.window_ptr[batch.window]  # (N,) first row of each row's window
    rows = torch.arange(batch.num_rows, device=cells.device)
    keep = (rows != ego) & (cells >= 0) & batch.hist_valid[:, -1] & batch.hist_valid[ego, -1]
    (j,) = keep.nonzero(as_tuple=True)
    return GridPairs(ego[j], j, cells[j])
