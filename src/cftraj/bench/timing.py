"""What the dataset preparation benchmarks share (``benchmarks/perf/ngsim_prepare.py``,
``highd_prepare.py``): the child process pinned to some cores that times a preparation
and prints its report as JSON, the parent that starts it and prints the stages, and the
CPU's model name.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def cpu_model(unknown: str = "unknown") -> str:
    """The CPU model as ``lscpu`` names it (``/proc/cpuinfo`` where lscpu is missing),
    ``unknown`` where neither says."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except (OSError, subprocess.CalledProcessError):
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return unknown


def pin_cores(cores: int) -> None:
    """Run this process on its first ``cores`` CPUs (0: all; no-op where unsupported)."""
    if cores and hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))[:cores]
        os.sched_setaffinity(0, cpus)


def print_measured(prepare: Callable[[], dict[str, Any]]) -> None:
    """Run ``prepare`` (returning a preparation report) and print, as one JSON line, its
    wall time, this process's peak resident memory and the report's stage timings, row
    counts, parts and defects."""
    t0 = time.perf_counter()
    report = prepare()
    wall = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(
        json.dumps(
            {
                "wall_sec": wall,
                "peak_rss_mb": peak_kb / 1024,
                "timings_sec": report["timings_sec"],
                "rows_read": report["rows_read"],
                "rows_kept": report["rows_kept"],
                "parts": report["parts"],
                "defects": report["defects"],
            }
        )
    )


def run_child(script: str, args: argparse.Namespace, flag: str, value: str) -> dict[str, Any]:
    """Run ``script`` again as the child (``flag value`` naming its input, the same
    ``--workdir``, ``--stride`` and ``--cores``) and return what it printed."""
    cmd = [
        sys.executable,
        script,
        "--workdir",
        str(args.workdir),
        "--stride",
        str(args.stride),
        "--cores",
        str(args.cores),
        flag,
        value,
    ]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def print_report(res: dict[str, Any], mb: float) -> None:
    """The child's result: input size, rows, parts, defects and seconds per stage."""
    print(f"input size {mb:.0f} MB, rows read {res['rows_read']}, kept {res['rows_kept']}")
    print(f"parts: {json.dumps(res['parts'])}")
    print(f"defects: {json.dumps(res['defects'])}")
    print(f"{'stage':<16}{'seconds':>10}")
    for stage, sec in res["timings_sec"].items():
        print(f"{stage:<16}{sec:>10.2f}")
    print(f"{'total':<16}{res['wall_sec']:>10.2f}")
