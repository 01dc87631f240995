"""The grid-bounded pair search (cftraj.metrics.pairs) and the collision checks that use
it from SPARSE_AGENTS agents: every pair within the distance is found, and the
collisions are the same, bit for bit, as testing every pair."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

import cftraj.metrics.collisions as collisions
import cftraj.metrics.pairs as pairs
from cftraj.metrics import first_collision_step, first_collision_step_boxes
from cftraj.metrics.pairs import near_pairs


@pytest.mark.parametrize("budget", [1, 37, 1 << 23])
def test_near_pairs_finds_every_pair_within_the_distance_once(
    monkeypatch: pytest.MonkeyPatch, budget: int
) -> None:
    monkeypatch.setattr(pairs, "PAIR_BUDGET", budget)
    gen = torch.Generator().manual_seed(budget)
    for _ in range(20):
        ma, mb = torch.randint(0, 200, (2,), generator=gen).tolist()
        a = torch.rand(ma, 2, generator=gen, dtype=torch.float64) * 30 - 10
        b = torch.rand(mb, 2, generator=gen, dtype=torch.float64) * 30 - 10
        ga, gb = (
            torch.randint(0, 3, (ma,), generator=gen),
            torch.randint(0, 3, (mb,), generator=gen),
        )
        distance = float(torch.rand(1, generator=gen)) * 4 + 0.05
        found: list[tuple[int, int]] = []
        for ia, ib in near_pairs(a, ga, b, gb, distance):
            found += list(zip(ia.tolist(), ib.tolist(), strict=True))
        assert len(found) == len(set(found))
        assert all(ga[i] == gb[j] for i, j in found)
        close = (torch.cdist(a, b) <= distance) & (ga[:, None] == gb[None])
        assert {tuple(ij) for ij in close.nonzero().tolist()} <= set(found)


def test_near_pairs_declines_what_a_grid_cannot_do() -> None:
    x, g = torch.zeros(3, 2), torch.zeros(3, dtype=torch.int64)
    assert near_pairs(x, g, x, g, 0.0) is None
    assert near_pairs(torch.full((3, 2), float("nan")), g, x, g, 1.0) is None
    far = torch.tensor([[0.0, 0.0], [1e15, 1e15], [-1e15, 0.0]], dtype=torch.float64)
    assert near_pairs(far, g, far, g, 1e-3) is None  # more cells than an int64 key
    assert list(near_pairs(x[:0], g[:0], x, g, 1.0)) == []


def _scene(gen: torch.Generator, batch: int, n: int, t: int, spread: float):
    """Agents on random straight paths in a square growing with their number, some
    missing at some steps, a few at the same place (so pairs do collide)."""
    side = spread * n**0.5
    start = torch.rand(batch, n, 1, 2, generator=gen, dtype=torch.float64) * side
    vel = torch.randn(batch, n, 1, 2, generator=gen, dtype=torch.float64) * 2
    steps = torch.arange(t, dtype=torch.float64)[None, None, :, None]
    traj = (start + vel * steps * 0.2).float()
    valid = torch.rand(batch, n, t, generator=gen) > 0.1
    return traj, valid


def _same_without_and_with_the_grid(
    monkeypatch: pytest.MonkeyPatch,
    first_step,
    *args,
    **kw,  # noqa: ANN001, ANN002, ANN003
) -> torch.Tensor:
    """``first_step(*args, **kw)`` computed over all pairs and through the grid (from 2
    agents); asserts both are equal and returns it."""
    monkeypatch.setattr(collisions, "SPARSE_AGENTS", 10**9)
    dense = first_step(*args, **kw)
    monkeypatch.setattr(collisions, "SPARSE_AGENTS", 2)
    sparse = first_step(*args, **kw)
    assert torch.equal(dense, sparse)
    return dense


@pytest.mark.parametrize("with_others", [False, True])
def test_discs_are_the_same_with_the_grid(
    monkeypatch: pytest.MonkeyPatch, with_others: bool
) -> None:
    gen = torch.Generator().manual_seed(1)
    traj, valid = _scene(gen, 3, 150, 12, 1.5)
    others = traj + torch.randn(traj.shape, generator=gen) * 0.3 if with_others else None
    kw = {"others": others, "others_valid": valid if with_others else None}
    dense = _same_without_and_with_the_grid(
        monkeypatch, first_collision_step, traj, valid, 0.3, **kw
    )
    assert (dense < 12).sum() > 20 and (dense == 12).sum() > 20  # both kinds present


@pytest.mark.parametrize("with_others", [False, True])
def test_boxes_are_the_same_with_the_grid(
    monkeypatch: pytest.MonkeyPatch, with_others: bool
) -> None:
    gen = torch.Generator().manual_seed(2)
    traj, valid = _scene(gen, 2, 120, 10, 30.0)
    length = 3 + torch.rand(2, 120, generator=gen) * 12  # cars to buses
    width = 1.6 + torch.rand(2, 120, generator=gen)
    heading0 = torch.rand(2, 120, generator=gen) * 6.28
    others = traj + torch.randn(traj.shape, generator=gen) if with_others else None
    kw = {"heading0": heading0, "others": others}
    dense = _same_without_and_with_the_grid(
        monkeypatch, first_collision_step_boxes, traj, valid, length, width, **kw
    )
    assert (dense < 10).sum() > 10 and (dense == 10).sum() > 10


def test_the_grid_is_used_and_bounds_the_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """At a fixed density, 4x the agents ask about 4x the candidate pairs, not 16x."""
    counted: list[int] = []
    original = pairs._parts

    def counting(*args):  # noqa: ANN002, ANN202
        for ia, ib in original(*args):
            counted.append(len(ia))
            yield ia, ib

    monkeypatch.setattr(pairs, "_parts", counting)
    totals = []
    for n in (500, 2000):
        gen = torch.Generator().manual_seed(n)
        traj, valid = _scene(gen, 1, n, 6, 4.0)
        counted.clear()
        first_collision_step(traj, valid, 0.5)
        totals.append(sum(counted))
    assert totals[0] > 0 and totals[1] / totals[0] < 6


def test_metric_grid_pairs_are_the_same_with_the_grid(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import pandas as pd

    import cftraj.models.components.grid as grid
    from cftraj.data.batch import collate_windows
    from cftraj.data.grid import GridSpec
    from cftraj.data.table import load_tracks
    from cftraj.data.windows import WindowSpec, make_windows

    gen = torch.Generator().manual_seed(3)
    n, frames = 400, 8
    start = torch.rand(n, 2, generator=gen) * 120
    vel = torch.randn(n, 2, generator=gen) * 3
    rows = [
        (f, i, *(start[i] + vel[i] * f * 0.2).tolist())
        for f in range(frames) for i in range(n) if f > 0 or i % 7
    ]  # fmt: skip
    csv = tmp_path / "t.csv"
    pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"]).to_csv(csv, index=False)
    scene = load_tracks(csv, dt=0.2)
    ws = make_windows(scene, WindowSpec(dt=0.2, n_hist=4, n_fut=3))
    batch = collate_windows(ws, list(range(ws.num_windows)))
    spec = GridSpec(kind="metric", n_lon=13, n_lat=5, cell_size=2.0)
    monkeypatch.setattr(grid, "SPARSE_AGENTS", 10**9)
    dense = grid.grid_pairs(batch, spec)
    monkeypatch.setattr(grid, "SPARSE_AGENTS", 2)
    sparse = grid.grid_pairs(batch, spec)
    assert len(dense.focal) > 100
    for d, s in zip(dense, sparse, strict=True):
        assert torch.equal(d, s)
