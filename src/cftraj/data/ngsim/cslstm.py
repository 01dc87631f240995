"""Converting between CS-LSTM's ``traj``/``tracks`` arrays and cftraj windows.

:func:`cslstm_windows` turns the samples of a CS-LSTM file into cftraj windows, to
evaluate on the community's files; :func:`cslstm_from_windows` turns cftraj windows
(and the tracks they were cut from) into the arrays CS-LSTM's own code reads.  Reading
and writing the ``.mat`` files themselves is :mod:`~cftraj.data.ngsim.matfile`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from cftraj.data.ngsim.matfile import CslstmData
from cftraj.data.ngsim.protocol import (
    DECIMATION,
    GRID_CELL_M,
    GRID_CELLS_PER_LANE,
    GRID_SIZE,
    PERIODS,
    SOURCE_DT,
    dataset_ids,
)
from cftraj.data.ngsim.samples import window_spec
from cftraj.data.ngsim.tracks import PeriodTracks
from cftraj.data.scene import AGENT_TYPES, MAX_DENSE_CELLS
from cftraj.data.tracks import TrackView
from cftraj.data.windows import WindowChoice, WindowSet, WindowSpec, cut_windows
from cftraj.errors import DataError
from cftraj.geometry import finite_difference_velocity


def cslstm_from_windows(ws: WindowSet, tracks: Mapping[str, PeriodTracks]) -> CslstmData:
    """CS-LSTM's ``traj``/``tracks`` from NGSIM windows and the tracks they were cut from.

    One sample per window (its ego at the last observed frame); the grid holds one
    neighbour per cell (where two share a cell, the one nearest the cell's centre);
    ``tracks`` holds every agent of the windows' periods, keyed by ``agent_id``.

    Args:
        ws: windows made by the NGSIM pipeline (extras ``grid_cell``, ``lane``,
            ``lat_maneuver``, ``lon_maneuver``).
        tracks: the periods' tracks by period key (``ws.scene_names``).
    """
    missing = [
        k for k in ("grid_cell", "lane", "lat_maneuver", "lon_maneuver") if k not in ws.extras
    ]
    if missing:
        raise DataError(f"windows lack the NGSIM extras {', '.join(missing)}")
    h = ws.spec.n_hist
    ids = np.array(dataset_ids(list(ws.scene_names)), dtype=np.int64)
    ego = ws.window_ptr[:-1]
    win = ws.window_of_row()
    cell = ws.extras["grid_cell"].astype(np.int64)
    nb = np.nonzero(cell >= 0)[0]
    dy = ws.pos[nb, h - 1, 1].astype(np.float64) - ws.pos[ego[win[nb]], h - 1, 1]
    centre = (cell[nb] % GRID_CELLS_PER_LANE - (GRID_CELLS_PER_LANE - 1) / 2) * GRID_CELL_M
    order = np.lexsort((ws.agent_id[nb], np.abs(dy - centre), cell[nb], win[nb]))
    nb = nb[order]
    first = np.concatenate(
        [[True], (win[nb][1:] != win[nb][:-1]) | (cell[nb][1:] != cell[nb][:-1])]
    )
    nb = nb[first]
    grid = np.zeros((ws.num_windows, GRID_SIZE), dtype=np.int64)
    grid[win[nb], cell[nb]] = ws.agent_id[nb]

    used = sorted(set(np.unique(ws.scene_index).tolist()))
    pieces = []
    for si in used:
        name = ws.scene_names[si]
        if name not in tracks:
            raise DataError(f"no tracks given for period {name}")
        tr = tracks[name]
        order_a = np.argsort(tr.agent_id, kind="stable")
        pieces.append((int(ids[si]), tr, order_a))
    pieces.sort(key=lambda p: p[0])
    t_ds, t_veh, sizes, frames, xys, lanes = [], [], [], [], [], []
    for d, tr, order_a in pieces:
        n = np.diff(tr.agent_ptr)[order_a]
        rows = np.arange(int(n.sum()), dtype=np.int64) + np.repeat(
            tr.agent_ptr[order_a] - (np.cumsum(n) - n), n
        )
        t_ds.append(np.full(len(order_a), d, dtype=np.int64))
        t_veh.append(tr.agent_id[order_a])
        sizes.append(n)
        frames.append(tr.frame[rows])
        xys.append(tr.xy[rows].astype(np.float32))
        lanes.append(tr.lane[rows].astype(np.int64))
    sizes_all = np.concatenate(sizes) if sizes else np.zeros(0, dtype=np.int64)
    ptr = np.zeros(len(sizes_all) + 1, dtype=np.int64)
    np.cumsum(sizes_all, out=ptr[1:])
    track_veh = np.concatenate(t_veh) if t_veh else np.zeros(0, dtype=np.int64)
    n_ds = int(max(ids[used].max(), 1)) if used else 0
    n_veh = int(track_veh.max()) if len(track_veh) else 0
    cat = lambda xs, shape, dt: np.concatenate(xs) if xs else np.zeros(shape, dt)  # noqa: E731
    return CslstmData(
        dataset_id=ids[ws.scene_index],
        vehicle_id=ws.agent_id[ego].astype(np.int64),
        frame=ws.t_obs_frame.astype(np.int64),
        xy=ws.pos[ego, h - 1].astype(np.float32),
        lane=ws.extras["lane"][ego].astype(np.int64),
        lat_maneuver=ws.extras["lat_maneuver"][ego].astype(np.int8),
        lon_maneuver=ws.extras["lon_maneuver"][ego].astype(np.int8),
        grid=grid,
        track_dataset=cat(t_ds, (0,), np.int64),
        track_vehicle=track_veh,
        track_ptr=ptr,
        track_frame=cat(frames, (0,), np.int64),
        track_xy=cat(xys, (0, 2), np.float32),
        track_lane=cat(lanes, (0,), np.int64),
        track_shape=(n_ds, n_veh),
    )


class _SampleRows(NamedTuple):
    """The rows of the kept samples' windows, ``M`` of them: each window's ego, then its
    grid neighbours by cell.

    Attributes:
        window: ``(M,)`` int64 window (kept sample) of each row.
        cell: ``(M,)`` int64 grid cell, -1 for the ego.
        vehicle: ``(M,)`` int64 vehicle id (the sample's, or the grid's).
        dataset: ``(M,)`` int64 dataset id of the window.
        t: ``(M,)`` int64 frame of the window's sample (its last observed frame).
    """

    window: np.ndarray
    cell: np.ndarray
    vehicle: np.ndarray
    dataset: np.ndarray
    t: np.ndarray

    @property
    def is_ego(self) -> np.ndarray:
        """``(M,)`` bool, the row is its window's ego."""
        return self.cell < 0


class _RowCells(NamedTuple):
    """The track cell of each row: ``k`` ``(M,)`` int64 (meaningless where not ``ok``),
    ``ok`` ``(M,)`` bool where the file has a cell of the row's (dataset, vehicle)."""

    k: np.ndarray
    ok: np.ndarray


def cslstm_windows(
    data: CslstmData, spec: WindowSpec | None = None, *, stride: int = 1
) -> WindowSet:
    """cftraj windows of CS-LSTM samples, to evaluate on the community's files.

    Each kept sample becomes a window: its ego and the grid neighbours, at frames
    ``t - 30, ..., t + 50`` every 2 frames, looked up in ``tracks``; velocities are
    10 Hz finite differences.  The files carry no vehicle sizes or classes: ``extent``
    is 0 (unknown) and every agent is a ``vehicle``.  A row whose vehicle has no track
    cell has no valid point and ``agent_index`` -1.

    Args:
        data: the file's content.
        spec: default: the CS-LSTM spec with ``stride_sec = stride * 0.1``.
        stride: keep every ``stride``-th frame of each dataset, counted from its first
            sample (CS-LSTM has a sample at every frame; a cftraj preparation written
            with ``--write-mat`` has them every ``--stride``).
    """
    if spec is None:
        spec = window_spec(stride * SOURCE_DT)
    keep = _kept_samples(data, stride)
    rows = _sample_rows(data, keep)
    cells = _row_cells(data, rows)
    f_span = _frame_span(data, spec)
    tracks, skey, p_order = _cell_tracks(data, f_span)
    lane = _row_lanes(data, keep, rows, cells.k, f_span, skey, p_order)
    choice = _window_choice(data, keep, rows, cells, lane, tracks.num_agents - 1)
    ws = cut_windows(
        tracks,
        choice,
        spec,
        DECIMATION,
        _dataset_names(data),
        (data.dataset_id[keep] - 1).astype(np.int64),
        {"dataset": "ngsim", "source": "cslstm-mat", "units": "metres, seconds"},
    )
    # An ego is evaluated only where the file has its whole window; ids come from the
    # samples, since a vehicle named in the grid may have no cell.
    ws.focal &= ws.valid.all(axis=1)
    ws.agent_index = np.where(cells.ok, cells.k, -1).astype(np.int64)
    ws.agent_id = rows.vehicle.astype(np.int64)
    return ws


def _kept_samples(data: CslstmData, stride: int) -> np.ndarray:
    """``(W,)`` indices of the samples kept: sample times on a grid of ``stride`` frames
    per dataset, starting at its first sample's frame."""
    _, ds_inv = np.unique(data.dataset_id, return_inverse=True)
    first = np.full(int(ds_inv.max(initial=-1)) + 1, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(first, ds_inv, data.frame)
    return np.nonzero((data.frame - first[ds_inv]) % stride == 0)[0]


def _sample_rows(data: CslstmData, keep: np.ndarray) -> _SampleRows:
    """The windows' rows: the kept samples' egos and the vehicles named in their grids."""
    w = len(keep)
    grid = data.grid[keep]
    nb_w, nb_cell = np.nonzero(grid)
    r_win = np.concatenate([np.arange(w), nb_w])
    r_cell = np.concatenate([np.full(w, -1, dtype=np.int64), nb_cell])
    r_veh = np.concatenate([data.vehicle_id[keep], grid[nb_w, nb_cell]])
    order = np.lexsort((r_cell, r_win))
    r_win, r_cell, r_veh = r_win[order], r_cell[order], r_veh[order]
    r_ds = data.dataset_id[keep][r_win]
    t = data.frame[keep][r_win]
    return _SampleRows(r_win, r_cell, r_veh, r_ds, t)


def _row_cells(data: CslstmData, rows: _SampleRows) -> _RowCells:
    """Look up (dataset, vehicle) -> track cell ``k`` of each row by sorted keys."""
    m = len(rows.window)
    r_ds, r_veh = rows.dataset, rows.vehicle
    n_veh = int(max(data.track_shape[1], r_veh.max(initial=0))) + 1
    cell_key = data.track_dataset * n_veh + data.track_vehicle
    cell_order = np.argsort(cell_key, kind="stable")
    k_pos = np.searchsorted(cell_key[cell_order], r_ds * n_veh + r_veh)
    k_pos = np.minimum(k_pos, max(len(cell_key) - 1, 0))
    if len(cell_key):
        k = cell_order[k_pos]
        k_ok = cell_key[k] == r_ds * n_veh + r_veh
    else:
        k, k_ok = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=bool)
    return _RowCells(k, k_ok)


def _frame_span(data: CslstmData, spec: WindowSpec) -> int:
    """Frames per track cell in the ``cell * f_span + frame`` keys: past the file's
    largest frame by twice a window's length in source frames, so that the keys of one
    cell stay apart from the next cell's."""
    return (
        int(max(data.track_frame.max(initial=0), data.frame.max(initial=0)))
        + 2 * spec.length * DECIMATION
        + 2
    )


def _row_lanes(
    data: CslstmData,
    keep: np.ndarray,
    rows: _SampleRows,
    k: np.ndarray,
    f_span: int,
    skey: np.ndarray,
    p_order: np.ndarray,
) -> np.ndarray:
    """``(M,)`` int16 Lane_ID of each row at its window's sample frame: the sample's for
    the ego, from the neighbour's track cell (``k``) otherwise."""
    lane = data.lane[keep][rows.window].astype(np.int16)
    if len(skey):
        # A neighbour's lane is that of the track point found at (or after) its key at t.
        at = np.minimum(np.searchsorted(skey, k * f_span + rows.t), len(skey) - 1)
        lane = np.where(rows.is_ego, lane, data.track_lane[p_order[at]]).astype(np.int16)
    return lane


def _dataset_names(data: CslstmData) -> list[str]:
    """Scene names of the dataset ids 1, 2, ...: the period keys, then ``dataset-<id>``."""
    n_ds = int(max(data.track_shape[0], data.dataset_id.max(initial=0)))
    return [PERIODS[i] if i < len(PERIODS) else f"dataset-{i + 1}" for i in range(n_ds)]


def _window_choice(
    data: CslstmData,
    keep: np.ndarray,
    rows: _SampleRows,
    cells: _RowCells,
    lane: np.ndarray,
    empty_agent: int,
) -> WindowChoice:
    """The windows as a choice for the shared gather: the agent of a row is its track
    cell (``empty_agent`` where it has none); the egos are focal and carry the file's
    maneuver labels, -1 for the neighbours."""
    m, w = len(rows.window), len(keep)
    is_ego = rows.is_ego
    ptr = np.zeros(w + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows.window, minlength=w), out=ptr[1:])
    lat = np.full(m, -1, dtype=np.int8)
    lon = np.full(m, -1, dtype=np.int8)
    lat[is_ego] = data.lat_maneuver[keep]
    lon[is_ego] = data.lon_maneuver[keep]
    return WindowChoice(
        t_obs=data.frame[keep].astype(np.int64),
        window_ptr=ptr,
        # Rows whose vehicle has no cell read the view's last agent, which is empty.
        agent=np.where(cells.ok, cells.k, empty_agent).astype(np.int64),
        focal=is_ego,
        extras={
            "grid_cell": rows.cell.astype(np.int8),
            "lane": lane,
            "lat_maneuver": lat,
            "lon_maneuver": lon,
            "vehicle_id": rows.vehicle.astype(np.int64),
        },
    )


def _cell_tracks(data: CslstmData, f_span: int) -> tuple[TrackView, np.ndarray, np.ndarray]:
    """The track cells as a view (agent ``k`` is cell ``k``, time steps are frames), plus
    the cells' points sorted by ``cell * f_span + frame``.

    Each cell spans its first to its last frame: frames it lacks, and negative frames,
    are invalid points; of several points at one frame the first in the file is used.
    Velocities are the 10 Hz finite differences between consecutive sorted points of
    the same cell one frame apart (duplicates included).  One empty agent is appended
    for rows without a cell.

    Returns:
        The view with ``K + 1`` agents, the sorted keys ``(Q,)`` int64 and the point
        order ``(Q,)`` int64 that sorts them.
    """
    n_cells = len(data.track_ptr) - 1
    point_cell = np.repeat(np.arange(n_cells), np.diff(data.track_ptr))
    pkey = point_cell * f_span + data.track_frame
    p_order = np.argsort(pkey, kind="stable")
    skey = pkey[p_order]
    linked = np.zeros(len(skey), dtype=bool)
    linked[1:] = skey[1:] - skey[:-1] == 1
    vel = finite_difference_velocity(data.track_xy[p_order].astype(np.float64), linked, SOURCE_DT)
    distinct = np.ones(len(skey), dtype=bool)
    distinct[1:] = skey[1:] != skey[:-1]
    point = p_order[distinct]  # the first point of each (cell, frame)
    cell, frame = point_cell[point], data.track_frame[point]

    first = np.zeros(n_cells + 1, dtype=np.int64)
    span = np.zeros(n_cells + 1, dtype=np.int64)
    has = np.bincount(cell, minlength=n_cells) > 0
    lo = np.full(n_cells, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(n_cells, np.iinfo(np.int64).min, dtype=np.int64)
    np.minimum.at(lo, cell, frame)
    np.maximum.at(hi, cell, frame)
    first[:n_cells] = np.where(has, lo, 0)
    span[:n_cells] = np.where(has, hi - lo + 1, 0)
    ptr = np.zeros(n_cells + 2, dtype=np.int64)
    np.cumsum(span, out=ptr[1:])
    n_points = int(ptr[-1])
    if n_points > MAX_DENSE_CELLS:
        raise DataError(
            f"the track cells span {n_points} frames in all, too many to index "
            "(a cell whose frames lie far apart?)"
        )
    dense = ptr[cell] + frame - first[cell]
    xy = np.zeros((n_points, 2), dtype=np.float32)
    v = np.zeros((n_points, 2), dtype=np.float32)
    valid = np.zeros(n_points, dtype=bool)
    xy[dense] = data.track_xy[point]
    v[dense] = vel[distinct]
    valid[dense] = frame >= 0
    view = TrackView(
        xy=xy,
        vel=v,
        agent_ptr=ptr,
        first=first,
        agent_ids=np.concatenate([data.track_vehicle, [0]]).astype(np.int64),
        agent_type=np.full(n_cells + 1, AGENT_TYPES.index("vehicle"), dtype=np.int8),
        extent=np.zeros((n_cells + 1, 2), dtype=np.float32),
        point_valid=valid,
    )
    return view, skey, p_order
