"""Write the generated pages of the documentation from what they are generated from.

    python benchmarks/release/render_docs.py [--check]

The command reference (``docs/cli.md``) from the argument parser, the collision study's
pages from their results files, and every results table of the README and ``docs/``
from the file its ``<!-- table: ... -->`` marker names (:mod:`cftraj.commands.docs_pages`).

``--check`` writes nothing and exits 1 naming every page that differs from a fresh
rendering (``tests/test_docs.py`` runs the same check).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cftraj.commands.docs_pages import stale_pages

ROOT = Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare, write nothing")
    args = ap.parse_args()
    stale = stale_pages(ROOT)
    for path, text in stale.items():
        if args.check:
            print(f"{path.relative_to(ROOT)}: differs from a fresh rendering; run "
                  "python benchmarks/release/render_docs.py", file=sys.stderr)  # fmt: skip
        else:
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
