"""What holds the GAIL policies back: the recorded drivers' actions, how fixed policies'
training episodes end, and where the policies' mean rollouts err.

    python benchmarks/studies/gail_diagnostics.py --data-dir syn_s0 [--runs RUN ...]

Prints, for the training part of ``--data-dir`` (the synthetic benchmark, all
scenarios):

1. the recorded drivers' actions as the demonstrations hold them (``env.expert``; GAIL-GRU's
   500 demonstration windows): quantiles of the acceleration (m/s²) and the steering
   angle (rad);
2. how the training episodes of two fixed policies end in the training environment
   (``DrivingVecEnv``, 32 controlled agents, 600 steps): the zero action (constant
   speed, no steering: constant velocity) for GAIL-GRU's setting (one driven vehicle per
   scene) and PS-GAIL's (four), as fractions of the episodes ending in a collision, off
   the road and at the horizon;
3. for every ``--runs`` folder (its last checkpoint, ``checkpoints/last.pt``) and constant
   velocity, on the validation windows that run scores: the error at 5 s of the mean
   rollout along the last observed heading (positive: ahead of the truth) and across it,
   mean and RMS over the focal rows, metres.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
import yaml

from cftraj.data.batch import collate_windows
from cftraj.data.registry import get_dataset
from cftraj.env.driving import EnvConfig
from cftraj.env.expert import expert_demonstrations
from cftraj.env.vec_env import DrivingVecEnv
from cftraj.models import build_model, get_predictor
from cftraj.models.learned import ModelContext
from cftraj.train.common import safe_load_checkpoint
from cftraj.train.gail import validation_windows

QUANTILES = (0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99)


def expert_actions(ws: object, cfg: EnvConfig) -> None:
    demos = expert_demonstrations(ws, cfg, 500, False, 0)
    print(f"1. recorded actions ({len(demos.acts):,} transitions), quantiles {QUANTILES}:")
    for j, (name, bound) in enumerate((("acceleration m/s²", cfg.accel_max),
                                       ("steering rad", cfg.steer_max))):  # fmt: skip
        x = demos.acts[:, j] * bound
        q = " ".join(f"{v:+.3f}" for v in np.quantile(x, QUANTILES))
        print(f"   {name}: std {x.std():.3f}; {q}")


def fixed_policy_endings(ws: object, cfg: EnvConfig) -> None:
    print("2. training episodes of the zero action (constant velocity):")
    for per, label in ((1, "GAIL-GRU's setting"), (4, "PS-GAIL's setting")):
        env = DrivingVecEnv(ws, cfg, 32 // per, per, 0, focal_only=per == 1)
        env.reset()
        for _ in range(600):
            env.step_async(np.zeros((env.num_envs, 2), np.float32))
            env.step_wait()
        n = sum(env.events.values())
        shares = ", ".join(f"{k} {v / n:.1%}" for k, v in env.events.items())
        print(f"   {label}: {n} episodes: {shares}")


def rollout_errors(runs: list[Path], data_dir: Path, info: object, train_ws: object) -> None:
    print("3. error at 5 s of the mean rollouts, along / across the last heading (m):")
    for run in [None, *runs]:
        cfg = yaml.safe_load(((run or runs[0]) / "config.yaml").read_text())
        val_ws = info.load(data_dir, cfg["split"], "val")
        windows = validation_windows(
            val_ws, cfg["model_config"]["val_windows"], cfg["train"]["seed"]
        )
        if run is None:
            model, label = get_predictor("cv"), "constant velocity"
        else:
            context = ModelContext.of(info, train_ws)
            model = build_model(cfg["model"], cfg["model_config"], context, cfg["sample"])
            saved = safe_load_checkpoint(run / "checkpoints" / "last.pt")["state_dict"]
            model.load_state_dict(saved["model"])
            model.eval()
            label = f"{run} (round {saved['rounds']})"
        along, across = [], []
        for s in range(0, len(windows), 32):
            b = collate_windows(val_ws, windows[s : s + 32])
            mean = model.predict(b).mean
            ok = b.fut_valid[:, -1] & b.focal & b.hist_valid[:, -2]
            heading = b.hist[:, -1] - b.hist[:, -2]
            heading = heading / heading.norm(dim=-1, keepdim=True).clamp_min(1e-6)
            err = mean[:, -1] - b.fut[:, -1]
            along.append((err * heading).sum(-1)[ok])
            across.append((err[:, 0] * heading[:, 1] - err[:, 1] * heading[:, 0])[ok])
        a, c = torch.cat(along), torch.cat(across)
        print(
            f"   {label}: along mean {a.mean():+.2f} rms {a.pow(2).mean().sqrt():.2f}; "
            f"across mean {c.mean():+.2f} rms {c.pow(2).mean().sqrt():.2f} ({len(a)} rows)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", required=True, type=Path)
    ap.add_argument("--runs", nargs="*", default=[], type=Path)
    args = ap.parse_args()
    torch.set_num_threads(1)
    info = get_dataset("synthetic")
    train_ws = info.load(args.data_dir, "all", "train")
    cfg = EnvConfig()
    expert_actions(train_ws, cfg)
    fixed_policy_endings(train_ws, cfg)
    if args.runs:
        rollout_errors(args.runs, args.data_dir, info, train_ws)


if __name__ == "__main__":
    main()
