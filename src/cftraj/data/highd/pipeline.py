"""``prepare``: highD / inD / rounD recordings -> the cftraj dataset cache, with a
defects report.

The output is laid out as ``cftraj prepare ngsim``'s, so every model, ``evaluate`` and
``benchmark`` read it unchanged::

    train.npz, val.npz, test.npz   WindowSet per part (WindowSet.save; npz, no pickle)
    tracks/<NN>.parquet            cleaned 25 Hz tracks of each recording (metres)
    report.json                    written last, atomically: what was read, dropped, made

Each recording is read, cleaned (:func:`~cftraj.data.ngsim.tracks.clean_period`: the
same duplicate, gap, jump and short-track handling as NGSIM), indexed and its tracks
cached, one at a time; then each part's windows are gathered from all recordings into
arrays allocated once (:func:`~cftraj.data.ngsim.samples.gather_windows`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cftraj.data.highd.raw import (
    FORMATS,
    LANE_BLOCK,
    DroneFormat,
    Recording,
    discover_recordings,
    read_recording,
)
from cftraj.data.ngsim.pipeline import (
    REPORT,
    ProgressFactory,
    StageTimer,
    add_counts,
    no_progress,
    period_entry,
    read_prepared_report,
    write_parts,
)
from cftraj.data.ngsim.protocol import FRACTIONS, MIN_TRACK_SEC, PARTS, SPEC, STRIDE_SEC
from cftraj.data.ngsim.samples import (
    SampleIndex,
    sample_index,
    stride_frames,
    window_spec,
)
from cftraj.data.ngsim.tracks import (
    SPLIT_METHODS,
    PeriodTracks,
    clean_period,
    prepared_tracks_scene,
    save_tracks,
)
from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSet
from cftraj.errors import DataError
from cftraj.geometry import track_headings
from cftraj.io import write_json_atomic

#: The split evaluating the test part of every recording together.
POOLED_SPLIT = "all-recordings"

#: A step longer than this between consecutive 25 Hz frames is impossible (250 m/s).
MAX_JUMP_M = 10.0

#: inD / rounD: the neighbours of an ego are the agents within this many metres of it at
#: the last observed step.  It covers the metric grid their models pool over (13 x 7
#: cells of 4 m: a half-diagonal of 29.5 m).
NEIGHBOUR_RADIUS_M = 30.0


def _format(dataset: str) -> DroneFormat:
    if dataset not in FORMATS:
        raise DataError(f"unknown dataset {dataset!r}; choose from {', '.join(FORMATS)}")
    return FORMATS[dataset]


class _Settings(NamedTuple):
    """The cleaning and sampling arguments of :func:`prepare_drone`, which every
    recording and the report share (seconds, metres)."""

    stride_sec: float
    split_method: str
    min_track_sec: float
    max_jump_m: float


class _CleanedRecording(NamedTuple):
    """One recording after reading and cleaning, its raw rows already let go.

    Attributes:
        tracks: the cleaned tracks (metres, the recording's frame time).
        facts: :func:`~cftraj.data.highd.raw.read_recording`'s facts for the report.
        dt: seconds per source frame.
        stride: source frames between sample times.
        rows_read: rows of ``NN_tracks.csv``, invalid ones included.
    """

    tracks: PeriodTracks
    facts: dict[str, Any]
    dt: float
    stride: int
    rows_read: int


class _CleanedRecordings(NamedTuple):
    """Every recording cleaned and indexed, in name order, for the parts and the report.

    Attributes:
        done: each recording's cleaned tracks with its sample index.
        names: the recordings' names, in the order of ``done``.
        per_recording: name -> the recording's report entry (counts and facts).
        inputs_report: per tracks file, its path and rows read.
        dt: seconds per source frame, the same in every recording.
    """

    done: list[tuple[PeriodTracks, SampleIndex]]
    names: list[str]
    per_recording: dict[str, dict[str, Any]]
    inputs_report: list[dict[str, Any]]
    dt: float


def prepare_drone(
    dataset: str,
    inputs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    stride_sec: float = STRIDE_SEC,
    split_method: str = "hash",
    min_track_sec: float = MIN_TRACK_SEC,
    max_jump_m: float = MAX_JUMP_M,
    progress: ProgressFactory | None = None,
) -> dict[str, Any]:
    """Prepare highD, inD or rounD for cftraj; returns the report (also ``report.json``).

    Args:
        dataset: ``highd``, ``ind`` or ``round``.
        inputs: folders holding ``NN_tracks.csv`` (with ``NN_tracksMeta.csv`` and
            ``NN_recordingMeta.csv`` beside each), or ``NN_tracks.csv`` files.
        out_dir: the dataset folder to write.
        stride_sec: seconds between sample times of ego windows (a multiple of the
            recording's frame time, 0.04 s at 25 Hz).
        split_method: ``hash`` (70/10/20 of each recording's vehicles by a hash of
            (recording, id)) or ``cslstm`` (CS-LSTM's id ranges, per recording).
        min_track_sec: tracks shorter than this (after splitting) are dropped.
        max_jump_m: a longer step between consecutive frames splits a track.
        progress: factory of progress callbacks (see
            :data:`~cftraj.data.ngsim.pipeline.ProgressFactory`).

    Raises:
        DataError: bad inputs or arguments (one clear message).
    """
    t_start = time.perf_counter()
    fmt = _format(dataset)
    out_dir = Path(out_dir)
    progress = progress or no_progress
    settings = _Settings(stride_sec, split_method, min_track_sec, max_jump_m)
    _check_settings(settings)
    recordings = discover_recordings(inputs, fmt)
    if not recordings:
        raise DataError(f"no {fmt.title} input given (folders or NN_tracks.csv files)")
    out_dir.mkdir(parents=True, exist_ok=True)
    # No report means an unfinished preparation: load_windows refuses the folder.
    (out_dir / REPORT).unlink(missing_ok=True)
    timer = StageTimer()
    cleaned = _clean_recordings(recordings, fmt, settings, out_dir, timer, progress)
    stride = stride_frames(stride_sec, cleaned.dt)
    spec = window_spec(stride * cleaned.dt)
    meta = {
        "dataset": fmt.name,
        "units": "metres, seconds",
        "stride_sec": round(stride * cleaned.dt, 6),
        "split_method": split_method,
    }
    parts = write_parts(cleaned.done, spec, cleaned.names, meta, out_dir, timer, progress)
    report = _report(fmt, settings, cleaned, stride, parts, timer)
    report["seconds_total"] = round(time.perf_counter() - t_start, 3)
    write_json_atomic(out_dir / REPORT, report)
    return report


def _check_settings(settings: _Settings) -> None:
    """Refuse bad arguments before any file is read or written (split method first)."""
    if settings.split_method not in SPLIT_METHODS:
        raise DataError(
            f"unknown split method {settings.split_method!r}; choose from "
            f"{', '.join(SPLIT_METHODS)}"
        )
    if not settings.min_track_sec > 0 or not settings.max_jump_m > 0:
        raise DataError("min_track_sec and max_jump_m must be positive")


def _clean_recordings(
    recordings: Sequence[Recording],
    fmt: DroneFormat,
    settings: _Settings,
    out_dir: Path,
    timer: StageTimer,
    progress: ProgressFactory,
) -> _CleanedRecordings:
    """Read, clean, cache and index the recordings one at a time, so that only one
    recording's raw rows are in memory at once; all must share one frame rate."""
    done: list[tuple[PeriodTracks, SampleIndex]] = []
    per_recording: dict[str, dict[str, Any]] = {}
    inputs_report = []
    dt_seen: float | None = None
    with progress("reading and cleaning", len(recordings)) as advance:
        for rec in recordings:
            one = _read_and_clean(rec, fmt, settings, dt_seen, timer)
            dt_seen = one.dt
            inputs_report.append({"path": str(rec.tracks), "rows_read": one.rows_read})
            index = _cache_and_index(one, fmt, out_dir, timer)
            done.append((one.tracks, index))
            per_recording[one.tracks.name] = {**period_entry(one.tracks, index), **one.facts}
            advance(1)
    assert dt_seen is not None  # at least one recording was read
    names = [t.name for t, _ in done]
    return _CleanedRecordings(done, names, per_recording, inputs_report, dt_seen)


def _read_and_clean(
    rec: Recording,
    fmt: DroneFormat,
    settings: _Settings,
    dt_seen: float | None,
    timer: StageTimer,
) -> _CleanedRecording:
    """One recording read and cleaned; its raw rows go when this returns, before its
    tracks are written.  ``dt_seen`` is the earlier recordings' seconds per frame."""
    with timer("read"):
        raw, facts = read_recording(rec, fmt)
    if dt_seen is not None and abs(raw.dt - dt_seen) > 1e-9:
        raise DataError(
            f"{rec.recording_meta}: frameRate {1 / raw.dt:g} Hz differs from the other "
            f"recordings' {1 / dt_seen:g} Hz"
        )
    stride = stride_frames(settings.stride_sec, raw.dt)
    with timer("clean"):
        tracks = clean_period(
            raw,
            min_track_frames=int(round(settings.min_track_sec / raw.dt)) + 1,
            max_jump_m=settings.max_jump_m,
            split_method=settings.split_method,
        )
        if fmt.lanes:
            tracks = _with_headings(tracks)
    return _CleanedRecording(tracks, facts, raw.dt, stride, raw.num_rows + raw.rows_invalid)


def _cache_and_index(
    one: _CleanedRecording, fmt: DroneFormat, out_dir: Path, timer: StageTimer
) -> SampleIndex:
    """Write one recording's cleaned tracks to ``tracks/<NN>.parquet`` and index its
    sample times: highD's neighbours by lane, inD/rounD's within a radius (metres)."""
    tracks = one.tracks
    with timer("write_tracks"):
        save_tracks(tracks, out_dir / "tracks" / f"{tracks.name}.parquet")
    with timer("grid"):
        radius = None if fmt.lanes else NEIGHBOUR_RADIUS_M
        return sample_index(tracks, one.stride, radius_m=radius)


def _report(
    fmt: DroneFormat,
    settings: _Settings,
    cleaned: _CleanedRecordings,
    stride: int,
    parts: dict[str, dict[str, int]],
    timer: StageTimer,
) -> dict[str, Any]:
    """``report.json`` but for ``seconds_total``: what was read, dropped and made,
    totalled over the recordings and per recording; ``stride`` is in source frames."""
    totals = _totals(cleaned)
    return {
        "dataset": fmt.name,
        "source": fmt.title,
        "units": "metres, seconds; centres in a right-handed frame"
        + (" (highD's image y flipped: y = -(y_corner + height / 2))" if fmt.lanes else ""),
        "inputs": cleaned.inputs_report,
        "settings": _settings_report(fmt, settings, cleaned.dt, stride),
        "recordings": cleaned.names,
        "rows_read": int(sum(i["rows_read"] for i in cleaned.inputs_report)),
        "rows_kept": totals["rows_kept"],
        "rows_dropped": totals["rows_dropped"],
        "defects": totals["defects"],
        "vehicles": totals["vehicles"],
        "agents": totals["agents"],
        "parts": parts,
        "samples": {p: parts[p]["windows"] for p in PARTS},
        "per_recording": cleaned.per_recording,
        "timings_sec": {k: round(v, 3) for k, v in timer.seconds.items()},
    }


def _settings_report(
    fmt: DroneFormat, settings: _Settings, dt: float, stride: int
) -> dict[str, Any]:
    """The report's ``settings``: enough to tell two preparations apart; ``dt`` is the
    source's seconds per frame and ``stride`` the source frames between samples."""
    return {
        "source_dt": round(dt, 9),
        "dt": SPEC.dt,
        "n_hist": SPEC.n_hist,
        "n_fut": SPEC.n_fut,
        "stride_sec": round(stride * dt, 6),
        "split": "by vehicle within each recording",
        "split_method": settings.split_method,
        "fractions": list(FRACTIONS),
        "min_track_frames": int(round(settings.min_track_sec / dt)) + 1,
        "max_jump_m": settings.max_jump_m,
        "grid": (
            "13 x 3 cells of 15 ft (4.572 m), lanes left/same/right of the ego's"
            if fmt.lanes
            else f"metric (models); neighbours within {NEIGHBOUR_RADIUS_M:g} m"
        ),
    }


_COUNTED = ("rows_kept", "rows_dropped", "defects", "vehicles", "agents")


def _totals(cleaned: _CleanedRecordings) -> dict[str, Any]:
    """The counts of :data:`_COUNTED` summed over the recordings, in name order."""
    totals: dict[str, Any] = {}
    for name in cleaned.names:
        entry = cleaned.per_recording[name]
        add_counts(totals, {k: v for k, v in entry.items() if k in _COUNTED})
    return totals


def _with_headings(tracks: PeriodTracks) -> PeriodTracks:
    """highD headings from the direction of motion; a vehicle that has not moved yet
    faces its carriageway's direction (0 on the lower one, pi on the upper one)."""
    assert tracks.grid_lane is not None
    first = tracks.grid_lane[tracks.agent_ptr[:-1]] // LANE_BLOCK
    heading0 = np.where(first == 1, np.pi, 0.0)
    return dataclasses.replace(
        tracks, heading=track_headings(tracks.xy, tracks.agent_ptr, heading0)
    )


def _read_report(dataset: str, data_dir: Path) -> dict[str, Any]:
    data = read_prepared_report(data_dir, dataset, _format(dataset).title)
    if data.get("dataset") != dataset:
        raise DataError(
            f"{data_dir}: prepared as {data.get('dataset')!r}, not {dataset!r}; use "
            f"--dataset {data.get('dataset')} or prepare it with `cftraj prepare {dataset}`"
        )
    return data


def prepared_splits(dataset: str, data_dir: str | Path) -> tuple[str, ...]:
    """The evaluation splits of a prepared folder: all recordings together, then each."""
    report = _read_report(dataset, Path(data_dir))
    return (POOLED_SPLIT, *report.get("recordings", []))


def load_windows(
    dataset: str, data_dir: str | Path, split: str = POOLED_SPLIT, part: str = "test"
) -> WindowSet:
    """Windows of a prepared folder.

    Args:
        dataset: ``highd``, ``ind`` or ``round``.
        data_dir: the folder written by ``cftraj prepare <dataset>``.
        split: ``all-recordings`` or one recording's name (``01``...).
        part: ``train``, ``val`` or ``test``.

    Raises:
        DataError: unknown part, a folder that is not (fully) prepared or prepared as
            another dataset, or a recording that was not prepared.
    """
    data_dir = Path(data_dir)
    if part not in PARTS:
        raise DataError(f"unknown split part {part!r}; choose from {', '.join(PARTS)}")
    report = _read_report(dataset, data_dir)
    ws = WindowSet.load(data_dir / f"{part}.npz")
    if split != POOLED_SPLIT:
        if split not in ws.scene_names:
            raise DataError(
                f"{data_dir}: recording {split!r} was not prepared (prepared: "
                f"{', '.join(report.get('recordings', [])) or 'none'})"
            )
        ws = ws.subset(np.nonzero(ws.scene_index == ws.scene_names.index(split))[0])
    ws.metadata.update({"dataset": dataset, "split": split, "part": part})
    return ws


def load_recording_scene(dataset: str, data_dir: str | Path, name: str) -> Scene:
    """One recording's cleaned 25 Hz tracks from a prepared folder as a dense Scene."""
    data_dir = Path(data_dir)
    _read_report(dataset, data_dir)
    return prepared_tracks_scene(data_dir, name, "recording")
