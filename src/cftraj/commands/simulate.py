"""``cftraj simulate``: generate the synthetic SUMO driving benchmark."""

from __future__ import annotations

import argparse
from pathlib import Path

from cftraj.errors import CftrajError


def parse_scenarios(text: str | None) -> list[str]:
    """Scenario names from ``a,b,c`` (kept in the canonical order, duplicates dropped;
    ``None``: all of them)."""
    from cftraj.sim.plan import scenario_names

    if text is None:
        return scenario_names(None)
    return scenario_names([n.strip() for n in text.split(",") if n.strip()])


def parse_shard(text: str | None) -> tuple[int, int]:
    """``i/N`` -> ``(i, N)`` with ``0 <= i < N``; ``None`` is ``(0, 1)``."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise CftrajError(f"--shard must look like i/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise CftrajError(f"--shard {text}: need 0 <= i < N")
    return i, n


def add_parser(sub: argparse._SubParsersAction) -> None:
    from cftraj.sim.plan import DEFAULT_CLIPS

    p = sub.add_parser(
        "simulate",
        help="generate the synthetic SUMO driving dataset",
        description="Simulate the four driving scenarios in SUMO (in-process, libsumo) and "
        "write 8 s clips (3 s history + 5 s future, 10 Hz) as parquet shards plus a JSON "
        "manifest.  Interrupted jobs resume: finished runs are skipped.",
    )
    p.add_argument("--out", required=True, type=Path, help="dataset folder")
    p.add_argument(
        "--clips",
        type=int,
        default=DEFAULT_CLIPS,
        help=f"about this many clips in total (default {DEFAULT_CLIPS}; the original "
        "benchmark has 3,300)",
    )
    p.add_argument(
        "--scenarios",
        default=None,
        help="comma-separated subset of highway,local,intersection,aggressive (default all)",
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel simulation processes (default: CPU count, at most 8)",
    )
    p.add_argument(
        "--shard",
        default=None,
        metavar="i/N",
        help="simulate only runs i, i+N, i+2N... (split one dataset across machines)",
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS|local",
        help="run the simulations as tasks on a Ray cluster (the ray extra; --out on a "
        "path every node sees), or on a Ray instance started here with --workers CPUs",
    )
    p.set_defaults(func=run)


#: Disk estimate per clip (tracks parquet + run JSON), measured on the default dataset
#: (84 MB for 3,300 clips) with a margin of about 1.5x.
BYTES_PER_CLIP = 40_000
#: The most clips one command plans (40 GB on disk, days of simulation): planning costs
#: time and memory in proportion, so a larger request is refused before it.
MAX_CLIPS = 1_000_000
#: Seeds are numpy SeedSequence entropy: non-negative, below 2**63.
MAX_SEED = 2**63 - 1


def run(args: argparse.Namespace) -> int:
    from cftraj.io import check_output_folder, remove_stale_temporaries
    from cftraj.progress import progress_bar
    from cftraj.sim.generate import default_workers, generate_dataset, pending_runs

    scenarios = parse_scenarios(args.scenarios)
    shard = parse_shard(args.shard)
    if args.ray is not None:
        from cftraj.cluster import ray_module

        ray_module()  # a missing extra is said before any work
    workers = default_workers() if args.workers is None else args.workers
    if workers < 1:
        raise CftrajError("--workers must be at least 1")
    if not 1 <= args.clips <= MAX_CLIPS:
        raise CftrajError(
            f"--clips must be from 1 to {MAX_CLIPS:,} (about {MAX_CLIPS * BYTES_PER_CLIP / 1e9:.0f}"
            f" GB), got {args.clips:,}; split a larger dataset by --seed"
        )
    if not 0 <= args.seed <= MAX_SEED:
        raise CftrajError(f"--seed must be from 0 to 2**63 - 1, got {args.seed}")
    check_output_folder(args.out)
    # The plan is cheap: count the pending runs first so the bar knows its total.
    todo = pending_runs(args.out, args.clips, scenarios, args.seed, shard)
    need = BYTES_PER_CLIP * sum(p.n_clips for p in todo)
    check_output_folder(args.out, need, f"simulating {len(todo)} runs")
    remove_stale_temporaries(args.out)
    with progress_bar(f"simulating {len(todo)} runs", total=len(todo)) as advance:
        result = generate_dataset(
            args.out,
            args.clips,
            scenarios,
            seed=args.seed,
            workers=workers,
            shard=shard,
            progress=lambda summary: advance(1),
            ray=args.ray,
        )
    runs = result["runs"]
    steps = sum(r["vehicle_steps"] for r in runs)
    wall = result["wall_s"]
    rate = f", {steps / wall:,.0f} vehicle-steps/s" if wall > 0 and steps else ""
    print(
        f"simulated {len(runs)} runs ({result['skipped']} already done) in {wall:.1f} s"
        f" with {f'Ray at {args.ray}' if args.ray else f'{workers} worker(s)'}: "
        f"{sum(r['clips'] for r in runs)} clips{rate}"
    )
    if result["manifest"] is None:
        print(
            f"shard {shard[0]}/{shard[1]} done; the manifest is written once all "
            f"{result['planned']} runs are in {args.out} (rerun the same command without "
            "--shard there after copying the other shards' runs/)"
        )
        return 0
    from cftraj.commands.stats import format_stats

    print(format_stats(result["manifest"]["stats"]))
    print(f"wrote {args.out / 'manifest.json'}")
    return 0
