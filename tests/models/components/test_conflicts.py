"""The conflict scorer: colliding pairs against a direct loop, a pair's features worked
by hand, a fit that separates a separable set, a file that round-trips (and bad files
refused by name), and the refinement leaving the rows of a kept conflict as predicted."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from cftraj.data.registry import CollisionGeometry
from cftraj.evaluate import batch_collisions
from cftraj.metrics.collisions import interpolate_steps
from cftraj.models.components import refine_apart
from cftraj.models.components.conflicts import (
    FEATURES,
    ConflictScorer,
    candidate_pairs,
    colliding_pairs,
    constant_velocity,
    fit_scorer,
    judge_conflicts,
    kept_rows,
    pair_features,
    pair_labels,
)
from tests.models.components._batches import batch_from_rows

DISCS = CollisionGeometry("circle", 0.3)


def _scene(last, step, counts, n_fut=6):
    """Windows of ``counts`` rows; row i at ``last[i]`` moving ``step[i]`` per 0.4 s
    step (its history, velocities and constant-velocity future, with Gaussians)."""
    last_a, step_a = np.asarray(last, dtype=np.float64), np.asarray(step, dtype=np.float64)
    hist = np.stack([last_a - step_a, last_a], axis=1)
    batch = batch_from_rows(hist, counts, n_fut=n_fut)
    vel = torch.as_tensor(step_a / 0.4, dtype=torch.float32)[:, None].expand(-1, 2, -1)
    k = torch.arange(1, n_fut + 1, dtype=torch.float32)[None, :, None]
    mean = (
        torch.as_tensor(last_a, dtype=torch.float32)[:, None]
        + k * torch.as_tensor(step_a, dtype=torch.float32)[:, None]
    )
    batch = dataclasses.replace(batch, hist_vel=vel.contiguous(), fut=mean.clone())
    sigma = 0.2 + 0.1 * k.expand(len(last), n_fut, 2)
    gaussian = torch.cat([mean, sigma, torch.zeros(len(last), n_fut, 1)], dim=-1)
    return batch, gaussian


def _direct_pairs(traj: torch.Tensor, window: torch.Tensor, radius: float) -> set:
    """Every pair of one window whose discs come within 2 * radius at some interpolated
    point: a plain loop over pairs and points."""
    pos, _ = interpolate_steps(traj, torch.ones(traj.shape[:2], dtype=torch.bool), 2)
    out = set()
    for i in range(len(traj)):
        for j in range(i + 1, len(traj)):
            if window[i] == window[j]:
                gap = (pos[i] - pos[j]).norm(dim=-1)
                if bool((gap <= 2 * radius).any()):
                    out.add((i, j))
    return out


def test_colliding_pairs_match_a_direct_loop() -> None:
    # Window 0: 0 meets 1 head-on and 2 later; 1 and 2 (same speed) never, though both
    # collide with 0; 3 is far.
    # Window 1: a head-on pair, and a row far from it.
    last = [(0.0, 0.0), (6.0, 0.0), (14.0, 0.0), (0.0, 40.0), (0.0, 0.0), (5.0, 0.0), (0.0, 9.0)]
    step = [(1.0, 0.0), (-1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)]
    batch, g = _scene(last, step, [4, 3], n_fut=8)
    pi, pj, first = colliding_pairs(batch, g[..., :2], DISCS)
    got = {(int(a), int(b)) for a, b in zip(pi, pj, strict=True)}
    assert got == _direct_pairs(g[..., :2], batch.window, 0.3)
    assert got == {(0, 1), (0, 2), (4, 5)}
    # 0 and 1 are 6 m apart closing at 2 m per step: within 0.6 m at 2.7 steps, so the
    # interpolated point 2.5 -> 3 counts for step index 2.
    assert int(first[0]) == 2


def test_a_pairs_features_worked_by_hand() -> None:
    # 10 m apart, head-on at 1 m/s each (0.4 m per 0.4 s step), 15 steps (6 s).
    batch, g = _scene([(0.0, 0.0), (10.0, 0.0)], [(0.4, 0.0), (-0.4, 0.0)], [2], n_fut=15)
    pi, pj, first = colliding_pairs(batch, g[..., :2], DISCS)
    x = pair_features(batch, pi, pj, first, DISCS)[0]
    f = dict(zip(FEATURES, x.tolist(), strict=True))
    assert f["gap_m"] == pytest.approx(10.0)
    assert f["closing_mps"] == pytest.approx(2.0)
    assert f["closest_approach_s"] == pytest.approx(5.0)
    assert f["speed_sum_mps"] == pytest.approx(2.0)
    assert f["speed_min_mps"] == pytest.approx(1.0)
    assert f["speed_diff_mps"] == pytest.approx(0.0, abs=1e-6)
    assert f["accel_min_mps2"] == pytest.approx(0.0, abs=1e-6)
    assert f["heading_diff_rad"] == pytest.approx(math.pi)
    # Within 0.6 m from 4.7 s: the point at 4.8 s (step 12) is the first.
    assert f["predicted_first_s"] == pytest.approx(4.8)
    assert f["cv_first_s"] == pytest.approx(4.8)  # the prediction is constant velocity
    assert f["cv_collides"] == 1.0
    # The ground truth here is the same future: the pair truly collides.
    assert pair_labels(batch, pi, pj, DISCS).tolist() == [True]


def test_the_fit_separates_a_separable_set_and_the_file_round_trips(tmp_path) -> None:
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(400, len(FEATURES), generator=gen)
    y = x[:, 1] > 0.5  # fast closing: a real conflict
    scorer = fit_scorer(x, y, steps=400)
    with torch.no_grad():
        p = scorer(x)
    assert float(((p >= 0.5) == y).float().mean()) > 0.97
    path = tmp_path / "scorer.safetensors"
    scorer.save(path)
    back = ConflictScorer.load(path)
    with torch.no_grad():
        torch.testing.assert_close(back(x), p)


def test_a_fit_without_both_labels_is_refused() -> None:
    with pytest.raises(ValueError, match="truly collide and pairs that do not"):
        fit_scorer(torch.zeros(5, len(FEATURES)), torch.zeros(5, dtype=torch.bool))


def test_files_that_are_not_scorers_are_refused_by_name(tmp_path) -> None:
    with pytest.raises(ValueError, match="no such conflict scorer"):
        ConflictScorer.load(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="junk.safetensors: not a safetensors file"):
        ConflictScorer.load(junk)
    other = tmp_path / "weights.safetensors"
    save_file({"w": torch.zeros(2)}, str(other))
    with pytest.raises(ValueError, match="weights.safetensors: not a conflict scorer"):
        ConflictScorer.load(other)
    good = tmp_path / "good.safetensors"
    ConflictScorer(hidden=4).save(good)
    from safetensors import safe_open

    with safe_open(str(good), "pt") as f:
        meta = f.metadata()
    save_file({"mean": torch.zeros(len(FEATURES))}, str(good), metadata=meta)
    with pytest.raises(ValueError, match="good.safetensors: a damaged conflict scorer"):
        ConflictScorer.load(good)


def _constant(p: float, pairs: str = "predicted") -> ConflictScorer:
    """A scorer of ``pairs`` that gives every pair probability ``p``."""
    scorer = ConflictScorer(hidden=2, pairs=pairs)
    with torch.no_grad():
        for param in scorer.parameters():
            param.zero_()
        scorer.net[2].bias.fill_(math.log(p / (1 - p)))
    return scorer.eval()


def test_refinement_leaves_a_kept_conflict_and_separates_the_others() -> None:
    # Two head-on pairs in one window, far apart from each other.
    last = [(0.0, -0.1), (6.0, 0.1), (0.0, 30.0), (6.0, 30.2)]
    step = [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)]
    batch, g = _scene(last, step, [4])
    mean = g[..., :2]
    assert batch_collisions(batch, mean, DISCS)["pred_pred"].all()
    # A scorer sure of every conflict keeps all; one sure of none keeps none.
    assert kept_rows(batch, mean, DISCS, _constant(0.9), 0.5).all()
    assert not kept_rows(batch, mean, DISCS, _constant(0.1), 0.5).any()
    kept = torch.tensor([True, True, False, False])  # the first pair judged real
    refined = refine_apart(batch, g, DISCS, steps=40, kept=kept)
    assert torch.equal(refined[:2], mean[:2])  # left exactly as predicted
    after = batch_collisions(batch, refined, DISCS)["pred_pred"]
    assert after.tolist() == [True, True, False, False]


def test_the_joint_samples_keep_the_same_conflicts() -> None:
    last = [(0.0, -0.1), (6.0, 0.1), (0.0, 30.0), (6.0, 30.2)]
    step = [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0)]
    batch, g = _scene(last, step, [4])
    samples = torch.stack([g[..., :2], g[..., :2] + 0.05], dim=1)  # (N, 2, F, 2)
    kept = torch.tensor([True, True, False, False])
    refined = refine_apart(batch, g, DISCS, steps=40, candidates=samples, kept=kept)
    assert torch.equal(refined[:2], samples[:2])
    for k in range(2):
        after = batch_collisions(batch, refined[:, k], DISCS)["pred_pred"]
        assert after.tolist() == [True, True, False, False]


def _braking_scene():
    """Window 0: two head-on pairs, the first (rows 0, 1) predicted to collide, the
    second (rows 2, 3) predicted to stop short of each other though their history
    brings them together; row 4 alone. Window 1: a row of its own.
    Returns the batch, its Gaussians and the predicted means."""
    last = [(0.0, -0.1), (6.0, 0.1), (0.0, 30.0), (6.0, 30.2), (0.0, 60.0), (0.0, 0.0)]
    step = [(1.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (1.0, 0.0)]
    batch, g = _scene(last, step, [5, 1])
    mean = g[..., :2].clone()
    # Rows 2 and 3 brake at once: each moves only 0.1 m per step.
    k = torch.arange(1, mean.shape[1] + 1, dtype=torch.float32)[:, None]
    mean[2] = torch.tensor([0.0, 30.0]) + 0.1 * k * torch.tensor([1.0, 0.0])
    mean[3] = torch.tensor([6.0, 30.2]) - 0.1 * k * torch.tensor([1.0, 0.0])
    return batch, torch.cat([mean, g[..., 2:]], dim=-1), mean


def test_candidate_pairs_add_the_pairs_constant_velocity_brings_together() -> None:
    batch, _, mean = _braking_scene()
    n_fut = mean.shape[1]
    cv = constant_velocity(batch)
    torch.testing.assert_close(cv, batch.fut)  # _scene's futures are constant velocity
    pi, pj, first = candidate_pairs(batch, mean, DISCS, "predicted")
    assert list(zip(pi.tolist(), pj.tolist(), strict=True)) == [(0, 1)]
    pi, pj, first = candidate_pairs(batch, mean, DISCS, "predicted+cv")
    got = list(zip(pi.tolist(), pj.tolist(), strict=True))
    # The union of the two direct loops, each pair once, sorted.
    direct = _direct_pairs(mean, batch.window, 0.3) | _direct_pairs(cv, batch.window, 0.3)
    assert got == sorted(direct) == [(0, 1), (2, 3)]
    # The predicted pair keeps its first step; the other never collides as predicted.
    own = colliding_pairs(batch, mean, DISCS)[2]
    assert first.tolist() == [int(own[0]), n_fut]
    with pytest.raises(ValueError, match="unknown conflict pairs 'cv'"):
        candidate_pairs(batch, mean, DISCS, "cv")


def test_judged_conflicts_commit_only_the_pairs_the_prediction_does_not_hold() -> None:
    batch, g, mean = _braking_scene()
    sure = _constant(0.9, "predicted+cv")
    kept, committed = judge_conflicts(batch, mean, DISCS, sure, 0.5)
    assert kept.tolist() == [True, True, True, True, False, False]
    assert committed.tolist() == [False, False, True, True, False, False]
    # A scorer of the predicted pairs never commits; one sure of nothing keeps nothing.
    kept, committed = judge_conflicts(batch, mean, DISCS, _constant(0.9), 0.5)
    assert kept.tolist() == [True, True, False, False, False, False] and not committed.any()
    kept, committed = judge_conflicts(batch, mean, DISCS, _constant(0.1, "predicted+cv"), 0.5)
    assert not kept.any() and not committed.any()
    # Committed rows at constant velocity collide, and the refinement leaves them so
    # while it separates nothing else here.
    kept, committed = judge_conflicts(batch, mean, DISCS, sure, 0.5)
    committed_mean = torch.where(committed[:, None, None], constant_velocity(batch), mean)
    gaussian = torch.cat([committed_mean, g[..., 2:]], dim=-1)
    refined = refine_apart(batch, gaussian, DISCS, steps=40, kept=kept)
    hit = batch_collisions(batch, refined, DISCS)["pred_pred"]
    assert hit.tolist() == [True, True, True, True, False, False]


def test_a_scorers_pairs_round_trip_and_older_files_judge_the_predicted(tmp_path) -> None:
    path = tmp_path / "cv.safetensors"
    _constant(0.9, "predicted+cv").save(path)
    assert ConflictScorer.load(path).pairs == "predicted+cv"
    from safetensors import safe_open

    with safe_open(str(path), "pt") as f:
        meta = dict(f.metadata())
        state = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    old = tmp_path / "old.safetensors"
    save_file(state, str(old), metadata={k: v for k, v in meta.items() if k != "pairs"})
    assert ConflictScorer.load(old).pairs == "predicted"
    bad = tmp_path / "bad.safetensors"
    save_file(state, str(bad), metadata={**meta, "pairs": "everything"})
    with pytest.raises(ValueError, match="bad.safetensors: unknown conflict pairs 'everything'"):
        ConflictScorer.load(bad)
    with pytest.raises(ValueError, match="unknown conflict pairs"):
        ConflictScorer(pairs="everything")
