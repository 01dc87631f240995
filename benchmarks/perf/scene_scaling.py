"""What one prediction of a large scene costs: ``cftraj predict`` against the agent count.

    python benchmarks/perf/scene_scaling.py [--models cf-lstm cs-lstm v-lstm]
        [--agents 200 1000 3000 10000] [--repeat 2] [--workdir /tmp/cftraj-scaling]

Writes one tracks file per agent count: vehicles in lanes of a straight road at a fixed
density (six lanes 3.7 m apart each way, a vehicle every 25 m of a lane, 20 to 30 m/s,
3 s of history at 10 Hz), the road as long as the count needs.  Then runs
``cftraj predict --model M --pretrained --input FILE --dt 0.1`` on each, in a fresh
process (start-up included), and prints the best wall time of ``--repeat`` runs and the
process's peak resident memory.  Run it with the other cores idle; it prints the CPU
and the load average.

``--crossover`` instead times, in this process on one thread, the pair searches with and
without the grid (``SPARSE_AGENTS`` of :mod:`cftraj.metrics.collisions` and of
:mod:`cftraj.models.components.grid`) on one window of N vehicles of the same road:
the boxes' first collision over 21 joint samples of 25 steps, and the metric pooling
grid's pairs; the grid pays from where its column is the smaller.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cftraj.bench.tables import Table, write_table
from cftraj.bench.timing import cpu_model

LANES, LANE_M, GAP_M, FRAMES, DT = 12, 3.7, 25.0, 31, 0.1


def road(n_agents: int, seed: int = 0) -> pd.DataFrame:
    """``n_agents`` vehicles on :data:`LANES` lanes at a fixed density (a long table)."""
    rng = np.random.default_rng(seed)
    lane = np.arange(n_agents) % LANES
    slot = np.arange(n_agents) // LANES
    forward = lane < LANES // 2
    x0 = slot * GAP_M + rng.uniform(-4, 4, n_agents)
    speed = rng.uniform(20, 30, n_agents) * np.where(forward, 1, -1)
    t = np.arange(FRAMES) * DT
    x = x0[:, None] + speed[:, None] * t[None]
    y = np.broadcast_to((lane * LANE_M)[:, None], x.shape)
    return pd.DataFrame(
        {
            "frame": np.tile(np.arange(FRAMES), n_agents),
            "agent_id": np.repeat(np.arange(n_agents), FRAMES),
            "x": x.ravel().round(3),
            "y": y.ravel(),
            "type": "car",
            "length": 4.5,
            "width": 1.8,
        }
    )


def run_once(model: str, tracks: Path, out: Path) -> tuple[float, float]:
    """Wall seconds and peak resident memory (GB) of one ``cftraj predict``."""
    cmd = [sys.executable, "-m", "cftraj", "predict", "--model", model, "--pretrained",
           "--input", str(tracks), "--dt", str(DT), "--out", str(out)]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode() if proc.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{err}")
    return wall, usage.ru_maxrss / 2**20  # KB on Linux


def _best(fn, repeat: int = 5) -> float:  # noqa: ANN001
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def crossover(agents: list[int]) -> None:
    """Dense against grid-bounded pair searches, in milliseconds, by agent count."""
    import torch

    import cftraj.metrics.collisions as collisions
    import cftraj.models.components.grid as grid
    from cftraj.data.batch import collate_windows
    from cftraj.data.grid import GridSpec
    from cftraj.data.table import load_tracks
    from cftraj.data.windows import WindowSpec, last_frame_windows
    from cftraj.metrics import first_collision_step, first_collision_step_boxes

    torch.set_num_threads(1)
    spec = GridSpec(kind="metric", n_lon=13, n_lat=5, cell_size=4.0)
    heads = ("boxes, all", "boxes, grid", "discs, all", "discs, grid", "pool, all", "pool, grid")
    print(f"{'agents':>7} " + " ".join(f"{h:>11}" for h in heads) + "  (ms, best of 5, 1 thread)")
    for n in agents:
        df = road(n)
        gen = torch.Generator().manual_seed(n)
        x = torch.tensor(df["x"].to_numpy(), dtype=torch.float32).view(n, FRAMES)
        y = torch.tensor(df["y"].to_numpy(), dtype=torch.float32).view(n, FRAMES)
        start = torch.stack([x[:, -1], y[:, -1]], -1)
        v = torch.stack([x[:, -1] - x[:, -2], y[:, -1] - y[:, -2]], -1) / DT
        steps = torch.arange(1, 26, dtype=torch.float32)[None, :, None] * 0.2
        wobble = torch.randn(21, n, 25, 2, generator=gen) * 0.5
        traj = start[None, :, None] + v[None, :, None] * steps + wobble
        length, width = torch.full((21, n), 4.5), torch.full((21, n), 1.8)
        row = []
        for check in (
            lambda: first_collision_step_boxes(traj, None, length, width),  # noqa: B023
            lambda: first_collision_step(traj, None, 1.0),  # noqa: B023
        ):
            for sparse_from in (10**9, 1):
                collisions.SPARSE_AGENTS = sparse_from
                row.append(_best(check))
        path = Path(f"/tmp/cftraj-scaling-{n}.csv")
        df.to_csv(path, index=False)
        batch = collate_windows(
            last_frame_windows(load_tracks(path, dt=DT), WindowSpec(0.1, 31, 1)), [0]
        )
        for sparse_from in (10**9, 1):
            grid.SPARSE_AGENTS = sparse_from
            row.append(_best(lambda: grid.grid_pairs(batch, spec)))  # noqa: B023
        print(f"{n:>7} " + " ".join(f"{1000 * r:>11.1f}" for r in row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["cf-lstm", "cs-lstm", "v-lstm"])
    ap.add_argument("--agents", nargs="+", type=int, default=[200, 1000, 3000, 10000])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--workdir", type=Path, default=Path("/tmp/cftraj-scaling"))
    ap.add_argument("--crossover", action="store_true", help="time the pair searches only")
    ap.add_argument("--table-out", type=Path, default=None, help="write a results table file")
    ap.add_argument("--about", default="cftraj predict on one frame", help="its caption")
    args = ap.parse_args()
    if args.crossover:
        crossover(args.agents)
        return
    args.workdir.mkdir(parents=True, exist_ok=True)
    print(f"{cpu_model('unknown CPU')}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    files = {}
    for n in args.agents:
        files[n] = args.workdir / f"road-{n}.csv"
        if not files[n].is_file():
            road(n).to_csv(files[n], index=False)
    print(f"{'model':<10}" + "".join(f"{n:>18,}" for n in args.agents))
    rows = []
    for model in args.models:
        cells = []
        for n in args.agents:
            runs = [run_once(model, files[n], args.workdir / "out.csv") for _ in range(args.repeat)]
            wall = min(r[0] for r in runs)
            cells.append(f"{wall:.1f} s, {max(r[1] for r in runs):.2f} GB")
        rows.append((model, *cells))
        print(f"{model:<10}" + "".join(f"{c:>18}" for c in cells), flush=True)
    command = "python benchmarks/perf/scene_scaling.py " + " ".join(sys.argv[1:])
    if args.table_out is not None:
        about = f"{args.about}; {cpu_model('unknown CPU')}, {os.cpu_count()} CPUs"
        columns = ("model", *(f"{n:,} agents" for n in args.agents))
        table = Table(columns, "l" + "r" * len(args.agents), tuple(rows), about, command)
        write_table(args.table_out, table)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    print(f"command: {command}")


if __name__ == "__main__":
    main()
