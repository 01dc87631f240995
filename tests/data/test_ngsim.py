"""NGSIM US-101 / I-80: readers, cleaning, grid, split, windows, .mat files and CV.

Every fixture is written by the tests themselves in the two raw formats (the CSV
export and the original per-period text files), in feet like the real data.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cftraj.data.ngsim import (
    FOOT,
    PERIODS,
    SPEC,
    assign_parts,
    clean_period,
    cslstm_from_windows,
    cslstm_windows,
    grid_cell,
    load_period_scene,
    load_tracks_cache,
    load_windows,
    maneuver_labels,
    prepare_ngsim,
    read_cslstm_mat,
    read_ngsim_csv,
    read_ngsim_txt,
    write_cslstm_mat,
)
from cftraj.data.ngsim.raw import TXT_COLUMNS, locate_txt
from cftraj.data.registry import get_dataset
from cftraj.data.windows import WindowSet
from cftraj.errors import DataError
from tests._cv_rmse import check_cv_rmse

#: 2005-06-15 07:50 Pacific daylight time, ms since the epoch.
T_0750 = 1118847000000
CSV_NAMES = {  # the CSV export's columns, in deliberately mixed case
    "Vehicle_ID": "vehicle_id",
    "Frame_ID": "Frame_ID",
    "Total_Frames": "Total_Frames",
    "Global_Time": "GLOBAL_TIME",
    "Local_X": "Local_X",
    "Local_Y": "local_y",
    "Global_X": "Global_X",
    "Global_Y": "Global_Y",
    "v_Length": "v_length",
    "v_Width": "v_Width",
    "v_Class": "v_Class",
    "v_Vel": "v_Vel",
    "v_Acc": "v_Acc",
    "Lane_ID": "Lane_ID",
    "Preceding": "Preceding",
    "Following": "Following",
    "Space_Headway": "Space_Headway",
    "Time_Headway": "Time_Headway",
}


def vehicle(
    vid: int,
    frames: np.ndarray | range,
    x_ft: float | np.ndarray,
    y_ft: float | np.ndarray,
    lane: int | np.ndarray,
    *,
    length: float = 15.0,
    width: float = 6.0,
    v_class: int = 2,
    t0: int = T_0750,
) -> pd.DataFrame:
    """Rows of one vehicle in the 18-column layout (feet)."""
    frames = np.asarray(frames, dtype=np.int64)
    n = len(frames)
    full = lambda v: np.broadcast_to(np.asarray(v), (n,)).copy()  # noqa: E731
    return pd.DataFrame(
        {
            "Vehicle_ID": vid,
            "Frame_ID": frames,
            "Total_Frames": n,
            "Global_Time": t0 + (frames - frames.min()) * 100,
            "Local_X": full(x_ft).astype(float),
            "Local_Y": full(y_ft).astype(float),
            "Global_X": 6451000.5,
            "Global_Y": 1873000.25,
            "v_Length": length,
            "v_Width": width,
            "v_Class": v_class,
            "v_Vel": 30.0,
            "v_Acc": 0.0,
            "Lane_ID": full(lane).astype(int),
            "Preceding": 0,
            "Following": 0,
            "Space_Headway": 0.0,
            "Time_Headway": 0.0,
        }
    )


def write_txt(path: Path, rows: pd.DataFrame) -> Path:
    """The original text format: no header, columns separated by runs of spaces."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(_lines(rows, TXT_COLUMNS, "   ")))
    return path


def _lines(rows: pd.DataFrame, columns: tuple[str, ...], sep: str) -> list[str]:
    cols = [np.array([str(v) for v in rows[c].tolist()], dtype=object) for c in columns]
    text = cols[0]
    for col in cols[1:]:
        text = text + sep + col
    return list("  " + text + "\n")


def write_csv(path: Path, rows_by_location: dict[str, pd.DataFrame]) -> Path:
    """The CSV export: all locations in one file, mixed-case header, extra columns."""
    frames = []
    for loc, rows in rows_by_location.items():
        df = rows.rename(columns=CSV_NAMES)
        for extra in ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement"):
            df[extra] = 0
        df["Location"] = loc
        frames.append(df)
    pd.concat(frames, ignore_index=True).to_csv(path, index=False)
    return path


def random_period(rng: np.random.Generator, n_vehicles: int, n_frames: int) -> pd.DataFrame:
    """Vehicles in three lanes with varying speed and some lane changes (feet)."""
    out = []
    for vid in range(1, n_vehicles + 1):
        start = int(rng.integers(1, n_frames // 2))
        n = int(rng.integers(90, n_frames - start + 1)) if n_frames - start > 90 else 90
        k = np.arange(n)
        speed = rng.uniform(20, 60)  # ft/s
        accel = rng.uniform(-1.5, 1.5)
        y = rng.uniform(0, 200) + speed * k * 0.1 + 0.5 * accel * (k * 0.1) ** 2
        y += 3 * np.sin(k * 0.05 + vid)
        lane0 = int(rng.integers(1, 4))
        change = int(rng.integers(0, n))
        to = lane0 + (1 if lane0 < 3 else -1) if rng.random() < 0.4 else lane0
        lane = np.where(k < change, lane0, to)
        x = (lane - 0.5) * 12.0 + rng.normal(0, 0.2, n)
        out.append(vehicle(vid, range(start, start + n), x, y, lane))
    return pd.concat(out, ignore_index=True)


# -- reading and units -------------------------------------------------------------------


def test_feet_become_metres_on_read(tmp_path: Path) -> None:
    rows = vehicle(7, range(1, 101), 12.0, 100 + 3.0 * np.arange(100), 2, length=15, width=6)
    raw = read_ngsim_txt(write_txt(tmp_path / "trajectories-0750am-0805am.txt", rows))
    assert (raw.name, raw.location) == ("us-101-0750am-0805am", "us-101")
    np.testing.assert_array_equal(raw.x, 12.0 * FOOT)
    np.testing.assert_allclose(raw.y, (100 + 3.0 * np.arange(100)) * FOOT, rtol=0, atol=1e-12)
    tracks = clean_period(raw)
    np.testing.assert_allclose(tracks.extent, [[15 * FOOT, 6 * FOOT]], rtol=1e-6)
    # 3 ft per 0.1 s is 9.144 m/s along +y.
    np.testing.assert_allclose(tracks.vel[:, 1], 3.0 * FOOT / 0.1, rtol=1e-5)
    np.testing.assert_allclose(tracks.vel[:, 0], 0.0, atol=1e-5)


def test_txt_and_csv_give_the_same_tracks(tmp_path: Path) -> None:
    rows = random_period(np.random.default_rng(1), 12, 300)
    txt = read_ngsim_txt(write_txt(tmp_path / "us-101" / "trajectories-0805am-0820am.txt", rows))
    periods, stats = read_ngsim_csv(
        write_csv(tmp_path / "all.csv", {"us-101": vehicle_time(rows, 15)})
    )
    assert [p.name for p in periods] == ["us-101-0805am-0820am"]
    assert stats.rows_read == len(rows)
    a, b = clean_period(txt), clean_period(periods[0])
    for name in ("frame", "xy", "lane", "agent_id", "extent", "part"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def vehicle_time(rows: pd.DataFrame, minutes_after_0750: int) -> pd.DataFrame:
    """The same rows with Global_Time moved to another period start."""
    out = rows.copy()
    out["Global_Time"] = T_0750 + minutes_after_0750 * 60000 + (out["Frame_ID"] - 1) * 100
    return out


def test_csv_periods_from_global_time_and_locations(tmp_path: Path) -> None:
    # The US-101 periods are back to back: the last rows of 07:50-08:05 (frames up to
    # 9000) come 0.1 s before the first of 08:05-08:20, whose Frame_ID restarts at 1.
    a = vehicle(1, range(8901, 9001), 6.0, 10 * np.arange(100.0), 1)
    a["Global_Time"] = T_0750 + (a["Frame_ID"] - 1) * 100
    b = vehicle(1, range(1, 101), 18.0, 500 + 10 * np.arange(100.0), 2)  # same id, frames
    c = vehicle(2, range(1, 101), 30.0, 10 * np.arange(100.0), 3)
    i80 = vehicle(5, range(10, 110), 6.0, 10 * np.arange(100.0), 1)
    i80["Global_Time"] = 1118876400000 + (i80["Frame_ID"] - 1) * 100  # 16:00 PDT
    other = vehicle(9, range(1, 51), 6.0, 0.0, 1)
    us101 = pd.concat([a, vehicle_time(b, 15), vehicle_time(c, 30)]).sample(frac=1, random_state=0)
    path = write_csv(tmp_path / "ngsim.csv", {"us-101": us101, "i-80": i80, "peachtree": other})
    periods, stats = read_ngsim_csv(path)
    names = [p.name for p in periods]
    assert names == [*PERIODS[:3], "i-80-0400-0415"]
    assert stats.rows_other_location == {"peachtree": 50}
    assert [p.num_rows for p in periods] == [100, 100, 100, 100]
    # Frame_ID restarts per period: vehicle 1 of each period stays apart.
    np.testing.assert_allclose(periods[0].x, 6.0 * FOOT)
    np.testing.assert_allclose(periods[1].x, 18.0 * FOOT)
    np.testing.assert_array_equal(np.sort(periods[0].frame), np.arange(8901, 9001))


def test_location_from_names_or_argument(tmp_path: Path) -> None:
    assert locate_txt(tmp_path / "trajectories-0400-0415.txt") == ("i-80", "i-80-0400-0415")
    assert locate_txt(tmp_path / "I-80" / "part1.txt") == ("i-80", "i-80-part1")
    assert locate_txt(tmp_path / "raw" / "us101-0820am-0835am.txt")[1] == "us-101-0820am-0835am"
    with pytest.raises(DataError, match="--location"):
        locate_txt(tmp_path / "data.txt")
    assert locate_txt(tmp_path / "data.txt", "us-101") == ("us-101", "us-101-data")
    with pytest.raises(DataError, match="says us-101"):
        locate_txt(tmp_path / "trajectories-0750am-0805am.txt", "i-80")


# -- defects -------------------------------------------------------------------------------


def test_missing_columns_are_named(tmp_path: Path) -> None:
    rows = vehicle(1, range(1, 50), 6.0, 0.0, 1)
    path = write_csv(tmp_path / "x.csv", {"us-101": rows.drop(columns="Lane_ID")})
    with pytest.raises(DataError, match=r"x\.csv: missing column 'Lane_ID'"):
        read_ngsim_csv(path)
    short = tmp_path / "trajectories-0750am-0805am.txt"
    short.write_text("".join(_lines(rows, TXT_COLUMNS[:-1], " ")))
    with pytest.raises(DataError, match=r"trajectories-0750am-0805am\.txt.*'Time_Headway'"):
        read_ngsim_txt(short)


def test_defects_are_handled_and_counted(tmp_path: Path) -> None:
    y = 10.0 * np.arange(120)
    ok = vehicle(1, range(1, 121), 6.0, y, 1)
    dup = vehicle(2, range(1, 121), 6.0, y, 2)
    dup_row = dup.iloc[[40]].copy()
    dup_row["Local_X"] = 99.0  # a second, different row for (vehicle 2, frame 41)
    gap = vehicle(3, [*range(1, 51), *range(61, 121)], 6.0, np.arange(110.0), 1)
    jump_y = np.where(np.arange(120) < 60, np.arange(120.0), 1000 + np.arange(120.0))
    jump = vehicle(4, range(1, 121), 18.0, jump_y, 2)  # 1000 ft = 305 m in 0.1 s
    short = vehicle(5, range(1, 21), 18.0, np.arange(20.0), 3)  # 2 s: too short
    rows = pd.concat([ok, dup.iloc[:41], dup_row, dup.iloc[41:], gap, jump, short])
    raw = read_ngsim_txt(write_txt(tmp_path / "trajectories-0750am-0805am.txt", rows))
    tracks = clean_period(raw)
    d = tracks.defects
    assert d["duplicate_rows"] == 1
    assert d["gaps"] == 1
    assert d["jumps"] == 1
    assert d["short_tracks"] == 1 and d["short_track_rows"] == 20
    assert d["vehicles"] == 5 and d["vehicles_dropped"] == 1
    # The first of the duplicates is kept.
    a2 = int(np.nonzero(tracks.agent_id == 2)[0][0])
    np.testing.assert_allclose(
        tracks.xy[tracks.agent_ptr[a2] : tracks.agent_ptr[a2 + 1], 0], 6 * FOOT
    )
    # Gaps and jumps split a vehicle into agents; later pieces get fresh ids.
    np.testing.assert_array_equal(tracks.vehicle_id, [1, 2, 3, 3, 4, 4])
    np.testing.assert_array_equal(tracks.agent_id, [1, 2, 3, 6, 4, 7])
    np.testing.assert_array_equal(np.diff(tracks.agent_ptr), [120, 120, 50, 60, 60, 60])
    np.testing.assert_array_equal(tracks.first_frame, [1, 1, 1, 61, 1, 61])
    # The report accounts for every row read.
    report = prepare_ngsim([tmp_path], tmp_path / "out")
    dropped = report["rows_dropped"]
    assert report["rows_read"] == len(rows)
    assert report["rows_kept"] + sum(dropped.values()) == report["rows_read"]
    assert dropped == {"other_location": 0, "invalid_values": 0, "duplicate": 1, "short_track": 20}
    assert report["defects"]["gaps_split"] == 1 and report["defects"]["jumps_split"] == 1


def test_invalid_values_are_dropped_and_counted(tmp_path: Path) -> None:
    rows = vehicle(1, range(1, 101), 6.0, np.arange(100.0), 1).astype({"Local_Y": object})
    rows.loc[5, "Local_Y"] = "NaN"
    raw = read_ngsim_txt(write_txt(tmp_path / "trajectories-0750am-0805am.txt", rows))
    assert raw.rows_invalid == 1 and raw.num_rows == 99
    rows.loc[6, "Local_Y"] = ""
    periods, _ = read_ngsim_csv(write_csv(tmp_path / "x.csv", {"us-101": rows}))
    assert (periods[0].rows_invalid, periods[0].num_rows) == (2, 98)
    # A whole number past what int64 holds exactly is invalid, not wrapped by the cast.
    huge = vehicle(1, range(1, 101), 6.0, np.arange(100.0), 1).astype({"Frame_ID": object})
    huge.loc[8, "Frame_ID"] = "1e30"
    raw = read_ngsim_txt(write_txt(tmp_path / "h" / "trajectories-0750am-0805am.txt", huge))
    assert raw.rows_invalid == 1 and raw.num_rows == 99
    assert raw.frame.min() >= 1 and raw.frame.max() <= 100
    bad = rows.copy()
    bad.loc[7, "Local_Y"] = "abc"
    with pytest.raises(DataError, match="not an NGSIM trajectory file"):
        read_ngsim_txt(write_txt(tmp_path / "b" / "trajectories-0750am-0805am.txt", bad))
    with pytest.raises(DataError, match="'abc'"):
        read_ngsim_csv(write_csv(tmp_path / "y.csv", {"us-101": bad}))


def test_prepare_refuses_bad_arguments(tmp_path: Path) -> None:
    txt = write_txt(tmp_path / "trajectories-0750am-0805am.txt", vehicle(1, range(1, 90), 6, 0, 1))
    mat = tmp_path / "TestSet.mat"
    mat.write_bytes(b"x")
    with pytest.raises(DataError, match="cannot be prepared together"):
        prepare_ngsim([txt, mat], tmp_path / "out")
    with pytest.raises(DataError, match="unknown split method"):
        prepare_ngsim([txt], tmp_path / "out", split_method="random")
    with pytest.raises(DataError, match="multiple of 0.1"):
        prepare_ngsim([txt], tmp_path / "out", stride_sec=0.15)
    with pytest.raises(DataError, match="in two inputs"):
        prepare_ngsim(
            [txt, write_txt(tmp_path / "b" / txt.name, vehicle(1, range(1, 90), 6, 0, 1))],
            tmp_path / "out",
        )


# -- windows ---------------------------------------------------------------------------------


def prepared_single(tmp_path: Path, rows: pd.DataFrame, **kwargs: object) -> Path:
    write_txt(tmp_path / "in" / "trajectories-0750am-0805am.txt", rows)
    out = tmp_path / "out"
    prepare_ngsim([tmp_path / "in"], out, **kwargs)  # type: ignore[arg-type]
    return out


def all_windows(out: Path) -> WindowSet:
    return WindowSet.concat(
        [load_windows(out, "all-locations", p) for p in ("train", "val", "test")]
    )


def test_decimation_to_5hz_and_window_counts(tmp_path: Path) -> None:
    y = 1000 + 7.0 * np.arange(100) + 0.01 * np.arange(100) ** 2
    out = prepared_single(tmp_path / "a", vehicle(3, range(1, 101), 6.0, y, 1), stride_sec=1.0)
    ws = all_windows(out)
    assert ws.spec.dt == SPEC.dt and (ws.spec.n_hist, ws.spec.n_fut) == (16, 25)
    # Sample times 1, 11, 21, ...; an ego needs 30 frames before t and 2 after.
    np.testing.assert_array_equal(ws.t_obs_frame, [31, 41, 51, 61, 71, 81, 91])
    np.testing.assert_array_equal(ws.focal, [True, True, False, False, False, False, False])
    # The window at t = 31 holds frames 1, 3, ..., 81: every second 10 Hz frame.
    frames = np.arange(1, 82, 2)
    np.testing.assert_array_equal(ws.pos[0, :, 1], (y[frames - 1] * FOOT).astype(np.float32))
    assert ws.valid[0].all()
    # t = 81: future frames up to 100 exist, i.e. 9 of the 25 future points.
    assert ws.valid[5].sum() == 16 + 9
    every = all_windows(
        prepared_single(tmp_path / "b", vehicle(3, range(1, 101), 6.0, y, 1), stride_sec=0.2)
    )
    np.testing.assert_array_equal(every.t_obs_frame, np.arange(31, 98, 2))
    assert every.num_focal == 10  # t = 31, 33, ..., 49


def test_ego_windows_equal_make_windows_on_the_period_scene(tmp_path: Path) -> None:
    from cftraj.data.windows import WindowSpec, make_windows

    rows = random_period(np.random.default_rng(3), 25, 400)
    out = prepared_single(tmp_path, rows)
    ws = all_windows(out)
    scene = load_period_scene(out, "us-101-0750am-0805am")
    ref = make_windows(scene, WindowSpec(dt=0.2, n_hist=16, n_fut=25, stride_sec=1.0))
    ref_rows = {
        (int(ref.agent_id[r]), int(ref.t_obs_frame[w])): r
        for r, w in zip(np.nonzero(ref.focal)[0], ref.window_of_row()[ref.focal], strict=True)
    }
    ego = ws.window_ptr[:-1][ws.focal[ws.window_ptr[:-1]]]
    win = ws.window_of_row()[ego]
    keys = [(int(ws.agent_id[r]), int(ws.t_obs_frame[w])) for r, w in zip(ego, win, strict=True)]
    assert set(keys) == set(ref_rows)
    for r, key in zip(ego, keys, strict=True):
        np.testing.assert_array_equal(ws.pos[r], ref.pos[ref_rows[key]])
        np.testing.assert_array_equal(ws.vel[r], ref.vel[ref_rows[key]])


def test_grid_cell_convention() -> None:
    ft = FOOT
    dy = np.array([0.0, 20, -40, 89, -89.9, 7.5, -7.5, 90, -90, 82.5, -82.5]) * ft
    lane = np.array([0, -1, 0, 1, 1, 0, 0, 0, 0, 0, 0])
    # round((dy_ft + 90) / 15), half away from zero; lanes left, same, right.
    np.testing.assert_array_equal(grid_cell(lane, dy), [19, 7, 16, 38, 26, 20, 19, -1, -1, 25, 14])
    assert grid_cell(np.array([2]), np.array([0.0]))[0] == -1


def test_grid_neighbours_on_a_three_lane_scene(tmp_path: Path) -> None:
    frames = range(1, 101)
    k = np.arange(100)
    base = 500 + 30 * k  # every vehicle drives at 30 ft/s... per frame: same speed
    cars = {  # vehicle id: (lane, dy in feet from the ego)
        2: (1, 20.0),  # left, cell 7
        3: (2, -40.0),  # same lane behind, cell 16
        4: (3, 89.0),  # right, far ahead, cell 38
        5: (3, -89.9),  # right, far behind, cell 26
        6: (2, 7.5),  # half-cell boundary rounds away from zero: cell 20
        7: (2, -7.5),  # cell 19
        8: (2, 90.0),  # exactly 90 ft: outside
        9: (4, 0.0),  # two lanes right: outside
        10: (1, -90.5),  # outside
    }
    rows = [vehicle(1, frames, 18.0, base, 2)]
    rows += [vehicle(v, frames, (ln - 0.5) * 12, base + dy, ln) for v, (ln, dy) in cars.items()]
    out = prepared_single(tmp_path, pd.concat(rows))
    ws = all_windows(out)
    w = int(np.nonzero((ws.agent_id[ws.window_ptr[:-1]] == 1) & (ws.t_obs_frame == 31))[0][0])
    sub = ws.subset(np.array([w]))
    got = dict(zip(sub.agent_id.tolist(), sub.extras["grid_cell"].tolist(), strict=True))
    assert got == {1: -1, 2: 7, 7: 19, 3: 16, 6: 20, 5: 26, 4: 38}
    assert sub.agent_id[0] == 1 and sub.focal.tolist() == [True] + [False] * 6
    np.testing.assert_array_equal(sub.extras["lane"], [2, 1, 2, 2, 2, 3, 3])
    # Rows are ordered ego first, then by cell.
    np.testing.assert_array_equal(sub.extras["grid_cell"], [-1, 7, 16, 19, 20, 26, 38])


def test_maneuver_labels(tmp_path: Path) -> None:
    k = np.arange(200)
    lane = np.where(k < 100, 2, 3)  # a change to the right at frame 101
    y = np.where(k < 100, 40.0 * k, 4000 + 10.0 * (k - 100))  # 40 ft/frame, then 10
    rows = vehicle(1, range(1, 201), 18.0, y, lane)
    tracks = clean_period(read_ngsim_txt(write_txt(tmp_path / "trajectories-0400-0415.txt", rows)))
    t = np.array([41, 61, 81, 101, 140, 160, 191])
    lat, lon = maneuver_labels(tracks, np.zeros(len(t), dtype=np.int64), t)
    # Right where the lane id grows within 4 s; at t = 141 the change would sit exactly
    # on the window's edge (frame 101) and, as in CS-LSTM, not count.
    np.testing.assert_array_equal(lat, [0, 2, 2, 2, 2, 0, 0])
    # Braking where the 5 s future is slower than 0.8 x the 3 s history: at t = 61 the
    # ratio is (1700 / 50) / 40 = 0.85, at t = 81 it is 0.55.
    np.testing.assert_array_equal(lon, [0, 0, 1, 1, 0, 0, 0])


# -- split -------------------------------------------------------------------------------------


def test_split_is_deterministic_70_10_20_within_each_period() -> None:
    ids = np.arange(1, 2001)
    parts = assign_parts(PERIODS[0], ids)
    np.testing.assert_array_equal(parts, assign_parts(PERIODS[0], ids))
    np.testing.assert_array_equal(np.bincount(parts), [1400, 200, 400])
    np.testing.assert_array_equal(np.bincount(assign_parts(PERIODS[0], ids[:11])), [8, 1, 2])
    other = assign_parts(PERIODS[1], ids)
    assert (parts != other).mean() > 0.3  # periods are split independently
    by_range = assign_parts(PERIODS[0], ids, method="cslstm")
    np.testing.assert_array_equal(np.bincount(by_range), [1400, 200, 400])
    assert by_range[:1400].max() == 0 and by_range[-400:].min() == 2


def test_no_vehicle_in_two_parts_of_a_period(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    write_txt(tmp_path / "in" / "trajectories-0750am-0805am.txt", random_period(rng, 60, 400))
    write_txt(tmp_path / "in" / "trajectories-0500-0515.txt", random_period(rng, 60, 400))
    out = tmp_path / "out"
    report = prepare_ngsim([tmp_path / "in"], out)
    ego_vehicles: dict[str, list[set[tuple[int, int]]]] = {}
    for part in ("train", "val", "test"):
        ws = load_windows(out, "all-locations", part)
        ego = ws.window_ptr[:-1]
        ego_vehicles[part] = set(
            zip(ws.scene_index.tolist(), ws.extras["vehicle_id"][ego].tolist(), strict=True)
        )
    assert not ego_vehicles["train"] & ego_vehicles["val"]
    assert not ego_vehicles["train"] & ego_vehicles["test"]
    assert not ego_vehicles["val"] & ego_vehicles["test"]
    for period in report["per_period"].values():
        kept = period["vehicles_kept_by_part"]
        total = sum(kept.values())
        assert abs(kept["train"] / total - 0.7) < 0.05
        assert abs(kept["test"] / total - 0.2) < 0.05
    again = tmp_path / "again"
    prepare_ngsim([tmp_path / "in"], again)
    a, b = load_windows(out, part="test"), load_windows(again, part="test")
    np.testing.assert_array_equal(a.agent_id, b.agent_id)
    np.testing.assert_array_equal(a.pos, b.pos)


# -- CS-LSTM .mat files --------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["7.3", "5"])
def test_mat_round_trip_is_exact(tmp_path: Path, fmt: str) -> None:
    out = prepared_single(tmp_path, random_period(np.random.default_rng(7), 20, 300))
    ws = load_windows(out, part="train")
    tracks = {
        "us-101-0750am-0805am": load_tracks_cache(out / "tracks" / "us-101-0750am-0805am.parquet")
    }
    data = cslstm_from_windows(ws, tracks)
    assert data.num_samples == ws.num_windows
    path = write_cslstm_mat(tmp_path / "TrainSet.mat", data, fmt)
    back = read_cslstm_mat(path)
    assert back.equals(data)
    assert read_cslstm_mat(write_cslstm_mat(tmp_path / "again.mat", back, fmt)).equals(data)
    # The file is in feet with CS-LSTM's 1-based maneuver classes.
    if fmt == "5":
        import scipy.io

        traj = scipy.io.loadmat(path)["traj"]
    else:
        import h5py

        with h5py.File(path, "r") as f:
            traj = f["traj"][()].T  # MATLAB's column-major layout
    assert traj.shape == (data.num_samples, 47)
    np.testing.assert_allclose(traj[:, 4] * FOOT, data.xy[:, 1], rtol=1e-6)
    assert traj[:, 6].min() >= 1 and traj[:, 7].min() >= 1
    np.testing.assert_array_equal(traj[:, 0], 1)  # dataset id of us-101 07:50


def test_mat_windows_match_the_pipeline(tmp_path: Path) -> None:
    out = prepared_single(tmp_path, random_period(np.random.default_rng(11), 20, 300))
    ws = load_windows(out, part="train")
    name = "us-101-0750am-0805am"
    tracks = {name: load_tracks_cache(out / "tracks" / f"{name}.parquet")}
    path = write_cslstm_mat(tmp_path / "TrainSet.mat", cslstm_from_windows(ws, tracks))
    back = cslstm_windows(read_cslstm_mat(path))
    assert back.num_windows == ws.num_windows
    e1, e2 = ws.window_ptr[:-1], back.window_ptr[:-1]
    np.testing.assert_array_equal(back.agent_id[e2], ws.agent_id[e1])
    np.testing.assert_array_equal(back.pos[e2], ws.pos[e1])
    np.testing.assert_array_equal(back.valid[e2], ws.valid[e1])
    np.testing.assert_array_equal(back.focal, back.focal & np.isin(np.arange(back.num_rows), e2))
    np.testing.assert_array_equal(back.extras["lat_maneuver"][e2], ws.extras["lat_maneuver"][e1])
    assert back.scene_names[0] == name
    # Converting the community's files through the CLI's entry point.
    report = prepare_ngsim([path], tmp_path / "from-mat")
    assert report["parts"]["train"]["windows"] == ws.num_windows
    assert load_windows(tmp_path / "from-mat", part="train").num_windows == ws.num_windows
    with pytest.raises(DataError, match="part 'test' was not prepared"):
        load_windows(tmp_path / "from-mat", part="test")


def test_mat_reader_errors(tmp_path: Path) -> None:
    import scipy.io

    path = tmp_path / "TestSet.mat"
    scipy.io.savemat(path, {"traj": np.zeros((3, 10))})
    with pytest.raises(DataError, match="no variable 'tracks'"):
        read_cslstm_mat(path)
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = np.zeros((0, 0))
    scipy.io.savemat(path, {"traj": np.zeros((3, 10)), "tracks": cells})
    with pytest.raises(DataError, match=r"shape \(3, 10\), expected \(samples, 47\)"):
        read_cslstm_mat(path)


# -- end to end: CLI, registry and CV --------------------------------------------------------


def test_cli_prepare_and_registry_entry(tmp_path: Path) -> None:
    from cftraj.commands import prepare

    rng = np.random.default_rng(13)
    write_txt(
        tmp_path / "in" / "us-101" / "trajectories-0750am-0805am.txt", random_period(rng, 30, 300)
    )
    i80 = random_period(rng, 30, 300)
    i80["Global_Time"] = 1118876400000 + (i80["Frame_ID"] - 1) * 100
    write_csv(tmp_path / "in" / "i80.csv", {"i-80": i80})
    parser = argparse.ArgumentParser()
    prepare.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "out"
    args = parser.parse_args(
        ["prepare", "ngsim", "--input", str(tmp_path / "in"), "--out", str(out), "--write-mat", "5"]
    )
    assert args.func(args) == 0
    for name in ("train.npz", "val.npz", "test.npz", "report.json", "TestSet.mat"):
        assert (out / name).is_file()
    report = json.loads((out / "report.json").read_text())
    assert report["periods_found"] == ["us-101-0750am-0805am", "i-80-0400-0415"]
    assert set(report["per_location"]) == {"us-101", "i-80"}
    info = get_dataset("ngsim")
    both = info.load(out, "all-locations", "test")
    us, i = (info.load(out, s, "test") for s in ("us-101", "i-80"))
    assert us.num_windows + i.num_windows == both.num_windows > 0
    assert {us.scene_names[s] for s in us.scene_index} == {"us-101-0750am-0805am"}
    assert report["samples"]["test"] == both.num_windows
    with pytest.raises(DataError, match="unknown NGSIM split"):
        load_windows(out, "lankershim")
    with pytest.raises(DataError, match="not a prepared NGSIM folder"):
        load_windows(tmp_path / "in")


def test_cv_rmse_matches_an_independent_computation(tmp_path: Path) -> None:
    rows = random_period(np.random.default_rng(17), 25, 320)
    out = prepared_single(tmp_path, rows)
    ws = all_windows(out)
    # Independent: positions straight from the fixture rows (feet -> metres) by lookup.
    xy = {
        (int(v), int(f)): np.array([x, y]) * FOOT
        for v, f, x, y in rows[["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y"]].to_numpy()
    }
    check_cv_rmse(ws, xy, step=2, min_focal=50)


def test_utf16_text_files_are_named_with_their_encoding(tmp_path: Path) -> None:
    rows = vehicle(1, range(1, 41), 10.0, 100.0 + 4.0 * np.arange(40), 2)
    path = write_txt(tmp_path / "us-101" / "trajectories-0750am-0805am.txt", rows)
    path.write_bytes(path.read_text().encode("utf-16"))
    with pytest.raises(DataError, match=r"0805am\.txt: the file is UTF-16 text; NGSIM files"):
        read_ngsim_txt(path)


def test_no_track_left_hints_at_the_unit(tmp_path: Path) -> None:
    """Millimetres read as feet move 300x too far each 0.1 s: every step is a jump."""
    mm = 304.8
    rows = pd.concat(
        [vehicle(v, range(1, 61), 10.0 * mm, (100.0 + 40 * v + 4.0 * np.arange(60)) * mm, 2)
         for v in (1, 2)]
    )  # fmt: skip
    path = write_txt(tmp_path / "us-101" / "trajectories-0750am-0805am.txt", rows)
    with pytest.raises(
        DataError,
        match=r"no track of at least 31 frames after cleaning \(118 steps were split as jumps "
        r"of more than 25 m in 0\.1 s; the median speed read is 3,716 m/s: NGSIM positions "
        r"are feet; are these millimetres",
    ):
        clean_period(read_ngsim_txt(path))
