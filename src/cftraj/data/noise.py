"""Measurement noise of a real tracker, for the small-data protocol.

Positions a camera or radar tracker reports jitter around the true ones by tens of
centimetres, and the error of one frame is much like the next's (a track drifts off
and back rather than jumping).  The model here is a stationary Gauss-Markov process
(Ornstein-Uhlenbeck, sampled exactly) per track and axis:

    e_0 ~ N(0, std^2),   e_t = a e_{t-1} + sqrt(1 - a^2) std xi_t,   a = exp(-dt / tau),

so every frame's error has standard deviation ``std`` and errors ``k`` frames apart
correlate by ``a**k``.  A tracker's velocities are differences of its positions, so
the velocities change by the central difference of the same error
(:func:`jitter_tracks`).  Metres and seconds throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from cftraj.errors import CftrajError

__all__ = ["TrackerNoise", "gauss_markov", "jitter_tracks"]


@dataclass(frozen=True)
class TrackerNoise:
    """A tracker's position error.

    Attributes:
        std: the standard deviation of each axis's error, metres (0: none).
        corr_time: its correlation time ``tau``, seconds (errors ``tau`` apart
            correlate by ``1/e``; 0: independent frame to frame).
    """

    std: float = 0.3
    corr_time: float = 0.5

    def __post_init__(self) -> None:
        for name in ("std", "corr_time"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise CftrajError(f"tracker noise {name} must be a finite number >= 0, got {value}")


def gauss_markov(
    n_tracks: int, n_frames: int, dt: float, noise: TrackerNoise, rng: np.random.Generator
) -> np.ndarray:
    """``(n_tracks, n_frames, 2)`` stationary errors of :class:`TrackerNoise`, metres,
    frames ``dt`` seconds apart (the module docstring's recursion)."""
    if not dt > 0:
        raise CftrajError(f"dt must be > 0 seconds, got {dt}")
    xi = rng.standard_normal((n_tracks, n_frames, 2))
    a = float(np.exp(-dt / noise.corr_time)) if noise.corr_time > 0 else 0.0
    out = np.empty_like(xi)
    if n_frames == 0:
        return out
    out[:, 0] = xi[:, 0]
    innovation = np.sqrt(1.0 - a * a)
    for t in range(1, n_frames):  # over frames; every track at once
        out[:, t] = a * out[:, t - 1] + innovation * xi[:, t]
    return out * noise.std


def jitter_tracks(
    df: pd.DataFrame, dt: float, noise: TrackerNoise, seed: int, track: tuple[str, ...]
) -> pd.DataFrame:
    """A copy of ``df`` (columns ``frame``, ``x``, ``y``, ``vx``, ``vy`` and the
    ``track`` columns naming one track) with each track's positions jittered by
    :func:`gauss_markov` and its velocities by the error's central difference
    (one-sided at a track's ends), as a tracker that differences its positions reports
    them.  Deterministic in ``seed``; rows keep their order.

    Raises:
        CftrajError: a missing column, or two rows of one track at one frame.
    """
    need = {"frame", "x", "y", "vx", "vy", *track}
    missing = sorted(need - set(df.columns))
    if missing:
        raise CftrajError(f"tracks to jitter lack the column(s) {', '.join(missing)}")
    out = df.copy()
    if len(df) == 0 or noise.std == 0:
        return out
    track_id = df.groupby(list(track), sort=True).ngroup().to_numpy()
    frame = df["frame"].to_numpy(np.int64)
    first = np.full(track_id.max() + 1, np.iinfo(np.int64).max)
    np.minimum.at(first, track_id, frame)
    offset = frame - first[track_id]
    n_frames = int(offset.max()) + 1
    slots = track_id * n_frames + offset
    if len(np.unique(slots)) != len(slots):
        raise CftrajError("tracks to jitter hold two rows of one track at one frame")
    err = gauss_markov(int(track_id.max()) + 1, n_frames, dt, noise, np.random.default_rng(seed))
    # A frame a track lacks counts as absent for the differences.
    present = np.zeros((err.shape[0], n_frames), dtype=bool)
    present[track_id, offset] = True
    prev = np.roll(err, 1, axis=1)
    nxt = np.roll(err, -1, axis=1)
    has_prev = np.roll(present, 1, axis=1)
    has_prev[:, 0] = False
    has_next = np.roll(present, -1, axis=1)
    has_next[:, -1] = False
    both = (has_prev & has_next)[..., None]
    one_sided = np.where(has_next[..., None], (nxt - err) / dt, (err - prev) / dt)
    alone = ~(has_prev | has_next)[..., None]  # a track of one frame: no difference
    rate = np.where(both, (nxt - prev) / (2 * dt), np.where(alone, 0.0, one_sided))
    e, r = err[track_id, offset], rate[track_id, offset]
    for col, axis, src in (("x", 0, e), ("y", 1, e), ("vx", 0, r), ("vy", 1, r)):
        out[col] = (df[col].to_numpy(np.float64) + src[:, axis]).astype(df[col].dtype)
    return out
