"""cftraj.bench.tables: a results table's file, its markdown, and a page's markers."""

from __future__ import annotations

from pathlib import Path

import pytest

from cftraj.bench.tables import (
    Table,
    marked_tables,
    parse_table,
    read_table,
    render_page,
    split_row,
    write_table,
)

TABLE = Table(
    ("model", "ADE (m)", "note"), "lrc", (("cv", "4.352", ""), ("s-lstm", "**2.389**", "a \\| b"))
)


def test_a_table_round_trips_through_its_file_and_its_markdown(tmp_path: Path) -> None:
    write_table(tmp_path / "t" / "a.json", TABLE)
    back = read_table(tmp_path / "t" / "a.json")
    assert back == TABLE
    text = back.markdown()
    assert text.split("\n")[1] == "|---|---:|:---:|"
    assert text.split("\n")[2] == "| cv | 4.352 | |"
    assert parse_table(text.split("\n")) == TABLE


def test_an_escaped_pipe_stays_in_its_cell() -> None:
    assert split_row("| mean \\|h\\| | 0.074 |") == ("mean \\|h\\|", "0.074")


def test_a_page_is_rendered_from_its_files_and_nothing_else_changes(tmp_path: Path) -> None:
    write_table(tmp_path / "tables" / "p" / "a.json", TABLE)
    page = (
        "# P\n\ntext 1.0\n\n<!-- table: tables/p/a.json -->\n\n"
        "| old | table |\n|---|---|\n| 9 | 9 |\n\nafter\n"
    )
    fresh = render_page(page, tmp_path)
    assert fresh == page.replace("| old | table |\n|---|---|\n| 9 | 9 |", TABLE.markdown())
    assert render_page(fresh, tmp_path) == fresh
    assert marked_tables(fresh) == [(6, "tables/p/a.json")]
    assert marked_tables("x\n\n| a |\n|---|\n| 1 |\n") == [(2, None)]
    assert marked_tables("```\n| a |\n|---|\n```\n") == []
    example = "```\n<!-- table: tables/p/a.json -->\n\n| x |\n```\n"
    assert render_page(example, tmp_path) == example


def test_bad_markers_and_bad_files_are_errors_naming_them(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"p\.md, line 1: no table file"):
        render_page("<!-- table: tables/none.json -->\n\n| a |\n|---|\n", tmp_path, page="p.md")
    with pytest.raises(ValueError, match="followed by a blank line and a table"):
        render_page("<!-- table: tables/none.json -->\n| a |\n", tmp_path)
    (tmp_path / "bad.json").write_text('{"columns": ["a"], "align": "lr", "rows": []}')
    with pytest.raises(ValueError, match=r"bad\.json: not a results table .*align"):
        read_table(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="row 1 has 1 cells for 2 columns"):
        Table(("a", "b"), "ll", (("1",),))
