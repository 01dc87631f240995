"""Event labels from recorded states: following, overtaking, near-misses, collisions.

Definitions (all from the recorded tracks of one run; thresholds are module constants):

* **following**: vehicle ``f`` drives behind ``l`` on the same lane (SUMO lane id, not
  a junction) with a gap (rear bumper of ``l`` to front bumper of ``f``) under
  ``max(FOLLOW_MIN_GAP, FOLLOW_HEADWAY * speed_f)`` while moving, for at least
  ``FOLLOW_MIN_FRAMES`` frames of the clip.
* **near-miss**: a following pair whose time to collision ``gap / (v_f - v_l)`` drops
  below ``NEAR_MISS_TTC`` seconds in the clip (and that does not collide in it).
* **overtaking**: ``a`` passes a slower ``b`` driving the same way: ``a``'s position
  along ``b``'s heading goes from behind ``b`` (by ``PASS_MARGIN`` or more, up to
  ``PASS_WINDOW`` frames earlier) to ahead of it (likewise later), the sign change lying
  inside the clip, within ``PASS_LATERAL`` metres sideways, while ``a`` changes lane
  (a lane change, or a move onto the oncoming lane) within ``PASS_WINDOW`` frames.
* **collision**: SUMO's collisions (:mod:`cftraj.sim.runner`) of two clip members.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

FOLLOW_HEADWAY = 2.0
"""Seconds of time gap under which a vehicle counts as following its leader."""
FOLLOW_MIN_GAP = 10.0
"""Metres: gaps under this count as following at any (moving) speed."""
FOLLOW_MIN_SPEED = 1.0
"""m/s: slower followers (queues) are not following."""
FOLLOW_MIN_FRAMES = 50
"""Frames (0.1 s) of following inside a clip for the event to count (5 of its 8 s)."""
NEAR_MISS_TTC = 1.5
"""Seconds: minimum time to collision below which a following pair is a near-miss."""
PASS_MARGIN = 1.0
"""Metres behind / ahead that make a pass a pass (not a jitter around alongside)."""
PASS_LATERAL = 10.0
"""Metres sideways within which a pass counts (neighbouring and oncoming lanes)."""
PASS_WINDOW = 150
"""Frames (15 s) before and after a pass searched for the margin and the lane change."""
PASS_MAX_HEADING = np.deg2rad(45.0)
"""Radians: the two headings differ by less while passing (same direction)."""


@dataclass
class RunIndex:
    """Per-vehicle dense views of a run's tracks, for lookups by (vehicle, frame).

    ``first[v]``/``last[v]`` are the vehicle's first and last frames (a track is one
    contiguous span); ``row[v] + (frame - first[v])`` is the row of that frame in the
    vehicle-sorted arrays.
    """

    first: np.ndarray
    last: np.ndarray
    row: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    lane_change: np.ndarray  # (R,) bool: the lane id changed at this frame (not at a node)

    def present(self, v: np.ndarray, frame: np.ndarray) -> np.ndarray:
        return (frame >= self.first[v]) & (frame <= self.last[v])

    def rows(self, v: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """Rows of (vehicle, frame) pairs; only meaningful where :meth:`present`."""
        return self.row[v] + np.clip(frame - self.first[v], 0, None)


def index_run(tracks: pd.DataFrame, n_vehicles: int) -> RunIndex:
    """Build a :class:`RunIndex` from a recording's tracks (any row order)."""
    t = tracks.sort_values(["vehicle", "frame"], kind="stable")
    v = t["vehicle"].to_numpy()
    f = t["frame"].to_numpy()
    first = np.full(n_vehicles, np.iinfo(np.int64).max, dtype=np.int64)
    last = np.full(n_vehicles, -1, dtype=np.int64)
    np.minimum.at(first, v, f)
    np.maximum.at(last, v, f)
    count = np.bincount(v, minlength=n_vehicles)
    row = np.zeros(n_vehicles, dtype=np.int64)
    np.cumsum(count[:-1], out=row[1:])
    if np.any((last - first + 1)[count > 0] != count[count > 0]):
        raise AssertionError("a vehicle's track has gaps")
    lane = t["lane"].to_numpy()
    internal = t["lane"].str.startswith(":").to_numpy(bool)
    same_vehicle = np.zeros(len(v), dtype=bool)
    same_vehicle[1:] = v[1:] == v[:-1]
    changed = np.zeros(len(v), dtype=bool)
    changed[1:] = lane[1:] != lane[:-1]
    prev_internal = np.zeros(len(v), dtype=bool)
    prev_internal[1:] = internal[:-1]
    lane_change = same_vehicle & changed & ~internal & ~prev_internal
    return RunIndex(
        first=first,
        last=last,
        row=row,
        x=t["x"].to_numpy(np.float64),
        y=t["y"].to_numpy(np.float64),
        heading=t["heading"].to_numpy(np.float64),
        speed=t["speed"].to_numpy(np.float64),
        lane_change=lane_change,
    )


def leader_table(tracks: pd.DataFrame, length: np.ndarray) -> pd.DataFrame:
    """Each vehicle's leader on its lane at each frame (junction lanes excluded).

    Returns:
        rows ``frame``, ``follower``, ``leader``, ``gap`` (m, rear bumper of the
        leader to the front bumper of the follower), ``v_f``, ``v_l`` (m/s).
    """
    t = tracks[~tracks["lane"].str.startswith(":")]
    t = t.sort_values(["frame", "lane", "lane_pos"], kind="stable")
    frame = t["frame"].to_numpy()
    lane = t["lane"].to_numpy()
    pos = t["lane_pos"].to_numpy()
    veh = t["vehicle"].to_numpy()
    speed = t["speed"].to_numpy()
    heading = t["heading"].to_numpy()
    nxt = slice(1, None)
    cur = slice(None, -1)
    same = (frame[nxt] == frame[cur]) & (lane[nxt] == lane[cur])
    # A vehicle on the oncoming lane (overtaking) drives against the lane's direction.
    aligned = np.cos(heading[nxt] - heading[cur]) > 0
    keep = np.nonzero(same & aligned)[0]
    follower, leader = veh[keep], veh[keep + 1]
    gap = pos[keep + 1] - length[leader] - pos[keep]
    return pd.DataFrame(
        {
            "frame": frame[keep],
            "follower": follower,
            "leader": leader,
            "gap": gap,
            "v_f": speed[keep],
            "v_l": speed[keep + 1],
        }
    )


def following_events(
    leaders: pd.DataFrame, members: np.ndarray, f0: int, f1: int
) -> tuple[list[tuple[int, int]], list[tuple[int, int, float]]]:
    """Following pairs and near-misses among ``members`` over frames ``[f0, f1]``.

    ``leaders`` is a :func:`leader_table` (sorted by frame).

    Returns:
        ``[(follower, leader)]`` and ``[(follower, leader, min_ttc_s)]`` (vehicle
        numbers), sorted.
    """
    frame = leaders["frame"].to_numpy()
    lo, hi = np.searchsorted(frame, [f0, f1 + 1])
    fol = leaders["follower"].to_numpy()[lo:hi]
    lead = leaders["leader"].to_numpy()[lo:hi]
    keep = np.isin(fol, members) & np.isin(lead, members)
    if not keep.any():
        return [], []
    fol, lead = fol[keep], lead[keep]
    gap = leaders["gap"].to_numpy()[lo:hi][keep]
    v_f = leaders["v_f"].to_numpy()[lo:hi][keep]
    v_l = leaders["v_l"].to_numpy()[lo:hi][keep]
    follows = (v_f > FOLLOW_MIN_SPEED) & (gap < np.maximum(FOLLOW_MIN_GAP, FOLLOW_HEADWAY * v_f))
    closing = v_f - v_l
    ttc = np.full(len(gap), np.inf)
    ok = (closing > 0) & (gap > 0)
    ttc[ok] = gap[ok] / closing[ok]
    pairs, inv = np.unique(np.stack([fol, lead], axis=1), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n_follow = np.bincount(inv, weights=follows, minlength=len(pairs))
    min_ttc = np.full(len(pairs), np.inf)
    np.minimum.at(min_ttc, inv, ttc)
    following = [
        (int(a), int(b))
        for (a, b), n in zip(pairs, n_follow, strict=True)
        if n >= FOLLOW_MIN_FRAMES
    ]
    near = [
        (int(a), int(b), round(float(t), 3))
        for (a, b), t in zip(pairs, min_ttc, strict=True)
        if t < NEAR_MISS_TTC
    ]
    return following, near


def overtaking_events(
    idx: RunIndex, members: np.ndarray, f0: int, f1: int
) -> list[tuple[int, int]]:
    """Pairs ``(a, b)`` of ``members`` where ``a`` overtakes ``b`` with the pass inside
    frames ``[f0, f1]`` (see the module docstring)."""
    members = np.asarray(members, dtype=np.int64)
    frames = np.arange(f0, f1 + 1)
    m, t = len(members), len(frames)
    if m < 2:
        return []
    vv = np.repeat(members, t).reshape(m, t)
    ff = np.broadcast_to(frames, (m, t))
    ok = idx.present(vv, ff)
    r = idx.rows(vv, ff)
    x, y, h, s = (np.where(ok, arr[r], np.nan) for arr in (idx.x, idx.y, idx.heading, idx.speed))
    # Longitudinal offset of a (dim 0) in b's frame (dim 1): (M, M, T).
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    cb, sb = np.cos(h)[None, :], np.sin(h)[None, :]
    lon = dx * cb + dy * sb
    lat = -dx * sb + dy * cb
    with np.errstate(invalid="ignore"):
        cross = (lon[..., :-1] < 0) & (lon[..., 1:] >= 0)
        near = np.abs(lat[..., 1:]) < PASS_LATERAL
        aligned = np.cos(h[:, None, 1:] - h[None, :, 1:]) > np.cos(PASS_MAX_HEADING)
        faster = s[:, None, 1:] > s[None, :, 1:]
    cand = cross & near & aligned & faster
    cand[np.arange(m), np.arange(m)] = False
    events: set[tuple[int, int]] = set()
    for ia, ib, k in zip(*np.nonzero(cand), strict=True):
        a, b = int(members[ia]), int(members[ib])
        if (a, b) in events:
            continue
        if _confirmed_pass(idx, a, b, int(frames[k + 1])):
            events.add((a, b))
    return sorted(events)


def _confirmed_pass(idx: RunIndex, a: int, b: int, frame: int) -> bool:
    """``a`` is clearly behind ``b`` before ``frame`` and clearly ahead after it, and
    changes lane within :data:`PASS_WINDOW` frames of it."""
    lo = max(idx.first[a], idx.first[b], frame - PASS_WINDOW)
    hi = min(idx.last[a], idx.last[b], frame + PASS_WINDOW)
    if hi <= lo:
        return False
    fr = np.arange(lo, hi + 1)
    ra, rb = idx.rows(np.full_like(fr, a), fr), idx.rows(np.full_like(fr, b), fr)
    dx, dy = idx.x[ra] - idx.x[rb], idx.y[ra] - idx.y[rb]
    lon = dx * np.cos(idx.heading[rb]) + dy * np.sin(idx.heading[rb])
    before, after = lon[fr < frame], lon[fr >= frame]
    if len(before) == 0 or len(after) == 0:
        return False
    if before.min() > -PASS_MARGIN or after.max() < PASS_MARGIN:
        return False
    lo_a = max(idx.first[a], frame - PASS_WINDOW)
    hi_a = min(idx.last[a], frame + PASS_WINDOW)
    rows = idx.rows(np.full(hi_a - lo_a + 1, a), np.arange(lo_a, hi_a + 1))
    return bool(idx.lane_change[rows].any())
