"""Clean one period's rows into gap-free tracks, vectorised, counting every defect.

Real NGSIM data has duplicate (vehicle, frame) rows, gaps in a vehicle's frames,
position jumps no vehicle can make in 0.1 s and vehicle ids reused for a second
vehicle.  :func:`clean_period` handles each explicitly:

* duplicate rows: the first in file order is kept;
* a gap (missing frames) or an impossible jump (more than ``max_jump_m`` between
  consecutive frames) ends a track: what follows becomes a separate agent;
* tracks shorter than ``min_track_frames`` are dropped.

The result, :class:`PeriodTracks`, stores each agent's rows contiguously and without
gaps, so an agent's position at any frame is one index computation away; its
:meth:`~PeriodTracks.view` is what windows are gathered from.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from cftraj.data.ngsim.protocol import (
    FRACTIONS,
    LOCATIONS,
    MAX_JUMP_M,
    MIN_TRACK_SEC,
    SOURCE_DT,
    SPEC,
    V_CLASS_TYPES,
    location_of_period,
)
from cftraj.data.ngsim.raw import RawPeriod
from cftraj.data.scene import AGENT_TYPES, Scene, scene_from_table
from cftraj.data.tracks import TrackView
from cftraj.errors import DataError
from cftraj.geometry import finite_difference_velocity
from cftraj.io import atomic_path

SPLIT_METHODS = ("hash", "cslstm")


@dataclass(frozen=True, eq=False)
class PeriodTracks:
    """Cleaned tracks of one period file (NGSIM: 10 Hz) or recording, metres; ``P`` rows,
    ``A`` agents.

    Agent ``a`` owns rows ``agent_ptr[a]:agent_ptr[a+1]``, one per frame from
    ``first_frame[a]`` on without gaps.  An agent is one gap-free piece of a vehicle's
    track: a vehicle whose track was split keeps its ``Vehicle_ID`` as ``agent_id`` for
    its first piece; later pieces get ids above the period's largest vehicle id.

    Attributes:
        name: period key, e.g. ``'i-80-0400-0415'``.
        frame: ``(P,)`` int64 source Frame_ID.
        xy: ``(P, 2)`` float64 metres (Local_X lateral, Local_Y longitudinal).
        vel: ``(P, 2)`` float32 m/s, backward differences (forward at a track's start).
        lane: ``(P,)`` int16 Lane_ID.
        agent_ptr: ``(A + 1,)`` int64.
        agent_id: ``(A,)`` int64, unique in the period.
        vehicle_id: ``(A,)`` int64 source Vehicle_ID.
        first_frame: ``(A,)`` int64.
        extent: ``(A, 2)`` float32 (length, width) metres, from the track's first row.
        v_class: ``(A,)`` int8 source v_Class (1 motorcycle, 2 auto, 3 truck).
        part: ``(A,)`` int8 index into ``('train', 'val', 'test')`` of the vehicle.
        defects: counts of what cleaning found (see :func:`clean_period`).
        dt: seconds per source frame (NGSIM 0.1, the drone datasets 0.04).
        site: location name where the name is not an NGSIM period key (highD...).
        along: ``(P,)`` float64 metres along the direction of travel, what the lane grid
            and the braking label measure; None for NGSIM, whose ``xy[:, 1]`` it is.
        grid_lane: ``(P,)`` int16 lane numbers growing to the driver's right, apart by at
            least 2 between carriageways; None for NGSIM, whose ``lane`` it is.
        heading: ``(P,)`` float32 radians counter-clockwise from +x, or None.
    """

    name: str
    frame: np.ndarray
    xy: np.ndarray
    vel: np.ndarray
    lane: np.ndarray
    agent_ptr: np.ndarray
    agent_id: np.ndarray
    vehicle_id: np.ndarray
    first_frame: np.ndarray
    extent: np.ndarray
    v_class: np.ndarray
    part: np.ndarray
    defects: dict[str, int] = field(default_factory=dict)
    dt: float = SOURCE_DT
    site: str | None = None
    along: np.ndarray | None = None
    grid_lane: np.ndarray | None = None
    heading: np.ndarray | None = None

    @property
    def location(self) -> str:
        return self.site if self.site is not None else location_of_period(self.name)

    @property
    def decimation(self) -> int:
        """Source frames per 5 Hz window step (NGSIM 2, 25 Hz data 5)."""
        return int(round(SPEC.dt / self.dt))

    @property
    def lon(self) -> np.ndarray:
        """``(P,)`` metres along the direction of travel (see ``along``)."""
        return self.along if self.along is not None else self.xy[:, 1]

    @property
    def lanes(self) -> np.ndarray:
        """``(P,)`` lane numbers of the grid, growing to the right (see ``grid_lane``)."""
        return self.grid_lane if self.grid_lane is not None else self.lane

    @property
    def num_agents(self) -> int:
        return int(len(self.agent_id))

    @property
    def num_rows(self) -> int:
        return int(len(self.frame))

    @property
    def last_frame(self) -> np.ndarray:
        """``(A,)`` int64 last frame of each agent."""
        return self.first_frame + np.diff(self.agent_ptr) - 1

    @property
    def row_agent(self) -> np.ndarray:
        """``(P,)`` int64 agent index of each row."""
        return np.repeat(np.arange(self.num_agents), np.diff(self.agent_ptr))

    @property
    def agent_type(self) -> np.ndarray:
        """``(A,)`` int8 codes into :data:`~cftraj.data.scene.AGENT_TYPES`."""
        lookup = np.zeros(256, dtype=np.int8)
        for code, name in V_CLASS_TYPES.items():
            lookup[code] = AGENT_TYPES.index(name)
        return lookup[self.v_class.astype(np.uint8)]

    def view(self) -> TrackView:
        """The tracks as the window gather reads them: time steps are frame ids."""
        return TrackView(
            xy=self.xy.astype(np.float32),
            vel=self.vel,
            agent_ptr=self.agent_ptr,
            first=self.first_frame,
            agent_ids=self.agent_id,
            agent_type=self.agent_type,
            extent=self.extent,
        )

    def rows_at(self, agent: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row index of ``agent`` at ``frame`` (broadcast), and whether it exists there.

        Args:
            agent: int agent indices, any shape.
            frame: int frame ids, broadcastable with ``agent``.

        Returns:
            ``rows`` (int64, clipped into the agent's rows where absent) and ``ok`` (bool).
        """
        first = self.first_frame[agent]
        n = self.agent_ptr[agent + 1] - self.agent_ptr[agent]
        off = frame - first
        ok = (off >= 0) & (off < n)
        rows = self.agent_ptr[agent] + np.clip(off, 0, n - 1)
        return rows, ok


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """Vectorised splitmix64 finaliser: a well-mixed uint64 hash of uint64 input."""
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def assign_parts(
    period: str,
    vehicle_ids: np.ndarray,
    method: str = "hash",
    fractions: tuple[float, float, float] = FRACTIONS,
) -> np.ndarray:
    """Train/val/test part (0/1/2) of each vehicle of one period file, deterministic.

    ``hash``: a seeded permutation per period: vehicles are ranked by a hash of
    (period, vehicle id); the first 70 % are train, the next 10 % val, the rest test
    (counts rounded), so the fractions hold to one vehicle.
    ``cslstm``: CS-LSTM's preprocessing rule, by id range: ids up to ``round(0.7 *
    max id)`` are train, up to ``round(0.8 * max id)`` val, the rest test (ids grow with
    entry time, so this is close to a split by time).

    Args:
        period: period key (the hash seed).
        vehicle_ids: ``(V,)`` int64 distinct vehicle ids of the period.

    Returns:
        ``(V,)`` int8 parts.
    """
    vehicle_ids = np.asarray(vehicle_ids, dtype=np.int64)
    if method == "hash":
        seed = np.uint64(zlib.crc32(period.encode()))
        h = _splitmix64(vehicle_ids.astype(np.uint64) ^ _splitmix64(np.array([seed]))[0])
        rank = np.empty(len(h), dtype=np.int64)
        rank[np.lexsort((vehicle_ids, h))] = np.arange(len(h))
        n = len(h)
        bounds = np.floor(np.cumsum(fractions)[:2] * n + 0.5)
    elif method == "cslstm":
        rank = vehicle_ids
        top = int(vehicle_ids.max()) if len(vehicle_ids) else 0
        # MATLAB's round: half away from zero; ids up to the bound are in the part.
        bounds = np.floor(np.cumsum(fractions)[:2] * top + 0.5) + 1
    else:
        raise DataError(f"unknown split method {method!r}; choose from {', '.join(SPLIT_METHODS)}")
    return (rank >= bounds[0]).astype(np.int8) + (rank >= bounds[1]).astype(np.int8)


def _unit_hint(
    steps_m: np.ndarray, defects: dict[str, int], max_jump_m: float, raw: RawPeriod
) -> str:
    """Why no track survived, where the positions look like another unit than the source's."""
    if defects["jumps"] == 0 or len(steps_m) == 0:
        return ""
    speed = float(np.median(steps_m)) / raw.dt
    return (
        f" ({defects['jumps']:,} steps were split as jumps of more than {max_jump_m:g} m in "
        f"{raw.dt:g} s; the median speed read is {speed:,.0f} m/s: {raw.unit_note}; are "
        "these millimetres or another unit?)"
    )


class _Rows(NamedTuple):
    """Rows of a period in (vehicle, frame) order, ``n`` of them.

    Attributes:
        source: ``(n,)`` int64 index of each row in the file (into ``raw``'s arrays).
        vehicle_id: ``(n,)`` int64 source Vehicle_ID.
        frame: ``(n,)`` int64 source Frame_ID.
        xy: ``(n, 2)`` float64 metres (Local_X lateral, Local_Y longitudinal).
    """

    source: np.ndarray
    vehicle_id: np.ndarray
    frame: np.ndarray
    xy: np.ndarray

    def take(self, keep: np.ndarray) -> _Rows:
        """The rows where ``keep`` (``(n,)`` bool) holds, in the same order."""
        return _Rows(self.source[keep], self.vehicle_id[keep], self.frame[keep], self.xy[keep])


class _Breaks(NamedTuple):
    """Where the rows' tracks break, between each row and the next (``n - 1`` steps).

    Attributes:
        segment: ``(n,)`` int64 gap-free piece (0, 1, ...) of each row.
        gaps: pieces ended by missing frames.
        jumps: pieces ended by a step longer than ``max_jump_m``.
        step: ``(n - 1,)`` float64 metres from each row to the next.
        consecutive: ``(n - 1,)`` bool, the next row is the same vehicle one frame later.
    """

    segment: np.ndarray
    gaps: int
    jumps: int
    step: np.ndarray
    consecutive: np.ndarray


class _Agents(NamedTuple):
    """The kept pieces as agents (``A``) over the kept rows (``P``).

    Attributes:
        ptr: ``(A + 1,)`` int64 row ranges.
        first_row: ``(A,)`` int64 each agent's first row (into the kept rows).
        vehicle_id: ``(A,)`` int64 source Vehicle_ID.
        agent_id: ``(A,)`` int64, unique in the period.
        first_piece: ``(A,)`` bool, the agent is its vehicle's first kept piece.
    """

    ptr: np.ndarray
    first_row: np.ndarray
    vehicle_id: np.ndarray
    agent_id: np.ndarray
    first_piece: np.ndarray


def clean_period(
    raw: RawPeriod,
    *,
    min_track_frames: int = round(MIN_TRACK_SEC / SOURCE_DT) + 1,
    max_jump_m: float = MAX_JUMP_M,
    split_method: str = "hash",
) -> PeriodTracks:
    """Gap-free tracks of one period, every defect counted, without Python loops.

    Args:
        raw: the period's rows (metres).
        min_track_frames: shortest track kept (default 31 frames: 3 s at 10 Hz).
        max_jump_m: longest plausible step between consecutive frames (``raw.dt`` apart),
            metres.
        split_method: see :func:`assign_parts`.

    Returns:
        The tracks; ``defects`` holds ``rows_in``, ``rows_invalid``, ``duplicate_rows``,
        ``gaps`` (track splits at missing frames), ``jumps`` (splits at impossible
        steps), ``short_tracks`` / ``short_track_rows`` (dropped), ``vehicles``,
        ``vehicles_dropped`` (no track left), ``agents`` and ``rows_kept``.
    """
    n = len(raw.frame)
    defects: dict[str, int] = {"rows_in": n + raw.rows_invalid, "rows_invalid": raw.rows_invalid}
    key = _vehicle_frame_key(raw)
    rows, defects["duplicate_rows"] = _first_of_duplicates(raw, key)
    all_vehicles = np.unique(rows.vehicle_id)
    defects["vehicles"] = int(len(all_vehicles))

    breaks = _track_breaks(rows, max_jump_m)
    defects["gaps"] = breaks.gaps
    defects["jumps"] = breaks.jumps
    row_keep, defects["short_tracks"] = _long_segments(breaks.segment, min_track_frames)
    defects["short_track_rows"] = int((~row_keep).sum())

    kept, seg = rows.take(row_keep), breaks.segment[row_keep]
    if len(kept.source) == 0:
        hint = _unit_hint(breaks.step[breaks.consecutive], defects, max_jump_m, raw)
        raise DataError(
            f"{raw.source}: period {raw.name} has no track of at least {min_track_frames} "
            f"frames after cleaning{hint}"
        )
    agents = _agents(kept, seg, all_vehicles)
    defects["vehicles_dropped"] = int(len(all_vehicles) - agents.first_piece.sum())
    defects["agents"] = int(len(agents.agent_id))
    defects["rows_kept"] = int(len(kept.source))
    return _period_tracks(raw, kept, agents, all_vehicles, split_method, defects)


def _vehicle_frame_key(raw: RawPeriod) -> np.ndarray:
    """``(n,)`` int64 key ordering the rows by (vehicle, frame), once the ids are checked to
    be non-negative and small enough for the key not to overflow."""
    vid, frame = raw.vehicle_id, raw.frame
    if len(frame) == 0:
        raise DataError(f"{raw.source}: period {raw.name} has no valid rows")
    if frame.min() < 0 or vid.min() < 0:
        raise DataError(f"{raw.source}: negative Frame_ID or Vehicle_ID in period {raw.name}")
    frame_span = int(frame.max()) + 1
    if int(vid.max()) >= np.iinfo(np.int64).max // frame_span:
        raise DataError(f"{raw.source}: Vehicle_ID or Frame_ID too large in period {raw.name}")
    return vid * frame_span + frame


def _first_of_duplicates(raw: RawPeriod, key: np.ndarray) -> tuple[_Rows, int]:
    """The rows in (vehicle, frame) order with one row per key, and how many were dropped.

    A stable sort keeps the file order among duplicates, so "first" means first in the
    file.
    """
    n = len(key)
    order = np.argsort(key, kind="stable")
    key = key[order]
    keep = np.ones(n, dtype=bool)
    keep[1:] = key[1:] != key[:-1]
    duplicates = int(n - keep.sum())
    order = order[keep]
    xy = np.stack([raw.x[order], raw.y[order]], axis=1)
    return _Rows(order, raw.vehicle_id[order], raw.frame[order], xy), duplicates


def _track_breaks(rows: _Rows, max_jump_m: float) -> _Breaks:
    """Cut the vehicles' tracks into gap-free pieces: a new piece starts at each vehicle's
    first row, after missing frames (a gap) and after a step of more than ``max_jump_m``
    metres between consecutive frames (a jump)."""
    vid, frame, xy = rows.vehicle_id, rows.frame, rows.xy
    same = vid[1:] == vid[:-1]
    df = frame[1:] - frame[:-1]
    step = np.hypot(xy[1:, 0] - xy[:-1, 0], xy[1:, 1] - xy[:-1, 1])
    consecutive = same & (df == 1)
    gap = same & (df > 1)
    jump = consecutive & (step > max_jump_m)
    start = np.ones(len(vid), dtype=bool)
    start[1:] = ~same | gap | jump
    seg = np.cumsum(start) - 1
    return _Breaks(seg, int(gap.sum()), int(jump.sum()), step, consecutive)


def _long_segments(seg: np.ndarray, min_track_frames: int) -> tuple[np.ndarray, int]:
    """``(n,)`` bool: rows of pieces at least ``min_track_frames`` long; and how many
    pieces are shorter (dropped)."""
    seg_len = np.bincount(seg)
    long_seg = seg_len >= min_track_frames
    return long_seg[seg], int((~long_seg).sum())


def _agents(kept: _Rows, seg: np.ndarray, all_vehicles: np.ndarray) -> _Agents:
    """One agent per kept piece.  A vehicle's first kept piece keeps its Vehicle_ID as
    ``agent_id``; later pieces are numbered on from the period's largest vehicle id."""
    seg_start = np.nonzero(np.concatenate([[True], seg[1:] != seg[:-1]]))[0]
    ptr = np.concatenate([seg_start, [len(kept.source)]]).astype(np.int64)
    a_vid = kept.vehicle_id[seg_start]
    first_piece = np.concatenate([[True], a_vid[1:] != a_vid[:-1]])
    extra_id = int(all_vehicles.max()) + np.cumsum(~first_piece)
    agent_id = np.where(first_piece, a_vid, extra_id).astype(np.int64)
    return _Agents(ptr, seg_start, a_vid, agent_id, first_piece)


def _period_tracks(
    raw: RawPeriod,
    kept: _Rows,
    agents: _Agents,
    all_vehicles: np.ndarray,
    split_method: str,
    defects: dict[str, int],
) -> PeriodTracks:
    """The tracks: per-row values of the kept rows, per-agent values of each agent's
    first row, and each agent's part (its vehicle's, see :func:`assign_parts`)."""
    rows = kept.source
    parts_of_vehicle = assign_parts(raw.name, all_vehicles, split_method)
    part = parts_of_vehicle[np.searchsorted(all_vehicles, agents.vehicle_id)]
    first_rows = rows[agents.first_row]
    extent = np.stack([raw.length[first_rows], raw.width[first_rows]], axis=1).astype(np.float32)
    per_row = lambda a: None if a is None else a[rows]  # noqa: E731
    return PeriodTracks(
        name=raw.name,
        frame=kept.frame,
        xy=kept.xy,
        vel=track_velocity(kept.xy, agents.ptr, raw.dt),
        lane=raw.lane[rows].astype(np.int16),
        agent_ptr=agents.ptr,
        agent_id=agents.agent_id,
        vehicle_id=agents.vehicle_id.astype(np.int64),
        first_frame=kept.frame[agents.first_row],
        extent=extent,
        v_class=raw.v_class[first_rows].astype(np.int8),
        part=part.astype(np.int8),
        defects=defects,
        dt=raw.dt,
        site=raw.location,
        along=per_row(raw.along),
        grid_lane=per_row(raw.grid_lane),
        heading=per_row(raw.heading),
    )


def track_velocity(xy: np.ndarray, agent_ptr: np.ndarray, dt: float = SOURCE_DT) -> np.ndarray:
    """Velocity of contiguous gap-free tracks by finite differences.

    Backward difference ``(p[i] - p[i-1]) / dt``; at a track's first row the forward
    difference; zero for a one-row track
    (:func:`~cftraj.geometry.finite_difference_velocity` with every row linked to the
    one before except the first of each track).

    Args:
        xy: ``(P, 2)`` metres; the differences are taken in its dtype.
        agent_ptr: ``(A + 1,)`` row ranges.

    Returns:
        ``(P, 2)`` float32 m/s.
    """
    linked = np.ones(len(xy), dtype=bool)
    linked[agent_ptr[:-1][agent_ptr[:-1] < len(xy)]] = False
    return finite_difference_velocity(xy, linked, dt)


# -- the per-period track cache (parquet) --------------------------------------------------


#: Per-row columns of the cache that only some datasets have (highD, inD, rounD).
_OPTIONAL_COLUMNS: dict[str, type] = {
    "along": np.float64,
    "grid_lane": np.int16,
    "heading": np.float32,
}


def tracks_table(tracks: PeriodTracks) -> pd.DataFrame:
    """One row per (agent, frame): the cache layout, metres and m/s (and the optional
    ``along``, ``grid_lane``, ``heading`` columns where the tracks have them)."""
    a = tracks.row_agent
    optional = {k: getattr(tracks, k) for k in _OPTIONAL_COLUMNS if getattr(tracks, k) is not None}
    return pd.DataFrame(
        {
            "agent_id": tracks.agent_id[a],
            "vehicle_id": tracks.vehicle_id[a],
            "frame": tracks.frame,
            "x": tracks.xy[:, 0],
            "y": tracks.xy[:, 1],
            "vx": tracks.vel[:, 0],
            "vy": tracks.vel[:, 1],
            "lane": tracks.lane,
            "length": tracks.extent[a, 0],
            "width": tracks.extent[a, 1],
            "v_class": tracks.v_class[a],
            "part": tracks.part[a],
            **optional,
        }
    )


def save_tracks(tracks: PeriodTracks, path: str | Path) -> None:
    """Write the cleaned tracks to parquet atomically (never pickle)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(tracks_table(tracks), preserve_index=False)
    meta = {
        b"cftraj.period": tracks.name.encode(),
        b"cftraj.units": f"metres, m/s, {1 / tracks.dt:g} Hz".encode(),
        b"cftraj.dt": repr(tracks.dt).encode(),
        b"cftraj.site": tracks.location.encode(),
    }
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def load_tracks_cache(path: str | Path) -> PeriodTracks:
    """Read a file written by :func:`save_tracks` back into :class:`PeriodTracks`."""
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such track cache")
    try:
        table = pq.read_table(path)
        meta = table.schema.metadata
        name = meta[b"cftraj.period"].decode()
        dt = float(meta.get(b"cftraj.dt", repr(SOURCE_DT).encode()))
        site = meta[b"cftraj.site"].decode() if b"cftraj.site" in meta else None
        df = table.to_pandas()
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many types
        raise DataError(f"{path}: not a cftraj NGSIM track cache: {exc}") from None
    agent = df["agent_id"].to_numpy(np.int64)
    start = np.nonzero(np.concatenate([[True], agent[1:] != agent[:-1]]))[0]
    ptr = np.concatenate([start, [len(df)]]).astype(np.int64)
    col = lambda c: df[c].to_numpy()  # noqa: E731
    return PeriodTracks(
        name=name,
        frame=col("frame").astype(np.int64),
        xy=np.stack([col("x"), col("y")], axis=1).astype(np.float64),
        vel=np.stack([col("vx"), col("vy")], axis=1).astype(np.float32),
        lane=col("lane").astype(np.int16),
        agent_ptr=ptr,
        agent_id=agent[start],
        vehicle_id=col("vehicle_id")[start].astype(np.int64),
        first_frame=col("frame")[start].astype(np.int64),
        extent=np.stack([col("length")[start], col("width")[start]], axis=1).astype(np.float32),
        v_class=col("v_class")[start].astype(np.int8),
        part=col("part")[start].astype(np.int8),
        dt=dt,
        site=site,
        **{k: col(k).astype(t) if k in df else None for k, t in _OPTIONAL_COLUMNS.items()},
    )


def prepared_tracks_scene(data_dir: Path, name: str, what: str) -> Scene:
    """The cleaned tracks ``tracks/<name>.parquet`` of a prepared folder as a dense
    Scene; ``what`` (``period``, ``recording``) names them in the error.

    Raises:
        DataError: no such tracks (the message lists the ones there are).
    """
    path = data_dir / "tracks" / f"{name}.parquet"
    if not path.is_file():
        found = sorted(p.stem for p in (data_dir / "tracks").glob("*.parquet"))
        raise DataError(
            f"{data_dir}: no tracks of {what} {name!r} (found: {', '.join(found) or 'none'})"
        )
    return tracks_to_scene(load_tracks_cache(path))


def tracks_to_scene(tracks: PeriodTracks, metadata: dict[str, Any] | None = None) -> Scene:
    """The period as one dense :class:`~cftraj.data.scene.Scene` (dt ``tracks.dt``), e.g. to plot
    it or to cut it with :func:`~cftraj.data.windows.make_windows`."""
    a = tracks.row_agent
    table = pd.DataFrame(
        {
            "frame": tracks.frame,
            "agent_id": tracks.agent_id[a],
            "x": tracks.xy[:, 0],
            "y": tracks.xy[:, 1],
            "vx": tracks.vel[:, 0],
            "vy": tracks.vel[:, 1],
            "type": tracks.agent_type[a],
            "length": tracks.extent[a, 0],
            "width": tracks.extent[a, 1],
        }
    )
    source = "ngsim" if tracks.location in LOCATIONS else tracks.location
    meta = {"name": tracks.name, "source": source, "location": tracks.location}
    return scene_from_table(
        table, tracks.dt, frame_step=1, metadata={**meta, **(metadata or {})}, where=tracks.name
    )
