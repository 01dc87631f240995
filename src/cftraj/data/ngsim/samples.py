"""Ego-centric windows of NGSIM tracks: the CS-LSTM grid, maneuvers, and which rows.

One window per (ego, sample time ``t``): the ego is the first row; the other rows are
the vehicles in its 13 x 3 grid at ``t`` (lanes left/same/right, 13 cells of 15 ft
along the road, ``|dy| < 90 ft``).  Positions are gathered at 5 Hz, frames
``t - 30, t - 28, ..., t + 50`` of the 10 Hz source: 16 observed points (``t``
included) and 25 future ones.  Tracks at another rate (highD's 25 Hz) take the same
spans in their own frames (``PeriodTracks.dt``), and datasets without lanes take the
agents within a radius instead of the grid (``sample_index(radius_m=...)``).

An ego needs its full 3 s history and at least the first future point (as CS-LSTM);
it is *focal* (evaluated) only where all 25 future points exist.  Neighbours are never
focal.  Choosing is index arithmetic on :class:`~cftraj.data.ngsim.tracks.PeriodTracks`
(:func:`sample_index`, :func:`ego_windows`); the points are gathered by the same code as
every dataset's (:func:`cftraj.data.windows.fill_windows`).  No Python loop over
vehicles, samples or rows.

Grid cell convention (CS-LSTM's, the MATLAB column-major flattening of a 13 x 3 grid)::

    cell = lane_index * 13 + lon_index
    lane_index = Lane_ID(neighbour) - Lane_ID(ego) + 1   # 0 left, 1 same, 2 right
    lon_index  = round((dy_ft + 90) / 15)                # 0 (90 ft behind) .. 12 (ahead)

with ``dy = Local_Y(neighbour) - Local_Y(ego)`` at ``t`` and MATLAB's rounding (half
away from zero); the ego itself would be cell 19 and is stored as -1.  CS-LSTM's
``traj`` columns 9..47 (1-based) are cells 0..38 in this order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cftraj.data.ngsim.protocol import (
    GRID_CELL_M,
    GRID_CELLS_PER_LANE,
    GRID_EPS_M,
    GRID_HALF_M,
    LAT_KEEP,
    LAT_LEFT,
    LAT_RIGHT,
    LAT_WINDOW_FRAMES,
    LON_BRAKE,
    LON_BRAKE_RATIO,
    LON_FUT_FRAMES,
    LON_HIST_FRAMES,
    LON_NORMAL,
    PARTS,
    SOURCE_DT,
    SPEC,
)
from cftraj.data.ngsim.tracks import PeriodTracks
from cftraj.data.windows import (
    WindowChoice,
    WindowSet,
    WindowSpec,
    allocate_windows,
    fill_windows,
)
from cftraj.errors import DataError

#: Extras every NGSIM window set carries (per row).
EXTRAS: tuple[str, ...] = ("grid_cell", "lane", "lat_maneuver", "lon_maneuver", "vehicle_id")
_EXTRA_DTYPES: dict[str, np.dtype] = {
    "grid_cell": np.dtype(np.int8),
    "lane": np.dtype(np.int16),
    "lat_maneuver": np.dtype(np.int8),
    "lon_maneuver": np.dtype(np.int8),
    "vehicle_id": np.dtype(np.int64),
}


def window_spec(stride_sec: float) -> WindowSpec:
    """The CS-LSTM spec with windows every ``stride_sec``; ``min_focal=0`` because an
    ego with a partial future still makes a (training) window."""
    return WindowSpec(
        dt=SPEC.dt, n_hist=SPEC.n_hist, n_fut=SPEC.n_fut, stride_sec=stride_sec, min_focal=0
    )


def stride_frames(stride_sec: float, dt: float = SOURCE_DT) -> int:
    """Source frames between sample times (``stride_sec`` must be a multiple of ``dt``,
    NGSIM's 0.1 s by default)."""
    k = stride_sec / dt
    if not stride_sec > 0 or abs(k - round(k)) > 1e-6:
        raise DataError(f"stride {stride_sec} s is not a positive multiple of {dt:g} s")
    return int(round(k))


def _frames(frames_at_10hz: int, dt: float) -> int:
    """A span given in NGSIM's 0.1 s frames, in frames of ``dt`` seconds."""
    return int(round(frames_at_10hz * SOURCE_DT / dt))


def grid_cell(lane_offset: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """CS-LSTM grid cell of a neighbour (see the module docstring for the convention).

    Args:
        lane_offset: ``(...)`` int, neighbour Lane_ID minus ego Lane_ID.
        dy: ``(...)`` float metres, neighbour Local_Y minus ego Local_Y (same frame).

    Returns:
        ``(...)`` int64 cell in 0..38, or -1 outside the grid (``|lane_offset| > 1`` or
        ``|dy| >= 90 ft``).
    """
    lane_offset = np.asarray(lane_offset)
    dy = np.asarray(dy, dtype=np.float64)
    u = dy / GRID_CELL_M + (GRID_CELLS_PER_LANE - 1) / 2
    # floor(u + 0.5) is MATLAB's round for u >= 0; the slack keeps a neighbour exactly on
    # a half-cell boundary in feet from rounding down after the conversion to metres.
    lon = np.floor(u + 0.5 + GRID_EPS_M / GRID_CELL_M).astype(np.int64)
    inside = (np.abs(lane_offset) <= 1) & (np.abs(dy) < GRID_HALF_M - GRID_EPS_M)
    return np.where(inside, (lane_offset + 1) * GRID_CELLS_PER_LANE + lon, -1)


@dataclass(frozen=True, eq=False)
class SampleIndex:
    """The windows of one period as indices into its tracks (``W`` windows, ``M`` rows).

    Attributes:
        t_obs: ``(W,)`` int64 frame of the last observed point.
        window_ptr: ``(W + 1,)`` int64 row ranges; the first row of a window is its ego.
        row_agent: ``(M,)`` int64 agent index in the tracks.
        row_cell: ``(M,)`` int8 grid cell, -1 for the ego.
        part: ``(W,)`` int8 part of the ego (index into ``('train', 'val', 'test')``).
        lane_grid: whether the rows are the lane grid's (cells, maneuver labels) or the
            agents within a radius (no cells: ``row_cell`` is -1 throughout).
    """

    t_obs: np.ndarray
    window_ptr: np.ndarray
    row_agent: np.ndarray
    row_cell: np.ndarray
    part: np.ndarray
    lane_grid: bool = True

    @property
    def num_windows(self) -> int:
        return int(len(self.t_obs))


class _SampleRows(NamedTuple):
    """The rows of a period at sample times (``S`` of them), as the neighbour search reads
    them: one "lane" coordinate and one coordinate to search along.

    Attributes:
        row: ``(S,)`` int64 row index in the tracks.
        agent: ``(S,)`` int64 agent index.
        frame: ``(S,)`` int64 frame.
        lane: ``(S,)`` int64 grid lane number (0 throughout without a lane grid).
        y: ``(S,)`` float64 metres searched along: along the road (lane grid) or ``x``.
        lat: ``(S,)`` float64 metres ``y``, the radius' second coordinate; None on the
            lane grid.
        half: metres either side of the ego searched: the grid's 90 ft or the radius.
        lane_grid: whether the neighbours are the lane grid's (else within a radius).
    """

    row: np.ndarray
    agent: np.ndarray
    frame: np.ndarray
    lane: np.ndarray
    y: np.ndarray
    lat: np.ndarray | None
    half: float
    lane_grid: bool


class _SearchKeys(NamedTuple):
    """Sample rows sorted by one float key ``group * big + (y - y0)``, with ``group`` the
    (sample time, lane) pair, so that the rows near a point of one lane at one time are one
    ``searchsorted`` range.

    Attributes:
        fidx: ``(S,)`` int64 sample time index of each sample row.
        group: ``(S,)`` int64 (time, lane) group of each sample row.
        y0: metres, the smallest ``y`` (the key's origin).
        big: metres, a power of two wider than any ``y`` range plus the search margin.
        order: ``(S,)`` int64 sample rows in key order.
        skey: ``(S,)`` float64 the sorted keys.
    """

    fidx: np.ndarray
    group: np.ndarray
    y0: float
    big: float
    order: np.ndarray
    skey: np.ndarray


class _Pairs(NamedTuple):
    """(ego, neighbour) pairs of sample rows, ``K`` of them.

    Attributes:
        ego: ``(K,)`` int64 the ego's sample row.
        cand: ``(K,)`` int64 the neighbour's sample row.
        cell: ``(K,)`` int64 the neighbour's grid cell (-1 without a lane grid).
    """

    ego: np.ndarray
    cand: np.ndarray
    cell: np.ndarray


def sample_index(
    tracks: PeriodTracks,
    stride: int,
    frame0: int | None = None,
    radius_m: float | None = None,
) -> SampleIndex:
    """Egos and their grid neighbours at every sample time of one period.

    Sample times are the frames ``frame0 + k * stride`` (``frame0`` defaults to the
    period's first frame), shared by all vehicles so that the windows of one time form
    one consistent scene.

    Args:
        tracks: the cleaned period.
        stride: source frames between sample times.
        frame0: the frame the sample grid starts from.
        radius_m: None for the lane grid (``tracks.lanes``, ``tracks.lon``); otherwise
            the neighbours are the agents whose centre is within this many metres of
            the ego's at ``t`` (datasets without lanes, whose models pool over a
            metric grid computed from positions).

    Returns:
        Windows ordered by time, then ego ``agent_id``; rows in a window ordered ego
        first, then by grid cell and ``agent_id``.
    """
    if frame0 is None:
        frame0 = int(tracks.frame.min())
    samples = _sample_rows(tracks, frame0, stride, radius_m)
    ego = _egos(tracks, samples)
    if len(ego) == 0:
        return _empty_index(samples.lane_grid)
    keys = _search_keys(samples, frame0, stride)
    pair_ego, cand = _candidate_pairs(samples, keys, ego)
    pairs = _neighbours(samples, keys.fidx, pair_ego, cand)
    return _ordered_index(tracks, samples, keys.fidx, ego, pairs)


def _sample_rows(
    tracks: PeriodTracks, frame0: int, stride: int, radius_m: float | None
) -> _SampleRows:
    """The rows at sample times, in the coordinates the neighbour search uses."""
    on_grid = (tracks.frame - frame0) % stride == 0
    srow = np.nonzero(on_grid)[0]  # rows at sample times
    s_agent = tracks.row_agent[srow]
    s_frame = tracks.frame[srow]
    lane_grid = radius_m is None
    s_lat = None
    if lane_grid:
        s_lane = tracks.lanes[srow].astype(np.int64)
        s_y = tracks.lon[srow]
        half = GRID_HALF_M
    else:
        # One "lane" and the search along x; the radius is checked on (x, y) below.
        s_lane = np.zeros(len(srow), dtype=np.int64)
        s_y, s_lat = tracks.xy[srow, 0], tracks.xy[srow, 1]
        half = float(radius_m)  # type: ignore[arg-type]
    return _SampleRows(srow, s_agent, s_frame, s_lane, s_y, s_lat, half, lane_grid)


def _egos(tracks: PeriodTracks, samples: _SampleRows) -> np.ndarray:
    """Sample rows that make a window: the agent has its full history (``n_hist`` points
    at 5 Hz) and at least the first future point; ``(E,)`` indices into the sample rows."""
    step = tracks.decimation
    hist = (SPEC.n_hist - 1) * step
    s_agent, s_frame = samples.agent, samples.frame
    is_ego = (s_frame - tracks.first_frame[s_agent] >= hist) & (
        tracks.last_frame[s_agent] - s_frame >= step
    )
    return np.nonzero(is_ego)[0]  # indices into the sample rows


def _search_keys(samples: _SampleRows, frame0: int, stride: int) -> _SearchKeys:
    """Sort the sample rows by one float key (frame, lane, y), for range lookups."""
    s_lane, s_y = samples.lane, samples.y
    # A margin of one lane on each side keeps lane +-1 lookups inside their frame's range.
    fidx = (samples.frame - frame0) // stride
    lane_min = int(s_lane.min()) - 1
    span = int(s_lane.max()) - lane_min + 2
    group = fidx * span + (s_lane - lane_min)
    y0 = float(s_y.min())
    big = 2.0 ** np.ceil(np.log2(float(s_y.max()) - y0 + 2 * samples.half + 2.0))
    key = group * big + (s_y - y0)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    return _SearchKeys(fidx, group, y0, big, order, skey)


def _candidate_pairs(
    samples: _SampleRows, keys: _SearchKeys, ego: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every (ego, sample row) pair within ``half`` (+1 mm) along ``y`` in the ego's lane
    and the lanes either side (its own "lane" only without a lane grid), the ego itself
    included; ``(K,)`` ego and ``(K,)`` candidate sample rows."""
    margin = samples.half + 1e-3
    lo_all, hi_all, ego_all = [], [], []
    for d in (-1, 0, 1) if samples.lane_grid else (0,):
        q = (keys.group[ego] + d) * keys.big + (samples.y[ego] - keys.y0)
        lo_all.append(np.searchsorted(keys.skey, q - margin, side="left"))
        hi_all.append(np.searchsorted(keys.skey, q + margin, side="right"))
        ego_all.append(ego)
    lo, hi, pe = np.concatenate(lo_all), np.concatenate(hi_all), np.concatenate(ego_all)
    counts = hi - lo
    starts = np.cumsum(counts) - counts
    pair_ego = np.repeat(pe, counts)
    pair_pos = np.arange(int(counts.sum())) - np.repeat(starts - lo, counts)
    return pair_ego, keys.order[pair_pos]


def _neighbours(
    samples: _SampleRows, fidx: np.ndarray, pair_ego: np.ndarray, cand: np.ndarray
) -> _Pairs:
    """The candidate pairs that are neighbours: another agent at the same time, in the
    ego's grid (with its cell) or within the radius."""
    s_lane, s_y, half = samples.lane, samples.y, samples.half
    if samples.lane_grid:
        cell = grid_cell(s_lane[cand] - s_lane[pair_ego], s_y[cand] - s_y[pair_ego])
        near = cell >= 0
    else:
        s_lat: np.ndarray = samples.lat  # type: ignore[assignment]  # set without lanes
        d2 = (s_y[cand] - s_y[pair_ego]) ** 2 + (s_lat[cand] - s_lat[pair_ego]) ** 2
        near = d2 <= half * half
        cell = np.full(len(cand), -1, dtype=np.int64)
    ok = (cand != pair_ego) & near & (fidx[cand] == fidx[pair_ego])
    return _Pairs(pair_ego[ok], cand[ok], cell[ok])


def _ordered_index(
    tracks: PeriodTracks,
    samples: _SampleRows,
    fidx: np.ndarray,
    ego: np.ndarray,
    pairs: _Pairs,
) -> SampleIndex:
    """The index: windows in (time, ego agent_id) order; rows: ego, then by (cell,
    agent_id)."""
    s_agent = samples.agent
    pair_ego, cand, cell = pairs
    aid = tracks.agent_id
    w_order = np.lexsort((aid[s_agent[ego]], fidx[ego]))
    ego = ego[w_order]
    win_of_sample = np.full(len(samples.row), -1, dtype=np.int64)
    win_of_sample[ego] = np.arange(len(ego))
    r_win = np.concatenate([np.arange(len(ego)), win_of_sample[pair_ego]])
    r_sample = np.concatenate([ego, cand])
    r_cell = np.concatenate([np.full(len(ego), -1, dtype=np.int64), cell])
    r_nb = np.concatenate([np.zeros(len(ego), dtype=bool), np.ones(len(cand), dtype=bool)])
    r_order = np.lexsort((aid[s_agent[r_sample]], r_cell, r_nb, r_win))
    r_win, r_sample, r_cell = r_win[r_order], r_sample[r_order], r_cell[r_order]
    ptr = np.zeros(len(ego) + 1, dtype=np.int64)
    np.cumsum(np.bincount(r_win, minlength=len(ego)), out=ptr[1:])
    return SampleIndex(
        t_obs=samples.frame[ego].astype(np.int64),
        window_ptr=ptr,
        row_agent=s_agent[r_sample].astype(np.int64),
        row_cell=r_cell.astype(np.int8),
        part=tracks.part[s_agent[ego]].astype(np.int8),
        lane_grid=samples.lane_grid,
    )


def _empty_index(lane_grid: bool = True) -> SampleIndex:
    z = np.zeros(0, dtype=np.int64)
    return SampleIndex(z, np.zeros(1, np.int64), z, z.astype(np.int8), z.astype(np.int8), lane_grid)


def maneuver_labels(
    tracks: PeriodTracks, agent: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """CS-LSTM maneuver classes of agents at frames ``t`` (from the source-rate track;
    lanes are ``tracks.lanes`` and the longitudinal position ``tracks.lon``).

    Lateral: with ``lb``/``ub`` the frames 4 s before/after ``t`` clipped to the track,
    *right* (2) if the lane id grows from ``t`` to ``ub`` or from ``lb`` to ``t``, else
    *left* (1) if it shrinks, else *keep* (0).  Longitudinal: with ``lb`` 3 s before and
    ``ub`` 5 s after (clipped), *braking* (1) if the mean future speed
    ``(y[ub] - y[t]) / (ub - t)`` is below 0.8 x the mean history speed
    ``(y[t] - y[lb]) / (t - lb)`` (compared as a ratio, like CS-LSTM's MATLAB code),
    else *normal* (0); *normal* where ``t`` is a track end.

    Args:
        agent: ``(K,)`` agent indices; ``t``: ``(K,)`` frames where they exist.

    Returns:
        ``lat`` ``(K,)`` int8 and ``lon`` ``(K,)`` int8.
    """
    first, last = tracks.first_frame[agent], tracks.last_frame[agent]
    lanes, along = tracks.lanes, tracks.lon
    lane = lambda f: lanes[tracks.rows_at(agent, f)[0]]  # noqa: E731
    y = lambda f: along[tracks.rows_at(agent, f)[0]]  # noqa: E731
    lat_frames = _frames(LAT_WINDOW_FRAMES, tracks.dt)
    lb = np.maximum(t - lat_frames, first)
    ub = np.minimum(t + lat_frames, last)
    l_lb, l_t, l_ub = lane(lb), lane(t), lane(ub)
    right = (l_ub > l_t) | (l_t > l_lb)
    left = (l_ub < l_t) | (l_t < l_lb)
    lat = np.where(right, LAT_RIGHT, np.where(left, LAT_LEFT, LAT_KEEP)).astype(np.int8)

    lb = np.maximum(t - _frames(LON_HIST_FRAMES, tracks.dt), first)
    ub = np.minimum(t + _frames(LON_FUT_FRAMES, tracks.dt), last)
    y_t = y(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        v_hist = (y_t - y(lb)) / (t - lb)
        v_fut = (y(ub) - y_t) / (ub - t)
        brake = (v_fut / v_hist) < LON_BRAKE_RATIO
    brake &= (ub != t) & (lb != t)
    lon = np.where(brake, LON_BRAKE, LON_NORMAL).astype(np.int8)
    return lat, lon


def ego_windows(
    tracks: PeriodTracks, index: SampleIndex, part: str, spec: WindowSpec
) -> WindowChoice:
    """The windows of one part of a period as a choice for the shared gather.

    Rows keep the index's order (ego first, then its grid neighbours); the ego is
    focal where its track covers all ``spec.n_fut`` future points.  Extras (see
    :data:`EXTRAS`): ``grid_cell`` (-1 for the ego), ``lane`` at ``t``, the ego's
    ``lat_maneuver`` / ``lon_maneuver`` (-1 for neighbours, and for every row without
    a lane grid) and ``vehicle_id``.

    Args:
        tracks: the period's tracks.
        index: its sample index (:func:`sample_index`).
        part: ``train``, ``val`` or ``test``: whose egos.
        spec: the window spec (5 Hz, 16 + 25 points).
    """
    sel = np.nonzero(index.part == PARTS.index(part))[0]
    starts = index.window_ptr[sel]
    sizes = index.window_ptr[sel + 1] - starts
    ptr = np.zeros(len(sel) + 1, dtype=np.int64)
    np.cumsum(sizes, out=ptr[1:])
    local = np.repeat(np.arange(len(sel)), sizes)
    rows = np.arange(ptr[-1], dtype=np.int64) - ptr[local] + starts[local]
    t_obs = index.t_obs[sel]
    a, t = index.row_agent[rows], t_obs[local]
    cell = index.row_cell[rows]
    is_ego = np.zeros(len(rows), dtype=bool)
    is_ego[ptr[:-1][sizes > 0]] = True
    lat = np.full(len(rows), -1, dtype=np.int8)
    lon = np.full(len(rows), -1, dtype=np.int8)
    if index.lane_grid:
        ego_rows = np.nonzero(is_ego)[0]
        lat[ego_rows], lon[ego_rows] = maneuver_labels(tracks, a[ego_rows], t[ego_rows])
    return WindowChoice(
        t_obs=t_obs,
        window_ptr=ptr,
        agent=a,
        focal=is_ego & (tracks.last_frame[a] - t >= spec.n_fut * tracks.decimation),
        extras={
            "grid_cell": cell,
            "lane": tracks.lane[tracks.agent_ptr[a] - tracks.first_frame[a] + t],
            "lat_maneuver": lat,
            "lon_maneuver": lon,
            "vehicle_id": tracks.vehicle_id[a],
        },
    )


def gather_windows(
    periods: Sequence[tuple[PeriodTracks, SampleIndex]],
    part: str,
    spec: WindowSpec,
    scene_names: Sequence[str],
    metadata: dict | None = None,
) -> WindowSet:
    """The windows of one part (``train``/``val``/``test``) of several periods.

    The output arrays are allocated once and filled period by period
    (:func:`~cftraj.data.windows.fill_windows`, in chunks), so the peak memory is about
    the size of the result.

    Args:
        periods: (tracks, index) of each period.
        part: which part's egos.
        spec: the window spec (5 Hz, 16 + 25 points).
        scene_names: all period keys; ``scene_index`` points into it.
        metadata: stored on the result.
    """
    if part not in PARTS:
        raise DataError(f"unknown part {part!r}; choose from {', '.join(PARTS)}")
    code = PARTS.index(part)
    sizes = [np.diff(idx.window_ptr)[idx.part == code] for _, idx in periods]
    out = allocate_windows(
        sum(len(s) for s in sizes),
        sum(int(s.sum()) for s in sizes),
        spec,
        scene_names,
        metadata,
        _EXTRA_DTYPES,
    )
    names = list(scene_names)
    w0 = r0 = 0
    for (tracks, idx), size in zip(periods, sizes, strict=True):
        if len(size) == 0:
            continue
        choice = ego_windows(tracks, idx, part, spec)
        fill_windows(
            out, w0, r0, tracks.view(), choice, tracks.decimation, names.index(tracks.name)
        )
        w0 += choice.num_windows
        r0 += choice.num_rows
    return out
