"""The ``cftraj`` command line.

Bad arguments or data end in one line on stderr (``cftraj: error: ...``) and exit
code 2, never a traceback; Ctrl-C in ``cftraj: interrupted`` and exit code 130, SIGTERM
the same way with exit code 143 (the shell's 128 + the signal); input that is accepted
but looks wrong in ``cftraj: warning: ...`` (once per message).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from typing import NoReturn, TextIO

from cftraj.errors import CftrajError, CftrajWarning
from cftraj.version import __version__

#: Modules under ``cftraj.commands``; each has ``add_parser(subparsers)`` that sets
#: ``func`` to a callable taking the parsed arguments and returning an exit code.
COMMANDS: tuple[str, ...] = (
    "evaluate",
    "train",
    "predict",
    "benchmark",
    "prepare",
    "simulate",
    "stats",
    "plot",
    "view",
    "demo",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cftraj",
        description="Congestion-aware, collision-free multi-agent trajectory prediction.",
    )
    parser.add_argument("--version", action="version", version=f"cftraj {__version__}")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (default 1: at these model sizes extra threads gave "
        "no speed-up on 2 cores and a large slow-down when the cores are shared; see "
        "benchmarks/perf/inference_latency.py --threads)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"cftraj.commands.{name}").add_parser(sub)
    _threads_after_the_command(parser)
    return parser


def _threads_after_the_command(parser: argparse.ArgumentParser) -> None:
    """``--threads`` after a command (``cftraj train ... --threads 2``) as well as
    before it: each command's parser takes it too, setting it only where given."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                command.add_argument(
                    "--threads", type=int, default=argparse.SUPPRESS, help=argparse.SUPPRESS
                )
                _threads_after_the_command(command)


def max_threads() -> int:
    """The most intra-op threads ``--threads`` takes: four per core of this machine."""
    return 4 * (os.cpu_count() or 1)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the process is, so that it unwinds as Ctrl-C does (its
    ``finally`` blocks and context managers run, temporary folders go)."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def exit_interrupted(code: int = 130) -> NoReturn:
    """End the process with exit code ``code`` (130 after Ctrl-C, 143 after SIGTERM)
    without the interpreter's finalisation: a KeyboardInterrupt that passed through code
    a C extension ran during its import (torch's) leaves CPython marked as interrupted
    even once caught, and its normal exit then kills the process with SIGINT (-2)
    instead of returning the code."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def entry() -> NoReturn:
    """The ``cftraj`` console script: :func:`main`, its code as the exit status."""
    code = main()
    if code in (130, 143):
        exit_interrupted(code)
    sys.exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    # Ctrl-C can come at any moment, start-up and argument parsing included: every
    # command ends in one line and exit code 130 (the shell's 128 + SIGINT).
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("once", CftrajWarning)
            # torch's note on a checkpoint's pickle protocol would otherwise be the first
            # stderr line of refusing a crafted checkpoint (the refusal says it all).
            warnings.filterwarnings(
                "ignore", message="Detected pickle protocol", category=UserWarning
            )
            warnings.showwarning = _show_warning
            return _main(argv)
    except Terminated:
        print("cftraj: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("cftraj: interrupted", file=sys.stderr)
        return 130


def _import_torch_whole() -> None:
    """Import torch with SIGINT held back until the import is done: a KeyboardInterrupt
    raised inside torch's C++ start-up aborts the process (pybind11: terminate called,
    exit -6).  A Ctrl-C meanwhile arrives right after, as a normal KeyboardInterrupt."""
    if not hasattr(signal, "pthread_sigmask"):  # Windows
        import torch  # noqa: F401

        return
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        import torch  # noqa: F401
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _main(argv: Sequence[str] | None) -> int:
    _import_torch_whole()  # the commands import it anyway; first, and whole
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if not 1 <= args.threads <= max_threads():
            raise CftrajError(
                f"--threads must be from 1 to {max_threads()} (four per core of this "
                f"machine), got {args.threads}"
            )
        import torch

        from cftraj.runtime import keep_freed_memory

        torch.set_num_threads(args.threads)
        keep_freed_memory()  # freed tensors' memory reused, not faulted in again
        # Figures are written to files: no window, whatever display the shell has.  Only
        # this entry point chooses; library users keep theirs.
        os.environ.setdefault("MPLBACKEND", "Agg")
        return int(args.func(args))
    except CftrajError as exc:
        print(f"cftraj: error: {exc}", file=sys.stderr)
        return 2


_default_showwarning = warnings.showwarning


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """cftraj's own warnings as one ``cftraj: warning: ...`` line; others as Python shows them."""
    if issubclass(category, CftrajWarning):
        print(f"cftraj: warning: {message}", file=sys.stderr)
    else:
        _default_showwarning(message, category, filename, lineno, file, line)


if __name__ == "__main__":
    sys.exit(main())
