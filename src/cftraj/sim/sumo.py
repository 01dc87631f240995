"""Access to Eclipse SUMO from the PyPI wheels: binaries, ``libsumo`` and ``netconvert``.

The ``eclipse-sumo`` wheel ships the binaries under ``sumo.SUMO_HOME/bin``; ``libsumo``
is SUMO itself as a Python extension, so a simulation runs inside this process (no
socket, no ``SUMO_HOME`` needed).  ``libsumo`` holds one simulation per process at a
time; parallel runs therefore use a process pool (:mod:`cftraj.sim.generate`).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from cftraj.errors import CftrajError


class SimulationError(CftrajError):
    """SUMO is missing, or a SUMO tool or simulation failed."""


def sumo_home() -> Path:
    """SUMO's installation folder from the ``eclipse-sumo`` wheel."""
    try:
        import sumo
    except ImportError:
        raise SimulationError(
            "SUMO is not installed: pip install eclipse-sumo libsumo sumolib"
        ) from None
    return Path(sumo.SUMO_HOME)


def sumo_binary(name: str) -> Path:
    """Path of a SUMO executable (``sumo``, ``netconvert``...) shipped by the wheel."""
    path = sumo_home() / "bin" / name
    if not path.is_file():
        raise SimulationError(f"SUMO binary {name!r} not found at {path}")
    return path


def import_libsumo() -> ModuleType:
    """``libsumo``, imported once, without the banner it prints on stdout.

    The banner warns that ``pyarrow`` differs from the Arrow version SUMO was built
    with; the wheel bundles its own Arrow under hashed library names, and SUMO's parquet
    files are read back here by ``pyarrow`` (a file, not shared memory), so the two never
    mix.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            import libsumo
        except ImportError:
            raise SimulationError(
                "libsumo is not installed: pip install eclipse-sumo libsumo sumolib"
            ) from None
    return libsumo


def sumo_version() -> str:
    """SUMO's version string, e.g. ``1.28.0`` (from the installed ``libsumo`` wheel)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("libsumo")
    except PackageNotFoundError:
        return "unknown"


def run_tool(name: str, args: Sequence[str | os.PathLike[str]], where: str) -> None:
    """Run a SUMO command line tool with an argument list (never a shell string).

    Raises:
        SimulationError: with the tool's own error output when it fails.
    """
    cmd = [str(sumo_binary(name)), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-10:]
        raise SimulationError(f"{where}: {name} failed ({proc.returncode}): " + " | ".join(tail))
