"""The tracker noise of the small-data protocol against its definition: each frame's
error has the asked standard deviation, errors k frames apart correlate by
exp(-k dt / tau), tracks are independent, and velocities move by the error's
differences."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cftraj.data.noise import TrackerNoise, gauss_markov, jitter_tracks
from cftraj.errors import CftrajError

DT = 0.1


def test_each_frame_has_the_std_and_the_errors_correlate_as_exp_minus_lag_over_tau() -> None:
    noise = TrackerNoise(std=0.3, corr_time=0.5)
    e = gauss_markov(20_000, 12, DT, noise, np.random.default_rng(0))
    assert e.shape == (20_000, 12, 2)
    # Stationary: the same spread at the first frame as at the last.
    np.testing.assert_allclose(e.std(axis=0), 0.3, rtol=0.03)
    np.testing.assert_allclose(e.mean(axis=0), 0.0, atol=0.01)
    for lag in (1, 3, 8):
        corr = np.mean(e[:, lag:] * e[:, :-lag]) / 0.3**2
        assert corr == pytest.approx(np.exp(-lag * DT / 0.5), abs=0.02)
    # Two tracks, and the two axes, do not correlate.
    assert abs(np.corrcoef(e[0::2, 5, 0], e[1::2, 5, 0])[0, 1]) < 0.03
    assert abs(np.corrcoef(e[:, 5, 0], e[:, 5, 1])[0, 1]) < 0.03


def test_no_correlation_time_is_white_noise() -> None:
    e = gauss_markov(20_000, 4, DT, TrackerNoise(0.2, 0.0), np.random.default_rng(1))
    assert abs(np.mean(e[:, 1:] * e[:, :-1]) / 0.04) < 0.02
    np.testing.assert_allclose(e.std(axis=0), 0.2, rtol=0.03)


def _tracks() -> pd.DataFrame:
    """Two clips; agent 7 of clip 0 over frames 0-5, agent 3 of clip 0 over frames 2-4,
    agent 7 of clip 1 alone at frame 0; rows not in track order."""
    rows = [(0, f, 7, 1.0 * f, 0.0, 10.0, 0.0) for f in range(6)]
    rows += [(0, f, 3, 0.0, 2.0 * f, 0.0, 20.0) for f in (4, 2, 3)]
    rows += [(1, 0, 7, 5.0, 5.0, 1.0, 1.0)]
    df = pd.DataFrame(rows, columns=["clip", "frame", "agent_id", "x", "y", "vx", "vy"])
    return df.sample(frac=1.0, random_state=0).reset_index(drop=True)


def test_jitter_moves_positions_and_their_differenced_velocities_together() -> None:
    df = _tracks()
    out = jitter_tracks(df, DT, TrackerNoise(0.3, 0.5), seed=4, track=("clip", "agent_id"))
    assert out[["clip", "frame", "agent_id"]].equals(df[["clip", "frame", "agent_id"]])
    dx = (out["x"] - df["x"]).to_numpy()
    dvx = (out["vx"] - df["vx"]).to_numpy()
    assert np.all(dx != 0)
    track = df[(df["clip"] == 0) & (df["agent_id"] == 7)].sort_values("frame").index
    assert len(track) == 6
    err, rate = dx[track], dvx[track]
    np.testing.assert_allclose(rate[1:-1], (err[2:] - err[:-2]) / (2 * DT), rtol=1e-5)
    np.testing.assert_allclose(rate[0], (err[1] - err[0]) / DT, rtol=1e-5)
    np.testing.assert_allclose(rate[-1], (err[-1] - err[-2]) / DT, rtol=1e-5)
    # A track of one frame has no difference: its velocity is kept.
    alone = df.index[df["clip"] == 1]
    assert np.all(dvx[alone] == 0) and np.all(dx[alone] != 0)
    # The same seed, the same noise; another seed, another.
    again = jitter_tracks(df, DT, TrackerNoise(0.3, 0.5), seed=4, track=("clip", "agent_id"))
    pd.testing.assert_frame_equal(out, again)
    other = jitter_tracks(df, DT, TrackerNoise(0.3, 0.5), seed=5, track=("clip", "agent_id"))
    assert not np.allclose(other["x"], out["x"])


def test_jitter_keeps_dtypes_and_no_noise_is_the_data_itself() -> None:
    df = _tracks().astype({"x": np.float32, "y": np.float32})
    out = jitter_tracks(df, DT, TrackerNoise(0.3, 0.5), seed=0, track=("clip", "agent_id"))
    assert out.dtypes.equals(df.dtypes)
    none = jitter_tracks(df, DT, TrackerNoise(0.0, 0.5), seed=0, track=("clip", "agent_id"))
    pd.testing.assert_frame_equal(none, df)


def test_bad_noise_and_bad_tracks_are_refused_by_name() -> None:
    with pytest.raises(CftrajError, match="std must be a finite number >= 0"):
        TrackerNoise(std=-0.1)
    with pytest.raises(CftrajError, match="corr_time must be a finite number >= 0"):
        TrackerNoise(corr_time=float("nan"))
    df = _tracks()
    with pytest.raises(CftrajError, match="lack the column"):
        jitter_tracks(df.drop(columns="vy"), DT, TrackerNoise(), 0, ("clip", "agent_id"))
    twice = pd.concat([df, df.iloc[:1]], ignore_index=True)
    with pytest.raises(CftrajError, match="two rows of one track at one frame"):
        jitter_tracks(twice, DT, TrackerNoise(), 0, ("clip", "agent_id"))
