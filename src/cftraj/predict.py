"""Predict the future of every agent present at the last frame of a scene.

This is inference on a user's own data (``cftraj predict``, or
``cftraj.load_predictor(path).predict(scene)``): the history is the scene's last
``n_hist`` points at the model's time step, and there is no ground truth.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from cftraj.data.batch import SceneBatch, scene_batch
from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError
from cftraj.io import atomic_path
from cftraj.models.base import Prediction, Predictor

#: Rows a predictor whose rows are independent predicts at a time: its memory stays that
#: of this many agents however large the scene.
ROW_CHUNK = 8192
#: The most agents predicted at once by a predictor that pools neighbours, and by one
#: that also selects joint samples by their collisions.  Their pairs are bounded by a grid
#: (:mod:`cftraj.metrics.pairs`), so at a road's density time and memory grow with the
#: agents (``benchmarks/perf/scene_scaling.py``: the packaged CF-LSTM with its joint
#: selection held 1.5 GB at 10,000 vehicles); a denser crowd costs more per agent.
MAX_POOLED_AGENTS = 20_000
MAX_JOINT_AGENTS = 20_000
#: The most agents of a scene otherwise (its rows in parts of ``ROW_CHUNK``).
MAX_AGENTS = 1_000_000


def check_scene_size(predictor: Predictor, n_agents: int, where: str = "the scene") -> None:
    """Refuse a scene too large for ``predictor`` before any model work.

    Raises:
        CftrajError: naming the agent count and the limit.
    """
    if predictor.rows_independent:
        limit, why = MAX_AGENTS, "its rows are predicted in parts"
    elif predictor.sampling.joint_samples > 0:
        limit, why = (
            MAX_JOINT_AGENTS,
            "its joint selection checks the pairs of agents that can meet",
        )
    else:
        limit, why = MAX_POOLED_AGENTS, "its pooling pairs each agent with its neighbours"
    if n_agents > limit:
        raise CftrajError(
            f"{where}: {n_agents:,} agents at the last frame, more than {predictor.name} "
            f"predicts at once ({limit:,}: {why}); split the scene into parts"
        )


@torch.no_grad()
def predict_scene(
    predictor: Predictor, scene: Scene, spec: WindowSpec
) -> tuple[np.ndarray, Prediction]:
    """``(agent_ids (N,), prediction)`` for every agent present at the last frame,
    with ``spec``'s time step, history and future points; refused where the scene is
    too large (:func:`check_scene_size`), predicted in parts of ``ROW_CHUNK`` rows where
    the predictor's rows are independent."""
    ids = scene.agent_ids[scene.valid[:, -1]]
    check_scene_size(predictor, len(ids), getattr(scene, "name", None) or "the scene")
    batch = scene_batch(scene, spec)
    if not predictor.rows_independent or batch.num_rows <= ROW_CHUNK:
        return ids, predictor.predict(batch)
    parts = [
        predictor.predict(_rows(batch, start, min(start + ROW_CHUNK, batch.num_rows)))
        for start in range(0, batch.num_rows, ROW_CHUNK)
    ]
    return ids, Prediction(
        mean=torch.cat([p.mean for p in parts]),
        gaussian=_cat([p.gaussian for p in parts]),
        samples=_cat([p.samples for p in parts]),
    )


def _cat(parts: list[torch.Tensor | None]) -> torch.Tensor | None:
    return None if parts[0] is None else torch.cat(parts)  # type: ignore[arg-type]


def _rows(batch: SceneBatch, start: int, stop: int) -> SceneBatch:
    """Rows ``start:stop`` of a one-window batch, as a one-window batch."""
    n = stop - start
    return dataclasses.replace(
        batch,
        **{
            f: getattr(batch, f)[start:stop]
            for f in (
                "hist",
                "hist_vel",
                "hist_valid",
                "fut",
                "fut_valid",
                "focal",
                "agent_type",
                "extent",
            )
        },  # fmt: skip
        window=batch.window[start:stop] * 0,
        window_ptr=batch.window_ptr.new_tensor([0, n]),
        extras={k: v[start:stop] for k, v in batch.extras.items()},
    )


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
