"""One Lightning module that trains every learned model, and the data module.

Training, validation and test share one step (:meth:`LitModel._step`); validation also
streams ADE/FDE through torchmetrics, whose sum states reduce correctly across
processes under DDP.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import lightning.pytorch as pl
import torch
from torch import Tensor
from torch.utils.data import DataLoader, Sampler

from cftraj.config import to_dict
from cftraj.data.batch import SceneBatch, WindowDataset, identity_collate
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSet
from cftraj.metrics import ADE, FDE
from cftraj.models.learned import Adversarial, LearnedModel
from cftraj.train.adversarial import adversarial_optimizers, adversarial_step
from cftraj.train.schedule import PlateauDecay, ScheduleKind, lambda_schedule


class LitModel(pl.LightningModule):
    """Wraps a :class:`LearnedModel`; Adam at learning rate ``lr`` under a per-step
    schedule (:mod:`cftraj.train.schedule`)."""

    def __init__(
        self,
        model: LearnedModel,
        lr: float,
        weight_decay: float = 0.0,
        schedule: ScheduleKind = "constant",
        warmup_steps: int = 0,
        min_lr_ratio: float = 1.0,
        plateau: PlateauDecay | None = None,
    ) -> None:
        super().__init__()
        self.model = model
        self.lr, self.weight_decay = lr, weight_decay
        self.schedule, self.warmup_steps, self.min_lr_ratio = schedule, warmup_steps, min_lr_ratio
        self.plateau = plateau
        #: The cosine's length in optimiser steps (the budget's, or ``cosine_steps``); the
        #: trainer sets it.
        self.total_steps = 1
        # Plain types only, so checkpoints load with torch.load(weights_only=True).
        self.save_hyperparameters(
            {
                "model": model.name,
                "config": to_dict(model.config),
                "context": to_dict(model.context),
                "lr": lr,
                "weight_decay": weight_decay,
                "schedule": schedule,
                "warmup_steps": warmup_steps,
                "min_lr_ratio": min_lr_ratio,
            }
        )
        self.val_ade, self.val_fde = ADE(), FDE()
        if model.adversarial:
            self.automatic_optimization = False

    def transfer_batch_to_device(
        self, batch: SceneBatch, device: torch.device, dataloader_idx: int
    ) -> SceneBatch:
        return batch.to(device)

    def _step(self, batch: SceneBatch, stage: str) -> Tensor:
        batch.check_finite()
        out = self.model(batch)
        losses = self.model.loss(batch, out)
        on_step = stage == "train"
        for key, value in losses.items():
            self.log(
                f"{stage}_{key}",
                value,
                batch_size=batch.num_windows,
                on_step=on_step,
                on_epoch=True,
                prog_bar=key == "loss",
                sync_dist=not on_step,
            )
        if stage != "train" and out.mean is not None:
            f = batch.focal
            if f.any():
                self.val_ade.update(out.mean[f], batch.fut[f], batch.fut_valid[f])
                self.val_fde.update(out.mean[f], batch.fut[f], batch.fut_valid[f])
                self.log(f"{stage}_ade", self.val_ade, on_epoch=True, batch_size=int(f.sum()))
                self.log(f"{stage}_fde", self.val_fde, on_epoch=True, batch_size=int(f.sum()))
        return losses["loss"]

    def training_step(self, batch: SceneBatch, batch_idx: int) -> Tensor | None:
        if self.model.adversarial:
            gan = cast(Adversarial, self.model)
            before = self.trainer.global_step
            losses = adversarial_step(gan, batch, self.optimizers(), self.manual_backward)
            # Manual optimisation: the schedules advance here, once per optimiser step
            # taken (d_steps + g_steps per batch), so that warm-up and cosine lengths
            # count optimiser steps, as max_steps and cosine_steps do.
            for _ in range(self.trainer.global_step - before):
                for sched in self.lr_schedulers():  # type: ignore[union-attr]
                    sched.step()
            for key, value in losses.items():
                self.log(
                    f"train_{key}", value, batch_size=batch.num_windows, on_step=True, on_epoch=True
                )
            return None
        return self._step(batch, "train")

    def validation_step(self, batch: SceneBatch, batch_idx: int) -> Tensor:
        return self._step(batch, "val")

    def test_step(self, batch: SceneBatch, batch_idx: int) -> Tensor:
        return self._step(batch, "test")

    def configure_optimizers(self) -> Any:
        if self.model.adversarial:
            optimizers = adversarial_optimizers(cast(Adversarial, self.model), self.lr)
        else:
            optimizers = [
                torch.optim.Adam(
                    self.model.optimizer_groups(), lr=self.lr, weight_decay=self.weight_decay
                )
            ]
        # Not trainer.estimated_stepping_batches: asking it sets the training loader up
        # before a checkpoint is restored, so a resumed run could not restore its place.
        total = self.total_steps
        schedulers = [
            {
                "scheduler": lambda_schedule(
                    opt, self.schedule, total, self.warmup_steps, self.min_lr_ratio, self.plateau
                ),
                "interval": "step",
            }
            for opt in optimizers
        ]
        return optimizers, schedulers

    def on_train_batch_end(self, outputs: Any, batch: SceneBatch, batch_idx: int) -> None:
        # Every step: the logger writes it with the others every log_every_n_steps.  A
        # test of global_step here missed those writes after a resume, whose counter of
        # logged batches runs one behind global_step.
        self.log("lr", self.trainer.optimizers[0].param_groups[0]["lr"], on_step=True)

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        finish_saved_epoch(checkpoint)


def finish_saved_epoch(checkpoint: dict[str, Any]) -> None:
    """Marks an epoch whose end a checkpoint was saved in as finished, in place.

    A checkpoint written in ``on_train_epoch_end`` holds the epoch as processed but not
    completed.  Lightning resumes such an epoch by running its end again; with a step
    budget (``max_steps``) that second end counts the epoch once more, so the resumed run
    skips an epoch and shuffles every later one as the next.  Here the epoch is
    completed and the per-epoch batch counters start again at zero, as they would at
    the next epoch's start, so a resume continues exactly as the uninterrupted run.
    """
    fit = checkpoint.get("loops", {}).get("fit_loop")
    if not fit:
        return
    epochs = fit["epoch_progress"]
    batches = fit["epoch_loop.batch_progress"]
    total, current = epochs["total"], epochs["current"]
    if not (
        batches.get("is_last_batch")
        and total["completed"] == total["processed"] - 1
        and total["processed"] == total["started"] == total["ready"]
    ):
        return
    total["completed"], current["completed"] = total["processed"], current["processed"]
    batches["current"] = dict.fromkeys(batches["current"], 0)
    batches["is_last_batch"] = False


class EpochSeededSampler(Sampler[int]):
    """A random order that depends only on (seed, epoch), shared out between processes.

    Lightning calls :meth:`set_epoch` before every epoch, so a run resumed from a
    checkpoint sees exactly the batches the uninterrupted run would have seen.  Under
    DDP every process draws the same permutation and takes every ``world``-th index
    from ``rank``; the last ``n % world`` indices of the epoch are dropped so that all
    processes run the same number of steps (their gradients are averaged each step).
    """

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1) -> None:
        if not 0 <= rank < world:
            raise ValueError(f"rank {rank} outside world size {world}")
        self.n, self.seed, self.epoch = n, seed, 0
        self.rank, self.world = rank, world
        self._resume: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def resume_at(self, epoch: int, skip: int) -> None:
        """The next pass over ``epoch`` starts after its first ``skip`` indices (a run
        resumed from a checkpoint taken in the middle of that epoch)."""
        self._resume = (epoch, skip)

    def __len__(self) -> int:
        return self.n // self.world

    def __iter__(self) -> Iterator[int]:
        gen = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        perm = torch.randperm(self.n, generator=gen)
        mine = perm[: len(self) * self.world][self.rank :: self.world]
        if self._resume is not None:
            epoch, skip = self._resume
            self._resume = None
            if epoch == self.epoch:
                mine = mine[skip:]
        return iter(mine.tolist())


class ResumableLoader(DataLoader):
    """A training loader whose place in the epoch is saved in checkpoints, so a run
    resumed from a checkpoint taken mid-epoch (step-based validation) sees exactly the
    batches the uninterrupted run would have seen, not the epoch's first ones again.

    ``progress`` returns the batches done in the current epoch: the trainer's own
    count, which (unlike the loader's) does not include the batch prefetched ahead."""

    def __init__(self, *args: Any, progress: Any = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.progress = progress

    def state_dict(self) -> dict[str, int]:
        sampler = self.sampler
        assert isinstance(sampler, EpochSeededSampler)
        done = self.progress() if self.progress is not None else 0
        return {"epoch": int(sampler.epoch), "batches_done": int(done)}

    def load_state_dict(self, state_dict: dict[str, int]) -> None:
        sampler = self.sampler
        assert isinstance(sampler, EpochSeededSampler) and self.batch_size is not None
        sampler.resume_at(state_dict["epoch"], state_dict["batches_done"] * self.batch_size)


class ShardSampler(Sampler[int]):
    """Indices ``rank, rank + world, ...``: every window evaluated exactly once across
    processes (no padding by repetition, unlike ``DistributedSampler``), so metrics
    summed over processes equal the single-process ones."""

    def __init__(self, n: int, rank: int = 0, world: int = 1) -> None:
        if not 0 <= rank < world:
            raise ValueError(f"rank {rank} outside world size {world}")
        self.n, self.rank, self.world = n, rank, world

    def __len__(self) -> int:
        return len(range(self.rank, self.n, self.world))

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.rank, self.n, self.world))


class EpochSeed(pl.Callback):
    """Re-seeds torch's global RNG at each epoch start from (seed, epoch), so noise drawn
    by models (S-GAN, VAE) is the same after a resume as without one."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def on_train_epoch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        torch.manual_seed(self.seed * 100_003 + trainer.current_epoch)


class WindowDataModule(pl.LightningDataModule):
    """Train/val/test windows of one dataset split, batched by windows.

    Shuffling depends on (seed, epoch) only (:class:`EpochSeededSampler`).
    """

    def __init__(
        self,
        info: DatasetInfo,
        data_dir: str | Path,
        split: str,
        batch_size: int,
        seed: int = 0,
        num_workers: int = 0,
    ) -> None:
        super().__init__()
        self.info, self.data_dir, self.split = info, Path(data_dir), split
        self.batch_size, self.seed, self.num_workers = batch_size, seed, num_workers
        self._sets: dict[str, WindowSet] = {}

    def windows(self, part: str) -> WindowSet:
        if part not in self._sets:
            self._sets[part] = self.info.load(self.data_dir, self.split, part)
        return self._sets[part]

    def _rank_world(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        if trainer is None:
            return 0, 1
        return int(trainer.global_rank), int(trainer.world_size)

    def _loader(self, part: str, shuffle: bool) -> DataLoader:
        """The part's loader; samplers are shared out by rank here (the trainer runs
        with ``use_distributed_sampler=False``)."""
        ds = WindowDataset(self.windows(part))
        rank, world = self._rank_world()
        sampler: Sampler[int] = (
            EpochSeededSampler(len(ds), self.seed, rank, world)
            if shuffle
            else ShardSampler(len(ds), rank, world)
        )
        kwargs: dict[str, Any] = {
            "batch_size": self.batch_size,
            "sampler": sampler,
            "collate_fn": identity_collate,
            "num_workers": self.num_workers,
            "persistent_workers": self.num_workers > 0,
        }
        if shuffle:
            return ResumableLoader(ds, progress=self._progress, **kwargs)
        return DataLoader(ds, **kwargs)

    def _progress(self) -> int:
        """Training batches the trainer has completed in the current epoch."""
        trainer = self.trainer
        assert trainer is not None
        return int(trainer.fit_loop.epoch_loop.batch_progress.current.completed)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
