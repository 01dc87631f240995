"""The driving environment's step rate: controlled-agent steps per second.

    OMP_NUM_THREADS=1 python benchmarks/perf/env_step_rate.py --data-dir /tmp/syn_s1 \
        [--seconds 5] [--threads 1]

Steps :class:`cftraj.env.vec_env.DrivingVecEnv` over the synthetic benchmark's training
windows (``--data-dir``; without it, over generated straight-lane windows) with random
actions, in GAIL-GRU's setting (one controlled vehicle per scene, the others replaying)
and PS-GAIL's (four per scene), at several numbers of scenes at once, and prints the
steps per second (every controlled agent's step counts; episode ends and scene resets
included) with the CPU model from /proc/cpuinfo.  The policy is not in the loop: this
is the environment alone.  Needs the ``rl`` extra.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from cftraj.data.windows import WindowSet, WindowSpec
from cftraj.env.driving import EnvConfig
from cftraj.env.vec_env import DrivingVecEnv


def cpu_model() -> str:
    """The ``model name`` of /proc/cpuinfo ("unknown" where there is none)."""
    path = Path("/proc/cpuinfo")
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown"


def lane_windows(n_windows: int, per_window: int = 8, seed: int = 0) -> WindowSet:
    """Cars on three straight lanes at 8 to 15 m/s, 5 Hz, 16 observed and 25 future
    steps (the synthetic benchmark's geometry)."""
    spec = WindowSpec(dt=0.2, n_hist=16, n_fut=25)
    rng = np.random.default_rng(seed)
    m = n_windows * per_window
    t = np.arange(spec.length) * spec.dt
    x = (25.0 * (np.arange(m) % per_window))[:, None] + rng.uniform(8, 15, m)[:, None] * t
    y = np.broadcast_to((3.7 * rng.integers(0, 3, m))[:, None], x.shape)
    pos = np.stack([x, y], -1).astype(np.float32)
    vel = np.zeros_like(pos)
    vel[:, 1:] = (pos[:, 1:] - pos[:, :-1]) / spec.dt
    return WindowSet(
        pos=pos,
        vel=vel,
        valid=np.ones((m, spec.length), bool),
        focal=np.ones(m, bool),
        agent_index=np.arange(m),
        agent_id=np.arange(m),
        agent_type=np.ones(m, np.int8),
        extent=np.tile(np.array([[4.5, 1.8]], np.float32), (m, 1)),
        window_ptr=np.arange(0, m + 1, per_window),
        scene_index=np.zeros(n_windows, np.int64),
        t_obs_frame=np.arange(n_windows),
        spec=spec,
    )


def step_rate(ws: WindowSet, scenes: int, per_scene: int, seconds: float) -> tuple[float, int]:
    """Controlled-agent steps per second over ``seconds``, and the episodes ended."""
    env = DrivingVecEnv(ws, EnvConfig(), scenes, per_scene, seed=0, focal_only=per_scene == 1)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (64, env.num_envs, 2))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions[steps % 64])
        steps += 1
    elapsed = time.perf_counter() - start
    return steps * env.num_envs / elapsed, sum(env.events.values())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data-dir", type=Path, default=None, help="a synthetic benchmark folder")
    p.add_argument("--seconds", type=float, default=5.0, help="seconds per setting")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    if args.data_dir is not None:
        from cftraj.data import synthetic

        ws, source = synthetic.load_windows(args.data_dir, "all", "train"), str(args.data_dir)
    else:
        ws, source = lane_windows(500), "generated straight lanes"
    print(f"CPU: {cpu_model()}; torch threads: {args.threads}; windows: {source}")
    print("| setting | scenes | controlled agents | steps/s | episodes ended |")
    print("|---|---|---|---|---|")
    for name, per_scene in (("GAIL-GRU", 1), ("PS-GAIL", 4)):
        for scenes in (4, 16, 64):
            rate, episodes = step_rate(ws, scenes, per_scene, args.seconds)
            agents = scenes * per_scene
            print(f"| {name} | {scenes} | {agents} | {rate:,.0f} | {episodes} |")


if __name__ == "__main__":
    main()
