"""Atomic file output: write to a temporary name in the same folder, fsync, rename.

An interrupted job therefore never leaves a half-written file under the final name.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cftraj.errors import CftrajError


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path beside ``path``; on success it is fsynced and renamed
    onto ``path``, on any error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json_atomic(path: str | Path, data: Any) -> None:
    """JSON (indented, trailing newline) written atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def _existing_parent(path: str | Path) -> Path:
    probe = Path(path).absolute().parent
    while not probe.exists():
        probe = probe.parent
    return probe


def check_writable(path: str | Path, need_bytes: int = 0, what: str = "the output") -> None:
    """Fail before the work, not after it, when ``path`` cannot be created or its disk
    lacks ``need_bytes`` free bytes (an estimate of what the work will write)."""
    probe = _existing_parent(path)
    if not os.access(probe, os.W_OK):
        raise CftrajError(f"{path}: output folder {probe} is not writable")
    if need_bytes > 0:
        free = shutil.disk_usage(probe).free
        if free < need_bytes:
            raise CftrajError(
                f"{path}: {what} needs about {_mb(need_bytes)} but only {_mb(free)} "
                f"are free on {probe}; free some space or choose another --out"
            )


def _mb(n: int) -> str:
    return f"{n / 1e6:,.0f} MB" if n >= 1e6 else f"{n / 1e3:,.0f} kB"
