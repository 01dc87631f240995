"""Importing the scripts under ``benchmarks/PURPOSE/`` (not a package) for their tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark_path(name: str) -> Path:
    """``benchmarks/PURPOSE/NAME.py``, whichever purpose's folder holds it."""
    found = sorted(BENCHMARKS.glob(f"*/{name}.py"))
    if len(found) != 1:
        raise ValueError(f"{len(found)} scripts named {name}.py under {BENCHMARKS}")
    return found[0]


def load_benchmark(name: str) -> ModuleType:
    """The module of ``benchmarks/PURPOSE/NAME.py``.  The scripts import nothing but the
    package (their shared helpers live in :mod:`cftraj.bench`), so nothing goes on
    ``sys.path``.  A script named like a module of the standard library would replace it
    in ``sys.modules``, so that is refused."""
    if name in sys.stdlib_module_names:
        raise ValueError(f"benchmarks/*/{name}.py shadows the standard library's {name!r}")
    spec = importlib.util.spec_from_file_location(name, benchmark_path(name))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while it loads
    spec.loader.exec_module(module)
    return module
