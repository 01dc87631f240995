"""Throughput of the synthetic dataset generator: vehicle-steps per second and wall time.

Two measurements:

* per scenario, one run of the default plan in this process (network build, SUMO via
  libsumo with its parquet trajectory output, clip cutting and labelling, writing);
* a whole dataset of ``--clips`` clips with ``--workers`` processes, timed end to end.

A vehicle-step is one vehicle advanced by one 0.1 s step.  Run from the repository
root::

    python benchmarks/perf/simulate.py --clips 200 --workers 2
    python benchmarks/perf/simulate.py --clips 3300 --workers 2 --skip-runs
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from cftraj.sim.generate import generate_dataset, generate_run
from cftraj.sim.plan import DEFAULT_CLIPS, make_plan
from cftraj.sim.scenarios import SCENARIOS


def bench_runs(seed: int) -> list[dict]:
    """One default-plan run of each scenario, in this process."""
    plans = make_plan(DEFAULT_CLIPS, SCENARIOS, seed)
    out = []
    with tempfile.TemporaryDirectory(prefix="cftraj-bench-") as tmp:
        for scenario in SCENARIOS:
            plan = next(p for p in plans if p.scenario == scenario)
            s = generate_run(plan, Path(tmp))
            out.append(
                {
                    "scenario": scenario,
                    "simulated_s": plan.duration,
                    "clips": s["clips"],
                    "vehicle_steps": s["vehicle_steps"],
                    "sim_wall_s": round(s["sim_s"], 3),
                    "run_wall_s": round(s["wall_s"], 3),
                    "sim_vehicle_steps_per_s": round(s["vehicle_steps"] / s["sim_s"]),
                    "run_vehicle_steps_per_s": round(s["vehicle_steps"] / s["wall_s"]),
                }
            )
    return out


def bench_dataset(clips: int, workers: int, seed: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="cftraj-bench-") as tmp:
        t0 = time.perf_counter()
        result = generate_dataset(tmp, clips, None, seed, workers=workers)
        wall = time.perf_counter() - t0
    steps = sum(r["vehicle_steps"] for r in result["runs"])
    stats = result["manifest"]["stats"]["total"]
    return {
        "clips_requested": clips,
        "workers": workers,
        "runs": len(result["runs"]),
        "clips": stats["clips"],
        "trajectories": stats["trajectories"],
        "vehicle_steps": steps,
        "wall_s": round(wall, 2),
        "vehicle_steps_per_s": round(steps / wall),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=200, help="dataset size (default 200)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-runs", action="store_true", help="only time the dataset")
    parser.add_argument("--json", type=Path, default=None, help="also write results here")
    args = parser.parse_args()
    result: dict = {"cpu_count": os.cpu_count()}
    if not args.skip_runs:
        result["runs"] = bench_runs(args.seed)
        head = ("scenario", "sim s", "veh-steps", "sim/s", "run/s", "wall s")
        print("".join(f"{h:<13}" if i == 0 else f"{h:>10}" for i, h in enumerate(head)))
        for r in result["runs"]:
            print(
                f"{r['scenario']:<13}{r['simulated_s']:>10.0f}{r['vehicle_steps']:>10,}"
                f"{r['sim_vehicle_steps_per_s']:>10,}{r['run_vehicle_steps_per_s']:>10,}"
                f"{r['run_wall_s']:>10.2f}"
            )
    d = bench_dataset(args.clips, args.workers, args.seed)
    result["dataset"] = d
    print(
        f"dataset: {d['clips']} clips ({d['trajectories']} trajectories) from {d['runs']} runs "
        f"with {d['workers']} workers in {d['wall_s']:.1f} s: "
        f"{d['vehicle_steps']:,} vehicle-steps, {d['vehicle_steps_per_s']:,}/s"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
