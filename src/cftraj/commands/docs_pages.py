"""The documentation's generated text, from what it is generated from.

* ``docs/cli.md``: every command and option, from the argument parser;
* ``docs/results/collisions-*.md``: from the results file beside each
  (``benchmarks/studies/collisions.py`` writes both);
* every results table of ``README.md`` and ``docs/*.md``: from the file its marker names
  under ``docs/results/`` (:mod:`cftraj.bench.tables`).

``benchmarks/release/render_docs.py`` writes them; ``--check`` (and the tests) compare.
"""

from __future__ import annotations

import json
from pathlib import Path

from cftraj.bench.tables import render_page


def marked_pages(root: Path) -> list[Path]:
    """The pages whose tables may be rendered: the README and every page under docs/."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def pages(root: Path) -> dict[Path, str]:
    """Every generated page of the checkout at ``root`` and its fresh text."""
    from cftraj.bench.collisions_page import render
    from cftraj.cli import build_parser
    from cftraj.commands.reference import cli_reference

    docs = root / "docs"
    out = {docs / "cli.md": cli_reference(build_parser())}
    for result in sorted((docs / "results").glob("collisions-*.json")):
        out[result.with_suffix(".md")] = render(json.loads(result.read_text()))
    for page in marked_pages(root):
        if page in out:
            continue
        text = page.read_text(encoding="utf-8")
        out[page] = render_page(text, docs / "results", page=str(page.relative_to(root)))
    return out


def stale_pages(root: Path) -> dict[Path, str]:
    """The generated pages whose committed text differs from a fresh rendering, with
    that rendering."""
    return {p: text for p, text in pages(root).items() if not p.is_file() or p.read_text() != text}
