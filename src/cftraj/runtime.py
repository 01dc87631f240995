"""Process settings that make PyTorch's CPU training faster: the memory allocator.

A training step allocates and frees tensors of megabytes: the recurrent kernels'
workspaces, their saved activations, the gradients.  glibc's ``malloc`` serves a block
that large with a fresh ``mmap`` and gives it back to the system on ``free``, so every
step touches new pages and faults each one in.  CS-LSTM's training step on NGSIM-like
windows (batch 128, one thread, packaged defaults) faulted 8,200 pages per step and took
264 ms; with the blocks kept in the heap for reuse, 320 and 248 ms, 1.06x (CF-LSTM's
step 1.09x; 2-core AVX2 AMD EPYC, the other core idle, best of 4 interleaved rounds of
``python benchmarks/perf/allocator.py``).  In the side-by-side comparison with the
reference CS-LSTM (``benchmarks/perf/vs_reference.py``) the same setting made the
reference's training step 1.07x faster.

:func:`keep_freed_memory` sets that: blocks up to 64 MiB come from the heap, and
freed heap memory is kept for the process (up to 1 GiB at the heap's top) instead of
being returned at once.  The price is memory that stays with
the process after its peak, which a training run reaches again at every step anyway.
``cftraj train`` and the other commands call it at start, as does
:func:`cftraj.train.train`; elsewhere, nothing changes unless it is called.  It does
nothing where the C library is not glibc, or with ``CFTRAJ_MALLOC=default`` in the
environment.
"""

from __future__ import annotations

import ctypes
import os
import sys
from functools import cache

__all__ = ["keep_freed_memory"]

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Blocks below this come from the heap (glibc's own threshold rises to 32 MiB at most).
MMAP_THRESHOLD = 64 * 1024 * 1024
#: Free memory at the heap's top kept for reuse before any is given back.
TRIM_THRESHOLD = 1024 * 1024 * 1024


@cache
def keep_freed_memory() -> bool:
    """Set glibc's allocator to keep freed blocks for reuse (see the module docstring);
    True where it was set.  Once per process; later calls return the first answer."""
    if os.environ.get("CFTRAJ_MALLOC", "").lower() == "default" or not sys.platform.startswith(
        "linux"
    ):
        return False
    try:
        # The symbols the process has loaded already: its C library's among them (no
        # search for the library's file, which runs ``ldconfig`` in a subprocess).
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # no mallopt in this C library
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
