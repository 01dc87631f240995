"""Datasets by name, as taken by ``--dataset`` everywhere.

Each entry knows its evaluation splits, its window geometry, the horizons at which
RMSE is reported and how agents are judged to collide (circles for pedestrians,
oriented boxes for vehicles).  Adding a dataset means one module and one entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from cftraj.data.grid import GridSpec
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError


@dataclass(frozen=True)
class CollisionGeometry:
    """How agents are judged to collide.

    ``circle``: centres within ``2 * radius`` metres (TrajNet++; 0.1 m for pedestrians).
    ``box``: oriented rectangles of each agent's (length, width) overlap.
    """

    kind: Literal["circle", "box"] = "circle"
    radius: float = 0.1


@dataclass(frozen=True)
class DatasetInfo:
    """One dataset as the CLI sees it.

    Attributes:
        name: registry name.
        splits: evaluation split names (``--split``); ``all`` evaluates each and averages.
        default_split: used when ``--split`` is not given.
        horizons: seconds after the last observation at which RMSE is reported.
        collision: the collision geometry.
        load: ``(data_dir, split, part) -> WindowSet`` with part in train/val/test.
        grid: the neighbour grid models pool over (None: the model's own default).
        train_split: if set, one model trained on this split serves every evaluation
            split (e.g. all synthetic scenarios); otherwise each split trains its own
            (ETH/UCY leave-one-out).
        pooled_split: a split whose test set is the union of the others' (NGSIM's
            ``all-locations``): reported, but left out of the average over splits, which
            would otherwise count its windows twice.
        pos_scale: metres per network unit: learned models divide their inputs by it
            and multiply their outputs by it, so that vehicles (tens of metres per
            history) and pedestrians (a few metres) both reach the network at the order
            of one.  Losses and metrics stay in metres.
        prepared_splits: ``data_dir -> splits`` where a folder may hold only some of
            the splits (highD's recordings); ``--split all`` takes them (see
            :meth:`splits_in`).
    """

    name: str
    splits: tuple[str, ...]
    default_split: str
    horizons: tuple[float, ...]
    collision: CollisionGeometry
    load: Callable[[Path, str, str], WindowSet]
    grid: GridSpec | None = None
    train_split: str | None = None
    pos_scale: float = 1.0
    pooled_split: str | None = None
    prepared_splits: Callable[[Path], tuple[str, ...]] | None = None

    def splits_in(self, data_dir: str | Path) -> tuple[str, ...]:
        """The splits ``--split all`` evaluates on ``data_dir``: all of them, or for a
        dataset of many recordings (highD) those the folder was prepared with."""
        if self.prepared_splits is None:
            return self.splits
        return self.prepared_splits(Path(data_dir))

    def averaged(self, entries: list[dict]) -> list[dict]:
        """The result entries that enter the average over splits (see ``pooled_split``)."""
        return [e for e in entries if e["split"] != self.pooled_split]


def _ethucy_load(data_dir: Path, split: str, part: str) -> WindowSet:
    from cftraj.data import ethucy

    return ethucy.load_windows(data_dir, split, part)


def _synthetic_load(data_dir: Path, split: str, part: str) -> WindowSet:
    from cftraj.data import synthetic

    return synthetic.load_windows(data_dir, split, part)


def _ngsim_load(data_dir: Path, split: str, part: str) -> WindowSet:
    from cftraj.data import ngsim

    return ngsim.load_windows(data_dir, split, part)


def _drone_load(dataset: str) -> Callable[[Path, str, str], WindowSet]:
    def load(data_dir: Path, split: str, part: str) -> WindowSet:
        from cftraj.data import highd

        return highd.load_windows(dataset, data_dir, split, part)

    return load


def _drone_splits(dataset: str) -> Callable[[Path], tuple[str, ...]]:
    def splits(data_dir: Path) -> tuple[str, ...]:
        from cftraj.data import highd

        return highd.prepared_splits(dataset, data_dir)

    return splits


def _drone_info(dataset: str, recordings: int, first: int, grid: GridSpec) -> DatasetInfo:
    """highD, inD, rounD: one split per recording (``01``...) and ``all-recordings``,
    the test part of every recording together; one model trained on all recordings
    serves every split."""
    names = tuple(f"{i:02d}" for i in range(first, first + recordings))
    return DatasetInfo(
        name=dataset,
        splits=("all-recordings", *names),
        default_split="all-recordings",
        horizons=(1.0, 2.0, 3.0, 4.0, 5.0),
        collision=CollisionGeometry("box"),
        load=_drone_load(dataset),
        grid=grid,
        train_split="all-recordings",
        pos_scale=10.0,
        pooled_split="all-recordings",
        prepared_splits=_drone_splits(dataset),
    )


#: Vehicles, cyclists and pedestrians crossing: 13 x 7 cells of 4 m (52 m x 28 m).
_CROSSING_GRID = GridSpec.metric(13, 7, 4.0)

DATASETS: dict[str, DatasetInfo] = {
    "synthetic": DatasetInfo(
        name="synthetic",
        splits=("highway", "local", "intersection", "aggressive"),
        default_split="highway",
        horizons=(1.0, 2.0, 3.0, 4.0, 5.0),
        collision=CollisionGeometry("box"),
        load=_synthetic_load,
        # Vehicles, also crossing at junctions: 13 x 7 cells of 4 m (52 m x 28 m).
        grid=GridSpec.metric(13, 7, 4.0),
        # One model learns all four scenarios and is evaluated on each.
        train_split="all",
        pos_scale=10.0,
    ),
    "ethucy": DatasetInfo(
        name="ethucy",
        splits=("eth", "hotel", "univ", "zara1", "zara2"),
        default_split="eth",
        # 0.4 s steps: whole seconds fall between steps, so report at 3, 6, 9, 12 steps.
        horizons=(1.2, 2.4, 3.6, 4.8),
        collision=CollisionGeometry("circle", 0.1),
        load=_ethucy_load,
        # Pedestrians: a 9 x 9 grid of 0.8 m cells (7.2 m square) around each agent.
        grid=GridSpec.metric(9, 9, 0.8),
    ),
    "ngsim": DatasetInfo(
        name="ngsim",
        splits=("all-locations", "us-101", "i-80"),
        default_split="all-locations",
        horizons=(1.0, 2.0, 3.0, 4.0, 5.0),
        collision=CollisionGeometry("box"),
        load=_ngsim_load,
        # The CS-LSTM 13 x 3 lane grid; cells come from the prepared windows.
        grid=GridSpec.lane(),
        pos_scale=10.0,
        pooled_split="all-locations",
    ),
    # The CS-LSTM 13 x 3 lane grid of each driving direction; 60 recordings 01..60.
    "highd": _drone_info("highd", 60, 1, GridSpec.lane()),
    # No lanes: the metric grid; recordings 00..32 and 00..23.
    "ind": _drone_info("ind", 33, 0, _CROSSING_GRID),
    "round": _drone_info("round", 24, 0, _CROSSING_GRID),
}


def get_dataset(name: str) -> DatasetInfo:
    if name not in DATASETS:
        raise CftrajError(f"unknown dataset {name!r}; available: {', '.join(sorted(DATASETS))}")
    return DATASETS[name]
