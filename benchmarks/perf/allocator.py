"""The training step with glibc's allocator as it comes and as cftraj sets it (CPU).

    python benchmarks/perf/allocator.py [--models cs-lstm cf-lstm] [--neighbours 5]
        [--steps 30] [--rounds 4] [--threads 1]

Each measurement is a fresh process running the bare training loop of
``benchmarks/perf/train_throughput.py`` (batch 128 NGSIM-like windows, packaged
defaults) with either the allocator untouched (``CFTRAJ_MALLOC=default``) or
:func:`cftraj.runtime.keep_freed_memory` called first, as ``cftraj train`` does.  The
rounds interleave the two; reported are the best round's milliseconds per step and the
minor page faults per step (``getrusage``), the pages the kernel had to hand the
process again because freed memory went back to it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

_CHILD = r"""
import json, os, resource, sys, torch
from cftraj.runtime import keep_freed_memory
from cftraj.bench.throughput import highway_windows, make_model, train_loop
name, nb, steps, threads = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
torch.set_num_threads(threads)
kept = keep_freed_memory()
torch.manual_seed(0)
ws = highway_windows((5 + steps + 1) * 128, nb)
model = make_model(name, {})
train_loop(model, ws, 128, 5, 5)  # warm-up: oneDNN primitives, the heap's first growth
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
rate = train_loop(model, ws, 128, 0, steps)[0]
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps({"kept": kept, "ms": 128e3 / rate, "faults": faults / steps}))
"""


def measure(name: str, nb: float, steps: int, threads: int, kept: bool) -> dict:
    env = {**os.environ, "CFTRAJ_MALLOC": "" if kept else "default"}
    argv = [sys.executable, "-c", _CHILD, name, str(nb), str(steps), str(threads)]
    out = subprocess.run(argv, capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["cs-lstm", "cf-lstm"])
    ap.add_argument("--neighbours", type=float, default=5.0)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    from cftraj.bench.timing import cpu_model

    print(f"{cpu_model()}, {args.threads} torch threads, load {os.getloadavg()[0]:.2f}")
    print(
        "reproduce: python benchmarks/perf/allocator.py --models "
        + " ".join(args.models)
        + f" --neighbours {args.neighbours:g} --steps {args.steps} --rounds {args.rounds}"
        + f" --threads {args.threads}"
    )
    print(f"{'model':<9} {'allocator':<9} {'ms/step':>8} {'faults/step':>12}")
    for name in args.models:
        best: dict[bool, dict] = {}
        for _ in range(args.rounds):
            for kept in (False, True):
                r = measure(name, args.neighbours, args.steps, args.threads, kept)
                if kept and not r["kept"]:
                    sys.exit("keep_freed_memory() did not take effect here (not glibc?)")
                if kept not in best or r["ms"] < best[kept]["ms"]:
                    best[kept] = r
        for kept in (False, True):
            label = "kept" if kept else "default"
            r = best[kept]
            print(f"{name:<9} {label:<9} {r['ms']:8.1f} {r['faults']:12.0f}")
        print(f"{name:<9} speed-up  {best[False]['ms'] / best[True]['ms']:8.2f}x")
    print(f"load after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
