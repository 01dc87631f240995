"""Generate a synthetic dataset: plan runs, simulate them (in parallel), write shards.

Layout of a dataset folder::

    DIR/runs/run-00012.parquet   clips of run 12, one row per vehicle per frame
    DIR/runs/run-00012.json      that run's plan, drawn parameters, clip labels and
                                 collisions (written after its parquet: the marker
                                 that the run is complete)
    DIR/manifest.json            written last, once every planned run is complete

Every file is written to a temporary name and renamed, so an interrupted job leaves
only complete shards and no manifest; running the same command again skips the runs
already there.  A run's output depends only on the plan and ``(seed, run index)``, so
``--shard i/N`` jobs on different machines produce exactly the files of a single job.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from cftraj import __version__
from cftraj.errors import CftrajError, DataError
from cftraj.io import atomic_path
from cftraj.sim import events as ev
from cftraj.sim.clips import (
    CLIP_FRAMES,
    FUTURE_FRAMES,
    HISTORY_FRAMES,
    OBS_FRAME,
    Clip,
    ClipParams,
    cut_clips,
)
from cftraj.sim.drivers import ATTRIBUTES, STEP_LENGTH, profile_ranges
from cftraj.sim.runner import (
    COLLISION_TYPES,
    CONTACT_TOLERANCE,
    SUMO_OPTIONS,
    Recording,
    simulate,
)
from cftraj.sim.scenarios import RANGES, SCENARIOS, make_setup
from cftraj.sim.sumo import sumo_version

FORMAT_VERSION = 1
DEFAULT_CLIPS = 3300
"""The original benchmark's size: about 3,300 clips across the four scenarios."""
N_FOLDS = 4
TEST_FOLD = 3
MIN_RUNS = 8
"""Runs per scenario at least (when it has that many clips): two per fold, so every
fold, and the validation part, holds whole runs."""
MAX_CLIPS_PER_RUN = 40

#: Neighbourhood and collision share of each scenario's clips.
CLIP_PARAMS: dict[str, ClipParams] = {
    "highway": ClipParams(radius=100.0, max_agents=16, collision_share=0.2),
    "local": ClipParams(radius=300.0, max_agents=16, collision_share=0.2),
    "intersection": ClipParams(radius=80.0, max_agents=16, collision_share=0.45),
    "aggressive": ClipParams(radius=80.0, max_agents=16, collision_share=0.6),
}
#: Simulated seconds per clip of a run (after the warm-up), so runs have room for
#: clips that do not overlap much, and the aggressive runs for enough collisions.
SECONDS_PER_CLIP: dict[str, float] = {
    "highway": 2.0,
    "local": 4.0,
    "intersection": 5.0,
    "aggressive": 5.0,
}
AGENT_ID_STRIDE = 1_000_000
"""``agent_id = run * AGENT_ID_STRIDE + vehicle number``: unique across the dataset."""
CLIP_ID_STRIDE = 1000
"""``clip = run * CLIP_ID_STRIDE + clip number in the run``."""


@dataclass(frozen=True)
class RunPlan:
    """One simulation run of the plan.

    ``variant`` is the run's number within its scenario; ``fold`` is ``variant % 4``
    (fold 3 is the test fold) and ``part`` is ``test``, ``val`` (every second run of
    fold 2) or ``train``.
    """

    index: int
    scenario: str
    variant: int
    n_clips: int
    duration: float
    seed: int
    fold: int
    part: str

    @property
    def stem(self) -> str:
        return f"run-{self.index:05d}"


def run_seed(seed: int, index: int) -> int:
    """The seed of run ``index``: a function of ``(seed, index)`` only."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def parse_scenarios(text: str | Sequence[str] | None) -> list[str]:
    """Scenario names from ``a,b,c`` (kept in the canonical order, duplicates dropped)."""
    if text is None:
        return list(SCENARIOS)
    names = text.split(",") if isinstance(text, str) else list(text)
    names = [n.strip() for n in names if n.strip()]
    bad = [n for n in names if n not in SCENARIOS]
    if bad or not names:
        raise CftrajError(
            f"unknown scenario(s) {', '.join(bad) or '(none)'}; choose from {', '.join(SCENARIOS)}"
        )
    return [s for s in SCENARIOS if s in names]


def parse_shard(text: str | None) -> tuple[int, int]:
    """``i/N`` -> ``(i, N)`` with ``0 <= i < N``; ``None`` is ``(0, 1)``."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise CftrajError(f"--shard must look like i/N (e.g. 0/4), got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise CftrajError(f"--shard {text}: need 0 <= i < N")
    return i, n


def _split(total: int, parts: int) -> list[int]:
    return [total // parts + (k < total % parts) for k in range(parts)]


def make_plan(n_clips: int, scenarios: Sequence[str], seed: int) -> list[RunPlan]:
    """All runs of a dataset of about ``n_clips`` clips, split evenly over ``scenarios``."""
    if n_clips < 1:
        raise CftrajError(f"--clips must be at least 1, got {n_clips}")
    plans: list[RunPlan] = []
    for scenario, n_s in zip(scenarios, _split(n_clips, len(scenarios)), strict=True):
        if n_s == 0:
            continue
        n_runs = n_s if n_s < MIN_RUNS else max(MIN_RUNS, math.ceil(n_s / MAX_CLIPS_PER_RUN))
        for variant, quota in enumerate(_split(n_s, n_runs)):
            index = len(plans)
            warm = 40.0 if scenario in ("intersection", "aggressive") else 15.0
            record = quota * SECONDS_PER_CLIP[scenario] + CLIP_FRAMES * STEP_LENGTH
            fold = variant % N_FOLDS
            part = "test" if fold == TEST_FOLD else "val" if variant % 8 == 6 else "train"
            plans.append(
                RunPlan(
                    index=index,
                    scenario=scenario,
                    variant=variant,
                    n_clips=quota,
                    duration=round(warm + max(record, 30.0), 1),
                    seed=run_seed(seed, index),
                    fold=fold,
                    part=part,
                )
            )
    return plans


# -- one run ------------------------------------------------------------------------


def _readable(path: Path) -> None:
    """Give a temporary file (created owner-only) the permissions of a normal file."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def _write_json(path: Path, data: Any) -> None:
    """JSON written atomically (temporary name, fsync, rename), deterministic bytes."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        _readable(tmp)


def _setup_rng(plan: RunPlan, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([plan.seed, stream]))


def _run_table(plan: RunPlan, rec: Recording, clips: list[Clip]) -> pa.Table:
    """The parquet rows of a run's clips: one per member per frame present."""
    tracks = rec.tracks
    frame = tracks["frame"].to_numpy()
    vehicle = tracks["vehicle"].to_numpy()
    empty = np.zeros(0, np.int64)
    rows, clip_id, start = [empty], [empty], [empty]
    for clip in clips:
        r = np.nonzero(
            (frame >= clip.start) & (frame <= clip.end) & np.isin(vehicle, clip.members)
        )[0]
        rows.append(r)
        clip_id.append(np.full(len(r), plan.index * CLIP_ID_STRIDE + clip.index, np.int64))
        start.append(np.full(len(r), clip.start, np.int64))
    rows, clip_id, start = (np.concatenate(x) for x in (rows, clip_id, start))
    t = tracks.iloc[rows]
    veh = t["vehicle"].to_numpy()
    vinfo = rec.vehicles.iloc[veh]
    # Rows sorted by clip, frame, agent: a clip is one contiguous block.
    order = np.lexsort((veh, t["frame"].to_numpy(), clip_id))
    cols: dict[str, Any] = {
        "clip": clip_id,
        "run": np.full(len(t), plan.index, np.int32),
        "frame": (t["frame"].to_numpy() - start).astype(np.int32),
        "time": np.round(t["frame"].to_numpy() * STEP_LENGTH, 1),
        "agent_id": plan.index * AGENT_ID_STRIDE + veh.astype(np.int64),
        "x": t["x"].to_numpy(np.float64),
        "y": t["y"].to_numpy(np.float64),
        "vx": t["vx"].to_numpy(np.float32),
        "vy": t["vy"].to_numpy(np.float32),
        "speed": t["speed"].to_numpy(np.float32),
        "heading": t["heading"].to_numpy(np.float32),
        "length": vinfo["vt_length"].to_numpy(np.float32),
        "width": vinfo["vt_width"].to_numpy(np.float32),
        "lane": t["lane"].to_numpy().astype(str),
        "type": vinfo["type"].to_numpy().astype(str),
        "scenario": np.full(len(t), plan.scenario),
    }
    for name in ATTRIBUTES:
        if name not in ("length", "width"):
            cols[f"vt_{name}"] = vinfo[f"vt_{name}"].to_numpy(np.float32)
    table = pa.table({k: np.asarray(v)[order] for k, v in cols.items()})
    return table.replace_schema_metadata(None)


def _agent(plan: RunPlan, v: int) -> int:
    return plan.index * AGENT_ID_STRIDE + int(v)


def _clip_label(plan: RunPlan, rec: Recording, clip: Clip) -> dict[str, Any]:
    a = lambda v: _agent(plan, v)  # noqa: E731
    e = clip.events
    return {
        "clip": plan.index * CLIP_ID_STRIDE + clip.index,
        "run": plan.index,
        "scenario": plan.scenario,
        "scenario_index": SCENARIOS.index(plan.scenario),
        "fold": plan.fold,
        "part": plan.part,
        "kind": clip.kind,
        "road": rec.setup.road,
        "start_time": round(clip.start * STEP_LENGTH, 1),
        "anchor": a(clip.anchor),
        "n_agents": int(len(clip.members)),
        "events": {
            "following": [[a(f), a(ld)] for f, ld in e["following"]],
            "overtaking": [[a(x), a(y)] for x, y in e["overtaking"]],
            "near_miss": [[a(f), a(ld), ttc] for f, ld, ttc in e["near_miss"]],
            "collision": [
                {
                    "agents": [a(c["agents"][0]), a(c["agents"][1])],
                    "frame": c["frame"],
                    "type": c["type"],
                }
                for c in e["collision"]
            ],
        },
    }


def generate_run(plan: RunPlan, out: Path) -> dict[str, Any]:
    """Simulate one planned run and write its parquet shard and label file.

    Returns a summary for progress reports (``clips``, ``vehicle_steps``, ``wall_s``).
    """
    t0 = time.perf_counter()
    setup = make_setup(plan.scenario, _setup_rng(plan, 0), plan.duration, plan.variant)
    sumo_seed = int(_setup_rng(plan, 1).integers(2**31 - 1))
    rec = simulate(setup, sumo_seed)
    sim_s = time.perf_counter() - t0
    clips = cut_clips(rec, plan.n_clips, CLIP_PARAMS[plan.scenario], _setup_rng(plan, 2))
    table = _run_table(plan, rec, clips)
    runs = out / "runs"
    with atomic_path(runs / f"{plan.stem}.parquet") as tmp:
        pq.write_table(table, tmp, compression="zstd")
        _readable(tmp)
    label = {
        "format": "cftraj-synthetic-run",
        "version": FORMAT_VERSION,
        "plan": asdict(plan),
        "config": config_digest(),
        "file": f"runs/{plan.stem}.parquet",
        "params": setup.params,
        "road": setup.road,
        "warmup_s": setup.warmup,
        "sumo_seed": sumo_seed,
        "n_vehicles": len(rec.vehicles),
        "vehicle_steps": rec.vehicle_steps,
        "n_rows": table.num_rows,
        "rejected_collision_reports": rec.rejected,
        "collisions": [
            {
                "run": plan.index,
                "time": c["time"],
                "frame": c["frame"],
                "agents": [_agent(plan, c["a"]), _agent(plan, c["b"])],
                "type": c["type"],
                "sumo_type": c["sumo_type"],
                "lane": c["lane"],
                "box_gap_m": c["gap_m"],
            }
            for c in rec.collisions
        ],
        "clips": [_clip_label(plan, rec, c) for c in clips],
    }
    _write_json(runs / f"{plan.stem}.json", label)
    return {
        "index": plan.index,
        "clips": len(clips),
        "vehicle_steps": rec.vehicle_steps,
        "sim_s": sim_s,
        "wall_s": time.perf_counter() - t0,
    }


# -- a dataset ----------------------------------------------------------------------


def _read_run(out: Path, plan: RunPlan) -> dict[str, Any] | None:
    """The run's label file if the run is complete and matches ``plan``."""
    label = out / "runs" / f"{plan.stem}.json"
    if not label.is_file() or not (out / "runs" / f"{plan.stem}.parquet").is_file():
        return None
    data = json.loads(label.read_text())
    if data.get("plan") != asdict(plan) or data.get("version") != FORMAT_VERSION:
        raise CftrajError(
            f"{label}: run {plan.index} was generated with other parameters "
            f"({data.get('plan')}); use another --out folder or delete {out}"
        )
    if data.get("config") != config_digest():
        raise CftrajError(
            f"{label}: run {plan.index} was generated by another generator configuration "
            "(driver ranges, scenarios, SUMO or cftraj version); use another --out folder "
            f"or delete {out}"
        )
    return data


def generator_params(n_clips: int, scenarios: Sequence[str], seed: int) -> dict[str, Any]:
    """Everything that defines the dataset besides the code: written to the manifest."""
    return {
        "seed": seed,
        "clips": n_clips,
        "scenarios": list(scenarios),
        "config_digest": config_digest(),
        **_config(),
    }


def _config() -> dict[str, Any]:
    """The generator's configuration, independent of the dataset's size and seed."""
    return {
        "format_version": FORMAT_VERSION,
        "sumo_version": sumo_version(),
        "cftraj_version": __version__,
        "step_length_s": STEP_LENGTH,
        "clip": {
            "frames": CLIP_FRAMES,
            "history_frames": HISTORY_FRAMES,
            "future_frames": FUTURE_FRAMES,
            "obs_frame": OBS_FRAME,
            "hz": round(1 / STEP_LENGTH),
        },
        "clip_params": {k: asdict(v) for k, v in CLIP_PARAMS.items()},
        "seconds_per_clip": SECONDS_PER_CLIP,
        "sumo_options": list(SUMO_OPTIONS),
        "contact_tolerance_m": CONTACT_TOLERANCE,
        "collision_types": COLLISION_TYPES,
        "events": {
            "follow_headway_s": ev.FOLLOW_HEADWAY,
            "follow_min_gap_m": ev.FOLLOW_MIN_GAP,
            "follow_min_speed": ev.FOLLOW_MIN_SPEED,
            "follow_min_frames": ev.FOLLOW_MIN_FRAMES,
            "near_miss_ttc_s": ev.NEAR_MISS_TTC,
            "pass_margin_m": ev.PASS_MARGIN,
            "pass_lateral_m": ev.PASS_LATERAL,
            "pass_window_frames": ev.PASS_WINDOW,
        },
        "scenario_ranges": {k: {n: list(r) for n, r in v.items()} for k, v in RANGES.items()},
        "driver_profiles": profile_ranges(),
        "folds": {
            "n": N_FOLDS,
            "test_fold": TEST_FOLD,
            "rule": "fold = run's number within its scenario mod 4; fold 3 is test; "
            "val = every second run of fold 2 (number mod 8 == 6); the rest is train",
        },
        "ids": {
            "agent_id": f"run * {AGENT_ID_STRIDE} + vehicle",
            "clip": f"run * {CLIP_ID_STRIDE} + k",
        },
    }


def config_digest() -> str:
    """A short hash of :func:`_config`: runs made under another configuration are never
    mixed into a dataset when resuming."""
    text = json.dumps(_config(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_manifest(out: Path, plans: Sequence[RunPlan], params: dict[str, Any]) -> dict[str, Any]:
    """Gather the run label files into ``manifest.json`` (all runs must be complete)."""
    runs, clips, collisions = [], [], []
    for plan in plans:
        data = _read_run(out, plan)
        if data is None:
            raise CftrajError(f"{out}: run {plan.index} is not complete")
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
        "format": "cftraj-synthetic",
        "version": FORMAT_VERSION,
        "seed": params["seed"],
        "generator": params,
        "runs": runs,
        "clips": clips,
        "collisions": collisions,
    }
    manifest["stats"] = dataset_stats(manifest)
    _write_json(out / "manifest.json", manifest)
    return manifest


def generate_dataset(
    out: str | Path,
    n_clips: int = DEFAULT_CLIPS,
    scenarios: Sequence[str] | None = None,
    seed: int = 0,
    workers: int = 1,
    shard: tuple[int, int] = (0, 1),
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Generate (or resume) a dataset in ``out``.

    Args:
        out: dataset folder.
        n_clips: about this many clips in total.
        scenarios: scenario names (default all four).
        seed: dataset seed; run ``k``'s seed is :func:`run_seed` ``(seed, k)``.
        workers: simulation processes (each runs one simulation at a time).
        shard: ``(i, N)``: only runs with ``index % N == i`` are simulated here.
        progress: called with each finished run's summary.

    Returns:
        ``{"runs": [...summaries], "manifest": manifest or None, "skipped": n, ...}``;
        the manifest is written once every planned run is complete.
    """
    out = Path(out)
    scenarios = parse_scenarios(scenarios)
    if workers < 1:
        raise CftrajError(f"--workers must be at least 1, got {workers}")
    plans = make_plan(n_clips, scenarios, seed)
    params = generator_params(n_clips, scenarios, seed)
    mine = [p for p in plans if p.index % shard[1] == shard[0]]
    todo = [p for p in mine if _read_run(out, p) is None]
    (out / "runs").mkdir(parents=True, exist_ok=True)
    summaries: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    if workers == 1 or len(todo) <= 1:
        for plan in todo:
            summaries.append(generate_run(plan, out))
            if progress is not None:
                progress(summaries[-1])
    else:
        # Longest runs first keeps the pool busy to the end.
        todo = sorted(todo, key=lambda p: (-p.duration * _cost(p.scenario), p.index))
        ctx = get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
            futures = [pool.submit(generate_run, p, out) for p in todo]
            try:
                for fut in as_completed(futures):
                    summaries.append(fut.result())
                    if progress is not None:
                        progress(summaries[-1])
            except BaseException:
                # Fail fast: runs not started yet are dropped (finished ones are kept).
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    wall = time.perf_counter() - t0
    complete = all(_read_run(out, p) is not None for p in plans)
    manifest = write_manifest(out, plans, params) if complete else None
    return {
        "runs": sorted(summaries, key=lambda s: s["index"]),
        "planned": len(plans),
        "skipped": len(mine) - len(todo),
        "wall_s": wall,
        "manifest": manifest,
    }


def pending_runs(
    out: str | Path,
    n_clips: int,
    scenarios: Sequence[str] | None,
    seed: int,
    shard: tuple[int, int] = (0, 1),
) -> list[RunPlan]:
    """The runs of this shard that ``out`` does not hold yet."""
    plans = make_plan(n_clips, parse_scenarios(scenarios), seed)
    return [p for p in plans if p.index % shard[1] == shard[0] and _read_run(Path(out), p) is None]


def _cost(scenario: str) -> float:
    """Rough relative cost per simulated second (vehicles on the network)."""
    return {"highway": 3.0, "local": 1.0, "intersection": 1.0, "aggressive": 2.0}[scenario]


# -- reading ------------------------------------------------------------------------


def read_manifest(data_dir: str | Path) -> dict[str, Any]:
    """The manifest of a complete dataset folder."""
    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        partial = (
            list((Path(data_dir) / "runs").glob("run-*.json")) if Path(data_dir).is_dir() else []
        )
        hint = (
            f" ({len(partial)} runs are there: finish them with the same cftraj simulate command)"
            if partial
            else ""
        )
        raise DataError(f"{data_dir}: no manifest.json, not a complete synthetic dataset{hint}")
    data = json.loads(path.read_text())
    if data.get("format") != "cftraj-synthetic" or data.get("version") != FORMAT_VERSION:
        raise DataError(
            f"{path}: not a cftraj synthetic dataset manifest (version {FORMAT_VERSION})"
        )
    return data


EVENT_KINDS = ("following", "overtaking", "collision", "near_miss")


def dataset_stats(manifest: dict[str, Any]) -> dict[str, Any]:
    """The dataset table: per scenario and in total, clips, trajectories (agents in
    clips), highway vs local trajectories, and the number of each event."""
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


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 8))
