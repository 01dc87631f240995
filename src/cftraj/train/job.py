"""One training job, as the entry point hands it to a trainer, and the trainer protocol.

:func:`cftraj.train.run.train` checks the command (dataset, split, config, run folder)
into a :class:`TrainJob` and hands it to the first trainer that takes the model's class:
GAIL's imitation loop (:mod:`cftraj.train.gail`) for the policies, the Lightning trainer
(:mod:`cftraj.train.lightning`) for every other model.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError
from cftraj.models import build_model
from cftraj.models.learned import LearnedModel, ModelContext
from cftraj.train.config import TrainConfig

__all__ = ["Devices", "TrainJob", "Trainer"]


@dataclass(frozen=True)
class Devices:
    """Where a run trains: Lightning's ``accelerator``, ``devices``, ``strategy`` and
    ``num_nodes``."""

    accelerator: str = "cpu"
    devices: int | str = 1
    strategy: str = "auto"
    num_nodes: int = 1

    def world_size(self) -> int:
        """Processes the run will use, where ``devices`` says (``auto``: one, until the
        trainer has resolved it)."""
        return (self.devices if isinstance(self.devices, int) else 1) * self.num_nodes


@dataclass(frozen=True)
class TrainJob:
    """A checked training command.

    Attributes:
        model: the model's registry name.
        info: the dataset.
        data_dir: its folder.
        split: the training split.
        out: the run folder.
        run_cfg: the effective run configuration saved as ``config.yaml``
            (:mod:`cftraj.train.folder`); its ``model_config`` and ``sample`` build the
            model.
        train: its ``train`` section, checked.
        teacher: the run folder of a teacher, for the models that read one.
        devices: where it trains.
        progress: whether to draw progress bars.
        profile: whether to time the run's phases into ``profile.json``
            (:mod:`cftraj.train.profile`; Lightning-trained models).
    """

    model: str
    info: DatasetInfo
    data_dir: Path
    split: str
    out: Path
    run_cfg: dict[str, Any]
    train: TrainConfig
    teacher: Path | None = None
    devices: Devices = Devices()
    progress: bool = True
    profile: bool = False

    def build(self, train_ws: WindowSet, val_ws: WindowSet) -> LearnedModel:
        """The model the job trains, on the context of its training windows, from its
        run config's ``model_config`` and ``sample``; refused where either part holds
        no window."""
        if train_ws.num_windows == 0 or val_ws.num_windows == 0:
            raise CftrajError(
                f"{self.info.name}/{self.split}: no training or validation windows in "
                f"{self.data_dir}"
            )
        cfg = self.run_cfg
        context = ModelContext.of(self.info, train_ws)
        return build_model(self.model, cfg["model_config"], context, cfg["sample"])


class Trainer(Protocol):
    """How a kind of model is trained into its run folder."""

    def takes(self, model: type[LearnedModel]) -> bool:
        """Whether this trainer trains models of class ``model``."""
        ...

    def train(self, job: TrainJob) -> Path:
        """Train (or resume) ``job`` into ``job.out`` and return it."""
        ...
