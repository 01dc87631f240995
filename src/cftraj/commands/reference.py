"""The command-line reference page, written from the argument parser itself, so that it
cannot drift from the options (``docs/cli.md``; ``benchmarks/release/render_docs.py`` writes it,
``tests/test_docs.py`` checks it)."""

from __future__ import annotations

import argparse

__all__ = ["cli_reference"]


def _rows(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if action.help == argparse.SUPPRESS or isinstance(action, argparse._SubParsersAction):
            continue
        if isinstance(action, argparse._HelpAction):
            continue
        flags = ", ".join(f"`{o}`" for o in action.option_strings) or f"`{action.dest}`"
        if action.choices is not None and not isinstance(action.choices, dict):
            flags += " {" + ", ".join(map(str, action.choices)) + "}"
        default = action.default
        text = " ".join((action.help or "").split()).replace("|", "\\|")
        said = "default" in text  # the help names its default itself
        skip = default in (None, False, "", [], argparse.SUPPRESS) or action.required or said
        shown = "" if skip else f" (default `{default}`)"
        need = " **required**" if action.required else ""
        rows.append(f"| {flags}{need} | {text}{shown} |")
    return rows


def _section(parser: argparse.ArgumentParser, title: str, level: int) -> list[str]:
    out = [f"{'#' * level} `{title}`", ""]
    if parser.description:
        out += [" ".join(parser.description.split()), ""]
    rows = _rows(parser)
    if rows:
        out += ["| option | what it does |", "|---|---|", *rows, ""]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _section(sub, f"{title} {name}", min(level + 1, 4))
    return out


def cli_reference(parser: argparse.ArgumentParser) -> str:
    """Markdown of every command of ``parser``, its description and options."""
    head = [
        "# Command-line reference",
        "",
        "Every command and option, as `cftraj COMMAND --help` gives them (written from the",
        "argument parser by `python benchmarks/release/render_docs.py`). `--threads N` is taken",
        "before or after the command.",
        "",
    ]
    body: list[str] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                body += _section(sub, f"cftraj {name}", 2)
    return "\n".join(head + body).rstrip() + "\n"
