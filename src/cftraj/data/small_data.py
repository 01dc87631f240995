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

:func:`slice_ethucy` does the same for real recordings: an ETH/UCY folder whose
training and validation files keep only the first fraction of each recording's time (a
shorter recording of the same places), the test recordings whole, so the standard
leave-one-out evaluation is unchanged.
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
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

__all__ = ["SLICE_FILE", "choose_clips", "derive_small", "slice_ethucy"]

#: What :func:`slice_ethucy` wrote, in its output folder.
SLICE_FILE = "slice.json"


@contextmanager
def _new_folder(out: Path) -> Iterator[Path]:
    """Yields ``out.partial`` (emptied first), renamed onto ``out`` on success and
    removed on any error, so a failed write leaves no folder behind."""
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
    with _new_folder(out) as tmp:
        (tmp / "runs").mkdir()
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
    return derived


def slice_ethucy(source: str | Path, out: str | Path, fraction: float) -> dict[str, Any]:
    """Write to ``out`` (a new folder) the ETH/UCY copy at ``source`` with every file
    of its ``train/`` and ``val/`` cut to the first ``fraction`` of its frame span, the
    ``all_data/`` recordings (the test scenes) copied whole; return what was kept per
    file (also written to ``out/slice.json``).  Lines are kept as they are.

    Raises:
        CftrajError: ``fraction`` not in (0, 1], or ``out`` exists already.
        DataError: ``source`` is not an ETH/UCY folder, or one of its files is not a
            ``frame ped x y`` file (naming the file and the line).
    """
    from cftraj.data.ethucy import check_root, read_ethucy_file
    from cftraj.data.table import read_text_csv

    source, out = Path(source), Path(out)
    if not 0 < fraction <= 1:
        raise CftrajError(f"fraction must be in (0, 1], got {fraction}")
    check_root(source)
    if out.exists():
        raise CftrajError(f"{out}: exists already; the slice is written to a new folder")
    files: dict[str, dict[str, int]] = {}
    with _new_folder(out) as tmp:
        for part in ("all_data", "train", "val"):
            (tmp / part).mkdir(parents=True)
            for path in sorted((source / part).glob("*.txt")):
                read_ethucy_file(path)  # refuses a bad file by name and line
                cells = read_text_csv(path, sep=r"\s+", header=None, dtype=str,
                                      keep_default_na=False, engine="c")  # fmt: skip
                kept = np.ones(len(cells), dtype=bool)
                if part != "all_data":
                    frame = cells[0].astype(np.float64).to_numpy()
                    first, last = float(frame.min()), float(frame.max())
                    kept = frame <= first + fraction * (last - first)
                cells[kept].to_csv(tmp / part / path.name, sep="\t", header=False, index=False)
                files[f"{part}/{path.name}"] = {"lines": len(cells), "kept": int(kept.sum())}
        info = {"from": str(source), "fraction": fraction, "files": files}
        write_json_atomic(tmp / SLICE_FILE, info)
    return info
