"""Test-time joint selection: of several joint futures of a scene, keep one that does
not collide.

A model that predicts a distribution offers many futures per agent, but its mean may
run two agents into each other.  Here ``K`` joint samples of a window (sample ``k`` of
every agent of the window together) are scored by their likelihood minus a collision
cost, and the best is kept, for all the window's agents at once:

    score(b, k) = sum over the window's rows of log-density(k) - weight * colliding(b, k)

where ``colliding`` is the number of the window's agents that the collision metric
(:mod:`cftraj.metrics.collisions`, the dataset's discs or boxes) finds colliding with
another agent's sample ``k``.  Candidate 0 is the mean itself (the most likely joint
future), so a window whose mean is collision-free keeps it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.data.registry import CollisionGeometry
from cftraj.geometry import rotate, step_headings
from cftraj.metrics.collisions import (
    first_collision_step,
    first_collision_step_boxes,
    headings_from_motion,
)
from cftraj.models.components.draws import normal_draws
from cftraj.models.components.frames import rotate_gaussian, rotate_points

__all__ = [
    "choose_joint",
    "coherent_samples",
    "joint_collisions",
    "polar_samples",
    "sample_collisions",
    "scene_hits",
]


def _pair_draws(
    gaussian: Tensor,
    k: int,
    generator: torch.Generator | None,
    spread: float,
    groups: tuple[Tensor, int] | None,
    draws: str,
) -> Tensor:
    """``(N, k, 2)`` standard normal pairs times ``spread``, one set per row of
    ``gaussian`` or, with ``groups``, per group, shared by its rows."""
    n = gaussian.shape[0] if groups is None else groups[1]
    z = normal_draws(n, k, generator, draws, gaussian.device).to(gaussian.dtype)
    if groups is not None:
        z = z[groups[0]]
    return z * spread


def coherent_samples(
    gaussian: Tensor,
    k: int,
    generator: torch.Generator | None = None,
    spread: float = 1.0,
    groups: tuple[Tensor, int] | None = None,
    draws: str = "iid",
    headings: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """``k`` smooth samples per row of per-step bivariate Gaussians, and their scores.

    One standard normal pair ``z`` per (row, sample) is shared by all steps, so a sample
    is ``mu_t + L_t z`` (``L_t`` the Cholesky factor of step ``t``): a whole trajectory
    shifted coherently within its spread rather than jittered step by step.  Its
    log-density up to a constant is ``-|z|^2 / 2``.

    With ``groups``, the rows of a group share their draws too: sample ``k`` of every
    row of the group uses the same ``z`` in its own Gaussian, so the group's joint
    sample ``k`` puts all its rows at the same quantile (a comonotone coupling).  Each
    row's samples are distributed exactly as without groups; only their joint
    dependence changes.

    Args:
        gaussian: ``(N, F, 5)`` ``(mu_x, mu_y, sigma_x, sigma_y, rho)``, metres.
        k: samples per row.
        spread: ``z`` is drawn from ``N(0, spread^2 I)`` (1: the Gaussians themselves;
            smaller keeps the samples nearer the means).
        groups: ``(index, count)``: ``(N,)`` int64 group of each row (e.g. its scene
            window) and the number of groups.
        draws: ``iid`` or ``sobol``, the ``z`` of a row's (or group's) ``k`` samples
            independent or stratified (:func:`~cftraj.models.components.normal_draws`).
        headings: ``(N, 2)`` unit vectors: ``z`` is read in each row's heading frame
            (along and across its motion, ``L_t`` the Cholesky factor of the covariance
            turned into that frame), so rows sharing a draw move alike relative to
            their own motion, all faster or all veering left.  Without it, in the
            scene's x and y.  Either way a row's sample is ``N(mu_t, Sigma_t)``.

    Returns:
        ``(N, k, F, 2)`` samples (metres) and ``(N, k)`` scores.
    """
    z = _pair_draws(gaussian, k, generator, spread, groups, draws)
    # A heading frame's Gaussian: the scene's turned by minus the heading.
    local = gaussian
    if headings is not None:
        local = rotate_gaussian(gaussian, headings[:, 0], -headings[:, 1])
    sx, sy, rho = (local[:, None, :, i] for i in (2, 3, 4))
    z1, z2 = z[..., 0:1], z[..., 1:2]
    dx = sx * z1
    dy = sy * (rho * z1 + torch.sqrt((1 - rho.square()).clamp_min(0)) * z2)
    offsets = torch.stack([dx, dy], dim=-1)
    if headings is not None:
        offsets = rotate_points(offsets, headings[:, 0], headings[:, 1])
    return gaussian[:, None, :, :2] + offsets, -0.5 * z.square().sum(-1)


def polar_samples(
    gaussian: Tensor,
    last: Tensor,
    k: int,
    generator: torch.Generator | None = None,
    spread: float = 1.0,
    groups: tuple[Tensor, int] | None = None,
    draws: str = "iid",
    spread_groups: tuple[Tensor, int] | None = None,
) -> tuple[Tensor, Tensor]:
    """``k`` samples per row that turn and scale the predicted mean's own motion.

    Sample ``k`` of a row is ``last + s * R(theta) (mu_t - last)`` at every step ``t``:
    the mean's whole path from the last observed position turned by an angle ``theta``
    and stretched by a speed factor ``s``, with ``theta ~ N(0, a^2)`` and
    ``s ~ N(1, v^2)`` (clipped at 0) drawn once per sample.  The two spreads are read
    off the row's own predicted Gaussian at the last step, in the frame of the mean's
    displacement ``d = mu_F - last``:

        a = atan(sigma_across / |d|),   v = sigma_along / max(|d|, sigma_along)

    so at the horizon the sample's offset across and along the mean's motion has about
    the Gaussian's standard deviations (exactly, to first order, while they are small
    against ``|d|``), while a mean that stands still stays still in every sample and
    the speed factor's spread is at most 1.  This is the shape of ``cv-sampled``'s
    draws (:class:`~cftraj.models.cv.SampledConstantVelocity`) around the network's
    mean and with its per-row spreads; unlike :func:`coherent_samples` a row's samples
    are not exactly Gaussian.  ``spread``, ``groups`` and ``draws`` are as there
    (``z`` = (angle, speed) standard normal pairs); the scores are ``-|z|^2 / 2``.

    With ``spread_groups`` the rows of a group (e.g. a scene window) share one angle
    spread and one speed spread, read off the group's sums,

        a = atan(sum sigma_across / sum |d|),   v = sum sigma_along / max(sum |d|, sum sigma_along)

    so, with the group's draws shared too (``groups``), joint sample ``k`` turns every
    moving row by the same angle and stretches it by the same factor, as
    ``cv-sampled``'s coupled draws do; the sums weight each row by its motion, so a
    row standing still neither widens nor narrows the others'.

    Args:
        gaussian: ``(N, F, 5)`` ``(mu_x, mu_y, sigma_x, sigma_y, rho)``, metres.
        last: ``(N, 2)`` the last observed positions, metres.
        spread_groups: ``(index, count)``, ``(N,)`` int64 group of each row and the
            number of groups, or None (each row its own spreads).

    Returns:
        ``(N, k, F, 2)`` samples (metres) and ``(N, k)`` scores.
    """
    z = _pair_draws(gaussian, k, generator, spread, groups, draws)
    path = gaussian[..., :2] - last[:, None]  # (N, F, 2)
    d = path[:, -1]
    length = d.norm(dim=-1)
    tiny = torch.finfo(d.dtype).tiny
    heading, _ = step_headings(d, torch.ones_like(length, dtype=torch.bool), tiny)
    local = rotate_gaussian(gaussian[:, -1:], heading[:, 0], -heading[:, 1])[:, 0]
    along, across = local[:, 2], local[:, 3]  # the spreads along and across the motion
    if spread_groups is not None:
        index, count = spread_groups

        def summed(x: Tensor) -> Tensor:
            return x.new_zeros(count).index_add(0, index, x)[index]

        along, across, length = summed(along), summed(across), summed(length)
    a = torch.atan2(across, length)
    v = along / torch.maximum(length, along).clamp_min(tiny)
    angle = z[..., 0] * a[:, None]
    scale = (1 + z[..., 1] * v[:, None]).clamp_min(0)
    turned = rotate(path[:, None], torch.cos(angle)[..., None], torch.sin(angle)[..., None])
    return last[:, None, None] + turned * scale[..., None, None], -0.5 * z.square().sum(-1)


def scene_hits(
    traj: Tensor,
    ok: Tensor,
    geometry: CollisionGeometry,
    boxes: tuple[Tensor, Tensor, Tensor] | None = None,
) -> Tensor:
    """``(S, A)`` bool: agent ``a`` of scene ``s`` collides with another agent of its
    scene (the metric's check over the whole horizon, the dataset's discs or boxes).

    Args:
        traj: ``(S, A, F, 2)`` metres (padded agents all-invalid in ``ok``).
        ok: ``(S, A, F)`` bool.
        boxes: ``(length, width, heading0)``, each ``(S, A)``, for box geometry.
    """
    if geometry.kind == "box":
        if boxes is None:
            raise ValueError("box collisions need the agents' lengths, widths and headings")
        length, width, heading0 = boxes
        first = first_collision_step_boxes(traj, ok, length, width, heading0=heading0)
    else:
        first = first_collision_step(traj, ok, geometry.radius)
    return first < traj.shape[-2]


def sample_collisions(batch: SceneBatch, candidates: Tensor, geometry: CollisionGeometry) -> Tensor:
    """``(N, K)`` bool: row ``i`` collides with another agent when every agent of its
    window follows its candidate ``k`` (:func:`scene_hits` of each window and candidate).

    Args:
        candidates: ``(N, K, F, 2)`` metres, every row of the batch.
        geometry: the dataset's collision geometry.
    """
    n, k, f = candidates.shape[:3]
    b, a = batch.num_windows, batch.max_agents
    traj = batch.padded(candidates)  # (B, A, K, F, 2)
    traj = traj.permute(0, 2, 1, 3, 4).reshape(b * k, a, f, 2)
    ok = batch.padded(torch.ones(n, dtype=torch.bool, device=candidates.device), False)
    ok = ok[:, None, :, None].expand(b, k, a, f).reshape(b * k, a, f)
    boxes = None
    if geometry.kind == "box":
        h0 = headings_from_motion(batch.hist, batch.hist_valid)[:, -1]

        def each(x: Tensor) -> Tensor:
            return batch.padded(x)[:, None].expand(b, k, a).reshape(b * k, a)

        boxes = (each(batch.extent[:, 0]), each(batch.extent[:, 1]), each(h0))
    hits = scene_hits(traj, ok, geometry, boxes).view(b, k, a).permute(0, 2, 1)  # (B, A, K)
    return hits[batch.window, batch.slot()]


def joint_collisions(batch: SceneBatch, candidates: Tensor, geometry: CollisionGeometry) -> Tensor:
    """``(B, K)`` how many agents of window ``b`` collide with another agent when every
    agent follows its candidate ``k`` (:func:`sample_collisions` counted per window)."""
    hits = sample_collisions(batch, candidates, geometry).to(torch.int64)
    counts = torch.zeros(batch.num_windows, hits.shape[1], dtype=torch.int64, device=hits.device)
    return counts.index_add(0, batch.window, hits)


def choose_joint(
    batch: SceneBatch,
    candidates: Tensor,
    scores: Tensor | None,
    geometry: CollisionGeometry,
    weight: float,
) -> Tensor:
    """``(B,)`` the candidate kept for each window: the largest summed score minus
    ``weight`` per colliding agent (scores ``(N, K)``; None counts collisions only, ties
    going to the lower index)."""
    collisions = joint_collisions(batch, candidates, geometry).to(candidates.dtype)
    total = -weight * collisions
    if scores is not None:
        per_window = torch.zeros(
            batch.num_windows, scores.shape[1], dtype=scores.dtype, device=scores.device
        )
        total = total + per_window.index_add(0, batch.window, scores)
    return total.argmax(dim=1)
