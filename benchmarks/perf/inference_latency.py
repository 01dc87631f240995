"""Inference latency of one scene on CPU, and throughput against the number of agents.

    python benchmarks/perf/inference_latency.py [--model cf-lstm] [--agents 10,50,200] [--repeat 50]

A scene is one window with every agent predicted (16 observed points, 25 predicted,
5 Hz, vehicles on a 4-lane road, the synthetic benchmark's metric grid).  The model
has its packaged configuration (``cftraj/configs/MODEL.yaml``) and random weights:
latency does not depend on their values.  Reports the median and 90th
percentile per scene, and agents per second.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
import torch

from cftraj.data.batch import scene_batch
from cftraj.data.grid import GridSpec
from cftraj.data.scene import scene_from_table
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.learned import ModelContext
from cftraj.train.config import default_config

GRID = GridSpec.metric(13, 5, 4.6)


def road_scene(n_agents: int, seed: int = 0, n_frames: int = 40, dt: float = 0.1):
    rng = np.random.default_rng(seed)
    lane = rng.integers(0, 4, n_agents) * 3.6
    x0 = np.sort(rng.uniform(0, 8.0 * n_agents, n_agents))
    speed = rng.uniform(20, 30, n_agents)
    f = np.arange(n_frames)
    x = x0[:, None] + speed[:, None] * dt * f[None]
    df = pd.DataFrame(
        {
            "frame": np.tile(f, n_agents),
            "agent_id": np.repeat(np.arange(n_agents), n_frames),
            "x": x.reshape(-1),
            "y": np.repeat(lane, n_frames),
            "length": 4.5,
            "width": 1.8,
        }
    )
    return scene_from_table(df, dt)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="cf-lstm")
    ap.add_argument("--agents", default="10,50,200")
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    ctx = ModelContext(WindowSpec(0.2, 16, 25), dataset="synthetic", grid=GRID, pos_scale=10.0)
    config = default_config(args.model).get("model", {})
    model = build_model(args.model, config, ctx).eval()
    print(f"{args.model}, torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(f"{'agents':>7} {'median ms':>10} {'p90 ms':>8} {'agents/s':>10}")
    for n in [int(a) for a in args.agents.split(",")]:
        batch = scene_batch(road_scene(n), ctx.window)
        with torch.inference_mode():
            for _ in range(5):
                model.predict(batch)
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                model.predict(batch)
                times.append(time.perf_counter() - t0)
        med, p90 = np.median(times) * 1e3, np.percentile(times, 90) * 1e3
        print(f"{n:>7} {med:>10.2f} {p90:>8.2f} {n / (med / 1e3):>10.0f}")


if __name__ == "__main__":
    main()
