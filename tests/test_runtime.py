"""The allocator setting of cftraj.runtime: freed memory is reused, not faulted in again."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

# Allocates, touches and frees a 40 MiB tensor 40 times and reports the page faults of
# the last 20: the steady state of a training loop (the heap's first few reuses may still
# fault pages in).  40 MiB is above the largest threshold glibc's own dynamic rule
# reaches (32 MiB), so without the setting every block is a fresh mmap whatever the
# allocation history.
_CHILD = r"""
import json, resource, sys, torch
if sys.argv[1] == "keep":
    from cftraj.runtime import keep_freed_memory
    ok = keep_freed_memory()
else:
    ok = None
for _ in range(20):
    x = torch.empty(10 * 1024 * 1024); x.fill_(1.0); del x
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    x = torch.empty(10 * 1024 * 1024); x.fill_(1.0); del x
after = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
print(json.dumps({"set": ok, "faults": after - before}))
"""


def _run(mode: str, **env: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, mode],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_kept_memory_is_reused_without_page_faults() -> None:
    pages = 40 * 1024 * 1024 // os.sysconf("SC_PAGE_SIZE")
    plain = _run("plain")
    kept = _run("keep")
    if kept["set"] is False:
        pytest.skip("not glibc: mallopt unavailable")
    assert plain["faults"] >= 20 * pages // 2, plain
    assert kept["faults"] < pages, kept


def test_opt_out_leaves_the_allocator_alone() -> None:
    assert _run("keep", CFTRAJ_MALLOC="default")["set"] is False
