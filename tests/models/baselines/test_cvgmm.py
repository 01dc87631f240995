"""C-VGMM + VIM: mixture conditioning, the interaction model, prediction, training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.baselines.cvgmm import CVGMM, condition_mixture, vim_reweight
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.models.baselines._helpers import (
    assert_ignores_the_future,
    assert_round_trip,
    short_run,
    toy_batch,
)
from tests.models.components._batches import batch_from_rows, random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 5, 2.0))


def test_condition_mixture_against_the_textbook_formulas() -> None:
    rng = np.random.default_rng(0)
    g, c, dx, dy = 2, 3, 2, 3
    a = rng.normal(size=(g, c, dx + dy, dx + dy))
    cov = a @ np.swapaxes(a, -1, -2) + 0.5 * np.eye(dx + dy)
    mean = rng.normal(size=(g, c, dx + dy))
    log_w = np.log(rng.dirichlet(np.ones(c), size=g))
    x = rng.normal(size=(4, dx))
    got = condition_mixture(*(torch.tensor(v) for v in (log_w, mean, cov, x)))
    for n in range(4):
        for i in range(g):
            for j in range(c):
                s = cov[i, j]
                sxx, syx, syy = s[:dx, :dx], s[dx:, :dx], s[dx:, dx:]
                d = x[n] - mean[i, j, :dx]
                inv = np.linalg.inv(sxx)
                log_px = -0.5 * (d @ inv @ d + np.log(np.linalg.det(2 * np.pi * sxx)))
                np.testing.assert_allclose(got[0][n, i, j], log_w[i, j] + log_px, rtol=1e-9)
                want_mean = mean[i, j, dx:] + syx @ inv @ d
                np.testing.assert_allclose(got[1][n, i, j], want_mean, rtol=1e-9)
                np.testing.assert_allclose(got[2][i, j], syy - syx @ inv @ syx.T, atol=1e-9)


def test_vim_lowers_the_maneuver_that_runs_into_a_confident_neighbour() -> None:
    batch = batch_from_rows(np.zeros((3, 2, 2)), [2, 1])
    f = 4
    t = torch.arange(1, f + 1, dtype=torch.float32)[:, None]
    tracks = torch.zeros(3, 2, f, 2)
    tracks[0, 0] = torch.cat([t, torch.zeros_like(t)], -1)  # A, maneuver 0: along +x
    tracks[0, 1] = torch.cat([torch.zeros_like(t), t], -1)  # A, maneuver 1: along +y
    tracks[1, :] = torch.tensor([4.0, 0.0])  # B waits at (4, 0) whatever its maneuver
    tracks[2, 0] = torch.tensor([4.0, 0.0])  # C is in another window
    prob = torch.tensor([[0.6, 0.4], [0.5, 0.5], [0.7, 0.3]])
    q = vim_reweight(batch, prob, tracks, scale=1.0, iterations=5)
    assert q[0, 0] < 0.1 < 0.9 < q[0, 1]  # A no longer drives into B
    torch.testing.assert_close(q[2], prob[2])  # a lone agent keeps its probabilities
    torch.testing.assert_close(q.sum(-1), torch.ones(3))
    torch.testing.assert_close(vim_reweight(batch, prob, tracks, 1.0, iterations=0), prob)


def test_prediction_never_reads_the_future_and_is_seeded() -> None:
    torch.manual_seed(0)
    model = build_model("cvgmm-vim", {"components": 2, "eval_samples": 7}, CTX)
    assert isinstance(model, CVGMM)
    batch = random_batch(0, [3, 2, 1])
    pred = model.predict(batch)
    assert pred.mean.shape == (6, 3, 2) and pred.gaussian is not None
    assert pred.samples is not None and pred.samples.shape == (6, 7, 3, 2)
    torch.testing.assert_close(pred.gaussian[..., :2], pred.mean)
    assert_ignores_the_future(model, batch, pred)


def test_one_component_one_class_predicts_its_conditional_gaussian() -> None:
    """With the prior all on one class and one component, the mean is that Gaussian's
    conditional mean and the samples spread as its conditional covariance."""
    torch.manual_seed(0)
    cfg = {"components": 1, "eval_samples": 4000, "use_vim": False, "residual": False}
    model = build_model("cvgmm-vim", cfg, CTX)
    with torch.no_grad():
        model.maneuver_logits.copy_(torch.tensor([0.0, -50, -50, -50, -50, -50]))
    batch = random_batch(1, [1])
    model.eval()
    x, _, _ = model.features(batch)
    _, cmean, ccov = condition_mixture(torch.zeros(6, 1), model.means, model.covariances(), x)
    pred = model.predict(batch)
    frame = model.row_frame(batch)
    want = frame.points_to_scene(cmean[:, 0, 0].view(1, 3, 2))
    torch.testing.assert_close(pred.mean, want, rtol=1e-4, atol=1e-4)
    local = frame.vectors_to_local(pred.samples - batch.hist[:, -1, None, None])[0]  # (K, F, 2)
    emp = torch.cov(local.reshape(4000, 6).T)
    torch.testing.assert_close(emp, ccov[0, 0], rtol=0.15, atol=0.1)


def test_mixtures_start_at_the_first_training_batch() -> None:
    torch.manual_seed(0)
    model = build_model("cvgmm-vim", {"components": 2, "maneuver_labels": "trajectory"}, CTX)
    batch = random_batch(3, [4, 3, 2])
    model.train()
    out = model(batch)
    assert bool(model.initialised)
    tracks = torch.cat([out.aux["x"], out.aux["y"]], -1)[out.aux["label"] >= 0]
    # Every component's mean is one of the batch's labelled tracks.
    dist = (model.means.detach().reshape(-1, 1, tracks.shape[1]) - tracks).abs().sum(-1)
    assert bool((dist.min(-1).values < 1e-5).all())
    before = model.means.detach().clone()
    model(random_batch(4, [3, 3]))  # later batches leave the start alone
    torch.testing.assert_close(model.means.detach(), before)


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    run = short_run("cvgmm-vim", tmp_path, {"components": 2, "eval_samples": 5})
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)
