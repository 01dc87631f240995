"""Constant velocity on hand-worked inputs."""

from __future__ import annotations

import pandas as pd
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.scene import scene_from_table
from cftraj.data.windows import WindowSpec, make_windows
from cftraj.models import available_predictors, create_predictor


def test_cv_extrapolates_last_displacement() -> None:
    # Agent 1 accelerates: only the last displacement (2 -> 4, i.e. +2 per step) counts.
    # Agent 2 appears at the last observed frame: no displacement, predicted standing still.
    rows = [(0, 1, 0.0, 0.0), (1, 1, 1.0, 0.0), (2, 1, 2.0, 1.0), (3, 1, 4.0, 2.0)]
    rows += [(4, 1, 0.0, 0.0), (5, 1, 0.0, 0.0)]
    rows += [(3, 2, 7.0, 7.0), (4, 2, 7.0, 7.0), (5, 2, 7.0, 7.0)]
    scene = scene_from_table(pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"]), 1.0)
    ws = make_windows(scene, WindowSpec(dt=1.0, n_hist=4, n_fut=2))
    batch = collate_windows(ws, [0])
    pred = create_predictor("cv").predict(batch)
    torch.testing.assert_close(pred.mean[0], torch.tensor([[6.0, 3.0], [8.0, 4.0]]))
    torch.testing.assert_close(pred.mean[1], torch.tensor([[7.0, 7.0], [7.0, 7.0]]))
    assert pred.gaussian is None and pred.samples is None


def test_registry_lists_cv() -> None:
    assert "cv" in available_predictors()
