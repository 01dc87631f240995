"""Running the packaged models' own training commands again, for the training-time
benchmarks (``benchmarks/perf/train_profile.py``, ``benchmarks/perf/time_to_model.py``)."""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path

from cftraj.errors import CftrajError
from cftraj.models.pretrained import pretrained_provenance

__all__ = ["packaged_train_argv", "run_train"]


def packaged_train_argv(model: str, data: Path, run: Path, teacher: Path | None) -> list[str]:
    """The arguments after ``cftraj train`` of the command that trained the packaged
    ``model`` (its ``provenance.json``), on ``data`` into ``run`` (and, for a model that
    reads one, ``teacher``)."""
    command = pretrained_provenance(model)["command"]
    argv = shlex.split(command)
    if argv[:2] != ["cftraj", "train"]:
        raise CftrajError(f"{model}: its provenance command is not a cftraj train: {command}")
    places = {"DATA": str(data), "RUN": str(run)}
    if "TEACHER_RUN" in argv:
        if teacher is None:
            raise CftrajError(f"{model} trains with a teacher: give --teacher RUN")
        places["TEACHER_RUN"] = str(teacher)
    return [places.get(a, a) for a in argv[2:]]


def run_train(argv: list[str], threads: int) -> subprocess.Popen[bytes]:
    """``cftraj --threads THREADS train ARGV...`` started in a child process (the
    command printed first)."""
    cmd = [sys.executable, "-m", "cftraj", "--threads", str(threads), "train", *argv]
    print(f"[{time.strftime('%H:%M:%S')}] $ cftraj " + shlex.join(cmd[3:]), flush=True)
    return subprocess.Popen(cmd)
