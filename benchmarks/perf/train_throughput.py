"""Training and evaluation throughput of the learned models on NGSIM-like windows (CPU).

    python benchmarks/perf/train_throughput.py [--models cs-lstm s-lstm s-gan vae v-lstm]
        [--neighbours 1 5] [--steps 30] [--threads 2]
        [--set cs-lstm:train_rows=ego] [--eval-batch-sizes 128 512 2048]

A *sample* is one window: a focal ego and its neighbours.  Windows are synthesised
(no NGSIM needed): 16 observed and 25 future points at 5 Hz of vehicles in three
lanes, the ego first, each neighbour in its own cell of the 13 x 3 lane grid
(``extras["grid_cell"] = lat * 13 + lon``, lon 0 farthest back, lat 0 farthest
right, the ego's own cell 19 excluded), the number of neighbours Poisson-distributed
around ``--neighbours`` (the measured mean is printed).  Models use their packaged
defaults (``cftraj/configs/MODEL.yaml``) on the lane grid, without rotation
augmentation (a highway has a fixed road frame), plus any ``--set MODEL:KEY=VALUE``.

Reported per model and neighbour count:

* ``train/s``: samples per second of training at batch 128 through the real trainer
  (:class:`cftraj.train.module.LitModel` in a Lightning ``Trainer``, as ``cftraj
  train`` runs it, with its ``DataLoader``), after ``--warmup`` steps;
  ``load %``: the share of that time spent gathering batches in the loader;
* ``loop/s``: the same steps in a bare PyTorch loop (gather, forward, loss, backward,
  clipping, Adam), so the trainer's own overhead is visible;
* ``eval/s``: prediction samples per second (gather + ``predict``, every row of every
  window predicted, as evaluation needs) at the best of ``--eval-batch-sizes``;
* ``teacher %``, ``bound %`` (CF-LSTM): shares of the bare loop's time spent in the
  frozen teacher's batched Q(o) (graphs, GCN encoder, mixture) and in the forward pass
  of the KL upper bound (its backward is part of the rest).  The teacher is built with
  its packaged defaults and random weights: its cost does not depend on training;
* ``cpu/s``: the same per CPU second of this process (``time.process_time``).  On a
  machine shared with other jobs the wall-clock rates swing with their load, while
  with ``--threads 1`` this one approximates the rate of one uncontended core.

The load average is printed before and after: wall-clock rates are only comparable
between runs on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import logging
import os

import numpy as np
import torch

from cftraj.bench.throughput import (
    add_common_arguments,
    evaluate_rate,
    highway_windows,
    make_model,
    model_overrides,
    train_loop,
    train_trainer,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_common_arguments(ap, ["cs-lstm", "cf-lstm", "v-lstm", "s-lstm", "s-gan", "vae"], 4096)
    ap.add_argument("--no-trainer", action="store_true", help="skip the Lightning measurement")
    args = ap.parse_args()
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if args.threads:
        torch.set_num_threads(args.threads)
    per_model = model_overrides(args)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}"
    )
    header = f"{'model':<10} {'nb':>5} {'train/s':>8} {'load %':>7} {'loop/s':>8} {'cpu/s':>8}"
    print(header + f" {'load %':>7} {'eval/s':>8} {'cpu/s':>8} {'at batch':>8}")
    n_windows = (args.warmup + args.steps + 1) * args.batch_size
    for mean_nb in args.neighbours:
        ws = highway_windows(max(n_windows, args.eval_windows), mean_nb)
        nb = float(np.diff(ws.window_ptr).mean() - 1)
        for name in args.models:
            overrides = per_model[name]
            model = make_model(name, overrides)
            if args.no_trainer:
                tr, tr_load = float("nan"), float("nan")
            else:
                tr, tr_load = train_trainer(model, ws, args.batch_size, args.warmup, args.steps)
            model = make_model(name, overrides)
            lp, lp_cpu, lp_load, shares = train_loop(
                model, ws, args.batch_size, args.warmup, args.steps
            )
            rates = evaluate_rate(model, ws, args.eval_batch_sizes, args.eval_windows)
            best = max(rates, key=lambda size: rates[size][0])
            print(
                f"{name:<10} {nb:5.2f} {tr:8.0f} {100 * tr_load:7.1f} {lp:8.0f} {lp_cpu:8.0f} "
                f"{100 * lp_load:7.1f} {rates[best][0]:8.0f} {rates[best][1]:8.0f} {best:8d}"
                + "".join(f" {k} {100 * v:.1f}%" for k, v in shares.items()),
                flush=True,
            )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
