"""``cftraj train``: one entry point for every model, resumable, with the effective
config saved.

:func:`train` checks the command (dataset, split, the config's three sections, the run
folder, :mod:`cftraj.train.folder`) into a :class:`~cftraj.train.job.TrainJob` and
hands it to the trainer that takes the model: GAIL's imitation loop for the policies
(:mod:`cftraj.train.gail`), Lightning for every other model
(:mod:`cftraj.train.lightning`).  Running the same command again on an unfinished
folder resumes it; on a finished one it does nothing.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from cftraj.config import from_dict
from cftraj.data.registry import DatasetInfo, get_dataset
from cftraj.errors import CftrajError
from cftraj.io import check_writable, folder_lock, remove_stale_temporaries
from cftraj.models import model_class
from cftraj.runtime import keep_freed_memory
from cftraj.train.config import TrainConfig, effective_config
from cftraj.train.folder import (
    CONFIG_FILE,
    RUN_DIR_BYTES,
    check_same_run,
    is_finished,
    resolved,
    saved_config,
)
from cftraj.train.gail import GAILTrainer
from cftraj.train.job import Devices, Trainer, TrainJob
from cftraj.train.lightning import LightningTrainer

__all__ = ["TRAINERS", "train", "trainer_for"]

#: The trainers, asked in order; the first that takes a model trains it.
TRAINERS: tuple[Trainer, ...] = (GAILTrainer(), LightningTrainer())


def trainer_for(model: str) -> Trainer:
    """The trainer of registered model ``model``."""
    cls = model_class(model)
    return next(t for t in TRAINERS if t.takes(cls))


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
    profile: bool = False,
) -> Path:
    """Train ``model_name`` and return the run folder (:mod:`cftraj.train.folder`);
    with ``profile``, the time of each phase of the run goes into its ``profile.json``
    (:mod:`cftraj.train.profile`).

    It sets the process's allocator to keep freed memory for reuse
    (:func:`cftraj.runtime.keep_freed_memory`): a faster training step.

    The run folder is held for the run (:func:`cftraj.io.folder_lock`): a second
    ``train`` into it while the first runs is refused with a clear error.  The
    processes a multi-device run starts for its other ranks share their rank 0's hold.
    """
    out = Path(out)
    info = get_dataset(dataset)
    split = _checked_split(info, split)
    keep_freed_memory()

    where = Devices(accelerator, devices, strategy, num_nodes)

    def run() -> Path:
        job = _job(model_name, info, split, Path(data_dir), out, config_file, overrides, teacher)
        if job is None:
            return out
        trainer = trainer_for(model_name)
        if profile and not isinstance(trainer, LightningTrainer):
            raise CftrajError(f"--profile times Lightning runs; {model_name} is not one")
        return trainer.train(replace(job, devices=where, progress=progress, profile=profile))

    if _launched_rank():
        return run()
    check_writable(out / CONFIG_FILE, RUN_DIR_BYTES, "a training run")
    with folder_lock(out, "a training run"):
        return run()


def _checked_split(info: DatasetInfo, split: str | None) -> str:
    split = split or info.train_split or info.default_split
    allowed = (*info.splits, *([info.train_split] if info.train_split else []))
    if split not in allowed:
        raise CftrajError(
            f"unknown split {split!r} for {info.name}; choose from {', '.join(allowed)}"
        )
    return split


def _job(
    model: str,
    info: DatasetInfo,
    split: str,
    data_dir: Path,
    out: Path,
    config_file: str | Path | None,
    overrides: dict[str, Any] | None,
    teacher: str | Path | None,
) -> TrainJob | None:
    """The checked job, or None where ``out`` holds the run finished."""
    check_writable(out / CONFIG_FILE, RUN_DIR_BYTES, "a training run")
    remove_stale_temporaries(out)
    cfg = effective_config(model, config_file, overrides)
    # Paths are saved resolved, and compared resolved: a relative and an absolute
    # spelling of the same data (or teacher) are the same run.
    run_cfg = {
        "model": model,
        "dataset": info.name,
        "split": split,
        "data_dir": resolved(data_dir),
        "teacher": None if teacher is None else resolved(teacher),
        "model_config": cfg["model"],
        "sample": cfg["sample"],
        "train": cfg["train"],
    }
    saved, finished = saved_config(out), is_finished(out)
    if saved is not None:  # a finished run too: it must be this one
        check_same_run(out, saved, run_cfg, resuming=not finished)
    if finished:
        print(f"{out}: already trained (model.safetensors present); nothing to do")
        return None
    return TrainJob(
        model=model,
        info=info,
        data_dir=data_dir,
        split=split,
        out=out,
        run_cfg=run_cfg,
        train=from_dict(TrainConfig, cfg["train"], where="train"),
        teacher=None if teacher is None else Path(teacher),
    )


def _launched_rank() -> bool:
    """Whether this process is a rank other than 0 that a multi-device launcher started
    (Lightning sets these for the processes it starts)."""
    return any(int(os.environ.get(k, "0") or 0) != 0 for k in ("LOCAL_RANK", "NODE_RANK", "RANK"))
