"""Simulation worker processes that die with the process that started them.

A pool worker whose parent is killed (``kill -9``, an out-of-memory kill) is re-parented
and would go on simulating the runs queued for it, then wait forever.  Each worker asks
the kernel for SIGTERM when its parent dies (Linux's parent-death signal), and a
watchdog thread notices the re-parenting where that is not available.  On SIGTERM a
worker in the middle of a run unwinds it (so its temporary SUMO folder is removed) and
exits; an idle one exits at once.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["init_worker", "run_in_worker"]

T = TypeVar("T")

#: ``prctl`` option: the signal this process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
#: Seconds between the watchdog's looks at the parent.
_WATCH_INTERVAL = 0.5
#: Exit code of a worker ended by SIGTERM (the shell's 128 + 15).
_TERMINATED = 143

_parent = 0
_busy = False


class ParentGone(BaseException):
    """Raised in a worker's task when the worker is told to end (its parent died, or
    the parent terminates it): unwinding runs the task's clean-up."""


def _on_sigterm(signum: int, frame: object) -> None:
    # Once: a second SIGTERM (the parent-death signal and the watchdog both send one)
    # must not cut the first one's clean-up short and leave its folder behind.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if _busy:
        raise ParentGone
    os._exit(_TERMINATED)


def _watch_parent() -> None:
    while True:
        time.sleep(_WATCH_INTERVAL)
        if os.getppid() != _parent:
            os.kill(os.getpid(), signal.SIGTERM)
            return


def init_worker(parent: int) -> None:
    """A pool's ``initializer``: SIGTERM ends the worker cleanly, and comes when the
    process ``parent`` (the one that made the pool) is gone."""
    global _parent
    _parent = parent
    signal.signal(signal.SIGTERM, _on_sigterm)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still sees the parent go
    if os.getppid() != parent:  # gone before the request took effect
        os._exit(_TERMINATED)
    threading.Thread(target=_watch_parent, name="cftraj-parent-watch", daemon=True).start()


def run_in_worker(fn: Callable[..., T], *args: Any) -> T:
    """``fn(*args)`` in a worker, unwound (its ``finally`` blocks and context managers
    run) and the worker ended if SIGTERM comes meanwhile."""
    global _busy
    _busy = True
    try:
        return fn(*args)
    except ParentGone:
        os._exit(_TERMINATED)
    finally:
        _busy = False
