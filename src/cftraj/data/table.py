"""Generic long-table tracks (CSV or parquet) for a user's own data.

Format: one row per (frame, agent) with columns ``frame, agent_id, x, y`` (required;
``x``, ``y`` in metres) and ``type, length, width, heading`` (optional; metres and
radians counter-clockwise from +x).  The time step ``dt`` between consecutive frame ids
on the grid is given by the user: the file does not say it.

Every defect is reported as one :class:`~cftraj.errors.DataError` naming the file, the
column or row (1-based line number for CSV, counting the header), and what is wrong.
"""

from __future__ import annotations

import codecs
import difflib
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from cftraj.data.scene import Scene, scene_from_table
from cftraj.errors import DataError

REQUIRED_COLUMNS: tuple[str, ...] = ("frame", "agent_id", "x", "y")
OPTIONAL_NUMERIC: tuple[str, ...] = ("length", "width", "heading", "vx", "vy")
OPTIONAL_COLUMNS: tuple[str, ...] = ("type", *OPTIONAL_NUMERIC)

#: The time steps a tracks file may have, seconds: 10 kHz to one frame an hour.  Beyond
#: them finite differences overflow float32 (or every agent stands still).
MIN_DT = 1e-4
MAX_DT = 3600.0

#: Coordinates, sizes and speeds beyond this (10,000 km; far beyond any real scene)
#: are refused: they would overflow the float32 arrays models use.
MAX_ABS_VALUE = 1e7


def _row_label(path: Path, index: int, csv_header: bool) -> str:
    """Human row reference: CSV line number (header is line 1) or parquet row index."""
    if path.suffix.lower() in (".csv", ".txt", ".tsv"):
        return f"line {index + (2 if csv_header else 1)}"
    return f"row {index}"


#: Byte-order marks and the encodings they announce (UTF-32 first: its little-endian
#: mark starts with UTF-16's).
_BOMS: tuple[tuple[bytes, str], ...] = (
    (codecs.BOM_UTF32_LE, "utf-32"),
    (codecs.BOM_UTF32_BE, "utf-32"),
    (codecs.BOM_UTF8, "utf-8-sig"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
)


def check_input_file(path: str | Path) -> Path:
    """An input file that exists, is a file (not a folder) and is not empty.

    Raises:
        DataError: naming the path and which of these it is not.
    """
    path = Path(path)
    if path.is_dir():
        raise DataError(f"{path}: is a folder; give a file")
    if not path.exists():
        raise DataError(f"{path}: no such file")
    if not path.is_file():
        raise DataError(f"{path}: is not a regular file")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: file is empty")
    return path


def sniff_encoding(path: str | Path) -> str:
    """The text encoding of a file from its first 4 kB: a byte-order mark (UTF-8, -16,
    -32), or UTF-16 without one (told by the NUL byte of every ASCII character), else
    ``utf-8`` (which the readers retry as ``latin-1`` where it does not decode).

    Raises:
        DataError: NUL bytes without the UTF-16 pattern: a binary file.
    """
    with open(path, "rb") as fh:
        head = fh.read(4096)
    for bom, encoding in _BOMS:
        if head.startswith(bom):
            return encoding
    if b"\x00" in head:
        even, odd = head[0::2], head[1::2]
        if odd.count(0) > 0.4 * len(odd) and even.count(0) < 0.05 * len(even):
            return "utf-16-le"
        if even.count(0) > 0.4 * len(even) and odd.count(0) < 0.05 * len(odd):
            return "utf-16-be"
        raise DataError(f"{path}: holds NUL bytes: a binary file, not text")
    return "utf-8"


def read_text_csv(path: str | Path, **kwargs: Any) -> pd.DataFrame:
    """``pandas.read_csv`` of a text file in whatever encoding :func:`sniff_encoding`
    finds: UTF-16/32 are decoded first; UTF-8 that does not decode is read as latin-1
    (every byte is a character; a cell that is then not a number is reported by line).

    Raises:
        DataError: a file that does not decode in the encoding its start announces,
            naming the file and the encoding.
    """
    path = Path(path)
    encoding = sniff_encoding(path)
    if encoding.startswith(("utf-16", "utf-32")):
        try:
            text = path.read_bytes().decode(encoding)
        except UnicodeDecodeError as exc:
            raise DataError(
                f"{path}: not valid {encoding.upper()} text (byte {exc.start}: {exc.reason})"
            ) from None
        return pd.read_csv(io.StringIO(text), **kwargs)
    try:
        return pd.read_csv(path, encoding=encoding, **kwargs)
    except UnicodeDecodeError:
        return pd.read_csv(path, encoding="latin-1", **kwargs)


def read_table_file(path: str | Path, *, sep: str | None = None) -> pd.DataFrame:
    """Read a CSV/TSV (header row required) or parquet file into a DataFrame of strings/values.

    Text files may be UTF-8 (with or without a byte-order mark), UTF-16 or UTF-32 (with
    a mark, or UTF-16 without) or latin-1 (see :func:`read_text_csv`).

    Raises:
        DataError: missing or empty file, a folder, unreadable content.
    """
    path = check_input_file(path)
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        else:
            if sep is None:
                sep = "\t" if suffix == ".tsv" else ","
            # Read as text so that non-numeric cells can be reported by row.
            df = read_text_csv(
                path, sep=sep, dtype=str, skipinitialspace=True, keep_default_na=False
            )
    except DataError:
        raise
    except Exception as exc:  # noqa: BLE001 - pandas/pyarrow raise many types
        raise DataError(f"{path}: cannot read as a table: {_first_line(exc)}") from exc
    if len(df) == 0:
        raise DataError(f"{path}: file has a header but no data rows")
    return df


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _show(value: Any) -> str:
    """A cell as the user wrote it: ``'abc'`` for text, ``-1.0`` (not ``np.float64(-1.0)``)
    for a number."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value)


class _Source(NamedTuple):
    """Where a table came from, so that a message names a row as the user finds it."""

    where: str | Path
    path: Path
    csv_header: bool

    def row(self, i: int) -> str:
        """Row ``i`` of the table as the user finds it: its CSV line or parquet row."""
        return _row_label(self.path, i, self.csv_header)

    def bad_value(self, i: int, col: str, value: Any, what: str) -> DataError:
        """The error for the cell of row ``i``, column ``col``: its ``value`` and ``what``
        is wrong with it (``is not finite``...)."""
        return DataError(
            f"{self.where}: {self.row(i)}, column {col!r}: value {_show(value)} {what}"
        )


def validate_tracks(
    df: pd.DataFrame,
    where: str | Path,
    *,
    required: Sequence[str] = REQUIRED_COLUMNS,
    optional_numeric: Sequence[str] = OPTIONAL_NUMERIC,
    csv_header: bool = True,
) -> pd.DataFrame:
    """Check and convert a raw long table; returns a new frame with typed columns.

    Column names are matched case-insensitively and with surrounding spaces ignored.
    ``frame`` and ``agent_id`` must be integers (``10.0`` is accepted), the numeric
    columns finite numbers, and (frame, agent_id) unique.

    Raises:
        DataError: naming ``where``, the column or row, and the defect.
    """
    source = _Source(where, Path(str(where)), csv_header)
    df = _fold_column_names(df, where, required, optional_numeric)
    present = list(df.columns)
    _check_required_columns(present, [*required, *optional_numeric, "type"], required, where)
    out = pd.DataFrame(index=df.index)
    for col in [*required, *[c for c in optional_numeric if c in present]]:
        out[col] = _numeric_column(df[col], col, source)
    _check_positive_sizes(out, df, source)
    if "type" in present:
        out["type"] = df["type"].fillna("unknown").astype(str).str.strip().str.lower()
    _check_unique_rows(out, source)
    return out.reset_index(drop=True)


def _fold_column_names(
    df: pd.DataFrame,
    where: str | Path,
    required: Sequence[str],
    optional_numeric: Sequence[str],
) -> pd.DataFrame:
    """``df`` with its column names stripped and lower-cased, so that ``Frame `` finds
    ``frame``; two names the reader knows that fold to one would be ambiguous.

    Raises:
        DataError: two columns that fold to one known column name.
    """
    folded: dict[str, object] = {}
    for c in df.columns:
        key = str(c).strip().lower()
        if key in folded and key in (*required, *OPTIONAL_COLUMNS, *optional_numeric):
            raise DataError(
                f"{where}: columns {str(folded[key])!r} and {str(c)!r} are both column "
                f"{key!r} (names are matched ignoring case and spaces); keep one"
            )
        folded.setdefault(key, c)
    rename = {c: str(c).strip().lower() for c in df.columns}
    return df.rename(columns=rename)


def _check_required_columns(
    present: list[str], known: Sequence[str], required: Sequence[str], where: str | Path
) -> None:
    """Every required column among the (folded) names ``present``; a near miss is
    suggested, as a misspelt header is the usual cause (never a column that is another
    ``known`` one, which is no misspelling), and a header that is one column holding
    a delimiter names the delimiter.

    Raises:
        DataError: the first required column missing, with the columns found.
    """
    for col in required:
        if col not in present:
            spare = [c for c in present if c not in known]
            close = difflib.get_close_matches(col, spare, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            hint += delimiter_hint(present)
            raise DataError(
                f"{where}: missing required column {col!r} (columns found: "
                f"{', '.join(map(str, present))}){hint}"
            )


def delimiter_hint(columns: Sequence[object]) -> str:
    """A hint where a table read as comma-separated came out as one column whose name
    holds another delimiter (``frame;agent_id;x;y``), else ''."""
    if len(columns) != 1:
        return ""
    name = str(columns[0])
    for sep, word in ((";", "semicolon"), ("\t", "tab"), ("|", "bar"), (" ", "space")):
        if sep in name.strip():
            return (
                f"; the header is one column with {word}s in it: the file looks "
                f"{word}-separated, and cftraj reads comma-separated .csv (tab-separated .tsv)"
            )
    return ""


def _numeric_column(raw: pd.Series, col: str, source: _Source) -> np.ndarray:
    """The ``(R,)`` values of one numeric column: int64 for the ids ``frame`` and
    ``agent_id``, float64 otherwise (metres, m/s or radians).

    Raises:
        DataError: at the first cell that is not a finite number, not a whole id that
            float64 holds exactly, or (not an id) beyond :data:`MAX_ABS_VALUE`.
    """
    values = _finite_values(raw, col, source)
    if col in ("frame", "agent_id"):
        return _whole_ids(values, raw, col, source)
    _check_magnitude(values, raw, col, source)
    return values


def _finite_values(raw: pd.Series, col: str, source: _Source) -> np.ndarray:
    """The cells of ``raw`` (text or numbers) as ``(R,)`` float64, every one finite.

    Raises:
        DataError: at the first cell that is not a number (saying whether it is NaN,
            empty or other text), else at the first that is infinite.
    """
    num = pd.to_numeric(raw, errors="coerce")
    bad = num.isna().to_numpy()
    if bad.any():
        i = int(np.argmax(bad))
        value = raw.iloc[i]
        raise source.bad_value(i, col, value, _why_not_a_number(value))
    values = num.to_numpy(dtype=np.float64)
    nonfinite = ~np.isfinite(values)
    if nonfinite.any():
        i = int(np.argmax(nonfinite))
        raise source.bad_value(i, col, raw.iloc[i], "is not finite")
    return values


def _why_not_a_number(value: Any) -> str:
    """What is wrong with a cell that does not parse as a number, in the message's
    words: a NaN (written or a float), an empty cell, or other text."""
    text = "" if value is None else str(value).strip().lower()
    if isinstance(value, float) or text in ("nan", "-nan", "+nan"):
        return "is NaN"
    if text == "":
        return "is empty"
    return "is not a number"


def _whole_ids(values: np.ndarray, raw: pd.Series, col: str, source: _Source) -> np.ndarray:
    """Finite ``(R,)`` float64 ids as int64: each a whole number (``10.0`` is one) below
    2**53, where float64 stops telling neighbouring ids apart.

    Raises:
        DataError: at the first fractional id, else at the first too large.
    """
    frac = values != np.round(values)
    if frac.any():
        i = int(np.argmax(frac))
        raise source.bad_value(i, col, raw.iloc[i], "is not an integer")
    if np.abs(values).max() >= 2**53:
        i = int(np.argmax(np.abs(values) >= 2**53))
        raise source.bad_value(i, col, raw.iloc[i], "is too large for an id")
    return values.astype(np.int64)


def _check_magnitude(values: np.ndarray, raw: pd.Series, col: str, source: _Source) -> None:
    """Finite ``(R,)`` float64 coordinates, sizes or speeds within :data:`MAX_ABS_VALUE`,
    so that the float32 arrays of models do not overflow.

    Raises:
        DataError: at the first value beyond it.
    """
    huge = np.abs(values) > MAX_ABS_VALUE
    if huge.any():
        i = int(np.argmax(huge))
        raise source.bad_value(
            i,
            col,
            raw.iloc[i],
            f"is implausibly large (|value| > {MAX_ABS_VALUE:g}; positions are metres)",
        )


def _check_positive_sizes(out: pd.DataFrame, df: pd.DataFrame, source: _Source) -> None:
    """Agent ``length`` and ``width`` (metres, in the converted ``out``) above zero; the
    message shows the cell as written in the raw ``df``.

    Raises:
        DataError: at the first size not positive, ``length`` checked before ``width``.
    """
    for col in ("length", "width"):
        if col in out and (out[col] <= 0).any():
            i = int(np.argmax((out[col] <= 0).to_numpy()))
            raise source.bad_value(i, col, df[col].iloc[i], "must be positive (metres)")


def _check_unique_rows(out: pd.DataFrame, source: _Source) -> None:
    """One row per (frame, agent_id): a dense scene has one cell for each.

    Raises:
        DataError: at the first repeated row, naming the row it repeats.
    """
    dup = out.duplicated(["frame", "agent_id"], keep="first").to_numpy()
    if dup.any():
        i = int(np.argmax(dup))
        frame, agent = int(out["frame"].iloc[i]), int(out["agent_id"].iloc[i])
        first = int(np.argmax(((out["frame"] == frame) & (out["agent_id"] == agent)).to_numpy()))
        raise DataError(
            f"{source.where}: {source.row(i)}: duplicate row for frame {frame}, "
            f"agent {agent} (first seen at {source.row(first)})"
        )


def load_tracks(
    path: str | Path,
    dt: float,
    *,
    frame_step: int | None = None,
    sep: str | None = None,
    metadata: dict | None = None,
) -> Scene:
    """Load a user's long-table file (CSV, TSV or parquet) as one :class:`Scene`.

    Args:
        path: the file.
        dt: seconds between consecutive frames on the file's frame grid.
        frame_step: frame ids per time step (default: the most common step between an
            agent's consecutive frame ids); a frame id off the grid is an error.
        sep: CSV separator (default ``,``; ``\\t`` for ``.tsv``).
        metadata: extra scene metadata (``name`` defaults to the file stem).
    """
    path = Path(path)
    check_dt(dt, str(path))
    whole = isinstance(frame_step, (int, np.integer)) and not isinstance(frame_step, bool)
    if frame_step is not None and not (whole and frame_step >= 1):
        raise DataError(f"{path}: the frame step must be a whole number >= 1, got {frame_step}")
    df = validate_tracks(read_table_file(path, sep=sep), path)
    meta = {"name": path.stem, "source": str(path), **(metadata or {})}
    header = path.suffix.lower() in (".csv", ".txt", ".tsv")
    return scene_from_table(
        df,
        dt,
        frame_step=frame_step,
        metadata=meta,
        where=str(path),
        row_label=lambda i: _row_label(path, i, header),
    )


def last_frame_agents(path: str | Path) -> int | None:
    """How many agents a tracks file has at its last frame, read fast (the ``frame``
    and ``agent_id`` columns alone), so that a scene too large to predict is refused
    before the whole file is parsed; None where the quick read does not apply (another
    format or encoding, other column names: :func:`load_tracks` then says what is
    wrong)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            names = {n.strip().lower(): n for n in pq.read_schema(path).names}
            cols = [names.get("frame"), names.get("agent_id")]
            if None in cols:
                return None
            table = pq.read_table(path, columns=cols)
        elif suffix in (".csv", ".tsv", ".txt"):
            delimiter = "\t" if suffix == ".tsv" else ","
            parse = pcsv.ParseOptions(delimiter=delimiter)
            convert = pcsv.ConvertOptions(
                include_columns=["frame", "agent_id"], include_missing_columns=False
            )
            table = pcsv.read_csv(path, parse_options=parse, convert_options=convert)
            if table.num_columns != 2:
                return None
        else:
            return None
        frame, agent = table.column(0), table.column(1)
        last = pc.max(frame)
        return len(pc.unique(pc.filter(agent, pc.equal(frame, last))))
    except (pa.ArrowException, OSError, ValueError, TypeError):
        return None


def check_dt(dt: float, where: str) -> None:
    """A time step between :data:`MIN_DT` and :data:`MAX_DT` seconds.

    Raises:
        DataError: naming ``where`` and the value.
    """
    try:
        ok = MIN_DT <= float(dt) <= MAX_DT
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise DataError(
            f"{where}: dt must be a positive number of seconds from {MIN_DT:g} to {MAX_DT:g} "
            f"(the time between consecutive frames), got {dt}"
        )
