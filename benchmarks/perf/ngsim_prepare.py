"""Time ``cftraj prepare ngsim`` per stage on synthetic data of the real format and size.

Writes a synthetic NGSIM file (the CSV export with all six periods, or six per-period
text files) of ``--rows`` rows: vehicles driving in six lanes of a 600 m section at
10 Hz, changing lanes now and then, at a realistic density (``--spacing`` metres
between vehicles in a lane, so the 13 x 3 grid holds as many neighbours as in the real
data), with a few duplicate rows and gaps.  Then it prepares it in a child process
(pinned to ``--cores`` CPUs) and prints the seconds per stage and the child's peak
resident memory.

    python benchmarks/perf/ngsim_prepare.py --rows 2e6 --format csv --workdir /tmp/ngsim-bench
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from cftraj.bench.ngsim_synthetic import write_synthetic
from cftraj.bench.timing import pin_cores, print_measured, print_report, run_child


def _child(args: argparse.Namespace) -> None:
    pin_cores(args.cores)
    from cftraj.data.ngsim import prepare_ngsim

    print_measured(
        lambda: prepare_ngsim(
            json.loads(args.child_inputs), args.workdir / "prepared", stride_sec=args.stride
        )
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=float, default=1e6, help="total rows (default 1e6)")
    p.add_argument("--format", choices=("csv", "txt"), default="csv")
    p.add_argument("--spacing", type=float, default=20.0, help="metres between vehicles in a lane")
    p.add_argument("--stride", type=float, default=1.0, help="window stride, seconds")
    p.add_argument("--cores", type=int, default=2, help="CPUs to pin the preparation to")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-ngsim-bench"))
    p.add_argument("--child-inputs", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child_inputs is not None:
        _child(args)
        return
    t0 = time.perf_counter()
    paths = write_synthetic(args.workdir, int(args.rows), args.format, args.spacing, args.seed)
    print(f"inputs: {', '.join(map(str, paths))} ({time.perf_counter() - t0:.1f} s)")
    mb = sum(p.stat().st_size for p in paths) / 2**20
    res = run_child(__file__, args, "--child-inputs", json.dumps([str(p) for p in paths]))
    print_report(res, mb)
    print(f"peak RSS {res['peak_rss_mb']:.0f} MB on {args.cores} cores")


if __name__ == "__main__":
    main()
