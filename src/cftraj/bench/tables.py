"""Results tables kept as files and rendered into the documentation's pages.

A results table lives in ``docs/results/tables/PAGE/NAME.json``::

    {"about": "what was measured", "command": "what produced it (or null)",
     "columns": ["model", "ADE (m)"], "align": "lr",
     "rows": [["cv", "4.352"], ["cs-lstm", "**2.555**"]]}

Cells are markdown text, as they are printed (a study decides its digits and its bold).
A page names the table on the line before it, then a blank line, then the table::

    <!-- table: tables/results/seed-1-ade.json -->

    | model | ADE (m) |
    ...

and :func:`render_page` writes the rows of that file there.  A study writes its tables
with :func:`write_table`; ``benchmarks/release/render_docs.py`` renders every page, and
``--check`` (run by the tests) fails where a committed page differs from its files.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from cftraj.io import atomic_path

#: The marker line naming a table's file, relative to ``docs/results``.
MARKER = re.compile(r"^<!-- table: (?P<path>[\w./-]+\.json) -->$")
_ALIGN = {"l": "---", "r": "---:", "c": ":---:"}


@dataclass(frozen=True)
class Table:
    """One results table: its header, each column's alignment (``l``, ``r``, ``c``),
    its rows of markdown cells, what it measured and the command that produced it."""

    columns: tuple[str, ...]
    align: str
    rows: tuple[tuple[str, ...], ...]
    about: str = ""
    command: str | None = None

    def __post_init__(self) -> None:
        if len(self.align) != len(self.columns) or set(self.align) - set(_ALIGN):
            raise ValueError(
                f"align {self.align!r}: one of l, r, c per column ({len(self.columns)})"
            )
        for i, row in enumerate(self.rows):
            if len(row) != len(self.columns):
                raise ValueError(
                    f"row {i + 1} has {len(row)} cells for {len(self.columns)} columns"
                )

    def markdown(self) -> str:
        """The table as markdown, one line per row, no trailing newline."""
        lines = [_line(self.columns), "|" + "|".join(_ALIGN[a] for a in self.align) + "|"]
        lines += [_line(row) for row in self.rows]
        return "\n".join(lines)


def _line(cells: tuple[str, ...]) -> str:
    return "|" + "|".join(f" {c} " if c else " " for c in cells) + "|"


def read_table(path: Path) -> Table:
    """The table of a file :func:`write_table` wrote; a missing key or a wrong shape is
    an error naming the file."""
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
        return Table(
            columns=tuple(raw["columns"]),
            align=raw["align"],
            rows=tuple(tuple(row) for row in raw["rows"]),
            about=raw.get("about", ""),
            command=raw.get("command"),
        )
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a results table ({type(e).__name__}: {e})") from e


def write_table(path: Path, table: Table) -> None:
    """Write ``table`` atomically (its folder created), as :func:`read_table` reads it:
    JSON with one row per line, so that a changed number is a one-line diff."""

    def dump(value: object) -> str:
        return json.dumps(value, ensure_ascii=False)

    rows = ",\n".join(f"  {dump(list(row))}" for row in table.rows)
    text = (
        f'{{"about": {dump(table.about)},\n "command": {dump(table.command)},\n'
        f' "columns": {dump(list(table.columns))},\n "align": {dump(table.align)},\n'
        f' "rows": [\n{rows}\n ]}}\n'
    )
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def split_row(line: str) -> tuple[str, ...]:
    """The cells of one markdown table line; an escaped ``\\|`` stays inside its cell."""
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    return tuple(c.strip() for c in re.split(r"(?<!\\)\|", inner))


def parse_table(lines: list[str]) -> Table:
    """A markdown table (header, separator, rows) as a :class:`Table`."""
    columns = split_row(lines[0])
    align = "".join(
        "c" if s.startswith(":") and s.endswith(":") else "r" if s.endswith(":") else "l"
        for s in split_row(lines[1])
    )
    return Table(columns, align, tuple(split_row(line) for line in lines[2:]))


def table_end(lines: list[str], start: int) -> int:
    """The index after the table whose header is ``lines[start]``."""
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    return end


def render_page(text: str, results: Path, *, page: str = "page") -> str:
    """``text`` with every marked table rewritten from its file under ``results``.

    A marker must be followed by a blank line and a table; anything else is an error
    naming the page and line, as is a marker whose file does not exist.  Markers inside
    code fences are examples, left as they are.
    """
    lines = text.split("\n")
    out: list[str] = []
    fenced = False
    i = 0
    while i < len(lines):
        out.append(lines[i])
        fenced ^= lines[i].startswith("```")
        match = None if fenced else MARKER.match(lines[i])
        i += 1
        if match is None:
            continue
        where = f"{page}, line {i}"
        if i + 1 >= len(lines) or lines[i] != "" or not lines[i + 1].startswith("|"):
            raise ValueError(
                f"{where}: a table marker must be followed by a blank line and a table"
            )
        path = results / match["path"]
        if not path.is_file():
            raise ValueError(f"{where}: no table file {path}")
        out += ["", read_table(path).markdown()]
        i = table_end(lines, i + 1)
    return "\n".join(out)


def marked_tables(text: str) -> list[tuple[int, str | None]]:
    """Each table of a page (outside code fences): the line of its header and the file
    its marker names, or ``None`` where it has no marker."""
    lines = text.split("\n")
    found: list[tuple[int, str | None]] = []
    fenced = False
    i = 0
    while i < len(lines):
        if lines[i].startswith("```"):
            fenced = not fenced
        if not fenced and lines[i].startswith("|") and i + 1 < len(lines):
            if re.match(r"^\|\s*:?-{3}", lines[i + 1]):
                match = MARKER.match(lines[i - 2]) if i >= 2 and lines[i - 1] == "" else None
                found.append((i, match["path"] if match else None))
                i = table_end(lines, i)
                continue
        i += 1
    return found
