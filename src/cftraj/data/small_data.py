"""The small-data protocol's datasets: a few clips of a synthetic dataset, as a tracker
would have recorded them.

Most users of a predictor have a small recording of their own, not a full benchmark,
and its positions come from a tracker that jitters.  :func:`derive_small` writes such a
dataset from a simulated one (``cftraj simulate``): a random subset of its clips, the
same number from each scenario and part in proportion (so every split keeps its train,
validation and test clips, and no vehicle moves between parts), every position and
velocity jittered by :class:`~cftraj.data.noise.TrackerNoise`.  The result is an
ordinary synthetic dataset folder that ``cftraj train`` and ``cftraj evaluate`` read
as they read the source; its manifest's ``derived`` says what it was made from and how.
"""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cftraj.data.noise import TrackerNoise, jitter_tracks
from cftraj.data.synthetic_format import DT, MANIFEST, dataset_stats, read_manifest
from cftraj.errors import CftrajError
from cftraj.io import write_json_atomic

__all__ = ["choose_clips", "derive_small"]


def choose_clips(clips: list[dict[str, Any]], n: int, seed: int) -> list[dict[str, Any]]:
    """About ``n`` of ``clips`` (manifest labels), drawn without replacement from each
    (scenario, part) group in proportion to its size, at least one per group; in the
    source's order."""
    if not 0 < n <= len(clips):
        raise CftrajError(f"asked for {n} clips of a dataset of {len(clips)}")
    rng = np.random.default_rng(seed)
    groups: dict[tuple[str, str], list[int]] = {}
    for i, c in enumerate(clips):
        groups.setdefault((c["scenario"], c["part"]), []).append(i)
    keep: list[int] = []
    for key in sorted(groups):
        members = groups[key]
        take = max(1, round(n * len(members) / len(clips)))
        keep += rng.choice(members, size=min(take, len(members)), replace=False).tolist()
    return [clips[i] for i in sorted(keep)]


def derive_small(
    source: str | Path,
    out: str | Path,
    clips: int,
    noise: TrackerNoise,
    seed: int = 0,
) -> dict[str, Any]:
    """Write the small dataset of ``clips`` clips of ``source`` with ``noise`` to
    ``out`` (a new folder) and return its manifest.

    Raises:
        CftrajError: ``out`` exists already (a user's folder is never replaced), or
            fewer clips than asked.
    """
    source, out = Path(source), Path(out)
    manifest = read_manifest(source)
    if out.exists():
        raise CftrajError(f"{out}: exists already; the small dataset is written to a new folder")
    chosen = choose_clips(manifest["clips"], clips, seed)
    ids = {int(c["clip"]) for c in chosen}
    runs = sorted({int(c["run"]) for c in chosen})
    by_index = {int(r["plan"]["index"]): r for r in manifest["runs"]}
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "runs").mkdir(parents=True)
    try:
        for run in runs:
            entry = by_index[run]
            table = pq.read_table(source / entry["file"], filters=[("clip", "in", sorted(ids))])
            df = jitter_tracks(
                table.to_pandas(),
                DT,
                noise,
                seed=seed * 1_000_003 + run,
                track=("clip", "agent_id"),
            )
            pq.write_table(pa.Table.from_pandas(df, schema=table.schema, preserve_index=False),
                           tmp / entry["file"])  # fmt: skip
        derived = {
            **{k: v for k, v in manifest.items() if k not in ("clips", "runs", "collisions")},
            "clips": chosen,
            "runs": [by_index[r] for r in runs],
            "collisions": [
                {**e, "clips": [c for c in e["clips"] if c in ids]}
                for e in manifest.get("collisions", [])
                if any(c in ids for c in e["clips"])
            ],
        }
        source_sha = hashlib.sha256((source / MANIFEST).read_bytes()).hexdigest()
        derived["stats"] = dataset_stats(derived)
        derived["derived"] = {
            "from": str(source),
            "from_manifest_sha256": source_sha,
            "clips": len(chosen),
            "seed": seed,
            "tracker_noise": asdict(noise),
        }
        write_json_atomic(tmp / MANIFEST, derived)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return derived
