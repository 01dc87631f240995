"""FLOP ceilings on training and evaluation throughput: the most this CPU could reach.

    python benchmarks/perf/roofline.py [--models cs-lstm cf-lstm] [--neighbours 1 5]
        [--threads 2] [--set cs-lstm:train_rows=ego] [--no-measure]

Per model and neighbour count, on the NGSIM-like highway windows of
``benchmarks/perf/train_throughput.py`` (same models, same defaults, same ``--set``):

* ``train MF``: floating-point operations of one training step per sample (forward,
  loss and backward at batch ``--batch-size``; the optimizer's elementwise update is
  not counted), in millions;
* ``eval MF``: the same for one prediction of every row (what evaluation runs);
* ``ceil/s``: samples per second if every counted operation ran at this CPU's best
  measured matrix-multiply rate (printed first): ``rate / FLOPs per sample``.  Nothing
  real gets there: elementwise work, memory traffic and Python are left out, and small
  matrices run below the best rate; a throughput target above the ceiling cannot be met
  on this machine by any implementation of the same network;
* ``hoist/s``: the same ceiling without the FLOPs an LSTM spends re-projecting an input
  that does not change between steps (the decoders read one context vector at every
  step; see :class:`RepeatedInputs`): the bound for an implementation that computes
  that projection once;
* ``loop/s``, ``eval/s``: the rates measured as ``train_throughput.py`` measures them
  (bare training loop; gather + ``predict`` at the best of ``--eval-batch-sizes``), and
  ``% ceil``, the share of the ceiling they reach;
* where the forward FLOPs go, per top-level module (the forward pass is attributed
  exactly; the backward, about twice the forward, is left out of the split).

FLOPs are counted by :class:`torch.utils.flop_counter.FlopCounterMode` (matrix
multiplies and convolutions, two per multiply-add) with oneDNN switched off while
counting: oneDNN's fused ``nn.LSTM`` is invisible to the counter, while ATen's own LSTM
runs as matrix multiplies it sees (same arithmetic).  The rate is the best of
``torch.mm`` over a few shapes, those of the models' LSTM steps and a large square one,
in float32, and in bfloat16 when a model is run with ``precision=bf16``.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

import cftraj.bench.throughput as tt
from cftraj.data.batch import SceneBatch, collate_windows
from cftraj.data.windows import WindowSet
from cftraj.models.learned import LearnedModel
from cftraj.train.adversarial import adversarial_optimizers, adversarial_step

#: (rows, inner, out) of the matrix multiplies timed: an LSTM step's input and
#: recurrent projections at batch 128 (decoder 128 wide, encoders 64 and 128 wide) and
#: a large square one, the CPU's best case.
GEMM_SHAPES = [(128, 112, 512), (128, 128, 512), (256, 96, 256), (256, 160, 512), (1024,) * 3]


def gemm_rates(
    dtype: torch.dtype, seconds: float = 0.3, rounds: int = 3
) -> dict[tuple[int, ...], float]:
    """{(m, k, n): FLOP/s} of ``torch.mm`` of (m, k) by (k, n) matrices in ``dtype``, the
    best of ``rounds`` rounds of ``seconds`` each (a ceiling wants the best case, and a
    shared machine's rate dips while other jobs run)."""
    rates: dict[tuple[int, ...], float] = {}
    for _ in range(rounds):
        for m, k, n in GEMM_SHAPES:
            a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
            for _ in range(10):
                torch.mm(a, b)
            reps, t0 = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - t0) < seconds:
                for _ in range(20):
                    torch.mm(a, b)
                reps += 20
            rate = 2 * m * k * n * reps / elapsed
            rates[(m, k, n)] = max(rate, rates.get((m, k, n), 0.0))
    return rates


def count_flops(fn, root: str | None = None) -> tuple[int, dict[str, int]]:  # type: ignore[no-untyped-def]
    """(total FLOPs of ``fn()``, {part: FLOPs}), the parts being the direct children of
    the module class ``root`` (``"CSLSTM.decoder"`` → ``decoder``) and any other module
    tree it calls (the frozen teacher's, under their class names); empty if no ``root``."""
    with warnings.catch_warnings():
        # mkldnn.flags() also sets a TF32 switch and warns that it is for Intel GPUs.
        warnings.filterwarnings("ignore", message="TF32 acceleration")
        with (
            torch.backends.mkldnn.flags(enabled=False),
            FlopCounterMode(display=False, depth=2) as fc,
        ):
            fn()
    parts: dict[str, int] = {}
    if root is not None:
        for name, ops in fc.get_flop_counts().items():
            head, _, child = name.partition(".")
            if head == root and child and "." not in child:
                parts[child] = sum(ops.values())
            elif head not in (root, "Global") and not child:
                parts[head] = sum(ops.values())
    return fc.get_total_flops(), parts


class RepeatedInputs:
    """Counts the FLOPs an ``nn.LSTM`` spends re-projecting an input that is the same at
    every step (a decoder fed one context vector): ``2 * 4H * I * (T - 1)`` per row, what
    an LSTM computing ``W_ih x`` once per sequence would save in its forward pass (three
    times that in a training step: the forward, the input's gradient and the weight's)."""

    def __init__(self, model: torch.nn.Module) -> None:
        self.flops = 0
        self.handles = [
            m.register_forward_pre_hook(self._hook)
            for m in model.modules()
            if isinstance(m, torch.nn.LSTM) and m.batch_first
        ]

    def _hook(self, module: torch.nn.LSTM, args: tuple) -> None:  # type: ignore[type-arg]
        x = args[0]
        if isinstance(x, torch.Tensor) and x.dim() == 3 and torch.equal(x, x[:, :1].expand_as(x)):
            rows, steps, width = x.shape
            self.flops += 2 * 4 * module.hidden_size * width * (steps - 1) * rows

    def close(self) -> None:
        for h in self.handles:
            h.remove()


def train_step(model: LearnedModel, batch: SceneBatch) -> None:
    """Forward, loss and backward of one batch, as the training loop runs them."""
    model.train()
    if model.adversarial:
        opts = adversarial_optimizers(model, 1e-3)  # type: ignore[arg-type]
        adversarial_step(model, batch, opts, lambda loss: loss.backward())  # type: ignore[arg-type]
        return
    model.loss(batch, model(batch))["loss"].backward()


def forward(model: LearnedModel, batch: SceneBatch) -> None:
    """The forward pass of a training step, its loss included (CF-LSTM's teacher runs
    there); a GAN's generator pass only."""
    out = model(batch)
    if not model.adversarial:
        model.loss(batch, out)


def model_row(
    name: str, overrides: dict[str, Any], ws: WindowSet, rate: float, args: argparse.Namespace
) -> str:
    """The table's columns after ``nb`` and ``rows`` for one model (see the docstring)."""
    batch = collate_windows(ws, np.arange(args.batch_size))
    model = tt.make_model(name, overrides)
    train_f, _ = count_flops(lambda: train_step(model, batch))
    model.train()
    repeated = RepeatedInputs(model)
    with torch.no_grad():
        fwd_f, parts = count_flops(lambda: forward(model, batch), type(model).__name__)
    train_rep, repeated.flops = 3 * repeated.flops, 0
    model.eval()
    with torch.no_grad():
        eval_f, _ = count_flops(lambda: model.predict(batch))  # type: ignore[attr-defined]
    eval_rep = repeated.flops
    repeated.close()
    n = args.batch_size
    ceil_train, ceil_eval = rate * n / train_f, rate * n / eval_f
    hoist_train, hoist_eval = rate * n / (train_f - train_rep), rate * n / (eval_f - eval_rep)
    if args.no_measure:
        loop = ev = float("nan")
    else:
        model = tt.make_model(name, overrides)
        loop = tt.train_loop(model, ws, n, args.warmup, args.steps)[0]
        evals = tt.evaluate_rate(model, ws, args.eval_batch_sizes, args.eval_windows)
        ev = max(r[0] for r in evals.values())
    split = ", ".join(
        f"{part} {100 * f / fwd_f:.0f}%" for part, f in sorted(parts.items(), key=lambda x: -x[1])
    )
    return (
        f"{train_f / n / 1e6:9.2f} {ceil_train:7.0f} {hoist_train:7.0f} {loop:7.0f} "
        f"{100 * loop / ceil_train:6.1f} {eval_f / n / 1e6:8.2f} {ceil_eval:7.0f} "
        f"{hoist_eval:7.0f} {ev:7.0f} {100 * ev / ceil_eval:6.1f}  {split}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tt.add_common_arguments(ap, ["cs-lstm", "cf-lstm"], 2048)
    ap.add_argument("--no-measure", action="store_true", help="count and bound only")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    overrides = tt.model_overrides(args)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}"
    )
    peak = {}
    dtypes = [torch.float32]
    if any(o.get("precision") == "bf16" for o in overrides.values()):
        dtypes.append(torch.bfloat16)
    for dtype in dtypes:
        rates = gemm_rates(dtype)
        peak[dtype] = max(rates.values())
        shown = ", ".join(f"{'x'.join(map(str, s))} {r / 1e9:.0f}" for s, r in rates.items())
        print(
            f"torch.mm {str(dtype).split('.')[-1]} GFLOP/s: {shown}; best {peak[dtype] / 1e9:.0f}"
        )
    print(
        f"{'model':<10} {'nb':>5} {'rows':>5} {'train MF':>9} {'ceil/s':>7} {'hoist/s':>7} "
        f"{'loop/s':>7} {'% ceil':>6} {'eval MF':>8} {'ceil/s':>7} {'hoist/s':>7} {'eval/s':>7} "
        f"{'% ceil':>6}  forward by part"
    )
    n_windows = (args.warmup + args.steps + 1) * args.batch_size
    for mean_nb in args.neighbours:
        ws = tt.highway_windows(max(n_windows, args.eval_windows), mean_nb)
        nb = float(np.diff(ws.window_ptr).mean() - 1)
        rows = collate_windows(ws, np.arange(args.batch_size)).num_rows / args.batch_size
        for name in args.models:
            precision = overrides[name].get("precision")
            rate = peak[torch.bfloat16 if precision == "bf16" else torch.float32]
            print(
                f"{name:<10} {nb:5.2f} {rows:5.2f} "
                + model_row(name, overrides[name], ws, rate, args),
                flush=True,
            )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
