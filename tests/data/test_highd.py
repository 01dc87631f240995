"""highD, inD and rounD: coordinates, decimation, the lane grid, defects, and the CLI.

Every fixture recording is written by the tests in the exact file format of the
datasets (all the real columns, the unused ones filled with zeros), at 25 Hz.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cftraj.data.highd import (
    HIGHD,
    discover_recordings,
    load_recording_scene,
    load_windows,
    prepare_drone,
)
from cftraj.data.highd.raw import lane_grid, read_recording
from cftraj.data.ngsim import SPEC, load_tracks_cache
from cftraj.data.registry import get_dataset
from cftraj.data.windows import WindowSet
from cftraj.errors import DataError
from tests._cv_rmse import check_cv_rmse

HIGHD_TRACKS = (
    "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,"
    "frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,"
    "followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,"
    "rightAlongsideId,rightFollowingId,laneId"
).split(",")
HIGHD_TRACKS_META = (
    "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,"
    "traveledDistance,minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,"
    "numLaneChanges"
).split(",")
HIGHD_RECORDING_META = (
    "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,"
    "totalDrivenDistance,totalDrivenTime,numVehicles,numCars,numTrucks,"
    "upperLaneMarkings,lowerLaneMarkings"
).split(",")
DRONE_TRACKS = (
    "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,"
    "xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,"
    "lonAcceleration,latAcceleration"
).split(",")
DRONE_TRACKS_META = (
    "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class"
).split(",")
DRONE_RECORDING_META = (
    "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,"
    "numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter"
).split(",")

#: Three lanes each way: the upper carriageway's markings (image y, metres), then the
#: lower one's.  Lane ids as highD numbers them, top to bottom: 2, 3, 4 and 6, 7, 8.
UPPER = (8.0, 11.5, 15.0, 18.5)
LOWER = (21.0, 24.5, 28.0, 31.5)
LANE_TOP_Y = {2: 8.0, 3: 11.5, 4: 15.0, 6: 21.0, 7: 24.5, 8: 28.0}
LANE_W = 3.5


def highd_vehicle(
    vid: int,
    frames: np.ndarray,
    x_centre: np.ndarray,
    lane: int | np.ndarray,
    *,
    length: float = 4.5,
    width: float = 2.0,
) -> pd.DataFrame:
    """Rows of one highD vehicle: its box centred in ``lane``, corner coordinates."""
    frames = np.asarray(frames)
    lane = np.broadcast_to(np.asarray(lane), frames.shape)
    y_centre = np.array([LANE_TOP_Y[int(ln)] for ln in lane]) + LANE_W / 2
    return pd.DataFrame(
        {
            "frame": frames,
            "id": vid,
            "x": np.asarray(x_centre, float) - length / 2,
            "y": y_centre - width / 2,
            "width": length,
            "height": width,
            "laneId": lane,
        }
    )


def write_highd(
    folder: Path,
    name: str,
    rows: pd.DataFrame,
    *,
    classes: dict[int, str] | None = None,
    frame_rate: float = 25.0,
    drop: tuple[str, str] | None = None,
) -> Path:
    """The three files of one highD recording; ``drop`` = (file kind, column) to leave out."""
    folder.mkdir(parents=True, exist_ok=True)
    tracks = rows.reindex(columns=HIGHD_TRACKS, fill_value=0)
    ids = sorted(set(rows["id"]))
    first = rows.groupby("id")["frame"].min()
    last = rows.groupby("id")["frame"].max()
    lane = rows.groupby("id")["laneId"].first()
    meta = pd.DataFrame({"id": ids}).reindex(columns=HIGHD_TRACKS_META, fill_value=0)
    meta["initialFrame"] = first[ids].to_numpy()
    meta["finalFrame"] = last[ids].to_numpy()
    meta["class"] = [(classes or {}).get(i, "Car") for i in ids]
    meta["drivingDirection"] = [1 if lane[i] < 5 else 2 for i in ids]
    rec = pd.DataFrame({"id": [int(name)]}).reindex(columns=HIGHD_RECORDING_META, fill_value=0)
    rec["frameRate"] = frame_rate
    rec["upperLaneMarkings"] = ";".join(f"{v:g}" for v in UPPER)
    rec["lowerLaneMarkings"] = ";".join(f"{v:g}" for v in LOWER)
    frames = {"tracks": tracks, "tracksMeta": meta, "recordingMeta": rec}
    if drop is not None:
        frames[drop[0]] = frames[drop[0]].drop(columns=[drop[1]])
    for kind, df in frames.items():
        df.to_csv(folder / f"{name}_{kind}.csv", index=False)
    return folder / f"{name}_tracks.csv"


def random_recording(rng: np.random.Generator, n_vehicles: int = 30) -> pd.DataFrame:
    frames = np.arange(1, 401)
    rows = []
    for vid in range(1, n_vehicles + 1):
        lane = int(rng.choice([2, 3, 4, 6, 7, 8]))
        sign = 1 if lane > 5 else -1
        entry = int(rng.integers(0, 150))
        fr = frames[entry : entry + 250]
        x = rng.uniform(0, 400) + sign * rng.uniform(0.6, 1.2) * (fr - fr[0])
        x = x + 0.002 * sign * (fr - fr[0]) ** 1.5  # accelerating: CV has an error to measure
        rows.append(highd_vehicle(vid, fr, x, lane, length=rng.uniform(4, 5)))
    return pd.concat(rows)


def all_windows(dataset: str, out: Path) -> WindowSet:
    return WindowSet.concat(
        [load_windows(dataset, out, "all-recordings", p) for p in ("train", "val", "test")]
    )


def window_of(ws: WindowSet, ego: int, t: int) -> WindowSet:
    egos = ws.agent_id[ws.window_ptr[:-1]]
    w = np.nonzero((egos == ego) & (ws.t_obs_frame == t))[0]
    assert len(w) == 1, (ego, t)
    return ws.subset(w)


# -- coordinates ---------------------------------------------------------------------


def test_corner_becomes_centre_and_y_is_flipped(tmp_path: Path) -> None:
    frames = np.arange(1, 101)
    lower = highd_vehicle(1, frames, 100.0 + 1.0 * (frames - 1), 7, length=4.5, width=2.0)
    upper = highd_vehicle(2, frames, 300.0 - 1.2 * (frames - 1), 3, length=12.0, width=2.5)
    write_highd(tmp_path / "in", "01", pd.concat([lower, upper]), classes={2: "Truck"})
    raw, facts = read_recording(discover_recordings([tmp_path / "in"], HIGHD)[0], HIGHD)
    # Centre: corner + half the box; then the image's downward y is flipped.
    first = lower.iloc[0]
    assert raw.x[0] == pytest.approx(first["x"] + 4.5 / 2) == pytest.approx(100.0)
    assert raw.y[0] == pytest.approx(-(first["y"] + 2.0 / 2)) == pytest.approx(-26.25)
    assert (raw.length[0], raw.width[0]) == (4.5, 2.0)  # highD's width is the length
    out = tmp_path / "out"
    prepare_drone("highd", [tmp_path / "in"], out)
    tracks = load_tracks_cache(out / "tracks" / "01.parquet")
    assert tracks.dt == pytest.approx(0.04)
    a = int(np.nonzero(tracks.agent_id == 2)[0][0])
    rows = slice(tracks.agent_ptr[a], tracks.agent_ptr[a + 1])
    # The upper carriageway drives towards -x: heading pi, velocity -1.2 m/frame.
    np.testing.assert_allclose(np.abs(tracks.heading[rows]), math.pi, atol=1e-6)
    np.testing.assert_allclose(tracks.vel[rows, 0], -1.2 / 0.04, rtol=1e-5)
    np.testing.assert_allclose(tracks.xy[rows, 1], -(11.5 + 1.75))
    np.testing.assert_allclose(tracks.extent[a], [12.0, 2.5])
    b = int(np.nonzero(tracks.agent_id == 1)[0][0])
    np.testing.assert_allclose(tracks.heading[tracks.agent_ptr[b] : tracks.agent_ptr[b + 1]], 0)
    scene = load_recording_scene("highd", out, "01")
    assert scene.dt == pytest.approx(0.04) and scene.metadata["source"] == "highd"
    np.testing.assert_allclose(scene.positions[0, 0], [100.0, -26.25])
    ws = all_windows("highd", out)
    types = dict(zip(ws.agent_id.tolist(), ws.agent_type.tolist(), strict=True))
    assert types == {1: 1, 2: 4}  # vehicle, truck (AGENT_TYPES)
    assert facts["lanes"] == {
        "3": {"direction": 1, "lane_from_left": 1},
        "7": {"direction": 2, "lane_from_left": 1},
    }


def test_decimation_25_to_5_hz_and_window_counts(tmp_path: Path) -> None:
    frames = np.arange(1, 251)  # 10 s at 25 Hz
    x = 50.0 + 0.9 * (frames - 1) + 0.001 * (frames - 1) ** 2
    write_highd(tmp_path / "in", "01", highd_vehicle(5, frames, x, 7))
    out = tmp_path / "out"
    report = prepare_drone("highd", [tmp_path / "in"], out, stride_sec=1.0)
    ws = all_windows("highd", out)
    assert ws.spec.dt == SPEC.dt and (ws.spec.n_hist, ws.spec.n_fut) == (16, 25)
    # Sample times 1, 26, 51, ...: an ego needs 75 frames (3 s) before t and 5 after.
    np.testing.assert_array_equal(ws.t_obs_frame, [76, 101, 126, 151, 176, 201, 226])
    # Focal where all 125 future frames exist (t + 125 <= 250).
    np.testing.assert_array_equal(ws.focal, [True, True, False, False, False, False, False])
    # The window at t = 76 holds frames 1, 6, ..., 201: every fifth 25 Hz frame.
    want = x[np.arange(1, 202, 5) - 1].astype(np.float32)
    np.testing.assert_allclose(ws.pos[0, :, 0], want, rtol=1e-6)
    np.testing.assert_allclose(np.diff(ws.pos[0, :, 0]), np.diff(want), atol=1e-4)
    assert ws.valid[0].all() and ws.valid[6].sum() == 16 + 4
    assert report["settings"]["source_dt"] == pytest.approx(0.04)
    prepare_drone("highd", [tmp_path / "in"], tmp_path / "b", stride_sec=0.2)
    every = all_windows("highd", tmp_path / "b")
    np.testing.assert_array_equal(every.t_obs_frame, np.arange(76, 246, 5))
    with pytest.raises(DataError, match="multiple of 0.04"):
        prepare_drone("highd", [tmp_path / "in"], tmp_path / "c", stride_sec=0.1)


# -- the lane grid ---------------------------------------------------------------------


def test_lane_grid_in_both_driving_directions(tmp_path: Path) -> None:
    frames = np.arange(1, 251)
    k = frames - 1
    v = 1.0  # metres per frame, the same for everyone
    rows = []
    # Lower carriageway, driving +x: the ego in the middle lane 7; the median strip is
    # above it in the image, so lane 6 is its left and lane 8 its right.
    xe = 200.0 + v * k
    rows.append(highd_vehicle(1, frames, xe, 7))
    rows.append(highd_vehicle(2, frames, xe + 10.0, 7))  # ahead: lon round(8.19) = 8 -> 21
    rows.append(highd_vehicle(3, frames, xe - 5.0, 6))  # left, behind: lon 5 -> cell 5
    rows.append(highd_vehicle(4, frames, xe + 20.0, 8))  # right, ahead: lon 10 -> cell 36
    rows.append(highd_vehicle(5, frames, xe + 30.0, 7))  # beyond 90 ft: outside
    # Upper carriageway, driving -x: the ego in lane 3; lane 4 (below, by the median)
    # is its left, lane 2 its right, and "ahead" is towards -x.
    xu = 900.0 - v * k
    rows.append(highd_vehicle(11, frames, xu, 3))
    rows.append(highd_vehicle(12, frames, xu - 10.0, 3))  # ahead -> cell 21
    rows.append(highd_vehicle(13, frames, xu + 5.0, 4))  # left, behind -> cell 5
    rows.append(highd_vehicle(14, frames, xu - 20.0, 2))  # right, ahead -> cell 36
    # Across the median, level with ego 11: one lane id apart but never its neighbour.
    rows.append(highd_vehicle(15, frames, xu, 6))
    write_highd(tmp_path / "in", "02", pd.concat(rows))
    out = tmp_path / "out"
    prepare_drone("highd", [tmp_path / "in"], out)
    ws = all_windows("highd", out)
    for ego, nbs in {1: (2, 3, 4), 11: (12, 13, 14)}.items():
        sub = window_of(ws, ego, 76)
        got = dict(zip(sub.agent_id.tolist(), sub.extras["grid_cell"].tolist(), strict=True))
        assert got == {ego: -1, nbs[1]: 5, nbs[0]: 21, nbs[2]: 36}
        np.testing.assert_array_equal(sub.extras["grid_cell"], [-1, 5, 21, 36])
        assert sub.focal.tolist() == [True, False, False, False]
    lanes = window_of(ws, 11, 76).extras["lane"].tolist()
    assert lanes == [3, 4, 3, 2]  # the source laneId at t


def test_lane_grid_follows_the_markings_not_the_numbering() -> None:
    # Any laneId numbering: each id goes where its rows lie between the markings.
    upper, lower = np.array(UPPER), np.array(LOWER)
    lane_id = np.array([40, 40, 41, 42, 9, 8, 7])
    y = np.array([9.0, 9.5, 13.0, 17.0, 22.0, 26.0, 30.0])
    direction = np.array([1, 1, 1, 1, 2, 2, 2])
    grid, lanes = lane_grid(lane_id, y, direction, upper, lower)
    # Upper: counted from the median (bottom) up; lower: from the median (top) down.
    np.testing.assert_array_equal(grid, [102, 102, 101, 100, 200, 201, 202])
    assert lanes[42] == {"direction": 1, "lane_from_left": 0}


def test_lane_change_is_a_maneuver(tmp_path: Path) -> None:
    frames = np.arange(1, 301)
    lane = np.where(frames < 150, 7, 8)  # to the right (outer lane) at frame 150
    write_highd(tmp_path / "in", "01", highd_vehicle(1, frames, 1.0 * frames, lane))
    prepare_drone("highd", [tmp_path / "in"], tmp_path / "o")
    ws = all_windows("highd", tmp_path / "o")
    lat = dict(zip(ws.t_obs_frame.tolist(), ws.extras["lat_maneuver"].tolist(), strict=True))
    # Right (2) where the lane changes within 4 s (100 frames) of t.
    assert lat[76] == 2 and lat[226] == 2 and lat[276] == 0


# -- defects ---------------------------------------------------------------------------


def test_defects_are_handled_and_counted(tmp_path: Path) -> None:
    frames = np.arange(1, 201)
    a = highd_vehicle(1, frames, 100.0 + frames, 7)
    dup = a.iloc[[10, 11]]  # two duplicate rows
    b = highd_vehicle(2, frames, 100.0 + frames, 8)
    b = b[(b["frame"] < 90) | (b["frame"] > 95)]  # a gap: two pieces
    c = highd_vehicle(3, frames, 100.0 + frames, 6)
    c.loc[c["frame"] >= 120, "x"] += 50.0  # a jump of 50 m in 0.04 s: two pieces
    d = highd_vehicle(4, np.arange(1, 40), 400.0 + np.arange(1, 40), 7)  # 1.5 s: too short
    write_highd(tmp_path / "in", "03", pd.concat([a, dup, b, c, d]))
    report = prepare_drone("highd", [tmp_path / "in"], tmp_path / "out")
    defects = report["defects"]
    assert defects["duplicate_rows"] == 2
    assert defects["gaps_split"] == 1 and defects["jumps_split"] == 1
    assert defects["short_tracks_dropped"] == 1 and defects["vehicles_dropped"] == 1
    assert report["rows_dropped"]["duplicate"] == 2
    assert report["rows_dropped"]["short_track"] == 39
    assert report["rows_read"] == report["rows_kept"] + sum(report["rows_dropped"].values())
    assert report["per_recording"]["03"]["agents"] == 5  # 1, 2 twice, 3 twice
    assert json.loads((tmp_path / "out" / "report.json").read_text())["defects"] == defects


@pytest.mark.parametrize(
    ("kind", "column"),
    [
        ("tracks", "laneId"),
        ("tracks", "height"),
        ("tracksMeta", "drivingDirection"),
        ("recordingMeta", "lowerLaneMarkings"),
        ("recordingMeta", "frameRate"),
    ],
)
def test_missing_columns_are_named(tmp_path: Path, kind: str, column: str) -> None:
    frames = np.arange(1, 101)
    write_highd(tmp_path, "01", highd_vehicle(1, frames, frames * 1.0, 7), drop=(kind, column))
    with pytest.raises(DataError, match=rf"01_{kind}\.csv: missing column '{column}'"):
        prepare_drone("highd", [tmp_path], tmp_path / "out")


def test_bad_files_are_named(tmp_path: Path) -> None:
    frames = np.arange(1, 101)
    rows = highd_vehicle(1, frames, frames * 1.0, 7)
    path = write_highd(tmp_path / "a", "01", rows)
    (tmp_path / "a" / "01_tracksMeta.csv").unlink()
    with pytest.raises(DataError, match="no 01_tracksMeta.csv beside it"):
        prepare_drone("highd", [path], tmp_path / "out")
    write_highd(tmp_path / "b", "01", rows)
    meta = pd.read_csv(tmp_path / "b" / "01_tracksMeta.csv")
    meta["id"] = 7
    meta.to_csv(tmp_path / "b" / "01_tracksMeta.csv", index=False)
    with pytest.raises(DataError, match=r"01_tracks.csv: line 2: track 1 is not in 01_tracksMeta"):
        prepare_drone("highd", [tmp_path / "b"], tmp_path / "out")
    write_highd(tmp_path / "c", "01", rows, frame_rate=24.0)
    with pytest.raises(DataError, match="frameRate 24 Hz cannot be decimated to 5 Hz"):
        prepare_drone("highd", [tmp_path / "c"], tmp_path / "out")
    text = (tmp_path / "b" / "01_tracks.csv").read_text().splitlines()
    text[5] = text[5].replace(text[5].split(",")[2], "abc", 1)
    write_highd(tmp_path / "d", "01", rows)
    (tmp_path / "d" / "01_tracks.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(
        DataError,
        match=r"01_tracks.csv: cannot read as highD tracks: line 6, column 'x': not a number",
    ):
        prepare_drone("highd", [tmp_path / "d"], tmp_path / "out")
    with pytest.raises(DataError, match="no highD input given"):
        prepare_drone("highd", [], tmp_path / "out")
    with pytest.raises(DataError, match="no highD recording found"):
        prepare_drone("highd", [tmp_path / "out"], tmp_path / "out2")


# -- inD and rounD ---------------------------------------------------------------------


def write_centred(folder: Path, name: str, rows: pd.DataFrame, classes: dict[int, str]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    rows.reindex(columns=DRONE_TRACKS, fill_value=0).to_csv(
        folder / f"{name}_tracks.csv", index=False
    )
    ids = sorted(classes)
    meta = pd.DataFrame({"trackId": ids}).reindex(columns=DRONE_TRACKS_META, fill_value=0)
    meta["class"] = [classes[i] for i in ids]
    meta.to_csv(folder / f"{name}_tracksMeta.csv", index=False)
    rec = pd.DataFrame({"recordingId": [int(name)]}).reindex(
        columns=DRONE_RECORDING_META, fill_value=0
    )
    rec["frameRate"], rec["orthoPxToMeter"] = 25.0, 0.0126
    rec.to_csv(folder / f"{name}_recordingMeta.csv", index=False)


@pytest.mark.parametrize("dataset", ["ind", "round"])
def test_ind_and_round_take_centres_and_a_metric_grid(tmp_path: Path, dataset: str) -> None:
    frames = np.arange(0, 200)
    t = frames * 0.04

    def track(tid: int, x: np.ndarray, y: np.ndarray, heading_deg: float) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "trackId": tid,
                "frame": frames,
                "xCenter": x,
                "yCenter": y,
                "heading": heading_deg,
                "width": 1.8,
                "length": 4.4,
            }
        )

    rows = pd.concat(
        [
            track(0, 10 + 5 * t, 20 + 0 * t, 0.0),  # east
            track(1, 20 + 0 * t, 20 + 5 * t, 90.0),  # north, 15.8 m away at t: a neighbour
            track(2, 90 - 5 * t, 20 + 0 * t, 180.0),  # 50 m away at t: not a neighbour
            track(3, 12 + 0 * t, 15 + 0 * t, 270.0),  # a pedestrian standing still
        ]
    )
    classes = {0: "car", 1: "truck_bus" if dataset == "ind" else "truck", 2: "car", 3: "pedestrian"}
    write_centred(tmp_path / "in", "07", rows, classes)
    out = tmp_path / "out"
    report = prepare_drone(dataset, [tmp_path / "in"], out)
    assert report["recordings"] == ["07"] and report["dataset"] == dataset
    tracks = load_tracks_cache(out / "tracks" / "07.parquet")
    np.testing.assert_allclose(tracks.xy[: len(frames), 0], 10 + 5 * t)  # as given
    # Degrees counter-clockwise from +x become radians in (-pi, pi].
    np.testing.assert_allclose(
        tracks.heading[tracks.agent_ptr[:-1]], [0, math.pi / 2, math.pi, -math.pi / 2], atol=1e-6
    )
    ws = all_windows(dataset, out)
    sub = window_of(ws, 0, 75)
    assert sub.agent_id.tolist() == [0, 1, 3]  # ego first, then within 30 m by id
    assert sub.extras["grid_cell"].tolist() == [-1, -1, -1]
    assert sub.extras["lat_maneuver"].tolist() == [-1, -1, -1]
    assert sub.agent_type.tolist() == [1, 4, 2]  # vehicle, truck, pedestrian
    np.testing.assert_allclose(sub.extent[0], [4.4, 1.8])
    info = get_dataset(dataset)
    assert info.grid is not None and info.grid.kind == "metric"
    assert info.splits_in(out) == ("all-recordings", "07")
    assert (
        info.load(out, "07", "test").num_windows
        == info.load(out, "all-recordings", "test").num_windows
    )


# -- the command line and the registry -------------------------------------------------


def test_cli_prepare_and_evaluate_every_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cftraj.cli import main

    rng = np.random.default_rng(0)
    for name in ("01", "02"):
        write_highd(tmp_path / "in" / f"rec{name}", name, random_recording(rng))
    out = tmp_path / "out"
    assert main(["prepare", "highd", "--input", str(tmp_path / "in"), "--out", str(out)]) == 0
    assert "prepared highD into" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["recordings"] == ["01", "02"]
    info = get_dataset("highd")
    assert info.splits_in(out) == ("all-recordings", "01", "02")
    both = info.load(out, "all-recordings", "test")
    one, two = info.load(out, "01", "test"), info.load(out, "02", "test")
    assert one.num_windows + two.num_windows == both.num_windows > 0
    result = tmp_path / "cv.json"
    code = main(
        [
            "evaluate",
            "--model",
            "cv",
            "--dataset",
            "highd",
            "--data-dir",
            str(out),
            "--split",
            "all",
            "--out",
            str(result),
        ]
    )
    assert code == 0
    splits = [e["split"] for e in json.loads(result.read_text())]
    assert splits[:3] == ["all-recordings", "01", "02"]
    with pytest.raises(DataError, match="recording '05' was not prepared"):
        info.load(out, "05", "test")
    with pytest.raises(DataError, match="prepared as 'highd', not 'ind'"):
        get_dataset("ind").load(out, "all-recordings", "test")
    with pytest.raises(DataError, match="not a prepared highD folder"):
        load_windows("highd", tmp_path / "in")


def test_benchmark_writes_the_real_format(tmp_path: Path) -> None:
    from tests._benchmarks import load_benchmark

    bench = load_benchmark("highd_prepare")
    folder = bench.write_synthetic(tmp_path, 20_000, seed=1)
    assert pd.read_csv(folder / "01_tracks.csv", nrows=1).columns.tolist() == HIGHD_TRACKS
    assert pd.read_csv(folder / "01_tracksMeta.csv").columns.tolist() == HIGHD_TRACKS_META
    rec = pd.read_csv(folder / "01_recordingMeta.csv")
    assert rec.columns.tolist() == HIGHD_RECORDING_META
    report = prepare_drone("highd", [folder], tmp_path / "out")
    # laneId 2, 3, 4 (upper, top to bottom) and 6, 7, 8 (lower) sit between the markings.
    lanes = report["per_recording"]["01"]["lanes"]
    assert {k: (v["direction"], v["lane_from_left"]) for k, v in lanes.items()} == {
        "2": (1, 2),
        "3": (1, 1),
        "4": (1, 0),
        "6": (2, 0),
        "7": (2, 1),
        "8": (2, 2),
    }
    assert report["defects"]["duplicate_rows"] > 0 and report["samples"]["train"] > 0


def test_cv_rmse_matches_an_independent_computation(tmp_path: Path) -> None:
    rows = random_recording(np.random.default_rng(5))
    write_highd(tmp_path / "in", "04", rows)
    prepare_drone("highd", [tmp_path / "in"], tmp_path / "out")
    ws = all_windows("highd", tmp_path / "out")
    # Independent: centres straight from the fixture's corners, y flipped, by lookup.
    xy = {
        (int(v), int(f)): np.array([x + w / 2, -(y + h / 2)])
        for v, f, x, y, w, h in rows[["id", "frame", "x", "y", "width", "height"]].to_numpy()
    }
    ref = check_cv_rmse(ws, xy, step=5, min_focal=30)
    assert ref[-1] > 0.1
