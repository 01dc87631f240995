"""C-VGMM + VIM: mixture conditioning, the interaction model, prediction, training."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from cftraj.config import to_dict
from cftraj.data.grid import GridSpec
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError
from cftraj.models import build_model, load_model
from cftraj.models.baselines.cvgmm import (
    CVGMM,
    condition_mixture,
    fit_gaussian_mixture,
    vim_reweight,
)
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.conftest import toy_windows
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
    run = short_run("cvgmm-vim", tmp_path, {"components": 2, "fit": "gradient"}, max_steps=-1)
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)


def _two_gaussians(n: int, seed: int = 0) -> tuple[np.ndarray, list[tuple]]:
    """``n`` points from a known, well-separated mixture of two 3-d Gaussians."""
    rng = np.random.default_rng(seed)
    a = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.0, -0.3, 0.5]])
    parts = [
        (0.3, np.array([0.0, 0.0, 0.0]), 0.5 * np.eye(3)),
        (0.7, np.array([6.0, 2.0, -3.0]), a @ a.T),
    ]
    n0 = int(parts[0][0] * n)
    z = np.concatenate(
        [rng.multivariate_normal(parts[0][1], parts[0][2], n0),
         rng.multivariate_normal(parts[1][1], parts[1][2], n - n0)]
    )  # fmt: skip
    return z, parts


def test_em_recovers_a_known_mixture() -> None:
    z, parts = _two_gaussians(6000)
    weight, mean, cov, _ = fit_gaussian_mixture(torch.tensor(z), 2, reg_covar=1e-6)
    order = mean[:, 0].argsort()
    for got, (w, mu, sigma) in zip(order.tolist(), parts, strict=True):
        assert abs(float(weight[got]) - w) < 0.01
        np.testing.assert_allclose(mean[got].numpy(), mu, atol=0.06)
        np.testing.assert_allclose(cov[got].numpy(), sigma, atol=0.06)


def test_em_log_likelihood_is_its_mixtures_and_never_falls() -> None:
    z, _ = _two_gaussians(500, seed=1)
    lls = []
    for it in range(1, 8):
        weight, mean, cov, ll = fit_gaussian_mixture(
            torch.tensor(z), 3, reg_covar=1e-3, iterations=it, tol=1e-12
        )
        lls.append(ll)
    assert all(b >= a - 1e-9 for a, b in zip(lls, lls[1:], strict=False)), lls
    # The reported value is the returned mixture's mean log-likelihood, computed directly.
    dens = np.zeros(len(z))
    for w, mu, sigma in zip(weight.numpy(), mean.numpy(), cov.numpy(), strict=True):
        d = z - mu
        quad = np.einsum("ni,ij,nj->n", d, np.linalg.inv(sigma), d)
        dens += w * np.exp(-0.5 * quad) / np.sqrt(np.linalg.det(2 * np.pi * sigma))
    np.testing.assert_allclose(np.log(dens).mean(), lls[-1], rtol=1e-10)
    # Every covariance carries reg_covar: a component of one repeated point stays
    # positive definite.
    same = torch.zeros(10, 3, dtype=torch.float64)
    _, _, cov1, _ = fit_gaussian_mixture(same, 2, reg_covar=1e-3)
    assert bool((torch.linalg.eigvalsh(cov1) > 0).all())


def test_em_reaches_scikit_learns_likelihood() -> None:
    mixture = pytest.importorskip("sklearn.mixture")
    z, _ = _two_gaussians(800, seed=2)
    *_, ll = fit_gaussian_mixture(torch.tensor(z), 2, reg_covar=1e-6, tol=1e-10)
    ref = mixture.GaussianMixture(2, reg_covar=1e-6, tol=1e-10, max_iter=500, random_state=0)
    assert ll == pytest.approx(ref.fit(z).score(z), abs=1e-6)


def test_fit_em_fits_before_training_and_the_steps_leave_it(
    toy_dataset: DatasetInfo, tmp_path: Path
) -> None:
    run = short_run(
        "cvgmm-vim", tmp_path, {"components": 2, "fit": "em"}, weight_decay=0.1, max_steps=-1
    )
    losses = val_losses(run)
    assert len(losses) == 3 and losses[0] == losses[-1]  # nothing descended, not even decay
    trained = load_model(run)
    direct = build_model("cvgmm-vim", to_dict(trained.config), trained.context)
    direct.fit_closed_form(toy_windows("train"))
    for name, value in direct.state_dict().items():
        torch.testing.assert_close(trained.state_dict()[name], value, msg=name)
    # The prior is the training classes' frequencies; every class's weights sum to one.
    torch.testing.assert_close(trained.weight_logits.exp().sum(-1), torch.ones(6))


def test_fit_em_refuses_windows_without_a_complete_track() -> None:
    model = build_model("cvgmm-vim", {"fit": "em"}, CTX)
    empty = toy_windows("train").subset(np.zeros(0, dtype=np.int64))
    with pytest.raises(CftrajError, match="at least two complete, labelled tracks"):
        model.fit_closed_form(empty)


def test_the_losses_are_the_mixtures_densities() -> None:
    from scipy.stats import multivariate_normal

    torch.manual_seed(1)
    model = build_model("cvgmm-vim", {"components": 2, "maneuver_labels": "trajectory"}, CTX)
    batch = random_batch(3, [4, 3, 2])
    model.train()
    model(batch)  # the start at this batch
    model.eval()
    with torch.no_grad():
        out = model(batch)
        losses = model.loss(batch, out)
    x, y, label = out.aux["x"], out.aux["y"], out.aux["label"]
    keep = label >= 0
    z, m = torch.cat([x, y], -1)[keep].double().numpy(), label[keep].numpy()
    w = torch.softmax(model.weight_logits, -1).detach().double().numpy()
    mean = model.means.detach().double().numpy()
    cov = model.covariances().detach().double().numpy()
    want = [
        np.log(sum(w[k, c] * multivariate_normal(mean[k, c], cov[k, c]).pdf(t) for c in range(2)))
        for t, k in zip(z, m, strict=True)
    ]
    assert float(losses["track_nll"]) == pytest.approx(-np.mean(want) / (z.shape[1] / 2), rel=1e-5)
    # The predictive NLL: the true future under the conditional mixture, every class.
    log_joint = out.aux["log_joint"][keep].double().numpy()
    cmean = out.aux["cond_mean"][keep].double().numpy()
    ccov = out.aux["cond_cov"].double().numpy()
    prior = torch.log_softmax(model.maneuver_logits, -1).detach().double().numpy()
    got = []
    for r, t in enumerate(y[keep].double().numpy()):
        logits = (prior[:, None] + log_joint[r]).ravel()
        weights = np.exp(logits - logits.max())
        weights /= weights.sum()
        dens = [
            multivariate_normal(cmean[r, k, c], ccov[k, c]).pdf(t)
            for k in range(ccov.shape[0])
            for c in range(ccov.shape[1])
        ]
        got.append(np.log(np.dot(weights, dens)))
    assert float(losses["pred_nll"]) == pytest.approx(-np.mean(got) / (y.shape[1] / 2), rel=1e-4)
