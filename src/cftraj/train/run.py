"""``cftraj train``: one trainer for every model, resumable, with the effective config saved.

A run folder holds::

    config.yaml          the effective configuration (defaults + file + --set overrides):
                         model, dataset, split, data_dir, teacher, model_config, sample,
                         train
    run.json             versions, seed, data fingerprint, best validation loss
    checkpoints/         Lightning checkpoints (last.ckpt to resume, best.ckpt)
    logs/version_N/      metrics.csv: losses and validation metrics (one folder per attempt)
    model.safetensors    the best weights, with model.json: what `evaluate` loads

``model.safetensors`` is written last, so its presence means the run finished.
Running the same command again on an unfinished folder resumes from ``last.ckpt``
(optimizer, epoch, RNG and loader state); on a finished one it does nothing.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import threading
import warnings
from dataclasses import dataclass
from datetime import timedelta
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from cftraj.config import ConfigError, from_dict, load_yaml, merge, to_dict
from cftraj.data.registry import get_dataset
from cftraj.errors import CftrajError
from cftraj.io import (
    atomic_path,
    check_writable,
    folder_lock,
    remove_stale_temporaries,
    write_json_atomic,
)
from cftraj.models import build_model, load_model, model_class
from cftraj.models.learned import WEIGHTS_FILE, LearnedModel, ModelContext, save_model
from cftraj.provenance import fingerprint, versions
from cftraj.sampling import split_old_keys
from cftraj.train.common import safe_load_checkpoint
from cftraj.train.schedule import ScheduleKind

#: Lightning warnings that say nothing actionable about our setup.
_QUIET = (
    ".*smaller than the logging interval.*",
    ".*overridden `transfer_batch_to_device`.*",
    ".*does not have many workers.*",
    ".*isinstance\\(treespec, LeafSpec\\).*",
    # A resumed run's checkpoint folder holds its checkpoints, on purpose.
    ".*Checkpoint directory .* exists and is not empty.*",
)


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


#: Disk estimate of one run folder (best and last checkpoints with optimizer state,
#: exported weights, logs) for the packaged model sizes, with a margin.
RUN_DIR_BYTES = 50_000_000


def train(
    model_name: str,
    dataset: str,
    data_dir: str | Path,
    out: str | Path,
    *,
    split: str | None = None,
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    teacher: str | Path | None = None,
    accelerator: str = "cpu",
    devices: int | str = 1,
    strategy: str = "auto",
    num_nodes: int = 1,
    progress: bool = True,
) -> Path:
    """Train ``model_name`` and return the run folder (see the module docstring).

    The run folder is held for the run (:func:`cftraj.io.folder_lock`): a second
    ``train`` into it while the first runs is refused with a clear error.  The
    processes a multi-device run starts for its other ranks share their rank 0's hold.
    """
    kwargs = {
        "split": split,
        "config_file": config_file,
        "overrides": overrides,
        "teacher": teacher,
        "accelerator": accelerator,
        "devices": devices,
        "strategy": strategy,
        "num_nodes": num_nodes,
        "progress": progress,
    }
    if _launched_rank():
        return _train(model_name, dataset, data_dir, Path(out), **kwargs)
    check_writable(Path(out) / "config.yaml", RUN_DIR_BYTES, "a training run")
    with folder_lock(out, "a training run"):
        return _train(model_name, dataset, data_dir, Path(out), **kwargs)


def _launched_rank() -> bool:
    """Whether this process is a rank other than 0 that a multi-device launcher started
    (Lightning sets these for the processes it starts)."""
    return any(int(os.environ.get(k, "0") or 0) != 0 for k in ("LOCAL_RANK", "NODE_RANK", "RANK"))


def _train(
    model_name: str,
    dataset: str,
    data_dir: str | Path,
    out: Path,
    *,
    split: str | None,
    config_file: str | Path | None,
    overrides: dict[str, Any] | None,
    teacher: str | Path | None,
    accelerator: str,
    devices: int | str,
    strategy: str,
    num_nodes: int,
    progress: bool,
) -> Path:
    import lightning.pytorch as pl
    from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint, WeightAveraging
    from lightning.pytorch.loggers import CSVLogger

    from cftraj.train.module import EpochSeed, LitModel, WindowDataModule
    from cftraj.train.schedule import LastThirdStop, PlateauDecay, WallClock, warmed_ema

    # Lightning's INFO lines (GPU/TPU availability, tips) drown the progress output.
    for name in ("lightning.pytorch", "lightning.fabric", "pytorch_lightning"):
        logging.getLogger(name).setLevel(logging.WARNING)
    out = Path(out)
    info = get_dataset(dataset)
    split = split or info.train_split or info.default_split
    allowed = (*info.splits, *([info.train_split] if info.train_split else []))
    if split not in allowed:
        raise CftrajError(
            f"unknown split {split!r} for {dataset}; choose from {', '.join(allowed)}"
        )
    check_writable(out / "config.yaml", RUN_DIR_BYTES, "a training run")
    remove_stale_temporaries(out)
    cfg = effective_config(model_name, config_file, overrides)
    # Paths are saved resolved, and compared resolved: a relative and an absolute
    # spelling of the same data (or teacher) are the same run.
    run_cfg = {
        "model": model_name,
        "dataset": dataset,
        "split": split,
        "data_dir": _resolved(data_dir),
        "teacher": None if teacher is None else _resolved(teacher),
        "model_config": cfg["model"],
        "sample": cfg["sample"],
        "train": cfg["train"],
    }
    cfg_path = out / "config.yaml"
    if (out / WEIGHTS_FILE).is_file():
        print(f"{out}: already trained ({WEIGHTS_FILE} present); nothing to do")
        return out
    if cfg_path.is_file():
        saved = yaml.safe_load(cfg_path.read_text())
        _check_same_run(out, _with_resolved_paths(saved), run_cfg)
    tc = from_dict(TrainConfig, cfg["train"], where="train")
    if getattr(model_class(model_name), "trainer", "lightning") == "gail":
        # Imitation in an environment, not batches of windows: its own loop, the same
        # run folder (cftraj.train.gail).
        from cftraj.train.gail import train_gail

        return train_gail(model_name, info, data_dir, out, split, run_cfg, tc, progress)
    pl.seed_everything(tc.seed, workers=True, verbose=False)

    dm = WindowDataModule(
        info, data_dir, split, tc.batch_size, seed=tc.seed, num_workers=tc.num_workers
    )
    train_ws, val_ws = dm.windows("train"), dm.windows("val")
    if train_ws.num_windows == 0 or val_ws.num_windows == 0:
        raise CftrajError(f"{dataset}/{split}: no training or validation windows in {data_dir}")
    context = ModelContext.of(info, train_ws)
    model = build_model(model_name, cfg["model"], context, cfg["sample"])
    _attach_teacher(model, teacher)

    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(cfg_path) as tmp:
        tmp.write_text(yaml.safe_dump(run_cfg, sort_keys=False))
    ckpt_dir = out / "checkpoints"
    monitor = f"val_{tc.monitor or model.monitor}"
    budget = step_budget(tc, train_ws.num_windows, _world_size(devices, num_nodes))
    plateau = (
        PlateauDecay(monitor, tc.plateau_factor, tc.plateau_patience)
        if tc.schedule == "plateau"
        else None
    )
    lit = LitModel(
        model,
        lr=tc.lr,
        weight_decay=tc.weight_decay,
        schedule=tc.schedule,
        warmup_steps=min(tc.warmup_steps, budget // 10),
        min_lr_ratio=tc.min_lr_ratio,
        plateau=plateau,
    )
    # One best.ckpt, overwritten (a resume with a new monitor would otherwise leave the
    # old metric's best.ckpt beside a best-v1.ckpt).
    checkpoint = ModelCheckpoint(
        dirpath=ckpt_dir, filename="best", monitor=monitor, mode="min", enable_version_counter=False
    )
    # Since Lightning 2.6, save_last=True writes last.ckpt only when the best one is
    # saved, so a run would resume from its best epoch, not its last: a second
    # callback without a monitor overwrites last.ckpt after every validation instead.
    latest = ModelCheckpoint(
        dirpath=ckpt_dir, filename="last", monitor=None, enable_version_counter=False
    )
    max_time = tc.max_time_s
    trainer = pl.Trainer(
        max_epochs=tc.max_epochs,
        max_steps=tc.max_steps,
        max_time=None if max_time is None else timedelta(seconds=max_time),
        # At least one validation within the step budget, at its end if need be.
        val_check_interval=None if tc.val_every_steps is None else min(tc.val_every_steps, budget),
        # Step-based validation runs across epoch boundaries.
        check_val_every_n_epoch=None if tc.val_every_steps else 1,
        accelerator=accelerator,
        devices=devices,
        strategy=strategy,
        num_nodes=num_nodes,
        # WindowDataModule shares the windows out by rank itself (see its samplers).
        use_distributed_sampler=False,
        callbacks=[
            # Patience counts validations, wherever in an epoch they run.
            EarlyStopping(
                monitor=monitor, patience=tc.patience, mode="min", check_on_train_epoch_end=False
            ),
            checkpoint,
            latest,
            EpochSeed(tc.seed),
            WallClock(),
            *([plateau] if plateau is not None else []),
            *([LastThirdStop(monitor, tc.stop_rel)] if tc.stop == "last-third" else []),
            *([WeightAveraging(avg_fn=warmed_ema(tc.ema_decay))] if tc.ema_decay > 0 else []),
        ],
        # A resumed run logs into a new version_N folder instead of overwriting.
        logger=CSVLogger(out, name="logs"),
        deterministic=True,
        gradient_clip_val=None if model.adversarial else tc.grad_clip,
        limit_train_batches=tc.limit_train_batches,
        limit_val_batches=tc.limit_val_batches,
        enable_progress_bar=progress,
        enable_model_summary=False,
        log_every_n_steps=10,
        num_sanity_val_steps=0,
    )
    steps = step_budget(tc, train_ws.num_windows, trainer.world_size)
    if steps != budget:  # devices="auto" resolved to another world size
        lit.warmup_steps = min(tc.warmup_steps, steps // 10)
    lit.total_steps = tc.cosine_steps or steps
    last = ckpt_dir / "last.ckpt"
    if last.is_file():
        safe_load_checkpoint(last)  # refuse a tampered file before Lightning touches it
    sigint = signal.getsignal(signal.SIGINT)
    try:
        with warnings.catch_warnings():
            for pattern in _QUIET:
                warnings.filterwarnings("ignore", message=pattern)
            trainer.fit(
                lit, datamodule=dm, ckpt_path=last if last.is_file() else None, weights_only=True
            )
    except SystemExit:
        # Lightning 2.6 turns Ctrl-C into sys.exit(1) after its clean-up (and ignores
        # SIGINT from then on): the caller sees the interrupt it was.
        if trainer.interrupted:
            raise KeyboardInterrupt from None
        raise
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, sigint)
    if trainer.interrupted:
        # Older Lightning swallows Ctrl-C; the run is not finished, so nothing is exported.
        raise KeyboardInterrupt
    if trainer.global_rank != 0:
        return out
    if not checkpoint.best_model_path and not last.is_file():
        # A time budget can end a run before its first validation: keep its weights.
        trainer.save_checkpoint(last)
    best = Path(checkpoint.best_model_path) if checkpoint.best_model_path else last
    state = safe_load_checkpoint(best)["state_dict"]
    lit.load_state_dict(state)
    best_score = checkpoint.best_model_score
    meta = {
        "versions": versions(),
        "seed": tc.seed,
        "data_fingerprint": fingerprint(train_ws, val_ws),
        "monitor": monitor,
        "best_val_loss": None if best_score is None else float(best_score),
        "epochs": int(trainer.current_epoch),
        "steps": int(trainer.global_step),
        "best_step": _checkpoint_step(checkpoint.best_model_path),
        "train_seconds": round(_wall_clock(trainer).elapsed(), 1),
    }
    write_json_atomic(out / "run.json", {"config": run_cfg, **meta})
    save_model(model, out, extra={"run": meta})
    return out


#: Settings a resumed run may change: its budget (a run can be given more time or steps,
#: or cut short), its stopping rule and the metric that selects its checkpoint.  The
#: cosine schedule follows the new step budget from the resume on (a run resumed with a
#: budget a little past its step anneals its learning rate over the rest); a new
#: metric's best and stopping rule start from the resume.  ``cosine_steps`` fixes the
#: cosine's length instead: a run resumed past it with the same value keeps the schedule
#: it had and trains on at the final rate.
RESUMABLE_BUDGET = (
    "max_epochs",
    "max_steps",
    "cosine_steps",
    "max_time",
    "patience",
    "stop",
    "stop_rel",
    "monitor",
)


def _check_same_run(out: Path, saved: Any, run_cfg: dict[str, Any]) -> None:
    """Refuse to resume ``out`` with a different run's settings; a budget may differ."""

    def without_budget(cfg: Any) -> Any:
        if not isinstance(cfg, dict) or not isinstance(cfg.get("train"), dict):
            return cfg
        train = {k: v for k, v in cfg["train"].items() if k not in RESUMABLE_BUDGET}
        return {**cfg, "train": train}

    if without_budget(saved) != without_budget(run_cfg):
        raise CftrajError(
            f"{out} holds a different run (its config.yaml differs beyond the budget); "
            "use a new --out or delete the folder"
        )
    changed = [k for k in RESUMABLE_BUDGET if saved["train"].get(k) != run_cfg["train"].get(k)]
    if changed:
        text = ", ".join(
            f"{k} {saved['train'].get(k)} -> {run_cfg['train'].get(k)}" for k in changed
        )
        print(f"{out}: resuming with a new budget ({text})")


def _resolved(path: str | Path) -> str:
    return str(Path(path).expanduser().resolve())


def _with_resolved_paths(saved: Any) -> Any:
    """A saved run config as today's: its paths resolved (folders written before paths
    were saved resolved hold them as typed, relative to where training ran), its sample
    settings in ``sample`` (those written before it held them in ``model_config``)."""
    if not isinstance(saved, dict):
        return saved
    out = dict(saved)
    if isinstance(out.get("model_config"), dict) and "sample" not in out:
        model, sample = split_old_keys(out["model_config"])
        out.update(model_config=model, sample=sample)
    for key in ("data_dir", "teacher"):
        if isinstance(out.get(key), str):
            out[key] = _resolved(out[key])
    return out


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


def _world_size(devices: int | str, num_nodes: int) -> int:
    """Processes the trainer will run, where ``devices`` says (``auto``: one, until the
    trainer has resolved it)."""
    return (devices if isinstance(devices, int) else 1) * num_nodes


def _checkpoint_step(path: str) -> int | None:
    """The optimiser step a saved checkpoint was taken at (None: no checkpoint)."""
    if not path:
        return None
    return int(safe_load_checkpoint(Path(path))["global_step"])


def _wall_clock(trainer: Any) -> Any:
    from cftraj.train.schedule import WallClock

    return next(c for c in trainer.callbacks if isinstance(c, WallClock))


def _attach_teacher(model: LearnedModel, teacher: str | Path | None) -> None:
    needs = getattr(model, "needs_teacher", False)
    if needs and teacher is None:
        raise CftrajError(f"model {model.name} needs --teacher RUN_DIR (a trained teacher)")
    if teacher is not None:
        if not hasattr(model, "attach_teacher"):
            raise CftrajError(f"model {model.name} does not use a teacher; drop --teacher")
        model.attach_teacher(load_model(teacher))  # type: ignore[attr-defined]


def read_run(out: str | Path) -> dict[str, Any]:
    path = Path(out) / "run.json"
    if not path.is_file():
        raise CftrajError(f"{out}: no run.json (training not finished?)")
    return json.loads(path.read_text())
