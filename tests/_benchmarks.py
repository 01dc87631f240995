"""Importing the scripts under ``benchmarks/`` (not a package) for their tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load_benchmark(name: str) -> ModuleType:
    """The module of ``benchmarks/NAME.py``; its folder goes on ``sys.path`` so that a
    script can import its siblings, as it does when run.  A script named like a module
    of the standard library would replace it in ``sys.modules``, so that is refused."""
    if name in sys.stdlib_module_names:
        raise ValueError(f"benchmarks/{name}.py shadows the standard library's {name!r}")
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while it loads
    spec.loader.exec_module(module)
    return module
