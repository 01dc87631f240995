"""The documentation's generated pages match a fresh rendering, and the site lists every
page (``mkdocs build --strict`` itself runs in CI, with the ``docs`` extra)."""

from __future__ import annotations

import re
from pathlib import Path

from tests._benchmarks import load_benchmark

ROOT = Path(__file__).resolve().parents[1]


def test_generated_pages_match_a_fresh_rendering() -> None:
    render = load_benchmark("render_docs")
    pages = render.pages()
    assert ROOT / "docs" / "cli.md" in pages
    assert any(p.parent.name == "results" for p in pages)
    stale = [str(p) for p, text in pages.items() if p.read_text() != text]
    assert not stale, "run python benchmarks/render_docs.py: " + ", ".join(stale)


def test_the_cli_reference_names_every_command_and_option() -> None:
    from cftraj.cli import COMMANDS, build_parser
    from cftraj.commands.reference import cli_reference

    text = cli_reference(build_parser())
    for name in COMMANDS:
        assert f"## `cftraj {name}`" in text
    assert "`--sample-spread`" in text and "`--joint-weight`" in text
    assert "### `cftraj prepare ngsim`" in text and "### `cftraj plot curves`" in text


def test_the_site_lists_every_page() -> None:
    nav = (ROOT / "mkdocs.yml").read_text()
    listed = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, re.MULTILINE))
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert pages <= listed, f"not in mkdocs.yml's nav: {sorted(pages - listed)}"
