"""MFP: mode GRUs, the EM objective, prediction without the future, training, export."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.metrics.nll import bivariate_gaussian_nll
from cftraj.models import build_model
from cftraj.models.baselines.mfp import MFP, ModeGRU, mfp_em_terms, mode_weighted_ade
from cftraj.models.learned import ModelContext
from tests._logs import logged
from tests.models.baselines._helpers import (
    assert_ignores_the_future,
    assert_round_trip,
    short_run,
    toy_batch,
)
from tests.models.components._batches import random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 5, 2.0))


def test_mode_gru_equals_separate_gru_cells() -> None:
    torch.manual_seed(0)
    gru = ModeGRU(3, 5, 4)
    x, h = torch.randn(6, 3, 5), torch.randn(6, 3, 4)
    out = gru(x, h)
    for k in range(3):
        cell = torch.nn.GRUCell(5, 4)
        with torch.no_grad():
            cell.weight_ih.copy_(gru.weight_ih[k].t())
            cell.weight_hh.copy_(gru.weight_hh[k].t())
            cell.bias_ih.copy_(gru.bias_ih[k, 0])
            cell.bias_hh.copy_(gru.bias_hh[k, 0])
        torch.testing.assert_close(out[:, k], cell(x[:, k], h[:, k]))


def test_em_terms_by_hand_and_em_gradient_is_the_marginal_gradient() -> None:
    torch.manual_seed(1)
    n, k, f = 4, 3, 5
    logits = torch.randn(n, k, requires_grad=True)
    mu = torch.randn(n, k, f, 2, requires_grad=True)
    spread = torch.cat([torch.full((n, k, f, 2), 1.5), torch.zeros(n, k, f, 1)], -1)
    target = torch.randn(n, f, 2)
    mask = torch.ones(n, f, dtype=torch.bool)
    mask[1, 3:] = False
    mask[2] = False  # a row with no valid step is left out
    em, nll = mfp_em_terms(torch.log_softmax(logits, -1), torch.cat([mu, spread], -1), target, mask)
    # Marginal NLL, row by row and mode by mode.
    total = 0.0
    for i in range(n):
        if not mask[i].any():
            continue
        p = torch.softmax(logits[i], -1)
        lik = [
            torch.exp(
                -sum(
                    bivariate_gaussian_nll(torch.cat([mu[i, z, t], spread[i, z, t]]), target[i, t])
                    for t in range(f)
                    if mask[i, t]
                )
            )
            for z in range(k)
        ]
        total = total - torch.log(sum(p[z] * lik[z] for z in range(k)))
    torch.testing.assert_close(nll, total / mask.sum())
    # At the current weights, the EM objective's gradient is the marginal likelihood's.
    g_em = torch.autograd.grad(em, [logits, mu], retain_graph=True)
    g_nll = torch.autograd.grad(nll, [logits, mu])
    for a, b in zip(g_em, g_nll, strict=True):
        torch.testing.assert_close(a, b)


def test_prediction_never_reads_the_future_and_orders_the_modes() -> None:
    torch.manual_seed(0)
    model = build_model("mfp", {"encoder_dim": 16, "num_modes": 4}, CTX)
    assert isinstance(model, MFP)
    batch = random_batch(0, [3, 2, 1])
    pred = model.predict(batch)
    assert pred.mean.shape == (6, 3, 2) and pred.gaussian is not None
    assert pred.samples is not None and pred.samples.shape == (6, 4, 3, 2)
    torch.testing.assert_close(pred.samples[:, 0], pred.mean)
    assert_ignores_the_future(model, batch, pred)


def test_teacher_forcing_reads_the_true_future_only_while_training() -> None:
    torch.manual_seed(0)
    model = build_model("mfp", {"encoder_dim": 16}, CTX)
    batch = random_batch(2, [3, 2])
    moved = replace(batch, fut=batch.fut + 5.0)
    model.train()
    a, b = model(batch).aux["mode_gaussian"], model(moved).aux["mode_gaussian"]
    torch.testing.assert_close(a[:, :, 0], b[:, :, 0])  # the first step reads the past only
    assert not torch.allclose(a[:, :, 1:], b[:, :, 1:])
    free = build_model("mfp", {"encoder_dim": 16, "teacher_forcing": False}, CTX)
    free.load_state_dict(model.state_dict())
    free.train()
    torch.testing.assert_close(free(batch).aux["mode_gaussian"], free(moved).aux["mode_gaussian"])


def test_mode_weighted_ade_by_hand() -> None:
    """Each mode's ADE over the valid steps, weighted by the posterior p(z | y)."""
    torch.manual_seed(2)
    n, k, f = 3, 2, 4
    log_prior = torch.log_softmax(torch.randn(n, k), -1)
    mu = torch.randn(n, k, f, 2)
    spread = torch.cat([torch.full((n, k, f, 2), 0.8), torch.zeros(n, k, f, 1)], -1)
    gauss = torch.cat([mu, spread], -1)
    target = torch.randn(n, f, 2)
    mask = torch.ones(n, f, dtype=torch.bool)
    mask[0, 2:] = False
    mask[2] = False  # no valid step: left out
    total, rows = 0.0, 0
    for i in range(n):
        steps = [t for t in range(f) if mask[i, t]]
        if not steps:
            continue
        rows += 1
        logj = torch.stack(
            [
                log_prior[i, z]
                - sum(bivariate_gaussian_nll(gauss[i, z, t], target[i, t]) for t in steps)
                for z in range(k)
            ]
        )
        post = torch.softmax(logj, -1)
        for z in range(k):
            ade = sum(float((mu[i, z, t] - target[i, t]).norm()) for t in steps) / len(steps)
            total += float(post[z]) * ade
    got = mode_weighted_ade(log_prior, gauss, target, mask)
    torch.testing.assert_close(got, torch.tensor(total / rows))


def test_detached_nll_leaves_the_means_to_the_ade() -> None:
    """With nll_trains_means false, the loss's gradient on the means is the ADE term's."""
    torch.manual_seed(3)
    model = build_model(
        "mfp", {"encoder_dim": 16, "ade_weight": 1.0, "nll_trains_means": False}, CTX
    )
    model.train()
    batch = random_batch(3, [3, 2])
    out = model(batch)
    aux = out.aux
    losses = model.loss(batch, out)
    (g_loss,) = torch.autograd.grad(losses["loss"], aux["mode_gaussian"], retain_graph=True)
    ade = mode_weighted_ade(aux["log_prior"], aux["mode_gaussian"], aux["target"], batch.fut_valid)
    (g_ade,) = torch.autograd.grad(ade, aux["mode_gaussian"])
    torch.testing.assert_close(g_loss[..., :2], g_ade[..., :2])
    assert g_loss[..., 2:].abs().sum() > 0  # the spreads still learn from the likelihood


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    cfg = {"encoder_dim": 32, "decoder_dim": 32, "att_dim": 16}
    run = short_run("mfp", tmp_path, cfg)
    nll = logged(run, "val_nll")
    assert len(nll) == 3 and nll[-1] < nll[0]
    model = assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)
    assert model.config.num_modes == 3
