"""The training config schema: the optimisation settings, the packaged defaults, and
the merging of defaults, a user's file and ``--set`` overrides into one checked config.

A training config has three sections: ``model:`` (the model's hyperparameters, its
config dataclass), ``sample:`` (how it samples at prediction time,
:class:`~cftraj.sampling.SamplingConfig`) and ``train:`` (:class:`TrainConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from cftraj.config import ConfigError, from_dict, load_yaml, merge, to_dict
from cftraj.sampling import split_old_keys
from cftraj.train.schedule import ScheduleKind

__all__ = [
    "SECTIONS",
    "TrainConfig",
    "default_config",
    "effective_config",
    "parse_duration",
    "with_sample_section",
]


@dataclass
class TrainConfig:
    """Optimisation settings shared by all models (per-model defaults in configs/*.yaml).

    Attributes:
        max_epochs: epoch budget (passes over the training windows).
        max_steps: optimiser-step budget, ``-1`` for none; training stops at whichever
            budget (epochs, steps, time) runs out first.
        max_time: wall-clock budget, Lightning's ``DD:HH:MM:SS`` (or seconds), or None.
        val_every_steps: validate every this many training batches, across epoch
            boundaries; None validates once per epoch.
        batch_size: windows per batch.
        lr: peak learning rate of Adam.
        weight_decay: Adam's L2 penalty.
        monitor: the validation metric (without ``val_``: ``ade``, ``nll``, ``loss``, ...)
            that keeps the best checkpoint and stops the run; None: the model's own
            (its class's ``monitor``).
        patience: validations without a new best of the monitored metric before
            training stops early.
        stop: ``patience`` (the rule above) or ``last-third``: stop once the monitored
            metric has improved by less than ``stop_rel`` over the last third of the
            validations so far (the convergence study's plateau), patience still
            applying.
        stop_rel: relative improvement of the ``last-third`` rule.
        seed: seed of the weights, the batch order and the models' noise.
        grad_clip: gradient-norm clip (not for adversarial models, which clip their own).
        limit_train_batches, limit_val_batches: Lightning's fractions (or counts) of
            the batches used per epoch.
        num_workers: data-loader processes.
        schedule: ``cosine`` (warm-up, then a cosine decay to ``min_lr_ratio`` over the
            step budget: ``max_steps``, else ``max_epochs`` of batches, or over
            ``cosine_steps``), ``plateau``
            (warm-up, then the rate times ``plateau_factor`` after every
            ``plateau_patience`` validations without improvement) or ``constant``
            (warm-up only).
        warmup_steps: optimiser steps of linear warm-up from ``lr / warmup_steps``, at
            most a tenth of the step budget (a short run is not all warm-up).
        min_lr_ratio: the cosine's final rate, as a fraction of ``lr``.
        cosine_steps: the cosine's length in optimiser steps; None: the step budget.
            A budget longer than it holds the final rate after it: the run anneals,
            then trains on at ``min_lr_ratio`` until its stopping rule (or budget) ends
            it, so a run can be annealed and still be stopped by the ``last-third``
            rule once its curve is flat.
        plateau_factor, plateau_patience: the plateau schedule's cut and its patience
            (validations).
        ema_decay: keep an exponential moving average of the weights with this decay
            per optimiser step (0: none), warmed up over the first steps
            (:func:`~cftraj.train.schedule.warmed_ema`).  Validation, the checkpoints and
            the exported weights are the average's (Lightning's ``WeightAveraging``): it
            smooths away the noise the last steps leave in the weights.
    """

    max_epochs: int = 20
    max_steps: int = -1
    max_time: str | float | None = None
    monitor: str | None = None
    val_every_steps: int | None = None
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    patience: int = 5
    stop: Literal["patience", "last-third"] = "patience"
    stop_rel: float = 0.01
    seed: int = 0
    grad_clip: float = 10.0
    limit_train_batches: float = 1.0
    limit_val_batches: float = 1.0
    num_workers: int = 0
    schedule: ScheduleKind = "cosine"
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05
    cosine_steps: int | None = None
    plateau_factor: float = 0.5
    plateau_patience: int = 3
    ema_decay: float = 0.0

    def __post_init__(self) -> None:
        if self.max_epochs < 1 or self.batch_size < 1 or not self.lr > 0:
            raise ValueError("max_epochs and batch_size must be >= 1 and lr > 0")
        if self.max_steps != -1 and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 (or -1 for none), got {self.max_steps}")
        if self.val_every_steps is not None and self.val_every_steps < 1:
            raise ValueError(f"val_every_steps must be >= 1, got {self.val_every_steps}")
        if self.patience < 1:
            raise ValueError(f"patience must be >= 1 validation, got {self.patience}")
        if not 0 < self.limit_train_batches < math.inf:
            raise ValueError(
                "limit_train_batches must be above 0 (a fraction <= 1 of the batches, or a "
                f"number of them), got {self.limit_train_batches}: 0 would train nothing"
            )
        if self.warmup_steps < 0 or not 0 < self.min_lr_ratio <= 1:
            raise ValueError("warmup_steps must be >= 0 and min_lr_ratio in (0, 1]")
        if self.cosine_steps is not None and self.cosine_steps < 1:
            raise ValueError(f"cosine_steps must be >= 1 (or None), got {self.cosine_steps}")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if not 0 < self.stop_rel < 1:
            raise ValueError(f"stop_rel must be in (0, 1), got {self.stop_rel}")
        if not 0 < self.plateau_factor < 1 or self.plateau_patience < 1:
            raise ValueError("plateau_factor must be in (0, 1) and plateau_patience >= 1")
        if self.max_time is not None:
            parse_duration(self.max_time)

    @property
    def max_time_s(self) -> float | None:
        """``max_time`` in seconds (None: no time budget)."""
        return None if self.max_time is None else parse_duration(self.max_time)


def parse_duration(text: str | float) -> float:
    """Seconds of Lightning's ``DD:HH:MM:SS`` (also ``HH:MM:SS``, ``MM:SS``) or of a
    plain number of seconds.

    Raises:
        ValueError: anything else, or a duration that is not positive.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        seconds = float(text)
    else:
        parts = str(text).strip().split(":")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"max_time {text!r} is not DD:HH:MM:SS or seconds") from None
        if len(values) > 4 or any(v < 0 for v in values):
            raise ValueError(f"max_time {text!r} is not DD:HH:MM:SS or seconds")
        seconds = 0.0
        for v, unit in zip(reversed(values), (1, 60, 3600, 86400), strict=False):
            seconds += v * unit
    if not math.isfinite(seconds) or seconds <= 0:
        raise ValueError(f"max_time must be a positive duration, got {text!r}")
    return seconds


#: The sections of a training config: the model's hyperparameters, how it samples at
#: prediction time (:class:`~cftraj.sampling.SamplingConfig`), the optimisation.
SECTIONS = ("model", "sample", "train")


def default_config(model: str) -> dict[str, Any]:
    """The packaged defaults ``cftraj/configs/<model>.yaml`` (``model:``, ``sample:``
    and ``train:``)."""
    path = resources.files("cftraj") / "configs" / f"{model}.yaml"
    if not path.is_file():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    unknown = set(data) - set(SECTIONS)
    if unknown:
        raise ConfigError(f"{path}: unknown sections {sorted(unknown)}")
    return data


def with_sample_section(cfg: dict[str, Any]) -> dict[str, Any]:
    """A config's sample settings in its ``sample:`` section: those a ``model:``
    section holds under their old names (``eval_samples``, ``joint_*``...,
    :func:`~cftraj.sampling.split_old_keys`) move there, ``sample:`` winning."""
    model, old = split_old_keys(cfg.get("model") or {})
    if not old:
        return cfg
    return {**cfg, "model": model, "sample": {**old, **(cfg.get("sample") or {})}}


def effective_config(
    model: str,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Defaults, then the user's YAML file, then ``--set`` overrides; strictly checked
    (the sample settings where the model is built)."""
    cfg = default_config(model)
    if config_file is not None:
        user = load_yaml(config_file)
        unknown = set(user) - set(SECTIONS)
        if unknown:
            raise ConfigError(
                f"{config_file}: unknown sections {sorted(unknown)} (use model:, sample:, train:)"
            )
        cfg = merge(cfg, with_sample_section(user))
    for key, value in (overrides or {}).items():
        if key not in SECTIONS:
            raise ConfigError(f"--set {key}=...: keys start with model., sample. or train.")
        cfg = merge(cfg, with_sample_section({key: value}))
    train = from_dict(TrainConfig, cfg.get("train", {}), where="train")
    return {
        "model": dict(cfg.get("model", {})),
        "sample": dict(cfg.get("sample", {})),
        "train": to_dict(train),
    }
