"""Pairs of points that can be near each other, found in linear time with a uniform grid.

Collision checks and pooling grids ask, for every pair of agents, whether two points are
within some distance.  Done for every pair, that is quadratic in the agents: a scene of
3,000 vehicles holds 9 million pairs at each of 50 interpolated points.  Points more than
the distance apart can never pass such a test, so :func:`near_pairs` hashes each point
into square cells of that side and returns, for each point of one set, the points of the
other set in the 3 × 3 cells around its own: every pair within the distance is among
them (two points at most one side apart have cell indices at most one apart on each
axis).  The callers then run their own exact test on those pairs only, with the same
arithmetic as on all pairs, so the result is the same bit for bit; at a fixed density of
agents the work grows linearly with their number.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import torch
from torch import Tensor

#: Candidate pairs materialised at once (each costs a few int64 temporaries).
PAIR_BUDGET = 1 << 23


def _search(keys: Tensor, queries: Tensor, side: str) -> Tensor:
    """``torch.searchsorted`` of sorted ``queries``; on the CPU numpy's, which is about
    twice as fast there for sorted queries."""
    if keys.device.type == "cpu":
        import numpy as np

        found = np.searchsorted(keys.numpy(), queries.numpy(), side=side)  # type: ignore[call-overload]
        return torch.from_numpy(found.astype(np.int64, copy=False))
    return torch.searchsorted(keys, queries, right=side == "right")


def _cells(xy: Tensor, side: float) -> Tensor:
    return torch.floor(xy.double() / side).to(torch.int64)


def near_pairs(
    a: Tensor, a_group: Tensor, b: Tensor | None, b_group: Tensor | None, distance: float
) -> Iterator[tuple[Tensor, Tensor]] | None:
    """Index pairs ``(ia, ib)`` of points ``a[ia]``, ``b[ib]`` of the same group that may be
    at most ``distance`` apart, in parts of at most :data:`PAIR_BUDGET` pairs (or one part
    that a single point's neighbours exceed).

    Every pair of the same group within ``distance`` is returned (once); others may be
    too.  A point is never paired across groups (scenes, samples, time points).

    Args:
        a: ``(Ma, 2)`` finite coordinates.
        a_group: ``(Ma,)`` int64 group of each point, >= 0.
        b: ``(Mb, 2)`` finite coordinates, or None for ``a`` against itself (its cells
            and their order are then found once).
        b_group: ``(Mb,)`` int64 group of each point, >= 0 (None with ``b``).
        distance: > 0, in the coordinates' unit.

    Returns:
        An iterator over parts ``(ia, ib)`` of int64 tensors, or ``None`` where the grid
        cannot be used (a distance of 0, non-finite coordinates, or more cells than an
        int64 key holds): the caller then tests every pair.
    """
    same = b is None
    if b is None or b_group is None:
        b, b_group = a, a_group
    if not distance > 0 or not math.isfinite(distance):
        return None
    if len(a) == 0 or len(b) == 0:
        return iter(())
    if not (torch.isfinite(a).all() and (same or torch.isfinite(b).all())):
        return None
    ca = _cells(a, distance)
    cb = ca if same else _cells(b, distance)
    lo = torch.minimum(ca.min(0).values, cb.min(0).values) - 1
    span = (torch.maximum(ca.max(0).values, cb.max(0).values) - lo + 2).tolist()
    groups = int(max(int(a_group.max()), int(b_group.max()))) + 1
    if groups * span[0] * span[1] >= 2**62:
        return None
    ca, cb = ca - lo, cb - lo

    def key(group: Tensor, cell: Tensor) -> Tensor:
        return (group * span[0] + cell[:, 0]) * span[1] + cell[:, 1]

    # a's points in the order of their own keys: a neighbouring cell's key is the key
    # plus a constant, so each query is sorted too (a cache-friendly search).
    a_key, a_order = torch.sort(key(a_group, ca))
    b_key, b_order = (a_key, a_order) if same else torch.sort(key(b_group, cb))
    starts, counts = [], []
    for dx in (-1, 0, 1):
        # Cells (x + dx, y - 1), (x + dx, y), (x + dx, y + 1) have consecutive keys: one
        # run of b's sorted keys holds all three.
        query = a_key + dx * span[1]
        start = _search(b_key, query - 1, "left")
        starts.append(start)
        counts.append(_search(b_key, query + 1, "right") - start)
    start, count = torch.stack(starts, 1), torch.stack(counts, 1)  # (Ma, 3)
    return _parts(start, count, count.sum(1), a_order, b_order)


def _parts(
    start: Tensor, count: Tensor, per_point: Tensor, a_order: Tensor, b_order: Tensor
) -> Iterator[tuple[Tensor, Tensor]]:
    """The pairs of :func:`near_pairs`, cut into parts of whole points of ``a`` (row ``r``
    of ``start``/``count`` is point ``a_order[r]``; runs index ``b_order``)."""
    n = len(per_point)
    ends = torch.cumsum(per_point, 0)
    first = 0
    while first < n:
        done = int(ends[first - 1]) if first else 0
        last = int(torch.searchsorted(ends, done + PAIR_BUDGET, right=True))
        last = min(max(last, first + 1), n)
        s, c = start[first:last].reshape(-1), count[first:last].reshape(-1)
        total = int(c.sum())
        point = a_order[first:last].repeat_interleave(start.shape[1])
        ia = point.repeat_interleave(c, output_size=total)
        begin = torch.cumsum(c, 0) - c
        within = torch.arange(total, device=start.device) - begin.repeat_interleave(
            c, output_size=total
        )
        ib = b_order[s.repeat_interleave(c, output_size=total) + within]
        yield ia, ib
        first = last
