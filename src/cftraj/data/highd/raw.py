"""Reading highD, inD and rounD recordings into the rows the NGSIM cleaning takes.

The three datasets share one family of formats: each recording ``NN`` is three CSV
files, ``NN_tracks.csv`` (one row per track and frame), ``NN_tracksMeta.csv`` (one row
per track) and ``NN_recordingMeta.csv`` (one row), at 25 Hz.

* **highD** (highways): ``x``, ``y`` are the upper-left corner of the bounding box in
  metres, in the image-aligned frame whose ``y`` points down; ``width`` is the box's
  length along ``x`` and ``height`` the vehicle's width.  ``drivingDirection`` (in
  tracksMeta) is 1 for the upper lanes, driving towards -x, and 2 for the lower lanes,
  driving towards +x; ``upperLaneMarkings`` and ``lowerLaneMarkings`` (recordingMeta)
  are the markings' image ``y``, separated by semicolons.
* **inD, rounD** (intersections, roundabouts; no lanes): ``xCenter``, ``yCenter`` are
  already centres in a right-handed metric frame, ``heading`` is in degrees, and
  ``length`` / ``width`` are the box's.

Conversion to cftraj's frame (right-handed, metres): a highD row's centre is
``(x + width / 2, -(y + height / 2))``: the corner moved to the centre, then ``y``
flipped, so the image's downward ``y`` becomes the upward one and headings are
counter-clockwise from +x.  The lower carriageway then drives towards +x (heading 0) and
the upper one towards -x (heading pi).  inD and rounD are taken as they are, with the
heading converted to radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from cftraj.data.ngsim.protocol import SPEC
from cftraj.data.ngsim.raw import (
    RawPeriod,
    check_ascii_file,
    csv_header,
    header_names,
    match_columns,
)
from cftraj.errors import DataError

#: The three files of a recording are ``NN_<kind>.csv`` for these kinds.
TRACKS, TRACKS_META, RECORDING_META = "tracks", "tracksMeta", "recordingMeta"

#: Lane numbers of the two carriageways in ``grid_lane``: ``direction * LANE_BLOCK + k``
#: with ``k`` counted from the driver's left, so that neighbouring lanes differ by one
#: and the carriageways never touch.
LANE_BLOCK = 100

#: The class names of the three datasets -> NGSIM-style class codes (1 motorcycle, 2
#: car, 3 truck; 4 pedestrian, 5 bicycle); an unknown name is 0 (type ``unknown``).
CLASS_CODES: dict[str, int] = {
    "car": 2,
    "van": 2,
    "motorcycle": 1,
    "truck": 3,
    "bus": 3,
    "truck_bus": 3,
    "trailer": 3,
    "pedestrian": 4,
    "bicycle": 5,
}


@dataclass(frozen=True)
class DroneFormat:
    """One dataset of the family: its column names and whether it has lanes.

    Attributes:
        name: registry name (``highd``, ``ind``, ``round``).
        title: as the dataset spells itself.
        track_columns: field -> column of ``tracks.csv``.
        meta_columns: field -> column of ``tracksMeta.csv``.
        recording_columns: field -> column of ``recordingMeta.csv``.
        lanes: highD's lanes and corner boxes (True) or inD/rounD's centres (False).
    """

    name: str
    title: str
    track_columns: dict[str, str]
    meta_columns: dict[str, str]
    recording_columns: dict[str, str]
    lanes: bool


HIGHD = DroneFormat(
    name="highd",
    title="highD",
    track_columns={
        "frame": "frame",
        "id": "id",
        "x": "x",
        "y": "y",
        "width": "width",
        "height": "height",
        "lane": "laneId",
    },
    meta_columns={"id": "id", "class": "class", "direction": "drivingDirection"},
    recording_columns={
        "frame_rate": "frameRate",
        "upper": "upperLaneMarkings",
        "lower": "lowerLaneMarkings",
    },
    lanes=True,
)
_CENTRED_TRACKS = {
    "frame": "frame",
    "id": "trackId",
    "x": "xCenter",
    "y": "yCenter",
    "heading": "heading",
    "width": "width",
    "length": "length",
}
IND = DroneFormat(
    name="ind",
    title="inD",
    track_columns=_CENTRED_TRACKS,
    meta_columns={"id": "trackId", "class": "class"},
    recording_columns={"frame_rate": "frameRate"},
    lanes=False,
)
#: rounD's files are inD's.
ROUND = replace(IND, name="round", title="rounD")
FORMATS: dict[str, DroneFormat] = {f.name: f for f in (HIGHD, IND, ROUND)}


@dataclass(frozen=True)
class Recording:
    """The three files of one recording; ``name`` is their ``NN`` prefix."""

    name: str
    tracks: Path
    tracks_meta: Path
    recording_meta: Path


def _recording_of(tracks: Path) -> Recording:
    prefix = tracks.name[: -len(f"_{TRACKS}.csv")]
    files = {k: tracks.with_name(f"{prefix}_{k}.csv") for k in (TRACKS_META, RECORDING_META)}
    for f in files.values():
        if not f.is_file():
            raise DataError(f"{tracks}: its recording has no {f.name} beside it (expected {f})")
    return Recording(prefix, tracks, files[TRACKS_META], files[RECORDING_META])


def discover_recordings(paths: Sequence[str | Path], fmt: DroneFormat) -> list[Recording]:
    """The recordings under ``paths``: ``NN_tracks.csv`` files as given, or found in
    folders (searched recursively), each with its two metadata files beside it.

    Raises:
        DataError: a path does not exist, a folder holds no recording, a file is not an
            ``NN_tracks.csv``, or two inputs hold recordings of the same name.
    """
    found: list[Recording] = []
    suffix = f"_{TRACKS}.csv"
    for p in map(Path, paths):
        if p.is_dir():
            hits = sorted(f for f in p.rglob(f"*{suffix}") if f.is_file())
            if not hits:
                raise DataError(
                    f"{p}: no {fmt.title} recording found (looked for NN_tracks.csv files)"
                )
            found.extend(_recording_of(f) for f in hits)
        elif p.is_file():
            if not p.name.endswith(suffix):
                raise DataError(
                    f"{p}: not a {fmt.title} tracks file (expected NN_tracks.csv, or a folder)"
                )
            found.append(_recording_of(p))
        else:
            raise DataError(f"{p}: no such file or folder")
    unique: dict[str, Recording] = {}
    for r in found:
        if r.name in unique and unique[r.name].tracks.resolve() != r.tracks.resolve():
            raise DataError(
                f"recording {r.name} is in two inputs: {unique[r.name].tracks} and {r.tracks}"
            )
        unique.setdefault(r.name, r)
    return sorted(unique.values(), key=lambda r: r.name)


def _read_small_csv(path: Path, fmt: DroneFormat, wanted: dict[str, str]) -> pd.DataFrame:
    check_ascii_file(path, f"{fmt.title} files are ASCII")
    header = csv_header(path)
    actual = match_columns(path, header, wanted)
    try:
        # Named as csv_header spells them, which is what match_columns matched.
        df = pd.read_csv(
            path, header=0, names=header, usecols=list(actual.values()), skipinitialspace=True
        )
    except (ValueError, pd.errors.ParserError) as exc:
        raise DataError(f"{path}: cannot read as {fmt.title} metadata: {exc}") from None
    if len(df) == 0:
        raise DataError(f"{path}: file has a header but no data rows")
    return df.rename(columns={v: k for k, v in actual.items()})


def _number(path: Path, df: pd.DataFrame, key: str, spelled: str) -> np.ndarray:
    try:
        return df[key].to_numpy(dtype=np.float64)
    except (ValueError, TypeError):
        bad = (pd.to_numeric(df[key], errors="coerce").isna() & df[key].notna()).to_numpy()
        if not bad.any():
            raise DataError(f"{path}: column {spelled!r} must hold numbers") from None
        row = int(np.argmax(bad))
        raise DataError(
            f"{path}: line {row + 2}, column {spelled!r}: not a number: {df[key].iloc[row]!r}"
        ) from None


def frame_dt(path: Path, frame_rate: float) -> float:
    """Seconds per frame from ``frameRate``; it must divide into the 5 Hz window steps."""
    if not np.isfinite(frame_rate) or frame_rate <= 0:
        raise DataError(f"{path}: frameRate must be a positive number, got {frame_rate}")
    factor = SPEC.dt * frame_rate
    if abs(factor - round(factor)) > 1e-6 or round(factor) < 1:
        raise DataError(
            f"{path}: frameRate {frame_rate:g} Hz cannot be decimated to "
            f"{1 / SPEC.dt:g} Hz by an integer factor"
        )
    return 1.0 / frame_rate


def lane_markings(path: Path, text: Any, column: str) -> np.ndarray:
    """``"13.5;17.3;21.1"`` -> sorted float64 image ``y`` of the markings (at least two)."""
    parts = [t for t in str(text).replace(",", ";").split(";") if t.strip()]
    try:
        y = np.sort(np.array([float(t) for t in parts], dtype=np.float64))
    except ValueError:
        raise DataError(
            f"{path}: column {column!r} must hold lane markings separated by ';', got {text!r}"
        ) from None
    if len(y) < 2 or not np.isfinite(y).all():
        raise DataError(
            f"{path}: column {column!r} needs at least two finite markings (one lane), got {text!r}"
        )
    return y


def _read_tracks(path: Path, fmt: DroneFormat) -> tuple[dict[str, np.ndarray], int]:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    check_ascii_file(path, f"{fmt.title} files are ASCII")
    header = csv_header(path)
    actual = match_columns(path, header, fmt.track_columns)
    try:
        table = pcsv.read_csv(
            path,
            read_options=header_names(header),
            convert_options=pcsv.ConvertOptions(
                include_columns=list(actual.values()),
                column_types={c: pa.float64() for c in actual.values()},
            ),
        )
    except (pa.ArrowInvalid, OSError) as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        where = _first_bad_cell(path, header, actual) or text
        raise DataError(f"{path}: cannot read as {fmt.title} tracks: {where}") from None
    if table.num_rows == 0:
        raise DataError(f"{path}: file has a header but no data rows")
    cols = {k: table.column(c).to_numpy() for k, c in actual.items()}
    return cols, table.num_rows


def _first_bad_cell(path: Path, header: list[str], actual: dict[str, str]) -> str | None:
    """Where the first non-numeric cell of the wanted columns is (read again as text:
    only on the error path, pyarrow's message names no row)."""
    import pyarrow.csv as pcsv

    try:
        table = pcsv.read_csv(
            path,
            read_options=header_names(header),
            convert_options=pcsv.ConvertOptions(
                include_columns=list(actual.values()),
                column_types={c: "string" for c in actual.values()},
            ),
        )
    except Exception:  # noqa: BLE001 - the original error is reported instead
        return None
    for column in actual.values():
        text = table.column(column).to_pandas()
        bad = pd.to_numeric(text, errors="coerce").isna() & (text.fillna("").str.strip() != "")
        if bad.any():
            row = int(np.argmax(bad.to_numpy()))
            return f"line {row + 2}, column {column!r}: not a number: {text.iloc[row]!r}"
    return None


def _track_meta(rec: Recording, fmt: DroneFormat) -> dict[str, np.ndarray]:
    """Sorted track ids with their class code (and highD's driving direction)."""
    meta = _read_small_csv(rec.tracks_meta, fmt, fmt.meta_columns)
    ids = _number(rec.tracks_meta, meta, "id", fmt.meta_columns["id"])
    if not (np.isfinite(ids).all() and (ids == np.round(ids)).all()):
        raise DataError(f"{rec.tracks_meta}: column {fmt.meta_columns['id']!r} must be integers")
    ids = ids.astype(np.int64)
    order = np.argsort(ids, kind="stable")
    if len(ids) > 1 and (np.diff(ids[order]) == 0).any():
        dup = int(ids[order][1:][np.diff(ids[order]) == 0][0])
        raise DataError(f"{rec.tracks_meta}: track id {dup} is listed twice")
    names = meta["class"].astype(str).str.strip().str.lower()
    out = {
        "id": ids[order],
        "class": names.map(CLASS_CODES).fillna(0).to_numpy(np.int64)[order],
    }
    if fmt.lanes:
        direction = _number(rec.tracks_meta, meta, "direction", "drivingDirection")[order]
        bad = ~np.isin(direction, (1, 2))
        if bad.any():
            i = int(np.nonzero(bad)[0][0])
            raise DataError(
                f"{rec.tracks_meta}: track {out['id'][i]}: drivingDirection must be 1 (upper "
                f"lanes, driving left) or 2 (lower lanes, driving right), got {direction[i]:g}"
            )
        out["direction"] = direction.astype(np.int64)
    return out


def lane_grid(
    lane_id: np.ndarray,
    y_image: np.ndarray,
    direction: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
) -> tuple[np.ndarray, dict[int, dict[str, int]]]:
    """Grid lane of each highD row from its ``laneId`` placed between the lane markings.

    Each ``laneId`` is placed where the median image ``y`` of its rows' centres lies:
    between two markings of one carriageway (the one of the rows' driving direction if
    the median is outside both).  ``k`` counts that carriageway's lanes from the
    driver's left, next to the median strip: on the upper carriageway (driving -x) from
    the bottom marking up, on the lower one (driving +x) from the top marking down.

    Args:
        lane_id: ``(n,)`` int64 ``laneId``.
        y_image: ``(n,)`` float64 image ``y`` of the centres (pointing down).
        direction: ``(n,)`` int64 driving direction (1 upper, 2 lower).
        upper, lower: sorted marking ``y`` of the two carriageways.

    Returns:
        ``(n,)`` int16 ``direction * LANE_BLOCK + k``, and for each ``laneId`` its
        ``direction`` and ``lane_from_left`` (``k``) for the report.
    """
    out = np.zeros(len(lane_id), dtype=np.int16)
    order = np.argsort(lane_id, kind="stable")
    ids, starts = np.unique(lane_id[order], return_index=True)
    bounds = np.append(starts, len(order))
    lanes: dict[int, dict[str, int]] = {}
    # One small loop over the recording's lane ids (a handful), not over rows.
    for lid, a, b in zip(ids, bounds[:-1], bounds[1:], strict=True):
        rows = order[a:b]
        y = float(np.median(y_image[rows]))
        if upper[0] <= y <= upper[-1]:
            d = 1
        elif lower[0] <= y <= lower[-1]:
            d = 2
        else:
            d = int(np.bincount(direction[rows]).argmax())
        marks = upper if d == 1 else lower
        n_lanes = len(marks) - 1
        from_top = int(np.clip(np.searchsorted(marks, y) - 1, 0, n_lanes - 1))
        k = n_lanes - 1 - from_top if d == 1 else from_top
        out[rows] = d * LANE_BLOCK + k
        lanes[int(lid)] = {"direction": d, "lane_from_left": k}
    return out, lanes


class _Positions(NamedTuple):
    """The per-row geometry of a recording in cftraj's frame, and its facts.

    Attributes:
        x, y: ``(n,)`` float64 centres, metres, right-handed.
        length, width: ``(n,)`` float64 box sides, metres.
        lane: ``(n,)`` int64 lane as the source numbers it (0 without lanes).
        along: ``(n,)`` float64 metres along the driving direction (highD), or None.
        grid_lane: ``(n,)`` int16 :func:`lane_grid` lane (highD), or None.
        heading: ``(n,)`` float32 radians in (-pi, pi] (inD/rounD), or None.
        facts: report entries beyond the frame rate (highD's markings and lanes).
    """

    x: np.ndarray
    y: np.ndarray
    length: np.ndarray
    width: np.ndarray
    lane: np.ndarray
    along: np.ndarray | None
    grid_lane: np.ndarray | None
    heading: np.ndarray | None
    facts: dict[str, Any]


def read_recording(rec: Recording, fmt: DroneFormat) -> tuple[RawPeriod, dict[str, Any]]:
    """One recording as a :class:`~cftraj.data.ngsim.raw.RawPeriod` in cftraj's frame
    (centres, right-handed, metres) with its facts for the report.

    highD rows also get ``along`` (metres along the driving direction: ``x`` or
    ``-x``) and ``grid_lane`` (:func:`lane_grid`); inD/rounD rows get ``heading``.

    Raises:
        DataError: missing files or columns (named), non-numeric cells, a track id
            missing from ``tracksMeta.csv``, bad lane markings or frame rate.
    """
    meta, dt = _recording_meta(rec, fmt)
    tmeta = _track_meta(rec, fmt)
    cols, n_read = _read_tracks(rec.tracks, fmt)
    cols, ok = _drop_invalid_rows(cols, n_read)
    tid = cols["id"].astype(np.int64)
    where_c = _meta_rows(rec, tmeta["id"], tid, ok)
    v_class = tmeta["class"][where_c]
    if fmt.lanes:
        pos = _highd_positions(rec, meta, cols, tmeta["direction"][where_c])
    else:
        pos = _centred_positions(cols)
    raw = RawPeriod(
        name=rec.name,
        location=fmt.name,
        source=str(rec.tracks),
        vehicle_id=tid,
        frame=cols["frame"].astype(np.int64),
        x=pos.x,
        y=pos.y,
        length=pos.length,
        width=pos.width,
        v_class=v_class,
        lane=pos.lane,
        rows_invalid=int((~ok).sum()),
        dt=dt,
        along=pos.along,
        grid_lane=pos.grid_lane,
        heading=pos.heading,
        unit_note=f"{fmt.title} positions are metres",
    )
    return raw, {"frame_rate": round(1.0 / dt, 6), **pos.facts}


def _recording_meta(rec: Recording, fmt: DroneFormat) -> tuple[pd.DataFrame, float]:
    """``recordingMeta.csv`` (its one row, fields named as in ``fmt``) with the seconds
    per frame, read first so that a bad frame rate is reported before any track."""
    meta = _read_small_csv(rec.recording_meta, fmt, fmt.recording_columns)
    dt = frame_dt(
        rec.recording_meta, float(_number(rec.recording_meta, meta, "frame_rate", "frameRate")[0])
    )
    return meta, dt


def _drop_invalid_rows(
    cols: dict[str, np.ndarray], n_read: int
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Rows with an empty or non-finite cell, or a non-integer frame, id or lane, are
    counted and dropped rather than refused (as NGSIM's are).

    Returns:
        The kept rows' columns, and the ``(n_read,)`` bool mask of the kept rows in
        file order (for line numbers and ``rows_invalid``).
    """
    ok = np.ones(n_read, dtype=bool)
    for key, col in cols.items():
        ok &= np.isfinite(col)
        if key in ("frame", "id", "lane"):
            ok &= col == np.round(col)
    if not ok.all():
        cols = {k: v[ok] for k, v in cols.items()}
    return cols, ok


def _meta_rows(rec: Recording, ids: np.ndarray, tid: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Each kept row's index into the sorted ``tracksMeta.csv`` ids ``ids``, for its
    class and direction; a track missing there is refused with its line in the file.

    Args:
        ids: ``(m,)`` int64 sorted track ids of ``tracksMeta.csv``.
        tid: ``(n,)`` int64 track id of each kept row.
        ok: ``(n_read,)`` bool mask of the kept rows among those read.
    """
    where = np.searchsorted(ids, tid)
    where_c = np.minimum(where, len(ids) - 1)
    known = ids[where_c] == tid
    if not known.all():
        i = int(np.nonzero(~known)[0][0])
        line = int(np.nonzero(ok)[0][i]) + 2
        raise DataError(
            f"{rec.tracks}: line {line}: track {tid[i]} is not in {rec.tracks_meta.name}"
        )
    return where_c


def _highd_positions(
    rec: Recording, meta: pd.DataFrame, cols: dict[str, np.ndarray], direction: np.ndarray
) -> _Positions:
    """highD's corner boxes in the image frame -> centres with ``y`` flipped, and each
    row's lane placed between the recording's markings.

    Args:
        meta: ``recordingMeta.csv`` with its ``upper`` and ``lower`` markings.
        cols: the kept rows' columns (metres, image frame).
        direction: ``(n,)`` int64 driving direction of each row's track (1 upper, 2 lower).
    """
    upper = lane_markings(rec.recording_meta, meta["upper"].iloc[0], "upperLaneMarkings")
    lower = lane_markings(rec.recording_meta, meta["lower"].iloc[0], "lowerLaneMarkings")
    x = cols["x"] + cols["width"] / 2
    y_image = cols["y"] + cols["height"] / 2
    grid, lanes = lane_grid(cols["lane"].astype(np.int64), y_image, direction, upper, lower)
    return _Positions(
        x=x,
        y=-y_image,
        length=cols["width"],
        width=cols["height"],
        lane=cols["lane"].astype(np.int64),
        along=np.where(direction == 2, x, -x),
        grid_lane=grid,
        heading=None,
        facts={
            "upper_lane_markings": upper.tolist(),
            "lower_lane_markings": lower.tolist(),
            "lanes": {str(k): v for k, v in lanes.items()},
        },
    )


def _centred_positions(cols: dict[str, np.ndarray]) -> _Positions:
    """inD/rounD's centres as they are (metres), with the heading in radians; no lanes."""
    # Degrees counter-clockwise from +x -> radians in (-pi, pi].
    heading = (np.pi - np.mod(np.pi - np.deg2rad(cols["heading"]), 2 * np.pi)).astype(np.float32)
    return _Positions(
        x=cols["x"],
        y=cols["y"],
        length=cols["length"],
        width=cols["width"],
        lane=np.zeros(len(cols["x"]), dtype=np.int64),
        along=None,
        grid_lane=None,
        heading=heading,
        facts={},
    )
