"""Neighbour grids: hand-placed neighbours, lane cells, and a brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cftraj.models.components import GridPairs, GridSpec, grid_pairs
from tests.models.components._batches import batch_from_rows, random_batch, two_point_history


def _as_list(pairs: GridPairs) -> list[tuple[int, int, int]]:
    cols = (pairs.focal.tolist(), pairs.neighbour.tolist(), pairs.cell.tolist())
    return list(zip(*cols, strict=True))


def test_metric_grid_hand_placed() -> None:
    # 5 x 3 cells of 5 m: lon in [-12.5, 12.5), lat in [-7.5, 7.5) around the focal agent.
    spec = GridSpec.metric(n_lon=5, n_lat=3, cell_size=5.0)
    last = np.array(
        [
            [0.0, 0.0],  # 0: A, moving +y
            [0.0, 10.0],  # 1: B, 10 m ahead of A; standing still (heading +x)
            [-3.0, 0.0],  # 2: C, 3 m to A's left (heading +y: left is -x)
            [100.0, 0.0],  # 3: far away
            [0.0, 5.0],  # 4: window 1, near A's position but in another window
            [0.0, 0.0],  # 5: window 1
        ]
    )
    prev = last.copy()
    prev[0] = [0.0, -1.0]
    batch = batch_from_rows(two_point_history(last, prev), [4, 2])
    pairs = grid_pairs(batch, spec)
    # B: lon 10 -> floor(2 + 2.5) = 4, lat 0 -> 1: cell 1 * 5 + 4 = 9.
    # C: lon 0 -> 2, lat +3 -> floor(0.6 + 1.5) = 2: cell 2 * 5 + 2 = 12.
    # In B's +x frame A is at lat -10 and C at lat -10: outside.  C (heading +x) sees A
    # at (3, 0) -> cell 1 * 5 + 3 = 8, and B at (3, 10) -> lat 10: outside.
    # Window 1 (5 at origin, +x; 4 at (0, 5)): 5 sees 4 at lat 5 -> cell 2 * 5 + 2 = 12;
    # 4 sees 5 at lat -5 -> floor(-1 + 1.5) = 0 -> cell 2.
    assert _as_list(pairs) == [(0, 1, 9), (0, 2, 12), (2, 0, 8), (4, 5, 2), (5, 4, 12)]


def test_metric_grid_ignores_rows_absent_at_last_step() -> None:
    spec = GridSpec.metric(n_lon=3, n_lat=3, cell_size=2.0)
    last = np.array([[0.0, 0.0], [1.0, 0.0]])
    batch = batch_from_rows(two_point_history(last, last), [2], [[True, True], [True, False]])
    assert _as_list(grid_pairs(batch, spec)) == []


def _brute_force(batch, spec: GridSpec) -> list[tuple[int, int, int]]:
    """Reference by rotation angle, one pair at a time, in float64."""
    hist = batch.hist.double().numpy()
    valid = batch.hist_valid.numpy()
    ptr = batch.window_ptr.tolist()
    out = []
    for w in range(len(ptr) - 1):
        for i in range(ptr[w], ptr[w + 1]):
            step = hist[i, -1] - hist[i, -2]
            moved = valid[i, -2] and math.hypot(*step) >= 1e-3
            angle = math.atan2(step[1], step[0]) if moved else 0.0
            for j in range(ptr[w], ptr[w + 1]):
                if j == i or not (valid[i, -1] and valid[j, -1]):
                    continue
                dx, dy = hist[j, -1] - hist[i, -1]
                lon = math.cos(angle) * dx + math.sin(angle) * dy
                lat = -math.sin(angle) * dx + math.cos(angle) * dy
                # The grid spans [-n/2, n/2) cells around the focal agent.
                u = math.floor(lon / spec.cell_size + spec.n_lon / 2)
                v = math.floor(lat / spec.cell_size + spec.n_lat / 2)
                if 0 <= u < spec.n_lon and 0 <= v < spec.n_lat:
                    out.append((i, j, v * spec.n_lon + u))
    return out


@pytest.mark.parametrize("n_lon, n_lat, cell", [(7, 5, 3.0), (4, 6, 2.5)])
def test_metric_grid_matches_brute_force(n_lon: int, n_lat: int, cell: float) -> None:
    batch = random_batch(seed=7, counts=[1, 7, 3, 12, 5, 2])
    spec = GridSpec.metric(n_lon, n_lat, cell)
    pairs = grid_pairs(batch, spec)
    expected = _brute_force(batch, spec)
    assert len(expected) > 10
    assert _as_list(pairs) == expected
    assert torch.equal(batch.window[pairs.focal], batch.window[pairs.neighbour])


def test_lane_grid_cells_from_extras() -> None:
    last = np.zeros((6, 2))
    # Window 0: ego, cell 20, outside (-1), cell 0.  Window 1: ego (its value ignored), 38.
    cells = torch.tensor([-1, 20, -1, 0, 19, 38])
    batch = batch_from_rows(two_point_history(last, last), [4, 2], extras={"grid_cell": cells})
    pairs = grid_pairs(batch, GridSpec.lane())
    assert _as_list(pairs) == [(0, 1, 20), (0, 3, 0), (4, 5, 38)]

    bad = batch_from_rows(two_point_history(last, last), [4, 2], extras={"grid_cell": cells + 2})
    with pytest.raises(ValueError, match="-1..38"):
        grid_pairs(bad, GridSpec.lane())
    with pytest.raises(KeyError, match="grid_cell"):
        grid_pairs(batch_from_rows(two_point_history(last, last), [6]), GridSpec.lane())


def test_grid_spec_validation() -> None:
    assert GridSpec.lane().shape == (13, 3) and GridSpec.lane().n_cells == 39
    with pytest.raises(ValueError, match="cell_size"):
        GridSpec("metric", 4, 4)
    with pytest.raises(ValueError, match="lane grid"):
        GridSpec("lane", 5, 3)
    with pytest.raises(ValueError, match="unknown grid kind"):
        GridSpec("polar", 4, 4, 1.0)  # type: ignore[arg-type]


def test_empty_batch() -> None:
    batch = batch_from_rows(np.zeros((0, 2, 2)), [])
    pairs = grid_pairs(batch, GridSpec.metric(3, 3, 1.0))
    assert pairs.focal.shape == (0,)
