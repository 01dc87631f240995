"""Step budgets, learning-rate schedules, a plateau stopping rule and the wall clock of
a run.

A schedule is a factor on the configured learning rate, a function of the optimiser
step: a linear warm-up, then a cosine decay to ``min_lr_ratio`` at the last step of the
budget (``cosine``), or a constant rate that is cut by ``plateau_factor`` whenever the
monitored validation metric has not improved for ``plateau_patience`` validations
(``plateau``), or no schedule at all (``constant``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

import lightning.pytorch as pl
import torch
from torch import Tensor

if TYPE_CHECKING:
    from cftraj.train.config import TrainConfig

__all__ = [
    "LastThirdStop",
    "PlateauDecay",
    "ScheduleKind",
    "WallClock",
    "cosine_factor",
    "last_third_improvement",
    "lambda_schedule",
    "step_budget",
    "warmed_ema",
    "warmup_factor",
]

ScheduleKind = Literal["cosine", "plateau", "constant"]


def step_budget(tc: TrainConfig, n_windows: int, world: int = 1) -> int:
    """Optimiser steps the budget allows: the fewer of ``max_steps`` and ``max_epochs``
    passes of ``n_windows`` shared out over ``world`` processes, in batches of
    ``batch_size`` (``limit_train_batches`` as Lightning applies it: a fraction or a
    count).  The time budget cannot be known in steps; the cosine ignores it."""
    per_epoch = math.ceil((n_windows // world) / tc.batch_size)
    limit = tc.limit_train_batches
    if isinstance(limit, float) and limit <= 1.0:
        per_epoch = int(per_epoch * limit)
    else:
        per_epoch = min(per_epoch, int(limit))
    epochs = max(1, tc.max_epochs * per_epoch)
    return epochs if tc.max_steps <= 0 else min(epochs, tc.max_steps)


def warmup_factor(step: int, warmup_steps: int) -> float:
    """``(step + 1) / warmup_steps`` during the warm-up, then 1."""
    if warmup_steps <= 0 or step >= warmup_steps:
        return 1.0
    return (step + 1) / warmup_steps


def cosine_factor(step: int, total_steps: int, warmup_steps: int, min_ratio: float) -> float:
    """Factor on the learning rate at optimiser step ``step`` (0-based) of a run of
    ``total_steps``: linear warm-up over ``warmup_steps``, then half a cosine from 1 to
    ``min_ratio``, reached at the last step and held after it."""
    if step < warmup_steps:
        return warmup_factor(step, warmup_steps)
    span = max(1, total_steps - 1 - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / span)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


class PlateauDecay(pl.Callback):
    """Cuts :attr:`scale` by ``factor`` after ``patience`` validations without a new
    best of ``monitor`` (lower is better); the ``plateau`` schedule multiplies the
    learning rate by it.  Its count and scale are saved in checkpoints, so a resumed
    run continues the same schedule."""

    def __init__(self, monitor: str, factor: float, patience: int) -> None:
        self.monitor, self.factor, self.patience = monitor, factor, patience
        self.best = math.inf
        self.bad = 0
        self.scale = 1.0

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        value = trainer.callback_metrics.get(self.monitor)
        if value is None:
            return
        value = float(value)
        if value < self.best:
            self.best, self.bad = value, 0
            return
        self.bad += 1
        if self.bad >= self.patience:
            self.bad = 0
            self.scale *= self.factor

    def state_dict(self) -> dict[str, Any]:
        return {"monitor": self.monitor, "best": self.best, "bad": self.bad, "scale": self.scale}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.scale = float(state_dict["scale"])
        if state_dict.get("monitor", self.monitor) != self.monitor:
            return  # resumed with another metric: its count starts again
        self.best = float(state_dict["best"])
        self.bad = int(state_dict["bad"])


class WallClock(pl.Callback):
    """Logs ``time_s``, the seconds of training so far (resumed runs included: the
    count is saved in checkpoints), with every logged training step and validation."""

    def __init__(self) -> None:
        self.offset = 0.0
        self._start: float | None = None

    def elapsed(self) -> float:
        return self.offset + (0.0 if self._start is None else time.perf_counter() - self._start)

    def on_train_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self._start = time.perf_counter()

    def on_train_batch_end(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, *args: Any, **kwargs: Any
    ) -> None:
        if (trainer.global_step % trainer.log_every_n_steps) == 0:
            pl_module.log("time_s", self.elapsed(), on_step=True, on_epoch=False)

    def on_validation_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if not trainer.sanity_checking:
            pl_module.log("val_time_s", self.elapsed())

    def state_dict(self) -> dict[str, Any]:
        return {"elapsed": self.elapsed()}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.offset = float(state_dict["elapsed"])


def lambda_schedule(
    optimizer: torch.optim.Optimizer,
    kind: ScheduleKind,
    total_steps: int,
    warmup_steps: int,
    min_ratio: float,
    plateau: PlateauDecay | None = None,
) -> torch.optim.lr_scheduler.LambdaLR:
    """The per-step scheduler of ``kind``: cosine with warm-up; warm-up, then the cuts
    of ``plateau``; or warm-up alone (``constant``)."""
    if kind == "cosine":
        return torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda s: cosine_factor(s, total_steps, warmup_steps, min_ratio)
        )
    if kind == "plateau":
        if plateau is None:
            raise ValueError("the plateau schedule needs its PlateauDecay callback")
        return torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda s: warmup_factor(s, warmup_steps) * plateau.scale
        )
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: warmup_factor(s, warmup_steps))


def last_third_improvement(values: list[float]) -> float | None:
    """Relative improvement of the best of ``values`` (lower is better) made over their
    last third: ``(best before - best overall) / |best before|``; None with fewer than
    three values, or no value before the last third."""
    n = len(values)
    cut = n - n // 3
    if n < 3 or cut < 1 or cut == n:
        return None
    before = min(values[:cut])
    best = min(before, min(values[cut:]))
    return (before - best) / max(abs(before), 1e-12)


class LastThirdStop(pl.Callback):
    """Stops training once the monitored validation metric improved by less than
    ``rel`` (relative) over the last third of the validations so far, after at least
    ``min_validations``: the run has plateaued.  Validations are saved in checkpoints."""

    def __init__(self, monitor: str, rel: float = 0.01, min_validations: int = 6) -> None:
        self.monitor, self.rel, self.min_validations = monitor, rel, min_validations
        self.values: list[float] = []

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        value = trainer.callback_metrics.get(self.monitor)
        if value is None:
            return
        self.values.append(float(value))
        gain = last_third_improvement(self.values)
        if len(self.values) >= self.min_validations and gain is not None and gain < self.rel:
            trainer.should_stop = True

    def state_dict(self) -> dict[str, Any]:
        return {"monitor": self.monitor, "values": list(self.values)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        # A run resumed with another metric collects that metric's validations afresh.
        if state_dict.get("monitor", self.monitor) == self.monitor:
            self.values = [float(v) for v in state_dict["values"]]


def warmed_ema(decay: float) -> Callable[[Tensor, Tensor, Tensor], Tensor]:
    """The averaging step of an exponential moving average whose decay warms up:
    ``min(decay, (1 + n) / (10 + n))`` after ``n`` averaged steps, so a short run's
    average is not mostly its initial weights (a fixed 0.998 would still give them 79 %
    of the weight after 120 steps)."""

    def average(averaged: Tensor, current: Tensor, num_averaged: Tensor) -> Tensor:
        n = float(num_averaged)
        d = min(decay, (1.0 + n) / (10.0 + n))
        return averaged + (current - averaged) * (1.0 - d)

    return average
