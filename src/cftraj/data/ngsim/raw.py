"""Reading NGSIM US-101 / I-80 trajectories, converting feet to metres at the edge.

Two formats are read:

* the CSV export of the public dataset (a header row, column names in any case, a
  ``Location`` column; one file may hold all locations and periods, which are told
  apart by ``Location`` and by clustering ``Global_Time``);
* the original per-period text files (``trajectories-0750am-0805am.txt``): 18
  whitespace-separated columns, no header; the location and period come from the file
  or folder name, or from the caller.

Each yields :class:`RawPeriod` objects: the rows of one period file (one time base:
``Frame_ID`` restarts per file), with positions and sizes in metres.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from cftraj.data.ngsim.protocol import (
    FOOT,
    LOCATIONS,
    OFFSET_JUMP_MS,
    PERIOD_GAP_MS,
    PERIOD_START_SEC,
    PERIODS,
    SOURCE_DT,
    UTC_OFFSET_SEC,
    location_of_period,
    normalise_location,
    period_from_name,
)
from cftraj.data.table import check_input_file, sniff_encoding
from cftraj.errors import DataError

#: Columns of the original text files, in order.
TXT_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
)

#: Source column (as spelled by the dataset) of each field read; CSV names are matched
#: case-insensitively.
FIELDS: dict[str, str] = {
    "vehicle_id": "Vehicle_ID",
    "frame": "Frame_ID",
    "global_time": "Global_Time",
    "x": "Local_X",
    "y": "Local_Y",
    "length": "v_Length",
    "width": "v_Width",
    "v_class": "v_Class",
    "lane": "Lane_ID",
}
_FEET_FIELDS = ("x", "y", "length", "width")
_INT_FIELDS = ("vehicle_id", "frame", "global_time", "v_class", "lane")
#: The largest whole number a float64 column holds exactly: integer fields beyond it are
#: invalid values (a cast to int64 would silently wrap them).
_INT_MAX = 2.0**53

#: Suffixes read as raw trajectories; ``.mat`` files are CS-LSTM's preprocessed data.
RAW_SUFFIXES = (".csv", ".txt")


@dataclass(eq=False)
class RawPeriod:
    """The rows of one period file in file order, metres.

    Attributes:
        name: period key, e.g. ``'us-101-0750am-0805am'``.
        location: ``'us-101'`` or ``'i-80'``.
        source: the file it came from.
        vehicle_id, frame, v_class, lane: ``(n,)`` int64 as in the source.
        x: ``(n,)`` float64 metres, ``Local_X`` (lateral).
        y: ``(n,)`` float64 metres, ``Local_Y`` (longitudinal, along the direction of travel).
        length, width: ``(n,)`` float64 metres (``v_Length``, ``v_Width``).
        rows_invalid: rows of this period dropped on read (a NaN, empty or non-integer id).
        dt: seconds per frame (NGSIM 0.1).
        along, grid_lane, heading: optional per-row ``(n,)`` arrays that
            :class:`~cftraj.data.ngsim.tracks.PeriodTracks` carries (see there): datasets
            whose travel is not along ``y`` or whose lanes are not numbered to the right.
        unit_note: what the source's unit is, for the error when no track survives.
    """

    name: str
    location: str
    source: str
    vehicle_id: np.ndarray
    frame: np.ndarray
    x: np.ndarray
    y: np.ndarray
    length: np.ndarray
    width: np.ndarray
    v_class: np.ndarray
    lane: np.ndarray
    rows_invalid: int = 0
    dt: float = SOURCE_DT
    along: np.ndarray | None = None
    grid_lane: np.ndarray | None = None
    heading: np.ndarray | None = None
    unit_note: str = "NGSIM positions are feet"

    @property
    def num_rows(self) -> int:
        return int(len(self.frame))


@dataclass
class InputStats:
    """What was read from one input file (for the preparation report)."""

    path: str
    format: str
    rows_read: int = 0
    rows_other_location: dict[str, int] = field(default_factory=dict)
    periods: list[str] = field(default_factory=list)


def check_ascii_file(path: Path, what: str = "NGSIM files are ASCII") -> None:
    """The file exists and is not UTF-16/32 text (named as such if it is)."""
    check_input_file(path)
    # The readers parse bytes as ASCII (a period file is hundreds of MB): a UTF-16/32
    # file is named as such instead of failing as "not a number" cell by cell.
    encoding = sniff_encoding(path)
    if encoding.startswith(("utf-16", "utf-32")):
        raise DataError(
            f"{path}: the file is {encoding.upper()} text; {what}: convert it "
            f"first (e.g. iconv -f {encoding.upper()} -t UTF-8)"
        )


def _to_period(columns: dict[str, np.ndarray], name: str, location: str, source: str) -> RawPeriod:
    """Typed columns of valid rows; feet become metres here."""
    values = {k: columns[k] for k in FIELDS if k != "global_time" or k in columns}
    ok = np.ones(len(values["frame"]), dtype=bool)
    for key, col in values.items():
        ok &= np.isfinite(col)
        if key in _INT_FIELDS:  # a whole number, and one an int64 holds exactly
            ok &= (col == np.round(col)) & (np.abs(col) <= _INT_MAX)
    out = {}
    for key in FIELDS:
        if key == "global_time":
            continue
        col = values[key] if ok.all() else values[key][ok]
        if key in _INT_FIELDS:
            out[key] = col.astype(np.int64)
        elif key in _FEET_FIELDS:
            out[key] = col * FOOT
        else:
            out[key] = col.astype(np.float64)
    return RawPeriod(
        name=name,
        location=location,
        source=source,
        rows_invalid=int((~ok).sum()),
        **out,
    )


# -- the original text files -------------------------------------------------------------


def locate_txt(path: str | Path, location: str | None = None) -> tuple[str, str]:
    """(location, period key) of a text file from its name, its folders or ``location``.

    Raises:
        DataError: no location in the names and none given, or the names and
            ``location`` disagree.
    """
    path = Path(path)
    given = None
    if location is not None:
        given = normalise_location(location)
        if given is None:
            raise DataError(f"unknown location {location!r}; choose from {', '.join(LOCATIONS)}")
    loc, period = period_from_name(path.name)
    for parent in [path.parent, *path.parent.parents]:
        if loc is not None:
            break
        loc, _ = period_from_name(parent.name)
    if loc is None:
        loc = given
    elif given is not None and given != loc:
        raise DataError(
            f"{path}: the file or folder name says {loc} but the location given is {given}"
        )
    if loc is None:
        raise DataError(
            f"{path}: cannot tell the location (us-101 or i-80) from the file or folder "
            "name; pass --location"
        )
    if period is None or location_of_period(period) != loc:
        _, span_period = period_from_name(f"{loc}-{path.stem}")
        period = span_period if span_period is not None else f"{loc}-{path.stem.lower()}"
    return loc, period


def read_ngsim_txt(path: str | Path, location: str | None = None) -> RawPeriod:
    """One original period file (18 whitespace-separated columns, feet, no header).

    Args:
        path: e.g. ``.../us-101/trajectories-0750am-0805am.txt``.
        location: ``us-101`` or ``i-80`` where the names do not say it.

    Raises:
        DataError: missing file, wrong number of columns (naming the missing column),
            non-numeric values, unknown location.
    """
    path = Path(path)
    check_ascii_file(path)
    loc, period = locate_txt(path, location)
    with open(path, "rb") as fh:
        first = b""
        line_no = 0
        for line_no, line in enumerate(fh, 1):  # noqa: B007 - used after the loop
            if line.strip():
                first = line
                break
    n_cols = len(first.split())
    if n_cols != len(TXT_COLUMNS):
        if n_cols < len(TXT_COLUMNS):
            what = f"column {TXT_COLUMNS[n_cols]!r} is missing"
        else:
            what = "there are extra columns"
        raise DataError(
            f"{path}: line {line_no} has {n_cols} columns, expected {len(TXT_COLUMNS)} "
            f"({', '.join(TXT_COLUMNS)}): {what}"
        )
    usecols = [TXT_COLUMNS.index(FIELDS[k]) for k in FIELDS if k != "global_time"]
    names = [k for k in FIELDS if k != "global_time"]
    try:
        df = pd.read_csv(
            path,
            sep=r"\s+",
            header=None,
            usecols=usecols,
            dtype=np.float64,
            engine="c",
        )
    except (ValueError, pd.errors.ParserError) as exc:
        raise DataError(f"{path}: not an NGSIM trajectory file: {_first_line(exc)}") from None
    columns = {
        name: df[idx].to_numpy(dtype=np.float64) for name, idx in zip(names, usecols, strict=True)
    }
    return _to_period(columns, period, loc, str(path))


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# -- the CSV export ----------------------------------------------------------------------


def csv_header(path: Path) -> list[str]:
    """The column names of a CSV file's first line (quotes and spaces stripped)."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        line = fh.readline()
    return [c.strip().strip('"').strip() for c in line.rstrip("\r\n").split(",")]


def header_names(header: list[str]) -> Any:
    """pyarrow read options naming the columns as :func:`csv_header` spells them (spaces
    and quotes stripped), so that the names :func:`match_columns` returns are the
    table's: pyarrow alone keeps a header's ``"Frame "`` as it is."""
    import pyarrow.csv as pcsv

    return pcsv.ReadOptions(column_names=header, skip_rows=1)


def match_columns(path: Path, header: list[str], wanted: dict[str, str]) -> dict[str, str]:
    """The header's spelling of each wanted column, matched case-insensitively.

    Args:
        wanted: field key -> the column as the dataset spells it.

    Raises:
        DataError: a column is missing; the message names the file, the column, the
            columns found and the closest one.
    """
    lower = {c.lower(): c for c in header}
    # A column that is another wanted one is no misspelling of this one.
    spare = [c for c in lower if c not in {w.lower() for w in wanted.values()}]
    actual: dict[str, str] = {}
    for key, spelled in wanted.items():
        name = lower.get(spelled.lower())
        if name is None:
            close = difflib.get_close_matches(spelled.lower(), spare, n=1, cutoff=0.6)
            hint = f"; did you mean {lower[close[0]]!r}?" if close else ""
            raise DataError(
                f"{path}: missing column {spelled!r} (columns found: {', '.join(header)}){hint}"
            )
        actual[key] = name
    return actual


def read_ngsim_csv(path: str | Path) -> tuple[list[RawPeriod], InputStats]:
    """The CSV export: every US-101 / I-80 period it holds, rows of other locations
    (Lankershim, Peachtree) counted and left out.

    Periods are told apart per location by ``Global_Time`` and ``Frame_ID`` and named
    after their start time, see :func:`cluster_periods`.

    Raises:
        DataError: missing file or column (named), unreadable content.
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv

    path = Path(path)
    check_ascii_file(path)
    header = csv_header(path)
    actual = match_columns(path, header, {**FIELDS, "location": "Location"})
    types = {actual[k]: pa.float64() for k in FIELDS}
    types[actual["location"]] = pa.string()
    try:
        table = pcsv.read_csv(
            path,
            read_options=header_names(header),
            convert_options=pcsv.ConvertOptions(
                include_columns=list(actual.values()), column_types=types
            ),
        )
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path}: cannot read as the NGSIM CSV: {_first_line(exc)}") from None
    stats = InputStats(path=str(path), format="csv", rows_read=table.num_rows)
    if table.num_rows == 0:
        raise DataError(f"{path}: file has a header but no data rows")
    encoded = pc.dictionary_encode(table.column(actual["location"]).combine_chunks())
    names = encoded.dictionary.to_pylist()
    codes = encoded.indices.to_numpy(zero_copy_only=False)
    loc_of_code = np.array(
        [LOCATIONS.index(loc) if (loc := normalise_location(str(n))) else -1 for n in names],
        dtype=np.int64,
    )
    row_loc = loc_of_code[codes] if len(names) else np.full(len(codes), -1)
    for code, name in enumerate(names):
        if loc_of_code[code] < 0:
            key = str(name).strip().lower() or "(empty)"
            stats.rows_other_location[key] = stats.rows_other_location.get(key, 0) + int(
                (codes == code).sum()
            )
    columns = {k: table.column(actual[k]).to_numpy() for k in FIELDS}
    del table
    periods: list[RawPeriod] = []
    gtime = columns["global_time"]
    for li, loc in enumerate(LOCATIONS):
        in_loc = np.nonzero(row_loc == li)[0]
        if len(in_loc) == 0:
            continue
        t = gtime[in_loc]
        finite = np.isfinite(t)
        labels, period_names = cluster_periods(
            t[finite].astype(np.int64), _int_or_zero(columns["frame"][in_loc][finite]), loc
        )
        row_period = np.full(len(in_loc), -1, dtype=np.int64)
        row_period[finite] = labels
        # Rows without a time cannot be placed: they are invalid rows of the first period.
        row_period[~finite] = 0
        order = np.argsort(row_period, kind="stable")
        bounds = np.searchsorted(row_period[order], np.arange(len(period_names) + 1))
        for pi, pname in enumerate(period_names):
            rows = in_loc[order[bounds[pi] : bounds[pi + 1]]]
            period = _to_period({k: v[rows] for k, v in columns.items()}, pname, loc, str(path))
            periods.append(period)
            stats.periods.append(pname)
    return periods, stats


def _int_or_zero(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x, 0).astype(np.int64)


def cluster_periods(
    global_time_ms: np.ndarray, frame: np.ndarray, location: str
) -> tuple[np.ndarray, list[str]]:
    """Period label of each row of one location, and each period's name.

    The three periods of a location are back to back in time (07:50-08:05, 08:05-08:20,
    ...), so a time gap alone cannot separate them; but ``Frame_ID`` restarts in each,
    and within a period ``Global_Time - 100 ms * Frame_ID`` (the time of frame 0) is
    constant.  Rows are therefore grouped by that offset (a jump of more than a minute
    starts a new group) and each group is split again where ``Global_Time`` has a gap of
    more than 10 minutes.  A period is named after the known period whose start (Pacific
    daylight time) is within 7 minutes of its frame-0 time; where that fails but the
    location has exactly three periods, they take the three names in time order;
    otherwise ``<location>-t<HHMM>``.

    Args:
        global_time_ms: ``(n,)`` int64 milliseconds since the epoch.
        frame: ``(n,)`` int64 Frame_ID.
        location: ``'us-101'`` or ``'i-80'``.

    Returns:
        ``(n,)`` int64 labels ``0..P-1`` in time order and the ``P`` period keys.
    """
    n = len(global_time_ms)
    if n == 0:
        return np.zeros(0, dtype=np.int64), []
    offset = global_time_ms - 100 * frame
    by_offset = np.argsort(offset, kind="stable")
    off_group = np.empty(n, dtype=np.int64)
    off_group[by_offset] = np.cumsum(
        np.concatenate([[False], np.diff(offset[by_offset]) > OFFSET_JUMP_MS])
    )
    order = np.lexsort((global_time_ms, off_group))
    g_s, time_s = off_group[order], global_time_ms[order]
    new = np.zeros(n, dtype=bool)
    new[0] = True
    new[1:] = (g_s[1:] != g_s[:-1]) | (np.diff(time_s) > PERIOD_GAP_MS)
    group_sorted = np.cumsum(new) - 1
    first = np.nonzero(new)[0]
    starts = time_s[first]
    frame0_ms = np.array(
        [np.median(offset[order][a:b]) for a, b in zip(first, [*first[1:], n], strict=True)]
    )
    by_time = np.argsort(starts, kind="stable")
    rank = np.empty(len(first), dtype=np.int64)
    rank[by_time] = np.arange(len(first))
    labels = np.empty(n, dtype=np.int64)
    labels[order] = rank[group_sorted]
    frame0_ms, starts = frame0_ms[by_time], starts[by_time]
    known = [p for p in PERIODS if location_of_period(p) == location]
    names: list[str] = []
    for ms in frame0_ms:
        tod = _time_of_day(int(ms))
        match = [p for p in known if abs(PERIOD_START_SEC[p] - tod) <= 7 * 60]
        names.append(match[0] if match else "")
    if any(not n for n in names) or len(set(names)) != len(names):
        if len(starts) == len(known):
            names = list(known)
        else:
            names = []
            for ms in starts:
                tod = _time_of_day(int(ms))
                names.append(f"{location}-t{tod // 3600:02d}{tod % 3600 // 60:02d}")
            names = [n if names.count(n) == 1 else f"{n}-{i}" for i, n in enumerate(names)]
    return labels, names


def _time_of_day(ms: int) -> int:
    """Seconds after local (Pacific daylight) midnight of an epoch time in ms."""
    return (ms // 1000 + UTC_OFFSET_SEC) % 86400


# -- inputs ------------------------------------------------------------------------------


def discover_inputs(paths: Sequence[str | Path]) -> list[Path]:
    """Files to read: files as given; folders searched recursively for ``*.csv``,
    ``*.mat`` and ``*.txt`` files whose name holds a period (``0750am-0805am``...).

    Raises:
        DataError: a path does not exist or a folder holds no NGSIM file.
    """
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_file():
            found.append(p)
        elif p.is_dir():
            hits = sorted(
                f
                for f in p.rglob("*")
                if f.is_file()
                and (
                    f.suffix.lower() in (".csv", ".mat")
                    or (f.suffix.lower() == ".txt" and period_from_name(f.name)[1] is not None)
                )
            )
            if not hits:
                raise DataError(
                    f"{p}: no NGSIM file found (looked for *.csv, *.mat and "
                    "trajectories-<period>.txt files)"
                )
            found.extend(hits)
        else:
            raise DataError(f"{p}: no such file or folder")
    unique: list[Path] = []
    for f in found:
        if f.resolve() not in {u.resolve() for u in unique}:
            unique.append(f)
    return unique


def iter_raw_periods(
    files: Sequence[Path], location: str | None = None, stats: list[InputStats] | None = None
) -> Iterator[RawPeriod]:
    """Periods of raw input files one at a time (a text file is one period, a CSV may
    hold all six), so that only one file is in memory at once.

    ``stats`` (if given) receives one :class:`InputStats` per file as it is read.

    Raises:
        DataError: two inputs hold the same period, or a file is unreadable.
    """
    seen: dict[str, str] = {}
    for f in files:
        suffix = f.suffix.lower()
        if suffix == ".csv":
            periods, st = read_ngsim_csv(f)
        elif suffix == ".txt":
            period = read_ngsim_txt(f, location)
            periods = [period]
            st = InputStats(
                path=str(f),
                format="txt",
                rows_read=period.num_rows + period.rows_invalid,
                periods=[period.name],
            )
        else:
            raise DataError(f"{f}: not an NGSIM trajectory file (expected .csv or .txt)")
        if stats is not None:
            stats.append(st)
        periods.reverse()
        while periods:
            # Popped as yielded, so a period's rows are freed once the caller is done.
            period = periods.pop()
            if period.name in seen:
                raise DataError(
                    f"period {period.name} is in two inputs: {seen[period.name]} and {f}"
                )
            seen[period.name] = str(f)
            yield period
