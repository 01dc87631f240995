"""The geometry of a neighbour grid, as a dataset declares it and a model pools over it.

``metric``: ``n_lon x n_lat`` square cells of ``cell_size`` metres around each row, in
its heading frame; ``lane``: the NGSIM 13 x 3 lane grid, whose cells the dataset
adapter computes (``extras["grid_cell"]``).  Which rows fall in which cell is
:func:`cftraj.models.components.grid.grid_pairs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["LANE_GRID_CELL_KEY", "LANE_GRID_SHAPE", "GridKind", "GridSpec"]

GridKind = Literal["metric", "lane"]

#: ``(n_lon, n_lat)`` of the NGSIM lane grid (13 longitudinal cells x 3 lanes).
LANE_GRID_SHAPE = (13, 3)

#: Key in :attr:`SceneBatch.extras` of the ``(N,)`` int lane-grid cell of every row.
LANE_GRID_CELL_KEY = "grid_cell"


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a neighbour grid.

    Attributes:
        kind: ``"metric"`` (computed from positions) or ``"lane"`` (from extras).
        n_lon: cells along the heading (longitudinal).
        n_lat: cells across it (lateral).
        cell_size: side of a square cell, metres; required for ``metric``, must be
            ``None`` for ``lane`` (its cells are lane-wide and set by the adapter).
    """

    kind: GridKind
    n_lon: int = LANE_GRID_SHAPE[0]
    n_lat: int = LANE_GRID_SHAPE[1]
    cell_size: float | None = None

    def __post_init__(self) -> None:
        if self.n_lon < 1 or self.n_lat < 1:
            raise ValueError(f"grid needs at least one cell each way, got {self}")
        if self.kind == "metric":
            if self.cell_size is None or not self.cell_size > 0:
                raise ValueError(f"metric grid needs a positive cell_size (metres), got {self}")
        elif self.kind == "lane":
            if (self.n_lon, self.n_lat) != LANE_GRID_SHAPE or self.cell_size is not None:
                raise ValueError(
                    f"lane grid is {LANE_GRID_SHAPE[0]} x {LANE_GRID_SHAPE[1]} with no "
                    f"cell_size, got {self}"
                )
        else:
            raise ValueError(f"unknown grid kind {self.kind!r}; expected 'metric' or 'lane'")

    @classmethod
    def metric(cls, n_lon: int, n_lat: int, cell_size: float) -> GridSpec:
        """A heading-aligned grid of ``n_lon x n_lat`` cells of ``cell_size`` metres."""
        return cls("metric", n_lon, n_lat, cell_size)

    @classmethod
    def lane(cls) -> GridSpec:
        """The NGSIM 13 x 3 lane grid (cells from ``extras["grid_cell"]``)."""
        return cls("lane")

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_lon, n_lat)``."""
        return (self.n_lon, self.n_lat)

    @property
    def n_cells(self) -> int:
        return self.n_lon * self.n_lat
