"""Simulation workers die with their parent: after ``kill -9`` of ``cftraj simulate``
no process of it is alive soon after and no temporary SUMO folder remains (10 s on an
idle machine, as ``benchmarks/qa/bad_inputs.py`` class 19 measures; the test allows 30 s,
for a machine busy with other tests)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _session_members(sid: int) -> list[int]:
    """PIDs of the live processes in session ``sid``."""
    members = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if int(fields[3]) == sid and fields[0] != "Z":  # the session id; not a zombie
            members.append(int(stat.parent.name))
    return members


def _until(condition, seconds: float) -> bool:  # noqa: ANN001
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent_and_leave_no_temporary_folder(
    tmp_path: Path, how: signal.Signals
) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    cmd = [sys.executable, "-m", "cftraj", "simulate", "--out", str(tmp_path / "data")]
    cmd += ["--clips", "400", "--scenarios", "highway", "--workers", "2"]
    proc = subprocess.Popen(
        cmd,
        env={**os.environ, "TMPDIR": str(tmp)},
        start_new_session=True,  # its workers share its session id: the test finds them
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # Both workers are simulating once two SUMO folders exist.
        assert _until(lambda: len(list(tmp.glob("cftraj-sumo-*"))) >= 2, 60)
        os.kill(proc.pid, how)
        proc.wait(10)
        gone = _until(lambda: not _session_members(proc.pid), 30)
        assert gone, f"alive after 30 s: {_session_members(proc.pid)}"
        assert _until(lambda: not list(tmp.glob("cftraj-sumo-*")), 5)
        if how == signal.SIGTERM:  # handled as Ctrl-C is: one line, the shell's code
            assert proc.returncode == 143
            assert proc.stderr is not None
            assert proc.stderr.read().strip().splitlines()[-1] == "cftraj: terminated (SIGTERM)"
    finally:
        for pid in _session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
