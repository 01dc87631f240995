"""The on-disk format of a synthetic dataset folder, shared by its writer and its reader.

The generator (:mod:`cftraj.sim`) writes through this module and the loader
(:mod:`cftraj.data.synthetic`) reads through it; neither imports the other.  Layout::

    DIR/runs/run-00012.parquet   clips of run 12, one row per vehicle per frame
                                 (columns: :data:`SHARD_COLUMNS` and ``vt_*``)
    DIR/runs/run-00012.json      that run's label: plan, drawn parameters, clip labels
                                 and collisions (written after its parquet: the marker
                                 that the run is complete)
    DIR/manifest.json            written last, once every planned run is complete

Every file is written to a temporary name and renamed (:func:`cftraj.io.atomic_path`),
so an interrupted job leaves only complete runs and no manifest.  JSON files are
written with ``indent=1`` and a trailing newline: their bytes, like the parquet
shards', are a function of the generator's plan only.

Clip geometry: frames are :data:`DT` apart (10 Hz); a clip holds :data:`CLIP_FRAMES`
frames (8 s, both ends included) with the last observation at :data:`OBS_FRAME` (3 s);
models see it as one window of :data:`SPEC` (3 s history and 5 s future at 5 Hz).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from cftraj.data.windows import WindowSpec
from cftraj.errors import DataError
from cftraj.io import atomic_path

FORMAT = "cftraj-synthetic"
"""The manifest's ``format``."""
RUN_FORMAT = "cftraj-synthetic-run"
"""A run label's ``format``."""
FORMAT_VERSION = 1
"""The ``version`` of the manifest and of every run label."""
MANIFEST = "manifest.json"
RUNS = "runs"
"""The folder of the run shards and labels, relative to the dataset folder."""

SCENARIOS: tuple[str, ...] = ("highway", "local", "intersection", "aggressive")
"""Scenario names in their canonical order (a clip's ``scenario_index`` indexes it)."""
PARTS: tuple[str, ...] = ("train", "val", "test")
"""A clip's ``part``: whole runs, so no vehicle is in two parts."""

# -- clip geometry ------------------------------------------------------------------

DT = 0.1
"""Seconds between stored frames (the simulator records every step)."""
HISTORY_FRAMES = 30
"""Frames before the last observed one (3 s)."""
FUTURE_FRAMES = 50
"""Frames after it (5 s)."""
OBS_FRAME = HISTORY_FRAMES
"""Clip frame of the last observation (t_obs = 3 s)."""
CLIP_FRAMES = HISTORY_FRAMES + FUTURE_FRAMES + 1
"""Frames per clip, both ends included (8 s): clip frames ``0 .. CLIP_FRAMES - 1``."""
WINDOW_STRIDE = 2
"""Stored frames per window step: windows are at 5 Hz."""
SPEC = WindowSpec(
    dt=WINDOW_STRIDE * DT,
    n_hist=HISTORY_FRAMES // WINDOW_STRIDE + 1,
    n_fut=FUTURE_FRAMES // WINDOW_STRIDE,
    min_focal=1,
)
"""3 s history (16 points, the current one included) and 5 s future at 5 Hz."""

# -- ids ----------------------------------------------------------------------------

AGENT_ID_STRIDE = 1_000_000
"""``agent_id = run * AGENT_ID_STRIDE + vehicle number``: unique across the dataset."""
CLIP_ID_STRIDE = 1000
"""``clip = run * CLIP_ID_STRIDE + clip number in the run``."""

# -- run shards ---------------------------------------------------------------------

#: The columns of a run's parquet shard, in order, and their types; ``vt_<attribute>``
#: columns (float32, the vehicle's drawn vType attributes) follow.  Rows are sorted by
#: clip, frame and agent, so a clip is one contiguous block.
SHARD_COLUMNS: dict[str, pa.DataType] = {
    "clip": pa.int64(),  # clip id
    "run": pa.int32(),
    "frame": pa.int32(),  # clip frame, 0 .. CLIP_FRAMES - 1
    "time": pa.float64(),  # simulation time, s
    "agent_id": pa.int64(),
    "x": pa.float64(),  # vehicle centre, m
    "y": pa.float64(),
    "vx": pa.float32(),  # m/s
    "vy": pa.float32(),
    "speed": pa.float32(),
    "heading": pa.float32(),  # rad, counter-clockwise from +x
    "length": pa.float32(),  # m
    "width": pa.float32(),
    "lane": pa.string(),  # SUMO lane id
    "type": pa.string(),  # vehicle or truck
    "scenario": pa.string(),
}
DRIVER_PREFIX = "vt_"


def shard_schema(driver_attributes: Sequence[str]) -> pa.Schema:
    """The schema of a run shard whose vehicles carry ``driver_attributes`` (the vType
    attributes besides ``length`` and ``width``, in the generator's order)."""
    driver = [(f"{DRIVER_PREFIX}{name}", pa.float32()) for name in driver_attributes]
    return pa.schema([*SHARD_COLUMNS.items(), *driver])


def run_stem(index: int) -> str:
    """``run-00012`` for run 12."""
    return f"run-{index:05d}"


def shard_file(index: int) -> str:
    """Run ``index``'s parquet shard relative to the dataset folder (a run label's
    ``file``)."""
    return f"{RUNS}/{run_stem(index)}.parquet"


def label_path(root: str | Path, index: int) -> Path:
    """Run ``index``'s label file in the dataset folder ``root``."""
    return Path(root) / RUNS / f"{run_stem(index)}.json"


def _write_json(path: Path, data: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n")


def write_run(root: str | Path, index: int, table: pa.Table, label: dict[str, Any]) -> None:
    """Write run ``index``'s shard, then its label: a label means a complete run."""
    root = Path(root)
    with atomic_path(root / shard_file(index)) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    _write_json(label_path(root, index), label)


def read_run(root: str | Path, index: int) -> dict[str, Any] | None:
    """Run ``index``'s label, or ``None`` while the run is not complete (its label or
    its shard is missing)."""
    root = Path(root)
    label = label_path(root, index)
    if not label.is_file() or not (root / shard_file(index)).is_file():
        return None
    return json.loads(label.read_text())


# -- manifest -----------------------------------------------------------------------


def config_digest(config: Mapping[str, Any]) -> str:
    """A short hash of a generator configuration (JSON-ready): the ``config`` of every
    run label and the manifest's ``generator.config_digest``."""
    text = json.dumps(config, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_manifest(
    root: str | Path, generator: dict[str, Any], labels: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """Gather the labels of every run (in plan order) into ``manifest.json``.

    Args:
        root: dataset folder.
        generator: the generator's parameters (``seed`` among them).
        labels: each run's label (:func:`read_run`).

    Returns:
        the manifest written.
    """
    runs, clips, collisions = [], [], []
    for data in labels:
        clips += data["clips"]
        for c in data["collisions"]:
            members = [
                cl["clip"]
                for cl in data["clips"]
                if any(e["agents"] == c["agents"] for e in cl["events"]["collision"])
            ]
            collisions.append({**c, "clips": members})
        runs.append({k: v for k, v in data.items() if k not in ("clips", "collisions", "format")})
    manifest = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "seed": generator["seed"],
        "generator": generator,
        "runs": runs,
        "clips": clips,
        "collisions": collisions,
    }
    manifest["stats"] = dataset_stats(manifest)
    _write_json(Path(root) / MANIFEST, manifest)
    return manifest


def read_manifest(data_dir: str | Path) -> dict[str, Any]:
    """The manifest of a complete dataset folder, checked for format and version."""
    path = Path(data_dir) / MANIFEST
    if not path.is_file():
        runs = Path(data_dir) / RUNS
        partial = list(runs.glob("run-*.json")) if Path(data_dir).is_dir() else []
        hint = (
            f" ({len(partial)} runs are there: finish them with the same cftraj simulate command)"
            if partial
            else ""
        )
        raise DataError(f"{data_dir}: no manifest.json, not a complete synthetic dataset{hint}")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a cftraj synthetic dataset manifest: {exc}") from None
    if not isinstance(data, dict):
        raise DataError(
            f"{path}: not a cftraj synthetic dataset manifest: expected a JSON object, got "
            f"{type(data).__name__}"
        )
    if data.get("format") != FORMAT or data.get("version") != FORMAT_VERSION:
        raise DataError(
            f"{path}: not a cftraj synthetic dataset manifest (version {FORMAT_VERSION})"
        )
    return data


# -- stats --------------------------------------------------------------------------

EVENT_KINDS: tuple[str, ...] = ("following", "overtaking", "collision", "near_miss")
"""The event lists of a clip label's ``events`` (the stats count each)."""
STATS_KEYS: tuple[str, ...] = (
    "clips",
    "trajectories",
    "highway_trajectories",
    "local_trajectories",
    *EVENT_KINDS,
)
"""The counts of each row of the stats table, in order."""


def dataset_stats(manifest: dict[str, Any]) -> dict[str, Any]:
    """The dataset table (the manifest's ``stats``): per scenario and in total, clips,
    trajectories (agents in clips), highway vs local trajectories, and the number of
    each event (:data:`STATS_KEYS`)."""
    clips = pd.DataFrame(
        {
            "scenario": [c["scenario"] for c in manifest["clips"]],
            "road": [c["road"] for c in manifest["clips"]],
            "n_agents": [c["n_agents"] for c in manifest["clips"]],
            **{k: [len(c["events"][k]) for c in manifest["clips"]] for k in EVENT_KINDS},
        }
    )

    def row(df: pd.DataFrame) -> dict[str, int]:
        return {
            "clips": int(len(df)),
            "trajectories": int(df["n_agents"].sum()),
            "highway_trajectories": int(df.loc[df["road"] == "highway", "n_agents"].sum()),
            "local_trajectories": int(df.loc[df["road"] == "local", "n_agents"].sum()),
            **{k: int(df[k].sum()) for k in EVENT_KINDS},
        }

    per = {
        s: row(clips[clips["scenario"] == s]) for s in SCENARIOS if (clips["scenario"] == s).any()
    }
    return {"scenarios": per, "total": row(clips)}
