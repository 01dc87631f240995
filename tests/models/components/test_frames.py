"""Relative frames, their inverse, and headings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.scene import scene_from_table
from cftraj.data.windows import WindowSpec, make_windows
from cftraj.models.components import (
    RowFrame,
    gaussian_to_absolute,
    last_heading,
    relative_history,
    to_absolute,
)
from tests.models.components._batches import batch_from_rows


def _late_agent_batch():
    # Agent 1 walks +x from (0, 0); agent 2 appears at frame 2 at (5, 5) and walks +y.
    rows = [(f, 1, float(f), 0.0) for f in range(6)]
    rows += [(f, 2, 5.0, 5.0 + (f - 2)) for f in range(2, 6)]
    scene = scene_from_table(pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"]), 1.0)
    ws = make_windows(scene, WindowSpec(dt=1.0, n_hist=4, n_fut=2))
    return collate_windows(ws, [0])  # observed frames 0..3


def test_relative_history_values_and_flags() -> None:
    batch = _late_agent_batch()
    rel = relative_history(batch)
    assert rel.shape == (2, 4, 3)
    torch.testing.assert_close(rel[0, :, 0], torch.tensor([-3.0, -2.0, -1.0, 0.0]))
    torch.testing.assert_close(rel[0, :, 2], torch.ones(4))
    # Agent 2 is missing at frames 0, 1: zero offsets, flag 0; then (0, -1), (0, 0).
    torch.testing.assert_close(
        rel[1], torch.tensor([[0, 0, 0], [0, 0, 0], [0, -1, 1], [0, 0, 1]], dtype=torch.float32)
    )


def test_round_trip_history_and_futures() -> None:
    batch = _late_agent_batch()
    rel = relative_history(batch)
    back = to_absolute(rel[..., :2], batch)
    valid = batch.hist_valid
    torch.testing.assert_close(back[valid], batch.hist[valid])

    g = torch.Generator().manual_seed(0)
    fut = torch.randn(2, 5, 2, generator=g) * 10
    samples = torch.randn(2, 7, 5, 2, generator=g) * 10
    last = batch.hist[:, -1]
    torch.testing.assert_close(to_absolute(fut - last[:, None], batch), fut)
    torch.testing.assert_close(to_absolute(samples - last[:, None, None], batch), samples)


def test_gaussian_to_absolute_shifts_means_only() -> None:
    batch = _late_agent_batch()
    g = torch.Generator().manual_seed(1)
    params = torch.rand(2, 5, 5, generator=g)
    out = gaussian_to_absolute(params, batch)
    torch.testing.assert_close(out[..., :2], params[..., :2] + batch.hist[:, None, -1])
    torch.testing.assert_close(out[..., 2:], params[..., 2:])
    modes = torch.rand(2, 3, 5, 5, generator=g)
    out_k = gaussian_to_absolute(modes, batch)
    torch.testing.assert_close(out_k[..., :2], modes[..., :2] + batch.hist[:, None, None, -1])


def test_shape_errors() -> None:
    batch = _late_agent_batch()
    with pytest.raises(ValueError, match="rel_future"):
        to_absolute(torch.zeros(3, 5, 2), batch)
    with pytest.raises(ValueError, match="params"):
        gaussian_to_absolute(torch.zeros(2, 5, 2), batch)


def test_last_heading() -> None:
    # Moving +y; standing still; previous point missing; moving diagonally.
    hist = [
        [[0, -1], [0, 0]],
        [[3, 3], [3, 3]],
        [[0, 0], [7, 7]],
        [[0, 0], [2, 2]],
    ]
    valid = [[True, True], [True, True], [False, True], [True, True]]
    heading = last_heading(batch_from_rows(hist, [4], valid))
    s = 2**-0.5
    expected = torch.tensor([[0, 1], [1, 0], [1, 0], [s, s]], dtype=torch.float32)
    torch.testing.assert_close(heading, expected)


def test_row_frame_history_is_rotated_and_scaled() -> None:
    # Agent 1 moves +x, agent 2 moves +y: in their heading frames both move +x.
    batch = _late_agent_batch()
    frame = RowFrame.of(batch, rotate=True, scale=2.0)
    local = frame.history(batch)
    torch.testing.assert_close(local[0, :, 0], torch.tensor([-1.5, -1.0, -0.5, 0.0]))
    torch.testing.assert_close(local[1, 2:, :2], torch.tensor([[-0.5, 0.0], [0.0, 0.0]]))
    torch.testing.assert_close(local[..., 2], relative_history(batch)[..., 2])
    back = frame.points_to_scene(local[..., :2])
    valid = batch.hist_valid
    torch.testing.assert_close(back[valid], batch.hist[valid])


def test_row_frame_gaussian_matches_numpy_covariance() -> None:
    batch = _late_agent_batch()
    frame = RowFrame.of(batch, rotate=True, scale=3.0)
    g = torch.Generator().manual_seed(2)
    raw = torch.rand(2, 4, 5, generator=g)
    raw[..., 4] = raw[..., 4] * 1.8 - 0.9
    out = frame.gaussian_to_scene(raw).double().numpy()
    for n in range(2):
        angle = np.arctan2(frame.sin[n].item(), frame.cos[n].item())
        r = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        for t in range(4):
            mx, my, sx, sy, rho = raw[n, t].double().numpy()
            cov = 9.0 * np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
            want_cov = r @ cov @ r.T
            want_mu = r @ (3.0 * np.array([mx, my])) + batch.hist[n, -1].double().numpy()
            osx, osy, orho = out[n, t, 2:]
            got_cov = np.array([[osx * osx, orho * osx * osy], [orho * osx * osy, osy * osy]])
            np.testing.assert_allclose(out[n, t, :2], want_mu, rtol=1e-5, atol=1e-5)
            np.testing.assert_allclose(got_cov, want_cov, rtol=1e-4, atol=1e-5)


def test_row_frame_rejects_bad_scale() -> None:
    with pytest.raises(ValueError, match="scale"):
        RowFrame.of(_late_agent_batch(), scale=0.0)
