"""The documentation's generated pages match a fresh rendering, every results table is
rendered from a file, the benchmarks are sorted by purpose, and the site lists every
page (``mkdocs build --strict`` itself runs in CI, with the ``docs`` extra)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from cftraj.bench.tables import marked_tables, read_table
from cftraj.commands.docs_pages import marked_pages, pages, stale_pages

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"

#: The header rows of the tables that hold no results: options, columns, file layouts,
#: the commands and the pages.  Every other table of the docs is rendered from a file.
REFERENCE_TABLES = (
    "| layer | modules |",
    "| where | what |",
    "| `--model` | paper |",
    "| flag (config key) |",
    "| mechanism | config |",
    "| command | what it does |",
    "| option | default | meaning |",
    "| file | columns read |",
    "| registry name | splits |",
    "| defect | handling |",
    "| page | what it holds |",
    "| CS-LSTM dataset id |",
    "| scenario | network (per run) |",
    "| attribute | `normal_car` |",
    "| column | meaning |",
    "| option (`train:` key) |",
    "| column | required | unit |",
    "| folder | what | examples |",
)


def test_generated_pages_match_a_fresh_rendering() -> None:
    generated = pages(ROOT)
    assert ROOT / "docs" / "cli.md" in generated
    assert ROOT / "README.md" in generated
    stale = [str(p.relative_to(ROOT)) for p in stale_pages(ROOT)]
    assert not stale, "run python benchmarks/release/render_docs.py: " + ", ".join(stale)


def test_every_results_table_is_rendered_from_a_file() -> None:
    unrendered, used = [], set()
    for page in marked_pages(ROOT):
        if page.name == "cli.md" or page.parent == RESULTS:
            continue  # generated whole
        lines = page.read_text().split("\n")
        for line, path in marked_tables("\n".join(lines)):
            if path is not None:
                used.add(path)
            elif not lines[line].startswith(REFERENCE_TABLES):
                unrendered.append(f"{page.relative_to(ROOT)}:{line + 1}: {lines[line][:60]}")
    assert not unrendered, "results tables without a file:\n" + "\n".join(unrendered)
    files = {str(p.relative_to(RESULTS)) for p in (RESULTS / "tables").rglob("*.json")}
    assert files == used, f"table files no page renders: {sorted(files - used)}"
    for name in files:
        assert read_table(RESULTS / name).rows  # each one reads, with rows


def test_the_benchmarks_are_sorted_by_purpose_and_load_nothing_by_path() -> None:
    bench = ROOT / "benchmarks"
    assert {p.name for p in bench.iterdir() if p.is_dir()} >= {"perf", "qa", "release", "studies"}
    assert not list(bench.glob("*.py")), "a script outside the purposes' folders"
    scripts = {p.stem for p in bench.rglob("*.py")}
    for script in bench.rglob("*.py"):
        tree = ast.parse(script.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr == "path":
                value = node.value
                assert not (isinstance(value, ast.Name) and value.id == "sys"), (
                    f"{script.relative_to(ROOT)}:{node.lineno}: sys.path"
                )
            names = (
                [a.name for a in node.names] if isinstance(node, ast.Import)
                else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            )  # fmt: skip
            for name in names:
                top = name.split(".")[0]
                assert top not in scripts and not top.startswith("_") or top == "__future__", (
                    f"{script.relative_to(ROOT)}:{node.lineno}: imports the script {name}"
                )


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
    pages_ = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert pages_ <= listed, f"not in mkdocs.yml's nav: {sorted(pages_ - listed)}"
