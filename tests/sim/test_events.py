"""Event labels on hand-made tracks: following, near-miss and overtaking."""

from __future__ import annotations

import numpy as np
import pandas as pd

from cftraj.sim import events as ev


def _tracks(rows: list[tuple[int, int, float, float, float, str]]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=["frame", "vehicle", "x", "y", "speed", "lane"])
    df["heading"] = 0.0
    df["lane_pos"] = df["x"] + 2.0  # front bumper of 4 m long cars centred on x
    df["vx"], df["vy"] = df["speed"], 0.0
    return df.sort_values(["frame", "vehicle"]).reset_index(drop=True)


LENGTH = np.array([4.0, 4.0, 4.0])


def test_following_and_near_miss() -> None:
    rows = []
    for f in range(81):
        t = f * 0.1
        # 0 follows 1 at 20 m/s, 30 m behind (gap 26 m < 2 s * 20 m/s).
        rows += [(f, 0, 20.0 * t, 0.0, 20.0, "e_0"), (f, 1, 30.0 + 20.0 * t, 0.0, 20.0, "e_0")]
        # 2 is alone on the other lane.
        rows.append((f, 2, 20.0 * t, 3.2, 20.0, "e_1"))
    leaders = ev.leader_table(_tracks(rows), LENGTH)
    assert set(zip(leaders["follower"], leaders["leader"], strict=True)) == {(0, 1)}
    assert np.allclose(leaders["gap"], 26.0)
    following, near = ev.following_events(leaders, np.array([0, 1, 2]), 0, 80)
    assert following == [(0, 1)] and near == []
    # Not both in the clip: no event.
    assert ev.following_events(leaders, np.array([0, 2]), 0, 80) == ([], [])

    # Closing in at 10 m/s from 11 m gap: TTC = 1.1 s at the start, a near-miss.
    rows = []
    for f in range(11):
        t = f * 0.1
        rows += [(f, 0, 25.0 * t, 0.0, 25.0, "e_0"), (f, 1, 15.0 + 15.0 * t, 0.0, 15.0, "e_0")]
    leaders = ev.leader_table(_tracks(rows), LENGTH)
    following, near = ev.following_events(leaders, np.array([0, 1]), 0, 10)
    assert following == []  # only 11 frames
    assert len(near) == 1 and near[0][:2] == (0, 1)
    assert near[0][2] == np.round((15.0 - 4.0 - 10.0 * 1.0) / 10.0, 3)  # last frame: 0.1 s


def _overtake(change_lane: bool) -> pd.DataFrame:
    """1 drives at 15 m/s; 0 at 25 m/s starts 40 m behind it, in its lane, and moves to
    the left lane at frame 10 (or starts there when ``change_lane`` is False)."""
    rows = []
    for f in range(101):
        t = f * 0.1
        x0 = 25.0 * t
        on_left = (not change_lane) or f >= 10
        rows.append((f, 0, x0, 3.2 if on_left else 0.0, 25.0, "e_1" if on_left else "e_0"))
        rows.append((f, 1, 40.0 + 15.0 * t, 0.0, 15.0, "e_0"))
    return _tracks(rows)


def test_overtaking_needs_a_pass_and_a_lane_change() -> None:
    tracks = _overtake(change_lane=True)
    idx = ev.index_run(tracks, 2)
    # 0 draws level at t = 4 s (frame 40).
    assert ev.overtaking_events(idx, np.array([0, 1]), 30, 60) == [(0, 1)]
    # The pass is outside this clip.
    assert ev.overtaking_events(idx, np.array([0, 1]), 50, 100) == []
    # Passing from a lane it was on all along is not overtaking.
    idx = ev.index_run(_overtake(change_lane=False), 2)
    assert ev.overtaking_events(idx, np.array([0, 1]), 30, 60) == []


def test_lane_changes_ignore_junction_lanes() -> None:
    rows = [(0, 0, 0.0, 0.0, 10.0, "a_0"), (1, 0, 1.0, 0.0, 10.0, ":n_0_0")]
    rows += [(2, 0, 2.0, 0.0, 10.0, "b_0"), (3, 0, 3.0, 0.0, 10.0, "b_1")]
    idx = ev.index_run(_tracks(rows), 1)
    assert idx.lane_change.tolist() == [False, False, False, True]
