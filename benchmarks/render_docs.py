"""Write the generated pages of the documentation from what they are generated from.

    python benchmarks/render_docs.py [--check]

* ``docs/cli.md``: every command and option, from the argument parser;
* ``docs/results/collisions-*.md``: from the result files beside them (written by
  ``benchmarks/collisions.py``, which renders them the same way).

``--check`` writes nothing and exits 1 naming every page that differs from a fresh
rendering (``tests/test_docs.py`` runs it).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _collisions_module():  # noqa: ANN202
    path = ROOT / "benchmarks" / "collisions.py"
    spec = importlib.util.spec_from_file_location("cftraj_bench_collisions", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def pages() -> dict[Path, str]:
    """Every generated page and its fresh text."""
    from cftraj.cli import build_parser
    from cftraj.commands.reference import cli_reference

    out = {DOCS / "cli.md": cli_reference(build_parser())}
    collisions = _collisions_module()
    for result in sorted((DOCS / "results").glob("collisions-*.json")):
        out[result.with_suffix(".md")] = collisions.render(json.loads(result.read_text()))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare, write nothing")
    args = ap.parse_args()
    stale = []
    for path, text in pages().items():
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(path)
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    for path in stale:
        print(f"{path.relative_to(ROOT)}: differs from a fresh rendering; run "
              "python benchmarks/render_docs.py", file=sys.stderr)  # fmt: skip
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
