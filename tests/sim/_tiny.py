"""The tiny synthetic dataset shared by the simulation and loader tests.

Generated once per test session (about 10 s) into a temporary folder; module-scoped
fixtures call :func:`tiny_dataset` and get the same folder back.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

from cftraj.sim.generate import generate_dataset

#: 4 clips per scenario, one per run: 16 runs, one of them in each scenario's test fold.
TINY_CLIPS = 16
TINY_SEED = 7


@functools.cache
def tiny_dataset(seed: int = TINY_SEED, workers: int = 2) -> Path:
    root = Path(tempfile.mkdtemp(prefix="cftraj-tiny-"))
    atexit.register(shutil.rmtree, root, True)
    generate_dataset(root, TINY_CLIPS, None, seed, workers=workers)
    return root
