"""Predict the future of every agent present at the last frame of a scene.

This is inference on a user's own data (``cftraj predict``, or
``cftraj.load_predictor(path).predict(scene)``): the history is the scene's last
``n_hist`` points at the model's time step, and there is no ground truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import torch

from cftraj.data.batch import scene_batch
from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSpec
from cftraj.io import atomic_path
from cftraj.models.base import Prediction, Predictor


@torch.no_grad()
def predict_scene(
    predictor: Predictor, scene: Scene, spec: WindowSpec
) -> tuple[np.ndarray, Prediction]:
    """``(agent_ids (N,), prediction)`` for every agent present at the last frame,
    with ``spec``'s time step, history and future points."""
    batch = scene_batch(scene, spec)
    ids = scene.agent_ids[scene.valid[:, -1]]
    return ids, predictor.predict(batch)


def prediction_table(ids: np.ndarray, pred: Prediction, dt: float) -> pd.DataFrame:
    """Long table: one row per agent and future step, metres; ``t`` in seconds after the
    last observed frame; Gaussian columns where the model gives them."""
    n, f = pred.mean.shape[:2]
    steps = np.arange(1, f + 1)
    table = {
        "agent_id": np.repeat(ids, f),
        "step": np.tile(steps, n),
        "t": np.tile(steps * dt, n),
        "x": pred.mean[..., 0].reshape(-1).numpy(),
        "y": pred.mean[..., 1].reshape(-1).numpy(),
    }
    if pred.gaussian is not None:
        g = pred.gaussian.reshape(-1, 5).numpy()
        table.update({"sigma_x": g[:, 2], "sigma_y": g[:, 3], "rho": g[:, 4]})
    return pd.DataFrame(table)


def write_predictions(table: pd.DataFrame, path: str | Path) -> None:
    """CSV or parquet by suffix, written atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if path.suffix.lower() in (".parquet", ".pq"):
            table.to_parquet(tmp, index=False)
        else:
            table.to_csv(tmp, index=False, float_format="%.4f")
