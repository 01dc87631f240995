"""What the scene viewer shows (``cftraj view``): windows, their agents and each model's
prediction, as plain JSON-ready data in metres and seconds.

One window holds, per agent, the observed history, the ground-truth future (where the
data has one), the agent's size and type, its last observed speed; per model, each
agent's predicted mean, its bivariate Gaussian per step where the model gives one, its
samples, its ADE and FDE against the truth, and every collision by kind with the step
and place it first happens (:func:`cftraj.evaluate.first_collisions`: ``pred_pred``
between predictions, ``pred_gt`` with the other agents' true futures, ``gt`` between the
true futures).  The page itself is :mod:`cftraj.viz.view_page`.

Which windows: :func:`rank_windows` orders a split's windows by predicted collisions,
by error, or by agent count, so the picker opens on the telling ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from cftraj.data.batch import collate_windows
from cftraj.data.registry import CollisionGeometry
from cftraj.data.scene import AGENT_TYPES
from cftraj.data.windows import WindowSet
from cftraj.evaluate import COLLISION_KINDS, first_collisions, iter_batches
from cftraj.metrics import ade_per_agent, fde_per_agent
from cftraj.models.base import Prediction, Predictor
from cftraj.sampling import update

#: How the windows of a split are ordered for the picker.
PICKS = ("collisions", "errors", "agents")


@dataclass(frozen=True)
class WindowScore:
    """One window's place in the picker: predicted collisions (pred-pred rows), mean
    ADE of its evaluated agents (metres; NaN without a truth) and its agent count."""

    window: int
    collisions: int
    ade: float
    agents: int


def _round(x: np.ndarray, digits: int = 2) -> Any:
    """Nested lists of ``x`` rounded (centimetres for metres); NaN becomes None."""
    out = np.round(np.asarray(x, dtype=np.float64), digits)
    return np.where(np.isfinite(out), out, None).tolist()


def _points(pos: np.ndarray, valid: np.ndarray) -> list[Any]:
    """``(T, 2)`` positions as a list of ``[x, y]``, None where not valid."""
    rounded = _round(pos)
    return [p if ok else None for p, ok in zip(rounded, valid.tolist(), strict=True)]


@torch.no_grad()
def score_windows(
    predictor: Predictor,
    ws: WindowSet,
    geometry: CollisionGeometry,
    batch_size: int = 64,
    progress: Any = None,
) -> list[WindowScore]:
    """Every window's :class:`WindowScore` under ``predictor``'s mean prediction."""
    scores: list[WindowScore] = []
    for batch in iter_batches(ws, batch_size):
        pred = predictor.predict(batch).mean
        first = first_collisions(batch, pred, geometry, kinds=("pred_pred",))["pred_pred"]
        hits = first < pred.shape[1]
        err = (pred - batch.fut).norm(dim=-1)
        ok = batch.fut_valid & batch.focal[:, None]
        n_w = batch.num_windows
        hit_count = torch.zeros(n_w, dtype=torch.long).index_add_(0, batch.window, hits.long())
        err_sum = torch.zeros(n_w, dtype=torch.float64).index_add_(
            0, batch.window, (err * ok).sum(-1).double()
        )
        err_n = torch.zeros(n_w, dtype=torch.float64).index_add_(
            0, batch.window, ok.sum(-1).double()
        )
        ade = (err_sum / err_n).tolist()
        agents = batch.window_ptr.diff().tolist()
        for k, w in enumerate(batch.window_index.tolist()):
            scores.append(WindowScore(int(w), int(hit_count[k]), float(ade[k]), int(agents[k])))
        if progress is not None:
            progress(n_w)
    return scores


def rank_windows(scores: Sequence[WindowScore], pick: str, count: int) -> list[WindowScore]:
    """The ``count`` windows first by ``pick``: most predicted collisions (then largest
    error), largest error (NaN last), or most agents; ties keep the split's order."""
    if pick not in PICKS:
        raise ValueError(f"pick must be one of {', '.join(PICKS)}, got {pick!r}")

    def error(s: WindowScore) -> float:
        return -s.ade if np.isfinite(s.ade) else np.inf

    key = {
        "collisions": lambda s: (-s.collisions, error(s)),
        "errors": lambda s: (error(s),),
        "agents": lambda s: (-s.agents,),
    }[pick]
    return sorted(scores, key=key)[:count]


def _agents(ws: WindowSet, rows: np.ndarray) -> list[dict[str, Any]]:
    spec = ws.spec
    h = spec.n_hist
    out = []
    for r in rows.tolist():
        pos, valid = ws.pos[r], ws.valid[r]
        speed = float(np.linalg.norm(ws.vel[r, h - 1])) if valid[h - 1] else None
        has_future = bool(valid[h:].any())
        out.append(
            {
                "id": int(ws.agent_id[r]),
                "type": AGENT_TYPES[int(ws.agent_type[r])],
                "length": round(float(ws.extent[r, 0]), 2),
                "width": round(float(ws.extent[r, 1]), 2),
                "focal": bool(ws.focal[r]),
                "speed": None if speed is None else round(speed, 2),
                "hist": _points(pos[:h], valid[:h]),
                "fut": _points(pos[h:], valid[h:]) if has_future else None,
            }
        )
    return out


def _model_view(
    batch: Any, pred: Prediction, geometry: CollisionGeometry, samples: int | None
) -> dict[str, Any]:
    mean = pred.mean
    n_fut = mean.shape[1]
    firsts = first_collisions(batch, mean, geometry)
    ade, _ = ade_per_agent(mean, batch.fut, batch.fut_valid)
    fde, _ = fde_per_agent(mean, batch.fut, batch.fut_valid)
    collisions = []
    for kind in COLLISION_KINDS:
        first = firsts[kind]
        where = batch.fut if kind == "gt" else mean
        for i in torch.nonzero(first < n_fut).flatten().tolist():
            step = int(first[i])
            x, y = (float(v) for v in where[i, step])
            collisions.append(
                {"kind": kind, "agent": i, "step": step, "x": round(x, 2), "y": round(y, 2)}
            )
    view: dict[str, Any] = {
        "mean": _round(mean.numpy()),
        "ade": _round(ade.numpy(), 3),
        "fde": _round(fde.numpy(), 3),
        "collisions": collisions,
        "gaussian": None,
        "samples": None,
    }
    if pred.gaussian is not None:
        g = pred.gaussian.numpy()
        view["gaussian"] = _round(g[..., 2:5], 3)  # sigma_x, sigma_y (metres), rho
    if pred.samples is not None and samples != 0:
        view["samples"] = _round(pred.samples[:, :samples].numpy())
    return view


@torch.no_grad()
def window_view(
    ws: WindowSet,
    window: int,
    predictors: Mapping[str, Predictor],
    geometry: CollisionGeometry,
    *,
    label: str = "",
    samples: int | None = None,
) -> dict[str, Any]:
    """One window of ``ws`` and every model's prediction of it, ready for JSON, with
    the first ``samples`` of each model's samples (None: all it drew; 0: none)."""
    batch = collate_windows(ws, [window])
    rows, _, _ = ws.rows_of(np.asarray([window]))
    models = {
        name: _model_view(batch, p.predict(batch), geometry, samples)
        for name, p in predictors.items()
    }
    scene = ws.scene_names[int(ws.scene_index[window])] if ws.scene_names else ""
    pred_pred = {
        n: sum(c["kind"] == "pred_pred" for c in m["collisions"]) for n, m in models.items()
    }
    return {
        "label": label or f"{scene} at frame {int(ws.t_obs_frame[window])}",
        "scene": scene,
        "window": int(window),
        "frame": int(ws.t_obs_frame[window]),
        "agents": _agents(ws, rows),
        "models": models,
        "pred_pred": pred_pred,
    }


def page_data(
    windows: Sequence[dict[str, Any]],
    ws: WindowSet,
    geometry: CollisionGeometry,
    *,
    title: str,
    source: str,
) -> dict[str, Any]:
    """Everything the page draws: the windows and what they share."""
    spec = ws.spec
    return {
        "title": title,
        "source": source,
        "dt": spec.dt,
        "n_hist": spec.n_hist,
        "n_fut": spec.n_fut,
        "geometry": {"kind": geometry.kind, "radius": geometry.radius},
        "windows": list(windows),
    }


def draw_samples(predictors: Mapping[str, Predictor], k: int) -> None:
    """Make each predictor that can sample draw ``k`` samples per agent for the page
    (the Gaussian models from their predicted Gaussians).  0 asks for none; a model that
    always samples (``cv-sampled``: its point prediction is one of them) then draws its
    fewest, which the page leaves out (:func:`scene_page`'s ``samples``)."""
    if not 0 <= k <= 100:
        raise ValueError(f"samples per agent must be from 0 to 100 for a page, got {k}")
    for p in predictors.values():
        support = p.sampling_support
        if "samples" in support.options and (k > 0 or p.sampling.samples > 0):
            update(p, samples=max(k, support.min_samples))


def telling_windows(
    predictor: Predictor,
    ws: WindowSet,
    geometry: CollisionGeometry,
    *,
    pick: str = "collisions",
    count: int = 5,
    progress: Any = None,
) -> list[int]:
    """The ``count`` windows of ``ws`` first by ``pick`` under ``predictor``."""
    scores = score_windows(predictor, ws, geometry, progress=progress)
    return [s.window for s in rank_windows(scores, pick, count)]


def scene_page(
    ws: WindowSet,
    windows: Sequence[int],
    predictors: Mapping[str, Predictor],
    geometry: CollisionGeometry,
    *,
    title: str,
    source: str,
    samples: int | None = None,
) -> dict[str, Any]:
    """:func:`page_data` of ``windows`` of ``ws`` under every predictor, with the first
    ``samples`` of each model's samples (None: all it drew; 0: none)."""
    views = [window_view(ws, w, predictors, geometry, samples=samples) for w in windows]
    return page_data(views, ws, geometry, title=title, source=source)
