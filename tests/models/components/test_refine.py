"""Test-time joint refinement: it separates a constructed colliding pair, moving the
less certain agent more, leaves a scene without collisions unchanged, and refines each
joint sample of a window as a scene of its own."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cftraj.data.registry import CollisionGeometry
from cftraj.evaluate import batch_collisions
from cftraj.metrics.collisions import headings_from_motion
from cftraj.models.components import covariances, refine_apart, sample_collisions, scene_hits
from tests.models.components._batches import batch_from_rows

DISCS = CollisionGeometry("circle", 0.3)


def _scene(
    last: list[tuple[float, float]], step: list[tuple[float, float]], n_fut: int = 6
) -> tuple:
    """One window; agent i at ``last[i]`` moving ``step[i]`` per step; its Gaussians
    follow constant velocity with sigmas growing along the horizon."""
    last_a, step_a = np.asarray(last), np.asarray(step)
    hist = np.stack([last_a - step_a, last_a], axis=1)
    batch = batch_from_rows(hist, [len(last)], n_fut=n_fut)
    k = torch.arange(1, n_fut + 1, dtype=torch.float32)[None, :, None]
    mean = (
        torch.as_tensor(last_a, dtype=torch.float32)[:, None]
        + k * torch.as_tensor(step_a, dtype=torch.float32)[:, None]
    )
    sigma = 0.2 + 0.1 * k.expand(len(last), n_fut, 2)
    gaussian = torch.cat([mean, sigma, torch.zeros(len(last), n_fut, 1)], dim=-1)
    return batch, gaussian


def test_covariances_match_the_textbook_matrix() -> None:
    g = torch.tensor([[0.0, 0.0, 2.0, 0.5, -0.3]])
    want = torch.tensor([[[4.0, -0.3], [-0.3, 0.25]]])
    torch.testing.assert_close(covariances(g), want)


def test_a_colliding_pair_is_separated_and_a_far_agent_untouched() -> None:
    # Two walkers meet nearly head-on at x = 3 (step 3 of 6), 0.2 m apart sideways (the
    # discs need 0.6 m); a third walks far away.
    batch, g = _scene([(0.0, -0.1), (6.0, 0.1), (0.0, 50.0)], [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0)])
    before = batch_collisions(batch, g[..., :2], DISCS)["pred_pred"]
    assert before.tolist() == [True, True, False]
    refined = refine_apart(batch, g, DISCS, steps=40)
    after = batch_collisions(batch, refined, DISCS)["pred_pred"]
    assert not after.any()
    assert torch.equal(refined[2], g[2, :, :2])  # nothing near it: exactly as predicted
    moved = (refined - g[..., :2]).norm(dim=-1)
    assert float(moved.max()) < 1.0  # apart, not away: under the discs' 0.6 m plus a bit
    # Symmetric Gaussians, symmetric scene: each gives way by the same amount.
    torch.testing.assert_close(moved[0], moved[1], rtol=0, atol=1e-4)


def test_the_less_certain_agent_gives_way_more() -> None:
    batch, g = _scene([(0.0, -0.1), (6.0, 0.1)], [(1.0, 0.0), (-1.0, 0.0)])
    g = g.clone()
    g[1, :, 2:4] *= 4  # agent 1 is four times less sure of where it will be
    refined = refine_apart(batch, g, DISCS, steps=40)
    assert not batch_collisions(batch, refined, DISCS)["pred_pred"].any()
    moved = (refined - g[..., :2]).norm(dim=-1).amax(dim=1)
    assert float(moved[1]) > 3 * float(moved[0])


def test_a_scene_without_collisions_is_left_exactly_as_predicted() -> None:
    batch, g = _scene([(0.0, 0.0), (0.0, 3.0), (0.0, 6.0)], [(1.0, 0.0)] * 3)
    refined = refine_apart(batch, g, DISCS, steps=40)
    assert torch.equal(refined, g[..., :2])


def test_the_first_steps_are_kept_and_so_is_a_collision_they_hold() -> None:
    # They meet at step 1: within the kept steps, so the collision stays.
    batch, g = _scene([(0.0, 0.0), (2.0, 0.0)], [(1.0, 0.0), (-1.0, 0.0)])
    refined = refine_apart(batch, g, DISCS, steps=40, keep_first=2)
    assert torch.equal(refined[:, :2], g[:, :2, :2])
    assert batch_collisions(batch, refined, DISCS)["pred_pred"].all()


def test_boxes_are_separated_too() -> None:
    box = CollisionGeometry("box")
    batch, g = _scene([(0.0, 0.0), (40.0, 1.0)], [(5.0, 0.0), (-5.0, 0.0)], n_fut=8)
    batch.extent[:] = torch.tensor([4.5, 1.8])
    assert batch_collisions(batch, g[..., :2], box)["pred_pred"].all()
    refined = refine_apart(batch, g, box, steps=60)
    assert not batch_collisions(batch, refined, box)["pred_pred"].any()


def test_each_joint_sample_is_refined_as_a_scene_of_its_own() -> None:
    # Three joint samples of two windows: in sample 0 the walkers of window 0 meet, in
    # sample 1 they pass far apart, in sample 2 they meet elsewhere; window 1 (one pair
    # passing wide) never collides.
    batch, g = _scene(
        [(0.0, -0.1), (6.0, 0.1), (0.0, 20.0), (6.0, 24.0)],
        [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)],
    )
    batch = batch_from_rows(batch.hist.numpy(), [2, 2], n_fut=6)
    mean = g[..., :2]
    apart = mean + torch.tensor([[0.0, -5.0], [0.0, 5.0], [0.0, 0.0], [0.0, 0.0]])[:, None]
    shifted = mean + torch.tensor([[0.0, 2.0], [0.0, 2.0], [0.0, 0.0], [0.0, 0.0]])[:, None]
    samples = torch.stack([mean, apart, shifted], dim=1)  # (N, K, F, 2)
    hits = sample_collisions(batch, samples, DISCS)
    assert hits.tolist() == [[True, False, True]] * 2 + [[False, False, False]] * 2
    refined = refine_apart(batch, g, DISCS, candidates=samples, steps=40)
    assert refined.shape == samples.shape
    assert not sample_collisions(batch, refined, DISCS).any()
    # Untouched where a scene does not collide: sample 1, and window 1 in every sample.
    assert torch.equal(refined[:, 1], samples[:, 1])
    assert torch.equal(refined[2:], samples[2:])
    # The samples are refined each on its own: sample 0 as the mean alone is.
    torch.testing.assert_close(refined[:, 0], refine_apart(batch, g, DISCS, steps=40))
    # Moved in the same metric, so the symmetric pair of sample 2 gives way equally.
    moved = (refined[:2, 2] - samples[:2, 2]).norm(dim=-1)
    torch.testing.assert_close(moved[0], moved[1], rtol=0, atol=1e-4)


def test_scene_hits_are_the_metric_s_per_row_collisions() -> None:
    box = CollisionGeometry("box")
    batch, g = _scene([(0.0, 0.0), (40.0, 1.0), (0.0, 30.0)], [(5.0, 0.0), (-5.0, 0.0), (5.0, 0.0)])
    batch.extent[:] = torch.tensor([4.5, 1.8])
    traj = batch.padded(g[..., :2])
    ok = torch.ones(traj.shape[:3], dtype=torch.bool)
    h0 = batch.padded(headings_from_motion(batch.hist, batch.hist_valid)[:, -1])
    boxes = (batch.padded(batch.extent[:, 0]), batch.padded(batch.extent[:, 1]), h0)
    hits = scene_hits(traj, ok, box, boxes)
    assert hits[0].tolist() == batch_collisions(batch, g[..., :2], box)["pred_pred"].tolist()
    assert hits[0].tolist() == [True, True, False]
    with pytest.raises(ValueError, match="lengths, widths and headings"):
        scene_hits(traj, ok, box)


def test_a_collision_only_in_the_kept_steps_ends_the_refinement_at_once(monkeypatch) -> None:
    # They meet at step 1 and are apart after: nothing refinable collides, so the
    # refinement stops after its first step instead of running its whole budget.
    import cftraj.models.components.refine as refine

    calls = []
    penalty = refine.soft_overlap_penalty
    monkeypatch.setattr(
        refine, "soft_overlap_penalty", lambda *a, **k: calls.append(1) or penalty(*a, **k)
    )
    batch, g = _scene([(0.0, 0.0), (2.0, 0.0)], [(1.0, 0.0), (-1.0, 0.0)])
    g = g.clone()
    g[0, 2:, 1] += 5.0  # agent 0 swerves away after step 1
    refined = refine_apart(batch, g, DISCS, steps=500, keep_first=2)
    assert len(calls) == 1
    assert torch.equal(refined, g[..., :2])  # no fewer colliding agents: kept as predicted
