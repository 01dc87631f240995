"""The Lightning wiring: every model trained on batches of windows, one trainer.

:class:`LightningTrainer` builds the model from a :class:`~cftraj.train.job.TrainJob`,
the data module, the checkpoint, stopping and schedule callbacks and Lightning's
``Trainer``; fits (resuming from ``checkpoints/last.ckpt``); and exports the best
weights with ``run.json``.  The module that holds the model and its one training step
is :class:`~cftraj.train.module.LitModel`.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
import warnings
from datetime import timedelta
from pathlib import Path
from typing import Any

from cftraj.errors import CftrajError
from cftraj.models import load_model
from cftraj.models.learned import LearnedModel, save_model
from cftraj.provenance import fingerprint, versions
from cftraj.train.common import safe_load_checkpoint
from cftraj.train.config import TrainConfig
from cftraj.train.folder import write_config
from cftraj.train.job import TrainJob
from cftraj.train.schedule import WallClock, step_budget

__all__ = ["LightningTrainer"]

#: Lightning warnings that say nothing actionable about our setup.
_QUIET = (
    ".*smaller than the logging interval.*",
    ".*overridden `transfer_batch_to_device`.*",
    ".*does not have many workers.*",
    ".*isinstance\\(treespec, LeafSpec\\).*",
    # A resumed run's checkpoint folder holds its checkpoints, on purpose.
    ".*Checkpoint directory .* exists and is not empty.*",
)


class LightningTrainer:
    """Trains every model that learns from batches of windows (all but GAIL's)."""

    def takes(self, model: type[LearnedModel]) -> bool:
        return True

    def train(self, job: TrainJob) -> Path:
        import lightning.pytorch as pl

        from cftraj.train.module import WindowDataModule

        # Lightning's INFO lines (GPU/TPU availability, tips) drown the progress output.
        for name in ("lightning.pytorch", "lightning.fabric", "pytorch_lightning"):
            logging.getLogger(name).setLevel(logging.WARNING)
        started = time.perf_counter()
        tc = job.train
        pl.seed_everything(tc.seed, workers=True, verbose=False)
        dm = WindowDataModule(
            job.info, job.data_dir, job.split, tc.batch_size, seed=tc.seed,
            num_workers=tc.num_workers,
        )  # fmt: skip
        train_ws, val_ws = dm.windows("train"), dm.windows("val")
        model = job.build(train_ws, val_ws)
        _attach_teacher(model, job.teacher)
        write_config(job.out, job.run_cfg)
        monitor = f"val_{tc.monitor or model.monitor}"
        budget = step_budget(tc, train_ws.num_windows, job.devices.world_size())
        ckpt_dir = job.out / "checkpoints"
        # A model fitted in closed form on its training windows (C-VGMM's EM) is fitted
        # before the first step; a resumed run restores it from its checkpoint instead.
        closed_form = getattr(model, "fit_closed_form", None)
        fitted_s = 0.0
        if callable(closed_form) and not (ckpt_dir / "last.ckpt").is_file():
            fit_from = time.perf_counter()
            closed_form(train_ws)
            fitted_s = time.perf_counter() - fit_from
        lit, best, callbacks = _module_and_callbacks(model, tc, monitor, budget, ckpt_dir)
        # The run's training seconds (its time_s, run.json's train_seconds) count the
        # closed-form fit too.
        next(c for c in callbacks if isinstance(c, WallClock)).offset = fitted_s
        profiler = _profiler() if job.profile else None
        trainer = _trainer(job, callbacks, model.adversarial, budget, profiler)
        steps = step_budget(tc, train_ws.num_windows, trainer.world_size)
        if steps != budget:  # devices="auto" resolved to another world size
            lit.warmup_steps = min(tc.warmup_steps, steps // 10)
        lit.total_steps = tc.cosine_steps or steps
        fit_start = time.perf_counter()
        _fit(trainer, lit, dm, ckpt_dir / "last.ckpt")
        fit_end = time.perf_counter()
        if trainer.global_rank == 0:
            _export(job, trainer, best, lit, model, fingerprint(train_ws, val_ws))
            if profiler is not None:
                _write_profile(job.out, profiler, trainer, started, fit_start, fit_end)
        return job.out


def _module_and_callbacks(
    model: LearnedModel, tc: TrainConfig, monitor: str, budget: int, ckpt_dir: Path
) -> tuple[Any, Any, list[Any]]:
    """The Lightning module of ``model`` under ``tc``'s optimisation, the callback that
    keeps the best checkpoint in ``ckpt_dir``, and all the callbacks: early stopping,
    the best and the last checkpoint, the epoch seed, the wall clock, and the plateau
    schedule, last-third rule and weight average where ``tc`` asks."""
    from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint, WeightAveraging

    from cftraj.train.module import EpochSeed, LitModel
    from cftraj.train.schedule import LastThirdStop, PlateauDecay, warmed_ema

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
    best = ModelCheckpoint(
        dirpath=ckpt_dir, filename="best", monitor=monitor, mode="min",
        enable_version_counter=False,
    )  # fmt: skip
    # Since Lightning 2.6, save_last=True writes last.ckpt only when the best one is
    # saved, so a run would resume from its best epoch, not its last: a second
    # callback without a monitor overwrites last.ckpt after every validation instead.
    last = ModelCheckpoint(
        dirpath=ckpt_dir, filename="last", monitor=None, enable_version_counter=False
    )
    callbacks = [
        # Patience counts validations, wherever in an epoch they run.
        EarlyStopping(
            monitor=monitor, patience=tc.patience, mode="min", check_on_train_epoch_end=False
        ),
        best,
        last,
        EpochSeed(tc.seed),
        WallClock(),
        *([plateau] if plateau is not None else []),
        *([LastThirdStop(monitor, tc.stop_rel)] if tc.stop == "last-third" else []),
        *([WeightAveraging(avg_fn=warmed_ema(tc.ema_decay))] if tc.ema_decay > 0 else []),
    ]
    return lit, best, callbacks


def _profiler() -> Any:
    """Lightning's hook timer, for ``--profile`` (:mod:`cftraj.train.profile`)."""
    from lightning.pytorch.profilers import SimpleProfiler

    return SimpleProfiler(extended=True)


def _write_profile(
    out: Path, profiler: Any, trainer: Any, started: float, fit_start: float, fit_end: float
) -> None:
    """``out/profile.json``: where the run's time went, phase by phase."""
    from cftraj.io import write_json_atomic
    from cftraj.train.profile import profile_report

    report = profile_report(
        dict(profiler.recorded_durations),
        setup_s=fit_start - started,
        fit_s=fit_end - fit_start,
        export_s=time.perf_counter() - fit_end,
        steps=int(trainer.global_step),
    )
    write_json_atomic(out / "profile.json", report)


def _trainer(
    job: TrainJob, callbacks: list[Any], adversarial: bool, budget: int, profiler: Any = None
) -> Any:
    """Lightning's ``Trainer`` for ``job``: its budgets, validation interval, devices,
    the callbacks, a CSV logger into ``logs/``, ``profiler`` where one is given."""
    import lightning.pytorch as pl
    from lightning.pytorch.loggers import CSVLogger

    tc, d = job.train, job.devices
    max_time = tc.max_time_s
    return pl.Trainer(
        max_epochs=tc.max_epochs,
        max_steps=tc.max_steps,
        max_time=None if max_time is None else timedelta(seconds=max_time),
        # At least one validation within the step budget, at its end if need be.
        val_check_interval=None if tc.val_every_steps is None else min(tc.val_every_steps, budget),
        # Step-based validation runs across epoch boundaries.
        check_val_every_n_epoch=None if tc.val_every_steps else 1,
        accelerator=d.accelerator,
        devices=d.devices,
        strategy=d.strategy,
        num_nodes=d.num_nodes,
        # WindowDataModule shares the windows out by rank itself (see its samplers).
        use_distributed_sampler=False,
        callbacks=callbacks,
        # A resumed run logs into a new version_N folder instead of overwriting.
        logger=CSVLogger(job.out, name="logs"),
        deterministic=True,
        gradient_clip_val=None if adversarial else tc.grad_clip,
        limit_train_batches=tc.limit_train_batches,
        limit_val_batches=tc.limit_val_batches,
        enable_progress_bar=job.progress,
        enable_model_summary=False,
        log_every_n_steps=10,
        num_sanity_val_steps=0,
        profiler=profiler,
    )


def _fit(trainer: Any, lit: Any, dm: Any, last: Path) -> None:
    """``trainer.fit``, resumed from ``last`` where it exists (checked first: a tampered
    file is refused before Lightning touches it); Ctrl-C reaches the caller as the
    ``KeyboardInterrupt`` it was, with nothing exported."""
    if last.is_file():
        safe_load_checkpoint(last)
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


def _export(
    job: TrainJob, trainer: Any, checkpoint: Any, lit: Any, model: LearnedModel, data: str
) -> None:
    """The weights of ``checkpoint``'s best (the last checkpoint's if no validation
    ran: a time budget can end a run before its first) as ``model.safetensors``, after
    ``run.json``; ``data`` is the data's fingerprint."""
    from cftraj.io import write_json_atomic

    last = job.out / "checkpoints" / "last.ckpt"
    if not checkpoint.best_model_path and not last.is_file():
        trainer.save_checkpoint(last)
    best = Path(checkpoint.best_model_path) if checkpoint.best_model_path else last
    lit.load_state_dict(safe_load_checkpoint(best)["state_dict"])
    best_score = checkpoint.best_model_score
    clock = next(c for c in trainer.callbacks if isinstance(c, WallClock))
    meta = {
        "versions": versions(),
        "seed": job.train.seed,
        "data_fingerprint": data,
        "monitor": checkpoint.monitor,
        "best_val_loss": None if best_score is None else float(best_score),
        "epochs": int(trainer.current_epoch),
        "steps": int(trainer.global_step),
        "best_step": _checkpoint_step(checkpoint.best_model_path),
        "train_seconds": round(clock.elapsed(), 1),
    }
    write_json_atomic(job.out / "run.json", {"config": job.run_cfg, **meta})
    save_model(model, job.out, extra={"run": meta})


def _checkpoint_step(path: str) -> int | None:
    """The optimiser step a saved checkpoint was taken at (None: no checkpoint)."""
    if not path:
        return None
    return int(safe_load_checkpoint(Path(path))["global_step"])


def _attach_teacher(model: LearnedModel, teacher: Path | None) -> None:
    needs = getattr(model, "needs_teacher", False)
    if needs and teacher is None:
        raise CftrajError(f"model {model.name} needs --teacher RUN_DIR (a trained teacher)")
    if teacher is not None:
        if not hasattr(model, "attach_teacher"):
            raise CftrajError(f"model {model.name} does not use a teacher; drop --teacher")
        model.attach_teacher(load_model(teacher))  # type: ignore[attr-defined]
