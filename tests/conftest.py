"""Shared fixtures: a tiny registered dataset every learned model can train on in seconds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from cftraj.data import registry
from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry, DatasetInfo
from cftraj.data.scene import scene_from_table
from cftraj.data.windows import WindowSet, WindowSpec, windows_from_scenes

# Tiny test models gain nothing from intra-op threads, and OpenMP threads that spin on
# a loaded machine make them many times slower: one thread keeps the suite fast.
torch.set_num_threads(1)

TOY_SPEC = WindowSpec(dt=0.4, n_hist=8, n_fut=12, min_focal=1)


def toy_scene(seed: int, n_agents: int = 6, n_frames: int = 40) -> pd.DataFrame:
    """Walkers on gently curving paths with noise; enough structure to learn quickly."""
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(n_agents):
        p = rng.uniform(-5, 5, 2)
        heading = rng.uniform(0, 2 * np.pi)
        speed = rng.uniform(0.8, 1.5)
        turn = rng.uniform(-0.05, 0.05)
        start = int(rng.integers(0, 10))
        for f in range(start, n_frames):
            rows.append((f, a, p[0], p[1]))
            heading += turn
            p = p + 0.4 * speed * np.array([np.cos(heading), np.sin(heading)])
            p = p + rng.normal(0, 0.01, 2)
    return pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"])


def toy_windows(part: str) -> WindowSet:
    seeds = {"train": range(0, 12), "val": range(100, 103), "test": range(200, 203)}[part]
    scenes = [scene_from_table(toy_scene(s), 0.4, metadata={"name": f"toy{s}"}) for s in seeds]
    return windows_from_scenes(scenes, TOY_SPEC)


TOY = DatasetInfo(
    name="toy",
    splits=("main",),
    default_split="main",
    horizons=(1.2, 2.4, 4.8),
    collision=CollisionGeometry("circle", 0.1),
    load=lambda data_dir, split, part: toy_windows(part),
    grid=GridSpec.metric(9, 9, 1.0),
)


@pytest.fixture
def toy_dataset(monkeypatch: pytest.MonkeyPatch) -> DatasetInfo:
    """Registers the ``toy`` dataset for the duration of a test."""
    monkeypatch.setitem(registry.DATASETS, "toy", TOY)
    return TOY


@pytest.fixture
def ethucy_dir() -> Path:
    path = Path(__file__).resolve().parents[2] / "shared" / "data" / "ethucy"
    if not path.is_dir():
        pytest.skip("ETH/UCY not at ../shared/data/ethucy")
    return path


@pytest.fixture
def vlstm_run(tmp_path: Path, toy_dataset: DatasetInfo) -> Path:
    """A V-LSTM trained for one epoch on the toy dataset: a real run folder, fast."""
    from cftraj.train.run import train

    return train(
        "v-lstm",
        "toy",
        tmp_path,
        tmp_path / "run",
        overrides={"train": {"max_epochs": 1, "val_every_steps": None, "batch_size": 16}},
        progress=False,
    )
