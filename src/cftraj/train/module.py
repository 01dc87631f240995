"""One Lightning module that trains every learned model, and the data module.

Training, validation and test share one step (:meth:`LitModel._step`); validation also
streams ADE/FDE through torchmetrics, whose sum states reduce correctly across
processes under DDP.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch
from torch import Tensor
from torch.utils.data import DataLoader

from cftraj.config import to_dict
from cftraj.data.batch import SceneBatch, WindowDataset, identity_collate
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSet
from cftraj.metrics import ADE, FDE
from cftraj.models.learned import LearnedModel


class LitModel(pl.LightningModule):
    """Wraps a :class:`LearnedModel`; Adam at learning rate ``lr``."""

    def __init__(self, model: LearnedModel, lr: float, weight_decay: float = 0.0) -> None:
        super().__init__()
        self.model = model
        self.lr, self.weight_decay = lr, weight_decay
        # Plain types only, so checkpoints load with torch.load(weights_only=True).
        self.save_hyperparameters(
            {
                "model": model.name,
                "config": to_dict(model.config),
                "context": to_dict(model.context),
                "lr": lr,
                "weight_decay": weight_decay,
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
            losses = self.model.adversarial_step(batch, self.optimizers(), self.manual_backward)  # type: ignore[attr-defined]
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
            return self.model.configure_adversarial_optimizers(self.lr)  # type: ignore[attr-defined]
        return torch.optim.Adam(
            self.model.optimizer_groups(), lr=self.lr, weight_decay=self.weight_decay
        )


class WindowDataModule(pl.LightningDataModule):
    """Train/val/test windows of one dataset split, batched by windows.

    Shuffling draws from a generator seeded with ``seed``, so an epoch's order depends
    on the seed only (and Lightning restores the loader state on resume).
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

    def _loader(self, part: str, shuffle: bool) -> DataLoader:
        gen = torch.Generator().manual_seed(self.seed) if shuffle else None
        return DataLoader(
            WindowDataset(self.windows(part)),
            batch_size=self.batch_size,
            shuffle=shuffle,
            generator=gen,
            collate_fn=identity_collate,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False)
