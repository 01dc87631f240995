"""Test-time joint refinement: move a scene's predicted futures apart where they overlap.

A model's means may run two agents into each other although each agent's Gaussian
leaves room to pass.  Refinement pushes the agents of each window whose means collide
apart by small batched gradient steps on the soft overlap of their discs or boxes
(:func:`cftraj.losses.collision.soft_overlap_penalty`, the metric's geometry and
sub-steps), each step preconditioned by the agent's own predicted covariance,

    x <- x - weight * F * Sigma grad overlap(x)   (no point of a window by more than
                                                  max_move a step),

so an agent gives way where its own prediction is unsure (later steps, along its motion
more than across it) and the one more certain of its path moves less: steepest descent
in the Mahalanobis metric of the prediction, stopped for a window as soon as none of its
agents collides in the steps refined (the metric's own check), so each future moves
about as little as the overlap needs.  The first ``keep_first`` steps are not refined:
an overlap that near is what the history already commits the agents to (a collision
under way is kept, not explained away), and so are the rows a conflict scorer judges
to be in a real conflict (``kept``, :mod:`cftraj.models.components.conflicts`).  A
window keeps its refinement only where fewer of its agents collide over the whole
horizon than with its means, so refinement never adds a collision.  Joint samples are
refined the same way, each window's sample ``k`` as a scene of its own.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.data.registry import CollisionGeometry
from cftraj.losses.collision import soft_overlap_penalty
from cftraj.metrics.collisions import headings_from_motion
from cftraj.models.components.joint import joint_collisions, scene_hits

__all__ = ["covariances", "overlap_geometry", "refine_apart"]


def covariances(gaussian: Tensor) -> Tensor:
    """``(..., 2, 2)`` covariance matrices of ``(..., 5)`` bivariate Gaussians
    ``(mu_x, mu_y, sigma_x, sigma_y, rho)``, square metres."""
    sx, sy, rho = gaussian[..., 2], gaussian[..., 3], gaussian[..., 4]
    cxy = rho * sx * sy
    return torch.stack([torch.stack([sx * sx, cxy], -1), torch.stack([cxy, sy * sy], -1)], -2)


def overlap_geometry(batch: SceneBatch, geometry: CollisionGeometry) -> dict[str, Any]:
    """The keyword arguments of :func:`~cftraj.losses.collision.soft_overlap_penalty`
    that describe ``batch``'s agents under ``geometry``: the discs' radius, or the
    boxes' padded ``(B, A)`` lengths, widths and headings before any motion."""
    if geometry.kind == "circle":
        return {"kind": "circle", "radius": geometry.radius}
    heading0 = headings_from_motion(batch.hist, batch.hist_valid)[:, -1]
    return {
        "kind": "box",
        "length": batch.padded(batch.extent[:, 0]),
        "width": batch.padded(batch.extent[:, 1]),
        "heading0": batch.padded(heading0),
    }


def refine_apart(
    batch: SceneBatch,
    gaussian: Tensor,
    geometry: CollisionGeometry,
    *,
    candidates: Tensor | None = None,
    steps: int = 40,
    weight: float = 1.0,
    margin: float = 0.05,
    temperature: float = 0.02,
    keep_first: int = 0,
    max_move: float = 0.1,
    kept: Tensor | None = None,
) -> Tensor:
    """``(N, F, 2)`` the means of ``gaussian`` ``(N, F, 5)`` (every row of ``batch``,
    metres) refined apart as the module docstring says; with ``candidates``
    ``(N, K, F, 2)`` (joint samples: candidate ``k`` of every row of a window together
    is one scene), those ``K`` scenes of each window refined each on its own, in the
    metric of the same covariances, ``(N, K, F, 2)``.

    Args:
        steps: the most gradient steps.
        weight: the push per step, a factor on the covariance times the overlap's
            gradient.
        margin, temperature: the overlap's clearance and softness, metres.
        keep_first: future steps left as predicted.
        max_move: the most a step moves a point, metres.
        kept: ``(N,)`` bool, rows left as predicted and out of the overlap (a conflict
            judged real, :func:`~cftraj.models.components.conflicts.kept_rows`).
    """
    single = candidates is None
    start = gaussian[..., :2].detach()[:, None] if candidates is None else candidates.detach()
    n_fut = start.shape[2]
    if steps <= 0 or keep_first >= n_fut or batch.num_rows < 2:
        return start[:, 0] if single else start
    before = joint_collisions(batch, start, geometry)  # (B, K) colliding agents per scene
    active = before > 0  # the scenes still colliding
    if not bool(active.any()):
        return start[:, 0] if single else start
    present = batch.padded(torch.ones(batch.num_rows, dtype=torch.bool, device=start.device), False)
    ok = present[..., None].expand(-1, -1, n_fut).clone()  # (B, A, F)
    ok[..., :keep_first] = False
    if kept is not None:
        ok &= ~batch.padded(kept.to(start.device), True)[..., None]
    kw = overlap_geometry(batch, geometry)
    cov = batch.padded(covariances(gaussian.detach()))  # (B, A, F, 2, 2)
    scenes = batch.padded(start).transpose(1, 2).clone()  # (B, K, A, F, 2)
    for _ in range(steps):
        # Only the scenes still colliding take part, gathered into one batch.
        wi, ki = active.nonzero(as_tuple=True)
        sub = {k: v[wi] if isinstance(v, Tensor) else v for k, v in kw.items()}
        with torch.enable_grad():
            x = scenes[wi, ki].requires_grad_(True)  # (M, A, F, 2)
            overlap = soft_overlap_penalty(x, ok[wi], margin=margin, temperature=temperature, **sub)
            (grad,) = torch.autograd.grad(overlap.sum() * n_fut, x)
        step = weight * (cov[wi] @ grad[..., None]).squeeze(-1)
        # One scale per scene, so its agents keep their shares of the way given.
        longest = step.norm(dim=-1).flatten(1).amax(dim=1)  # (M,)
        x = x.detach() - step * (max_move / longest.clamp_min(max_move))[:, None, None, None]
        scenes[wi, ki] = x
        # Done where nothing collides in the steps refined (one in the kept steps stays).
        box = (sub["length"], sub["width"], sub["heading0"]) if geometry.kind == "box" else None
        active[wi, ki] = scene_hits(x, ok[wi], geometry, box).any(-1)
        if not bool(active.any()):
            break
    refined = scenes.transpose(1, 2)[batch.window, batch.slot()]  # (N, K, F, 2)
    # Keep a scene's refinement only where fewer of its agents collide.
    better = (joint_collisions(batch, refined, geometry) < before)[batch.window]  # (N, K)
    out = torch.where(better[..., None, None], refined, start)
    return out[:, 0] if single else out
