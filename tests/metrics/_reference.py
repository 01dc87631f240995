"""Slow, loop-based references for the collision metrics (independent of the vectorised code).

Interpolation uses ``np.linspace`` per segment as TrajNet++ does, box overlap uses shapely
polygons built with shapely's own box/rotate/translate, and every pair and step is a loop.
"""

from __future__ import annotations

import math

import numpy as np
from shapely import affinity
from shapely.geometry import box as shapely_box


def interpolate(traj: np.ndarray, valid: np.ndarray, substeps: int):
    """(T, 2), (T,) -> list of points and list of validity flags."""
    n_steps = len(traj)
    points, ok = [], []
    for t in range(n_steps - 1):
        segment = np.linspace(traj[t], traj[t + 1], substeps + 1)
        for s in range(substeps):
            points.append(segment[s])
            ok.append(bool(valid[t]) and (s == 0 or bool(valid[t + 1])))
    points.append(traj[-1])
    ok.append(bool(valid[-1]))
    return points, ok


def headings(traj: np.ndarray, valid: np.ndarray, heading0: float = 0.0, min_step=1e-3):
    """(T, 2), (T,) -> list of headings with hold-while-stopped."""
    n_steps = len(traj)
    out, current = [], heading0
    for t in range(n_steps):
        d = None
        if t >= 1 and valid[t - 1] and valid[t]:
            d = traj[t] - traj[t - 1]
        elif t + 1 < n_steps and valid[t] and valid[t + 1]:
            d = traj[t + 1] - traj[t]
        if d is not None and math.hypot(d[0], d[1]) >= min_step:
            current = math.atan2(d[1], d[0])
        out.append(current)
    return out


def interpolate_headings(heading: list[float], substeps: int) -> list[float]:
    out = []
    for t in range(len(heading) - 1):
        out += [heading[t]] + [heading[t + 1]] * (substeps - 1)
    out.append(heading[-1])
    return out


def shapely_rect(cx: float, cy: float, heading: float, length: float, width: float):
    rect = shapely_box(-length / 2, -width / 2, length / 2, width / 2)
    rect = affinity.rotate(rect, heading, origin=(0.0, 0.0), use_radians=True)
    return affinity.translate(rect, cx, cy)


def colliding_discs(traj, valid, radius, others=None, others_valid=None, substeps=2):
    """(N, T, 2), (N, T) -> (N,) bool by a loop over agents, partners and points."""
    others = traj if others is None else others
    others_valid = valid if others_valid is None else others_valid
    n_agents = len(traj)
    a = [list(zip(*interpolate(traj[i], valid[i], substeps), strict=True)) for i in range(n_agents)]
    b = [
        list(zip(*interpolate(others[j], others_valid[j], substeps), strict=True))
        for j in range(n_agents)
    ]
    out = np.zeros(n_agents, dtype=bool)
    for i in range(n_agents):
        for j in range(n_agents):
            if i == j:
                continue
            for (p, p_ok), (q, q_ok) in zip(a[i], b[j], strict=True):
                if p_ok and q_ok and math.hypot(p[0] - q[0], p[1] - q[1]) <= 2 * radius:
                    out[i] = True
    return out


def colliding_boxes(
    traj, valid, length, width, heading0, others=None, others_valid=None, substeps=2
):
    """(N, T, 2), (N, T), (N,), (N,), (N,) -> (N,) bool with shapely polygons."""
    others = traj if others is None else others
    others_valid = valid if others_valid is None else others_valid
    n_agents = len(traj)

    def boxes(xy, ok):
        out = []
        for i in range(n_agents):
            points, flags = interpolate(xy[i], ok[i], substeps)
            head = interpolate_headings(headings(xy[i], ok[i], heading0[i]), substeps)
            out.append(
                [
                    shapely_rect(p[0], p[1], h, length[i], width[i]) if f else None
                    for p, f, h in zip(points, flags, head, strict=True)
                ]
            )
        return out

    a, b = boxes(traj, valid), boxes(others, others_valid)
    hit = np.zeros(n_agents, dtype=bool)
    for i in range(n_agents):
        for j in range(n_agents):
            if i == j:
                continue
            for p, q in zip(a[i], b[j], strict=True):
                if p is not None and q is not None and p.intersects(q):
                    hit[i] = True
    return hit
