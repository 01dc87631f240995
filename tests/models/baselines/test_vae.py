"""The conditional VAE: prior/posterior, eval without the future, training, export."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.losses.point import masked_mean_sq_error
from cftraj.models import build_model
from cftraj.models.baselines.vae import VAE
from cftraj.models.learned import ModelContext
from cftraj.sampling import update
from cftraj.train.common import safe_load_checkpoint
from tests._logs import logged, val_losses
from tests.models.baselines._helpers import (
    assert_ignores_the_future,
    assert_round_trip,
    short_run,
    toy_batch,
)
from tests.models.components._batches import random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 5, 2.0))


def test_eval_outputs_and_never_reads_the_future() -> None:
    torch.manual_seed(0)
    model = build_model("vae", {"eval_samples": 6, "hidden_dim": 16}, CTX)
    assert isinstance(model, VAE)
    batch = random_batch(0, [3, 2])
    pred = model.predict(batch)
    assert pred.mean.shape == (5, 3, 2) and pred.gaussian is not None
    assert pred.samples is not None and pred.samples.shape == (5, 6, 3, 2)
    assert_ignores_the_future(model, batch, pred)


def test_latent_draws_follow_the_sampling_settings() -> None:
    torch.manual_seed(0)
    model = build_model("vae", {"hidden_dim": 16, "z_dim": 5}, CTX, {"samples": 8})
    model.eval()
    batch = random_batch(0, [3, 2])
    gen = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    iid = model.latent_draws(batch, gen())
    # Independent per agent: the stream of torch.randn, so earlier numbers stand.
    torch.testing.assert_close(iid, torch.randn(5, 8, 5, generator=gen()))
    update(model, coupling="window")
    shared = model.latent_draws(batch, gen())
    assert torch.equal(shared[0], shared[2]) and torch.equal(shared[3], shared[4])
    assert not torch.equal(shared[0], shared[3])
    update(model, draws="sobol", spread=0.5)
    sobol = model.latent_draws(batch, gen())
    assert sobol.shape == (5, 8, 5) and torch.equal(sobol[0], sobol[1])
    u = torch.special.ndtr(2 * sobol[0]).sort(dim=0).values  # back to uniforms, per axis
    assert float(u.diff(dim=0).max()) <= 2 / 8 + 1e-6  # one draw in every 1/8 of each axis
    # The samples decode those draws: a window's agents move together.
    pred = model.predict(batch)
    assert pred.samples is not None and pred.samples.shape == (5, 8, 3, 2)


def test_training_loss_is_reconstruction_plus_beta_kl() -> None:
    torch.manual_seed(0)
    model = build_model("vae", {"beta": 0.5, "hidden_dim": 16, "prior": "standard"}, CTX)
    batch = random_batch(1, [3, 2])
    model.train()
    out = model(batch)
    losses = model.loss(batch, out)
    mu, var = out.aux["mu_q"], out.aux["var_q"]
    # KL(N(mu, var) || N(0, I)) per row, computed again by hand, spread over F = 3 steps.
    kl = 0.5 * (var + mu.square() - 1 - var.log()).sum(-1).mean() / 3
    torch.testing.assert_close(losses["kl"], kl)
    torch.testing.assert_close(losses["loss"], losses["recon"] + 0.5 * kl)
    model.eval()
    assert set(model.loss(batch, model(batch))) == {"loss", "recon"}


def test_prior_ade_trains_the_evaluated_mean() -> None:
    torch.manual_seed(0)
    cfg = {"hidden_dim": 16, "prior_ade_weight": 2.0, "beta": 0.5}
    model = build_model("vae", cfg, CTX)
    batch = random_batch(1, [3, 2])
    model.train()
    out = model(batch)
    losses = model.loss(batch, out)
    # The decode trained is the one evaluated: the eval-mode mean of the same weights.
    model.eval()
    with torch.no_grad():
        evaluated = model(batch).mean
    torch.testing.assert_close(out.aux["prior_mean"].detach(), evaluated)
    # Its ADE, by a loop over the valid steps.
    gt, valid = batch.fut.numpy(), batch.fut_valid.numpy()
    pm = evaluated.numpy()
    dists = [
        float(((pm[i, t] - gt[i, t]) ** 2).sum() ** 0.5)
        for i in range(gt.shape[0])
        for t in range(gt.shape[1])
        if valid[i, t]
    ]
    assert abs(float(losses["prior_dist"]) - sum(dists) / len(dists)) < 1e-5
    without = float(losses["recon"]) + 0.5 * float(losses["kl"])
    assert abs(float(losses["loss"]) - (without + 2.0 * sum(dists) / len(dists))) < 1e-4
    # The term reaches the prior network; without the weight it is not there.
    losses["loss"].backward()
    assert model.prior_net[0].weight.grad.abs().sum() > 0
    model.train()
    plain = build_model("vae", {"hidden_dim": 16}, CTX).train()
    assert "prior_mean" not in plain(batch).aux


def test_masked_mean_sq_error_by_hand() -> None:
    pred = torch.tensor([[[1.0, 1.0], [3.0, 0.0]]])
    gt = torch.zeros(1, 2, 2)
    mask = torch.tensor([[True, False]])
    assert float(masked_mean_sq_error(pred, gt, mask)) == 2.0


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    cfg = {"hidden_dim": 32, "decoder_dim": 32, "eval_samples": 5}
    run = short_run("vae", tmp_path, cfg)
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)
    # The best checkpoint is the epoch of the lowest validation ADE.
    assert json.loads((run / "run.json").read_text())["monitor"] == "val_ade"
    ade = logged(run, "val_ade")
    best = safe_load_checkpoint(run / "checkpoints" / "best.ckpt")["epoch"]
    assert len(ade) == 3 and best == ade.index(min(ade))
