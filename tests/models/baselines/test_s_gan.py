"""S-GAN: pool-net, variety loss, samples and per-agent best-of-k, training, export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry, DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.evaluate import evaluate_windows
from cftraj.losses import variety_loss
from cftraj.models import build_model
from cftraj.models.base import Prediction, Predictor
from cftraj.models.baselines.s_gan import SGAN, step_displacements
from cftraj.models.components import PoolNetPooling, window_pairs
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.models.baselines._helpers import assert_round_trip, short_run, toy_batch
from tests.models.components._batches import random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(4, 4, 2.0))


def test_window_pairs_are_all_ordered_pairs_within_windows() -> None:
    batch = random_batch(0, [3, 1, 2])
    i, j = window_pairs(batch)
    want = [
        (a, b) for lo, hi in ((0, 3), (3, 4), (4, 6)) for a in range(lo, hi) for b in range(lo, hi)
    ]
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == want


def test_pool_net_factorised_equals_pair_by_pair() -> None:
    torch.manual_seed(0)
    batch = random_batch(1, [4, 1, 3])
    batch.hist += 300.0  # large scene coordinates
    pool = PoolNetPooling(hidden_dim=6, embed_dim=4, mlp_dim=16, out_dim=5)
    hidden = torch.randn(batch.num_rows, 6)
    fast = pool(hidden, batch)
    torch.testing.assert_close(fast, pool.reference(hidden, batch), rtol=1e-4, atol=1e-4)
    # A lone agent pools only itself; a second agent far away changes the others' max.
    lone = pool.act(pool.post(pool.act(pool.pre(torch.cat([pool.pos_embed.bias, hidden[4]])))))
    torch.testing.assert_close(fast[4], lone, rtol=1e-4, atol=1e-4)


def test_step_displacements_zero_where_a_step_is_missing() -> None:
    pos = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [3.0, 1.0]], [[0.0, 0.0], [5.0, 5.0], [6.0, 5.0]]])
    valid = torch.tensor([[True, True, True], [False, True, True]])
    out = step_displacements(pos, valid)
    torch.testing.assert_close(out[0, :, :2], torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]))
    torch.testing.assert_close(out[1, :, :2], torch.tensor([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]))
    torch.testing.assert_close(out[1, :, 2], torch.tensor([0.0, 1.0, 1.0]))


def test_variety_loss_takes_each_agents_best_sample() -> None:
    gt = torch.zeros(2, 2, 2)
    samples = torch.zeros(2, 3, 2, 2)
    samples[0, 0] = 1.0  # squared error 2 per step
    samples[0, 1] = 3.0  # 18
    samples[0, 2, :, 0] = 1.0  # 1: agent 0's best
    samples[1, :, :, 1] = torch.tensor([2.0, 0.5, 4.0])[:, None]  # best 0.25
    mask = torch.tensor([[True, True], [True, False]])
    # Agent 0: 1.0; agent 1: 0.25 on its one valid step -> mean 0.625.
    torch.testing.assert_close(variety_loss(samples, gt, mask), torch.tensor(0.625))
    assert float(variety_loss(samples, gt, torch.zeros(2, 2, dtype=torch.bool))) == 0.0


def test_eval_samples_shape_mean_and_reproducible() -> None:
    torch.manual_seed(0)
    model = build_model("s-gan", {"eval_samples": 7, "pool_hidden_dim": 32}, CTX)
    assert isinstance(model, SGAN) and model.adversarial
    batch = random_batch(2, [3, 2])
    pred = model.predict(batch)
    assert pred.samples is not None and pred.samples.shape == (5, 7, 3, 2)
    torch.testing.assert_close(pred.mean, pred.samples[:, 0])
    assert not torch.allclose(pred.samples[:, 0], pred.samples[:, 1])
    torch.testing.assert_close(model.predict(batch).samples, pred.samples)
    # Window-shared noise: the two rows of a window see the same draw.
    shared = build_model("s-gan", {"noise_mix": "window"}, CTX)
    z = shared.noise(batch, 4, None)
    torch.testing.assert_close(z[0], z[2])
    assert not torch.allclose(z[0], z[3])


class _KnownSamples(Predictor):
    """Sample 0 far off, sample 1 the ground truth, sample 2 slightly off."""

    name = "known"

    def predict(self, batch):  # type: ignore[no-untyped-def]
        fut = batch.fut.clone()
        samples = torch.stack([fut + 5.0, fut, fut + 0.3], dim=1)
        return Prediction(mean=fut + 5.0, samples=samples)


def test_evaluation_best_of_k_is_per_agent_with_its_collision_rate(
    toy_dataset: DatasetInfo, tmp_path: Path
) -> None:
    ws = toy_dataset.load(tmp_path, "main", "test")
    kw = {"horizons": toy_dataset.horizons, "geometry": toy_dataset.collision}
    _, m = evaluate_windows(_KnownSamples(), ws, **kw)
    assert m["best_of_k"] == "per agent" and m["k"] == 3
    assert m["min_ade"] == pytest.approx(0.0, abs=1e-6) and m["ade"] == pytest.approx(
        5 * np.sqrt(2), rel=1e-5
    )
    assert set(m["collision_rate_best_of_k"]) == {"pred_pred", "pred_gt", "gt"}


class _TruthAndApart(Predictor):
    """Sample 0 the ground truth, sample 1 every agent 50 m apart from the others."""

    name = "apart"

    def predict(self, batch):  # type: ignore[no-untyped-def]
        apart = batch.fut + 50.0 * torch.arange(batch.num_rows)[:, None, None]
        return Prediction(mean=batch.fut.clone(), samples=torch.stack([batch.fut, apart], 1))


def test_best_of_k_collisions_are_those_of_each_agents_best_sample() -> None:
    import pandas as pd

    from cftraj.data.registry import CollisionGeometry
    from cftraj.data.scene import scene_from_table
    from cftraj.data.windows import WindowSpec, make_windows

    # A and B cross at the origin at frame 12 (in the future); C walks far away.
    f = np.arange(20)
    rows = [
        pd.DataFrame({"frame": f, "agent_id": a, "x": x, "y": y})
        for a, x, y in ((0, -6 + 0.5 * f, 0 * f), (1, 0 * f, -6 + 0.5 * f), (2, 20 + 0.5 * f, 20))
    ]
    scene = scene_from_table(pd.concat(rows), 0.4, metadata={"name": "cross"})
    ws = make_windows(scene, WindowSpec(dt=0.4, n_hist=8, n_fut=12))
    _, m = evaluate_windows(
        _KnownSamples(),
        ws.subset(np.array([0])),
        horizons=(4.8,),
        geometry=CollisionGeometry("circle", 0.1),
    )
    gt = m["collision_rate"]["gt"]
    assert gt == pytest.approx(2 / 3)
    # Every row's best sample is its ground truth, so against the others' ground truth
    # and against their best samples it collides exactly where the ground truth does ...
    best = m["collision_rate_best_of_k"]
    assert best["pred_pred"] == pytest.approx(gt) and best["pred_gt"] == pytest.approx(gt)
    # ... while the mean (every row shifted by 5 m) never meets another's ground truth.
    assert m["collision_rate"]["pred_gt"] == 0.0
    # Jointly: sample 1 (the truth) is every window's best; every joint sample is the
    # truth shifted as a whole, so each collides as the truth does.
    assert m["joint_min_ade"] == pytest.approx(0.0, abs=1e-6)
    assert m["collision_rate_samples"]["pred_pred"] == pytest.approx(gt)
    assert m["collision_rate_joint_best"]["pred_pred"] == pytest.approx(gt)
    _, m = evaluate_windows(
        _TruthAndApart(),
        ws.subset(np.array([0])),
        horizons=(4.8,),
        geometry=CollisionGeometry("circle", 0.1),
    )
    assert m["collision_rate_samples"]["pred_pred"] == pytest.approx(gt / 2)  # gt, then 0
    assert m["collision_rate_joint_best"]["pred_pred"] == pytest.approx(gt)  # the truth


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    cfg = {"pool_hidden_dim": 32, "k": 6, "eval_samples": 6}
    run = short_run("s-gan", tmp_path, cfg, epochs=3)
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    batch = toy_batch(toy_dataset, tmp_path)
    model = assert_round_trip(run, batch, tmp_path)
    pred = model.predict(batch)
    assert pred.samples is not None and pred.samples.shape[1] == 6


def test_joint_select_keeps_the_least_colliding_joint_sample() -> None:
    from cftraj.models.components import joint_collisions

    ctx = ModelContext(
        WindowSpec(0.4, 4, 3), grid=CTX.grid, collision=CollisionGeometry("circle", 2.0)
    )
    torch.manual_seed(0)
    plain = build_model("s-gan", {"eval_samples": 6, "pool_hidden_dim": 32}, ctx)
    joint = build_model(
        "s-gan", {"eval_samples": 6, "pool_hidden_dim": 32, "joint_select": True}, ctx
    )
    joint.load_state_dict(plain.state_dict())
    batch = random_batch(2, [5, 4])
    a, b = plain.predict(batch), joint.predict(batch)
    torch.testing.assert_close(a.samples, b.samples)
    counts = joint_collisions(batch, a.samples, ctx.collision)  # (B, K)
    chosen = joint_collisions(batch, b.mean[:, None], ctx.collision)[:, 0]
    assert torch.equal(chosen, counts.min(dim=1).values)
    assert bool((chosen <= joint_collisions(batch, a.mean[:, None], ctx.collision)[:, 0]).all())
