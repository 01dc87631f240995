"""Run the plan of a synthetic dataset: one run, the process pool, resumption.

Each run is simulated (:mod:`cftraj.sim.runner`), cut into clips
(:mod:`cftraj.sim.clips`) and written as its parquet shard and label file; the manifest
is written once every planned run is complete.  The files and their layout are the
dataset format's (:mod:`cftraj.data.synthetic_format`); which runs there are is the
plan's (:mod:`cftraj.sim.plan`).

An interrupted job leaves only complete runs and no manifest; running the same command
again skips the runs already there.  A run's output depends only on the plan and
``(seed, run index)``, so ``--shard i/N`` jobs on different machines produce exactly
the files of a single job.

Everything imported here is torch-free: the pool's worker processes import this module.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from cftraj.data import synthetic_format as fmt
from cftraj.data.synthetic_format import AGENT_ID_STRIDE, CLIP_ID_STRIDE, DT, read_manifest
from cftraj.errors import CftrajError
from cftraj.sim.clips import CLIP_PARAMS, Clip, cut_clips
from cftraj.sim.config import config_digest, generator_params
from cftraj.sim.drivers import ATTRIBUTES
from cftraj.sim.plan import DEFAULT_CLIPS, RunPlan, in_shard, make_plan, scenario_names
from cftraj.sim.runner import Recording, simulate
from cftraj.sim.scenarios import SCENARIOS, make_setup
from cftraj.sim.workers import init_worker, run_in_worker

# read_manifest is the format's: re-exported for the readers that look for it here.
__all__ = [
    "default_workers",
    "generate_dataset",
    "generate_run",
    "pending_runs",
    "read_manifest",
]

#: The vType attributes stored as ``vt_*`` shard columns (length and width have their
#: own columns).
DRIVER_COLUMNS: tuple[str, ...] = tuple(n for n in ATTRIBUTES if n not in ("length", "width"))


# -- one run ------------------------------------------------------------------------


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
        "time": np.round(t["frame"].to_numpy() * DT, 1),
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
    for name in DRIVER_COLUMNS:
        cols[f"{fmt.DRIVER_PREFIX}{name}"] = vinfo[f"vt_{name}"].to_numpy(np.float32)
    schema = fmt.shard_schema(DRIVER_COLUMNS)
    return pa.table({k: np.asarray(v)[order] for k, v in cols.items()}, schema=schema)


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
        "start_time": round(clip.start * DT, 1),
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
    label = {
        "format": fmt.RUN_FORMAT,
        "version": fmt.FORMAT_VERSION,
        "plan": asdict(plan),
        "config": config_digest(),
        "file": fmt.shard_file(plan.index),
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
    fmt.write_run(out, plan.index, table, label)
    return {
        "index": plan.index,
        "clips": len(clips),
        "vehicle_steps": rec.vehicle_steps,
        "sim_s": sim_s,
        "wall_s": time.perf_counter() - t0,
    }


# -- a dataset ----------------------------------------------------------------------


def _read_run(out: Path, plan: RunPlan) -> dict[str, Any] | None:
    """The run's label if the run is complete and was made by this plan and
    configuration (``None`` while it is not complete)."""
    data = fmt.read_run(out, plan.index)
    if data is None:
        return None
    label = fmt.label_path(out, plan.index)
    if data.get("plan") != asdict(plan) or data.get("version") != fmt.FORMAT_VERSION:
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


def _write_manifest(
    out: Path, plans: Sequence[RunPlan], params: dict[str, Any]
) -> dict[str, Any] | None:
    """Write ``manifest.json`` once every planned run is complete, and return it
    (``None`` before)."""
    labels = []
    for plan in plans:
        data = _read_run(out, plan)
        if data is None:
            return None
        labels.append(data)
    return fmt.write_manifest(out, params, labels)


def generate_dataset(
    out: str | Path,
    n_clips: int = DEFAULT_CLIPS,
    scenarios: Sequence[str] | None = None,
    seed: int = 0,
    workers: int = 1,
    shard: tuple[int, int] = (0, 1),
    progress: Callable[[dict[str, Any]], None] | None = None,
    ray: str | None = None,
) -> dict[str, Any]:
    """Generate (or resume) a dataset in ``out``.

    Args:
        out: dataset folder.
        n_clips: about this many clips in total.
        scenarios: scenario names (default all four).
        seed: dataset seed; run ``k``'s seed is :func:`~cftraj.sim.plan.run_seed` ``(seed, k)``.
        workers: simulation processes (each runs one simulation at a time).
        shard: ``(i, N)``: only runs with ``index % N == i`` are simulated here.
        progress: called with each finished run's summary.
        ray: a Ray cluster's address (or ``local``): each run is a Ray task of one CPU
            writing into ``out``, which every node must see (:mod:`cftraj.cluster`);
            ``workers`` is then the CPUs of a ``local`` instance.

    Returns:
        ``{"runs": [...summaries], "manifest": manifest or None, "skipped": n, ...}``;
        the manifest is written once every planned run is complete.
    """
    out = Path(out)
    scenarios = scenario_names(scenarios)
    if workers < 1:
        raise CftrajError(f"--workers must be at least 1, got {workers}")
    plans = make_plan(n_clips, scenarios, seed)
    params = generator_params(n_clips, scenarios, seed)
    mine = in_shard(plans, shard)
    todo = [p for p in mine if _read_run(out, p) is None]
    (out / fmt.RUNS).mkdir(parents=True, exist_ok=True)
    summaries: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    if ray is not None:
        summaries = _on_ray(ray, todo, out, workers, progress)
    elif workers == 1 or len(todo) <= 1:
        for plan in todo:
            summaries.append(generate_run(plan, out))
            if progress is not None:
                progress(summaries[-1])
    else:
        # Longest runs first keeps the pool busy to the end.
        todo = sorted(todo, key=lambda p: (-p.duration * _cost(p.scenario), p.index))
        ctx = get_context("spawn")
        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(todo)),
            mp_context=ctx,
            # Workers die with this process, removing their temporary folders.
            initializer=init_worker,
            initargs=(os.getpid(),),
        )
        with pool:
            # Ctrl-C signals the terminal's whole process group: the workers, started
            # (by submit, with spawn) while SIGINT is ignored, keep it ignored, so only
            # this process sees the interrupt, and no worker prints a traceback.
            with _sigint_ignored():
                futures = [pool.submit(run_in_worker, generate_run, p, out) for p in todo]
            try:
                for fut in as_completed(futures):
                    summaries.append(fut.result())
                    if progress is not None:
                        progress(summaries[-1])
            except KeyboardInterrupt:
                # Runs being simulated are dropped (finished ones are kept; a run's files
                # appear only by renaming): stop the workers now rather than after them.
                for proc in list((getattr(pool, "_processes", None) or {}).values()):
                    proc.terminate()
                pool.shutdown(wait=True, cancel_futures=True)
                raise
            except BaseException:
                # Fail fast: runs not started yet are dropped (finished ones are kept).
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    wall = time.perf_counter() - t0
    manifest = _write_manifest(out, plans, params)
    return {
        "runs": sorted(summaries, key=lambda s: s["index"]),
        "planned": len(plans),
        "skipped": len(mine) - len(todo),
        "wall_s": wall,
        "manifest": manifest,
    }


def _on_ray(
    address: str,
    todo: Sequence[RunPlan],
    out: Path,
    workers: int,
    progress: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    """The runs as Ray tasks; the first that fails stops the others (finished ones are
    kept, as on one machine)."""
    from cftraj.cluster import ray_session, run_tasks

    todo = sorted(todo, key=lambda p: (-p.duration * _cost(p.scenario), p.index))
    summaries: list[dict[str, Any]] = []
    with ray_session(address, num_cpus=workers):
        for i, summary, error in run_tasks(generate_run, [(p, out) for p in todo]):
            if error is not None:
                raise CftrajError(
                    f"run {todo[i].index} ({todo[i].scenario}) failed on Ray: {error}"
                )
            summaries.append(summary)
            if progress is not None:
                progress(summary)
    return summaries


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored inside (where signals can be set: the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def pending_runs(
    out: str | Path,
    n_clips: int,
    scenarios: Sequence[str] | None,
    seed: int,
    shard: tuple[int, int] = (0, 1),
) -> list[RunPlan]:
    """The runs of this shard that ``out`` does not hold yet."""
    plans = make_plan(n_clips, scenario_names(scenarios), seed)
    return [p for p in in_shard(plans, shard) if _read_run(Path(out), p) is None]


def _cost(scenario: str) -> float:
    """Rough relative cost per simulated second (vehicles on the network)."""
    return {"highway": 3.0, "local": 1.0, "intersection": 1.0, "aggressive": 2.0}[scenario]


def default_workers() -> int:
    """The default number of simulation processes: the CPU count, at most 8."""
    return max(1, min(os.cpu_count() or 1, 8))
