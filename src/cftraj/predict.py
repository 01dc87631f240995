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

from cftraj.data.batch import SceneBatch, collate_windows
from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSet, WindowSpec, decimation_factor
from cftraj.errors import DataError
from cftraj.io import atomic_path
from cftraj.models.base import Prediction, Predictor


def last_frame_windows(scene: Scene, spec: WindowSpec) -> WindowSet:
    """One window whose last observed step is the scene's last frame.

    Rows are the agents present at that frame; history steps before the scene's start
    or where an agent is absent are invalid; the future is all invalid (unknown).
    """
    factor = decimation_factor(scene.dt, spec.dt, scene.name)
    t_last = scene.num_frames - 1
    hist_idx = t_last + factor * np.arange(-(spec.n_hist - 1), 1)  # (H,)
    agents = np.nonzero(scene.valid[:, t_last])[0]
    if len(agents) == 0:
        raise DataError(f"{scene.name}: no agent is present at the last frame")
    inside = hist_idx >= 0
    idx = np.clip(hist_idx, 0, None)
    valid_h = scene.valid[agents[:, None], idx[None, :]] & inside[None, :]
    m, length = len(agents), spec.length
    pos = np.zeros((m, length, 2), np.float32)
    vel = np.zeros((m, length, 2), np.float32)
    pos[:, : spec.n_hist] = np.where(valid_h[..., None], scene.positions[agents[:, None], idx], 0)
    vel[:, : spec.n_hist] = np.where(valid_h[..., None], scene.velocities[agents[:, None], idx], 0)
    valid = np.zeros((m, length), bool)
    valid[:, : spec.n_hist] = valid_h
    extent = scene.extent[agents] if scene.extent is not None else np.zeros((m, 2), np.float32)
    return WindowSet(
        pos=pos,
        vel=vel,
        valid=valid,
        focal=np.ones(m, bool),
        agent_index=agents.astype(np.int64),
        agent_id=scene.agent_ids[agents].astype(np.int64),
        agent_type=scene.agent_type[agents].astype(np.int8),
        extent=extent.astype(np.float32),
        window_ptr=np.array([0, m], np.int64),
        scene_index=np.zeros(1, np.int64),
        t_obs_frame=np.array([scene.frame0 + scene.frame_step * t_last], np.int64),
        spec=spec,
        scene_names=[scene.name],
    )


def scene_batch(scene: Scene, n_hist: int, n_fut: int, dt: float) -> SceneBatch:
    """The :class:`SceneBatch` to predict every agent at the scene's last frame."""
    ws = last_frame_windows(scene, WindowSpec(dt=dt, n_hist=n_hist, n_fut=n_fut))
    return collate_windows(ws, [0])


@torch.no_grad()
def predict_scene(
    predictor: Predictor, scene: Scene, n_hist: int, n_fut: int, dt: float
) -> tuple[np.ndarray, Prediction]:
    """``(agent_ids (N,), prediction)`` for every agent present at the last frame."""
    batch = scene_batch(scene, n_hist, n_fut, dt)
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
