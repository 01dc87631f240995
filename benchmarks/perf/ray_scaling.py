"""How ``cftraj simulate --ray local`` scales with the Ray workers of one machine.

    python benchmarks/perf/ray_scaling.py [--clips 3300] [--seed 25] [--workers 1 2]
        [--workdir /tmp/cftraj-ray-scaling] [--table-out FILE]

Simulates the same dataset once per worker count (a local Ray instance with that many
CPUs, one simulation run per task) into fresh folders, checks that every copy holds the
same files, and prints the wall time of each, its speed-up over the first and the ideal
(the worker ratio).  Run it with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from cftraj.bench.tables import Table, write_table
from cftraj.bench.timing import cpu_model


def simulate(out: Path, clips: int, seed: int, workers: int) -> float:
    """Wall seconds of one ``cftraj simulate --ray local`` (a fresh process)."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "cftraj", "simulate", "--clips", str(clips), "--seed",
           str(seed), "--workers", str(workers), "--ray", "local", "--out", str(out)]  # fmt: skip
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def same_files(a: Path, b: Path) -> bool:
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    if files != sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file()):
        return False
    _, mismatch, errors = filecmp.cmpfiles(a, b, [str(f) for f in files], shallow=False)
    return not mismatch and not errors


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", type=int, default=3300)
    ap.add_argument("--seed", type=int, default=25)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-ray-scaling"))
    ap.add_argument("--table-out", type=Path, default=None)
    args = ap.parse_args()
    cpu = f"{cpu_model('unknown CPU')}, {os.cpu_count()} CPUs"
    print(f"{cpu}, load average {os.getloadavg()[0]:.2f}")
    rows, first, first_dir = [], None, None
    for w in args.workers:
        out = args.workdir / f"w{w}"
        wall = simulate(out, args.clips, args.seed, w)
        first, first_dir = (wall, out) if first is None else (first, first_dir)
        same = "yes" if out == first_dir or same_files(first_dir, out) else "NO"
        ratio = first / wall
        ideal = w / args.workers[0]
        print(f"{w} worker(s): {wall:7.1f} s, speed-up {ratio:.2f} (ideal {ideal:.2f}), "
              f"same files {same}", flush=True)  # fmt: skip
        rows.append((str(w), f"{wall:.1f}", f"{ratio:.2f}", f"{ideal:.2f}", same))
    command = "python benchmarks/perf/ray_scaling.py " + " ".join(sys.argv[1:])
    print(f"load average after: {os.getloadavg()[0]:.2f}\ncommand: {command}")
    if args.table_out is not None:
        about = f"cftraj simulate --clips {args.clips} --seed {args.seed} --ray local; {cpu}"
        columns = ("Ray workers", "wall s", "speed-up", "ideal", "same files")
        write_table(args.table_out, Table(columns, "rrrrl", tuple(rows), about, command))


if __name__ == "__main__":
    main()
