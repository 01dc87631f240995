"""What the throughput benchmarks share (``benchmarks/perf/train_throughput.py``,
``roofline.py``): NGSIM-like synthetic windows on the 13 x 3 lane grid, a model built from
its packaged defaults, and the timed training and evaluation loops.
"""

from __future__ import annotations

import argparse
import time
import warnings
from typing import Any

import numpy as np
import torch

from cftraj.config import parse_overrides
from cftraj.data.batch import SceneBatch, WindowDataset, collate_windows, identity_collate
from cftraj.data.grid import GridSpec
from cftraj.data.windows import WindowSet, WindowSpec
from cftraj.models import build_model
from cftraj.models.learned import LearnedModel, ModelContext
from cftraj.train.adversarial import adversarial_optimizers, adversarial_step
from cftraj.train.config import default_config

#: NGSIM at 5 Hz: 3 s observed (16 points with the current one), 5 s predicted.
SPEC = WindowSpec(dt=0.2, n_hist=16, n_fut=25, min_focal=0)
LANE_WIDTH_M = 3.7
CELL_LENGTH_M = 15 * 0.3048
N_LON, N_LAT = 13, 3
EGO_CELL = 1 * N_LON + 6


def highway_windows(n_windows: int, mean_neighbours: float, seed: int = 0) -> WindowSet:
    """``n_windows`` ego-centric highway windows (see the module docstring).

    Vehicles drive along +y at 5..25 m/s with small accelerations and lateral noise;
    lanes are ``LANE_WIDTH_M`` apart, lat 0 (rightmost) at the largest x.
    """
    rng = np.random.default_rng(seed)
    n_nb = np.minimum(rng.poisson(mean_neighbours, n_windows), N_LON * N_LAT - 1)
    counts = n_nb + 1
    ptr = np.zeros(n_windows + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    m = int(ptr[-1])
    window = np.repeat(np.arange(n_windows), counts)
    ego = np.zeros(m, dtype=bool)
    ego[ptr[:-1]] = True
    # Distinct cells per window: rank random keys within each window, skip the ego's.
    free = np.array([c for c in range(N_LON * N_LAT) if c != EGO_CELL])
    keys = rng.random((n_windows, len(free))).argsort(axis=1)
    slot = np.arange(m) - ptr[window] - 1  # 0.. for neighbours, -1 for the ego
    cell = np.where(ego, -1, free[keys[window, np.maximum(slot, 0)]]).astype(np.int8)
    lat = np.where(ego, 1, cell // N_LON)
    lon = np.where(ego, 6, cell % N_LON)
    length = SPEC.length
    t = (np.arange(length) - (SPEC.n_hist - 1)) * SPEC.dt
    x0 = rng.uniform(0, 20, n_windows)[window] + (1 - lat) * LANE_WIDTH_M
    y0 = rng.uniform(0, 500, n_windows)[window] + (lon - 6) * CELL_LENGTH_M
    speed = rng.uniform(5, 25, m)[:, None]
    accel = rng.normal(0, 0.5, m)[:, None]
    x = x0[:, None] + rng.normal(0, 0.05, (m, length))
    y = y0[:, None] + speed * t + 0.5 * accel * t**2
    pos = np.stack([x, y], axis=-1).astype(np.float32)
    vel = np.gradient(pos, SPEC.dt, axis=1).astype(np.float32)
    return WindowSet(
        pos=pos,
        vel=vel,
        valid=np.ones((m, length), dtype=bool),
        focal=ego,
        agent_index=np.arange(m),
        agent_id=np.arange(m),
        agent_type=np.zeros(m, dtype=np.int8),
        extent=np.tile(np.array([[4.5, 1.8]], dtype=np.float32), (m, 1)),
        window_ptr=ptr,
        scene_index=np.zeros(n_windows, dtype=np.int64),
        t_obs_frame=np.arange(n_windows, dtype=np.int64),
        spec=SPEC,
        extras={
            "grid_cell": cell,
            "lat_maneuver": np.where(ego, rng.integers(0, 3, m), -1).astype(np.int8),
            "lon_maneuver": np.where(ego, rng.integers(0, 2, m), -1).astype(np.int8),
        },
    )


class _TimedWindows(WindowDataset):
    """Accumulates the seconds spent gathering batches."""

    def __init__(self, windows: WindowSet) -> None:
        super().__init__(windows)
        self.seconds = 0.0

    def __getitems__(self, indices: list[int]) -> SceneBatch:
        t0 = time.perf_counter()
        batch = super().__getitems__(indices)
        self.seconds += time.perf_counter() - t0
        return batch


def make_model(name: str, overrides: dict[str, Any]) -> LearnedModel:
    cfg = {**default_config(name).get("model", {}), **overrides}
    if "augment_rotation" in cfg:
        cfg["augment_rotation"] = overrides.get("augment_rotation", False)
    context = ModelContext(SPEC, "highway", GridSpec.lane(), pos_scale=10.0)
    torch.manual_seed(0)
    model = build_model(name, cfg, context)
    if getattr(model, "needs_teacher", False):
        teacher = build_model("teacher", default_config("teacher").get("model", {}), context)
        model.attach_teacher(teacher)  # type: ignore[attr-defined]
    return model


class _Stopwatch:
    """Wraps a callable and accumulates the seconds spent in it."""

    def __init__(self, fn: Any) -> None:
        self.fn, self.seconds = fn, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0


def timed_parts(model: LearnedModel) -> dict[str, _Stopwatch]:
    """Stopwatches on CF-LSTM's teacher and bound (none for other models)."""
    teacher = getattr(model, "_teacher", None)
    if teacher is None:
        return {}
    import cftraj.models.cf_lstm as cf

    watches = {"teacher": _Stopwatch(teacher.mixture), "bound": _Stopwatch(cf.gmm_kl_upper_bound)}
    teacher.mixture = watches["teacher"]  # type: ignore[method-assign]
    cf.gmm_kl_upper_bound = watches["bound"]  # type: ignore[assignment]
    return watches


def train_trainer(model: LearnedModel, ws: WindowSet, batch: int, warmup: int, steps: int):
    """(samples/s, loader share) through LitModel + Trainer + DataLoader."""
    import lightning.pytorch as pl

    from cftraj.train.module import LitModel

    data = _TimedWindows(ws)
    loader = torch.utils.data.DataLoader(
        data, batch_size=batch, shuffle=True, collate_fn=identity_collate, drop_last=True
    )
    marks: dict[str, float] = {}

    class Clock(pl.Callback):
        def on_train_batch_start(self, trainer, module, b, batch_idx):  # type: ignore[no-untyped-def]
            if batch_idx == warmup:
                marks["t0"], marks["load0"] = time.perf_counter(), data.seconds

        def on_train_batch_end(self, trainer, module, out, b, batch_idx):  # type: ignore[no-untyped-def]
            marks["t1"], marks["load1"] = time.perf_counter(), data.seconds
            marks["n"] = batch_idx + 1 - warmup

    trainer = pl.Trainer(
        # Batches, not optimizer steps: a GAN steps two optimizers per batch.
        max_epochs=1,
        limit_train_batches=warmup + steps,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        deterministic=True,
        gradient_clip_val=None if model.adversarial else 10.0,
        callbacks=[Clock()],
        num_sanity_val_steps=0,
        limit_val_batches=0,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer.fit(LitModel(model, lr=1e-3), train_dataloaders=loader)
    # The first measured batch was gathered before its batch-start hook.
    seconds = marks["t1"] - marks["t0"]
    load = marks["load1"] - marks["load0"]
    return marks["n"] * batch / seconds, load / seconds


def train_loop(model: LearnedModel, ws: WindowSet, batch: int, warmup: int, steps: int):
    """(samples/s, samples per CPU second of this process, loader share, {part: share})
    of a bare PyTorch training loop."""
    model.train()
    watches = timed_parts(model)
    rng = np.random.default_rng(0)
    if model.adversarial:
        opts = adversarial_optimizers(model, 1e-3)  # type: ignore[arg-type]
    else:
        opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    load = 0.0
    for i in range(warmup + steps):
        if i == warmup:
            t0, c0, load = time.perf_counter(), time.process_time(), 0.0
            for w in watches.values():
                w.seconds = 0.0
        ta = time.perf_counter()
        b = collate_windows(ws, rng.choice(ws.num_windows, batch, replace=False))
        load += time.perf_counter() - ta
        if model.adversarial:
            adversarial_step(model, b, opts, lambda loss: loss.backward())  # type: ignore[arg-type]
            continue
        loss = model.loss(b, model(b))["loss"]
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    if watches:
        import cftraj.models.cf_lstm as cf

        cf.gmm_kl_upper_bound = watches["bound"].fn  # type: ignore[assignment]
    shares = {k: w.seconds / seconds for k, w in watches.items()}
    return steps * batch / seconds, steps * batch / cpu, load / seconds, shares


@torch.no_grad()
def evaluate_rate(model: LearnedModel, ws: WindowSet, sizes: list[int], windows: int):
    """{batch size: (samples/s, samples per CPU second)} of gather + predict over
    ``windows`` windows."""
    model.eval()
    rates = {}
    for size in sizes:
        for rep in range(2):  # the first pass warms oneDNN up for this shape
            t0, c0 = time.perf_counter(), time.process_time()
            for start in range(0, windows, size):
                b = collate_windows(ws, np.arange(start, min(start + size, windows)))
                model.predict(b)  # type: ignore[attr-defined]
            if rep:
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                rates[size] = (windows / wall, windows / cpu)
    return rates


def add_common_arguments(ap: argparse.ArgumentParser, models: list[str], eval_windows: int) -> None:
    """The options this benchmark shares with ``roofline.py``."""
    ap.add_argument("--models", nargs="+", default=models)
    ap.add_argument("--neighbours", nargs="+", type=float, default=[1.0, 5.0])
    ap.add_argument("--batch-size", type=int, default=128)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--eval-batch-sizes", nargs="+", type=int, default=[128, 512, 2048])
    ap.add_argument("--eval-windows", type=int, default=eval_windows)
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    ap.add_argument(
        "--set", action="append", default=[], metavar="MODEL:KEY=VALUE", help="model config"
    )


def model_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """{model: its ``model:`` overrides} from the ``--set MODEL:KEY=VALUE`` options."""
    per_model: dict[str, list[str]] = {}
    for item in args.set:
        name, _, kv = item.partition(":")
        per_model.setdefault(name, []).append(f"model.{kv}")
    return {name: parse_overrides(per_model.get(name, [])).get("model", {}) for name in args.models}
