"""Random rotation, reflection and speed change: points, Gaussians (against explicit
covariance matrices), batches, and the models that use them."""

from __future__ import annotations

import math
from dataclasses import replace
from unittest import mock

import numpy as np
import pytest
import torch

from cftraj.config import ConfigError
from cftraj.data.windows import WindowSpec
from cftraj.metrics.nll import bivariate_gaussian_nll
from cftraj.models import build_model
from cftraj.models.components.augment import (
    mirror_batch,
    mirror_output,
    random_speed_factors,
    rotate_batch,
    rotate_gaussian,
    rotate_output,
    rotate_points,
    scale_motion_batch,
    scale_motion_output,
)
from cftraj.models.learned import ModelContext, ModelOutput
from tests.models.components._batches import batch_from_rows, random_batch


def test_rotate_points_quarter_turn() -> None:
    x = torch.tensor([[[1.0, 0.0], [0.0, 2.0]]])
    c, s = torch.tensor([0.0]), torch.tensor([1.0])
    torch.testing.assert_close(rotate_points(x, c, s), torch.tensor([[[0.0, 1.0], [-2.0, 0.0]]]))


def test_rotate_gaussian_matches_r_sigma_rt() -> None:
    gen = torch.Generator().manual_seed(0)
    n = 50
    params = torch.cat(
        [
            torch.randn(n, 2, generator=gen),
            torch.rand(n, 2, generator=gen) + 0.1,
            torch.rand(n, 1, generator=gen) * 1.8 - 0.9,
        ],
        dim=1,
    ).double()
    angle = torch.rand(n, generator=gen).double() * 2 * math.pi
    out = rotate_gaussian(params, torch.cos(angle), torch.sin(angle))
    for k in range(n):
        mu, (sx, sy, rho) = params[k, :2].numpy(), params[k, 2:].numpy()
        cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
        a = float(angle[k])
        r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        new_cov, new_mu = r @ cov @ r.T, r @ mu
        nsx, nsy = math.sqrt(new_cov[0, 0]), math.sqrt(new_cov[1, 1])
        want = [*new_mu, nsx, nsy, new_cov[0, 1] / (nsx * nsy)]
        np.testing.assert_allclose(out[k].numpy(), want, rtol=1e-9, atol=1e-9)


def test_nll_is_invariant_under_rotating_gaussian_and_target() -> None:
    gen = torch.Generator().manual_seed(1)
    params = torch.cat(
        [
            torch.randn(20, 2, generator=gen),
            torch.rand(20, 2, generator=gen) + 0.2,
            torch.rand(20, 1, generator=gen) - 0.5,
        ],
        dim=1,
    )
    target = torch.randn(20, 2, generator=gen)
    c, s = torch.cos(torch.tensor(0.7)).expand(20), torch.sin(torch.tensor(0.7)).expand(20)
    before = bivariate_gaussian_nll(params, target)
    after = bivariate_gaussian_nll(rotate_gaussian(params, c, s), rotate_points(target, c, s))
    torch.testing.assert_close(before, after, rtol=1e-5, atol=1e-5)


def test_rotate_batch_per_window_and_back() -> None:
    batch = random_batch(0, [3, 2])
    angles = torch.tensor([math.pi / 2, math.pi])
    rot = rotate_batch(batch, angles)
    # Window 0 turns a quarter: (x, y) -> (-y, x); window 1 a half: (x, y) -> (-x, -y).
    h = batch.hist
    torch.testing.assert_close(rot.hist[:3], torch.stack([-h[:3, ..., 1], h[:3, ..., 0]], -1))
    torch.testing.assert_close(rot.hist[3:], -h[3:])
    assert rot.hist_valid is batch.hist_valid and rot.extras is batch.extras
    out = ModelOutput(mean=rot.fut, samples=rot.fut[:, None].expand(-1, 4, -1, -1))
    back = rotate_output(out, batch, -angles)
    assert back.mean is not None and back.samples is not None
    torch.testing.assert_close(back.mean, batch.fut)
    torch.testing.assert_close(back.samples[:, 2], batch.fut)


def test_mirror_batch_flips_only_the_chosen_windows_and_back() -> None:
    batch = random_batch(2, [3, 2])
    flip = torch.tensor([False, True])
    m = mirror_batch(batch, flip)
    torch.testing.assert_close(m.hist[:3], batch.hist[:3])
    torch.testing.assert_close(m.hist[3:, ..., 0], batch.hist[3:, ..., 0])
    torch.testing.assert_close(m.hist[3:, ..., 1], -batch.hist[3:, ..., 1])
    torch.testing.assert_close(m.fut[3:, ..., 1], -batch.fut[3:, ..., 1])
    torch.testing.assert_close(m.hist_vel[3:, ..., 1], -batch.hist_vel[3:, ..., 1])
    out = ModelOutput(mean=m.fut, samples=m.fut[:, None].expand(-1, 4, -1, -1))
    back = mirror_output(out, batch, flip)
    assert back.mean is not None and back.samples is not None
    torch.testing.assert_close(back.mean, batch.fut)
    torch.testing.assert_close(back.samples[:, 3], batch.fut)


def test_mirror_gaussian_matches_reflected_covariance() -> None:
    # Reflecting y: mu_y -> -mu_y and the covariance F Sigma F with F = diag(1, -1).
    batch = random_batch(3, [4])
    gen = torch.Generator().manual_seed(3)
    n, f = batch.num_rows, batch.fut.shape[1]
    params = torch.cat(
        [
            torch.randn(n, f, 2, generator=gen),
            torch.rand(n, f, 2, generator=gen) + 0.1,
            torch.rand(n, f, 1, generator=gen) * 1.8 - 0.9,
        ],
        dim=-1,
    ).double()
    out = mirror_output(ModelOutput(gaussian=params), batch, torch.tensor([True])).gaussian
    assert out is not None
    flip = np.diag([1.0, -1.0])
    for i, t in [(0, 0), (2, f - 1)]:
        mu, (sx, sy, rho) = params[i, t, :2].numpy(), params[i, t, 2:].numpy()
        cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
        new_cov, new_mu = flip @ cov @ flip, flip @ mu
        nsx, nsy = math.sqrt(new_cov[0, 0]), math.sqrt(new_cov[1, 1])
        want = [*new_mu, nsx, nsy, new_cov[0, 1] / (nsx * nsy)]
        np.testing.assert_allclose(out[i, t].numpy(), want, rtol=1e-12)
    target = torch.randn(n, f, 2, generator=gen).double()
    torch.testing.assert_close(
        bivariate_gaussian_nll(out, target * torch.tensor([1.0, -1.0]).double()),
        bivariate_gaussian_nll(params, target),
    )


def test_mirror_refuses_lane_grid_batches() -> None:
    batch = random_batch(4, [3])
    batch.extras["grid_cell"] = torch.full((batch.num_rows,), -1, dtype=torch.int8)
    with pytest.raises(ValueError, match="grid_cell"):
        mirror_batch(batch, torch.tensor([True]))


@pytest.mark.parametrize("name", ["v-lstm", "s-lstm", "cs-lstm", "vae"])
def test_models_train_on_mirrored_windows(name: str) -> None:
    """With every window reflected, the loss is the loss of the reflected batch."""
    batch = random_batch(5, [3, 2])
    fut = batch.hist[:, -1:] + torch.randn(
        batch.fut.shape, generator=torch.Generator().manual_seed(5)
    )
    batch = replace(batch, fut=fut)
    context = ModelContext(WindowSpec(0.4, batch.hist.shape[1], batch.fut.shape[1]), "toy")
    torch.manual_seed(0)
    model = build_model(name, {"augment_mirror": True}, context)
    model.train()
    flipped = mirror_batch(batch, torch.ones(2, dtype=torch.bool))
    with mock.patch("torch.rand", lambda n, **kw: torch.zeros(n)):  # every window flips
        torch.manual_seed(1)
        augmented = model.loss(batch, model(batch))["loss"]
    model.config.augment_mirror = False
    torch.manual_seed(1)
    plain = model.loss(flipped, model(flipped))["loss"]
    torch.testing.assert_close(augmented, plain)


def test_scale_motion_batch_hand_worked() -> None:
    # One walker from (0, 0) to (1, 0), a second whose first step is missing; factor 2.
    batch = batch_from_rows(
        [[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [5.0, 5.0]]],
        [2],
        hist_valid=[[True, True], [False, True]],
        n_fut=1,
    )
    batch = replace(batch, fut=torch.tensor([[[2.0, 0.0]], [[5.0, 6.0]]]))
    batch = replace(batch, hist_vel=torch.ones_like(batch.hist))
    out = scale_motion_batch(batch, torch.tensor([2.0]))
    torch.testing.assert_close(out.hist[0], torch.tensor([[-1.0, 0.0], [1.0, 0.0]]))
    # The invalid step keeps its zeros; the last position stays where it is.
    torch.testing.assert_close(out.hist[1], torch.tensor([[0.0, 0.0], [5.0, 5.0]]))
    torch.testing.assert_close(out.fut[:, 0], torch.tensor([[3.0, 0.0], [5.0, 7.0]]))
    torch.testing.assert_close(out.hist_vel, 2 * torch.ones_like(batch.hist))


def test_scale_motion_per_window_and_back() -> None:
    batch = random_batch(6, [3, 2])
    factors = torch.tensor([1.4, 0.7])
    scaled = scale_motion_batch(batch, factors)
    f = factors[batch.window].numpy()[:, None, None]
    last = batch.hist[:, -1].numpy()[:, None]
    want = np.where(
        batch.hist_valid.numpy()[..., None], last + f * (batch.hist.numpy() - last), batch.hist
    )
    np.testing.assert_allclose(scaled.hist.numpy(), want, rtol=1e-6, atol=1e-6)
    gen = torch.Generator().manual_seed(6)
    n, t = batch.fut.shape[:2]
    sig = torch.rand(n, t, 2, generator=gen) + 0.1
    rho = torch.rand(n, t, 1, generator=gen) - 0.5
    out = ModelOutput(
        mean=scaled.fut,
        gaussian=torch.cat([scaled.fut, sig, rho], dim=-1),
        samples=scaled.fut[:, None].expand(-1, 4, -1, -1),
    )
    back = scale_motion_output(out, batch, factors)
    assert back.mean is not None and back.samples is not None and back.gaussian is not None
    ok = batch.fut_valid
    torch.testing.assert_close(back.mean[ok], batch.fut[ok])
    torch.testing.assert_close(back.samples[:, 3][ok], batch.fut[ok])
    torch.testing.assert_close(back.gaussian[..., 2:4], sig / factors[batch.window, None, None])
    torch.testing.assert_close(back.gaussian[..., 4:], rho)


def test_nll_of_the_mapped_back_gaussian_differs_by_two_log_s() -> None:
    # Mapping back divides the sigmas by s and the offsets too: the density times s^2.
    batch = random_batch(7, [4])
    gen = torch.Generator().manual_seed(7)
    n, t = batch.fut.shape[:2]
    params = torch.cat(
        [
            batch.hist[:, -1:] + torch.randn(n, t, 2, generator=gen),
            torch.rand(n, t, 2, generator=gen) + 0.2,
            torch.rand(n, t, 1, generator=gen) - 0.5,
        ],
        dim=-1,
    ).double()
    batch = replace(batch, hist=batch.hist.double(), fut=batch.fut.double())
    s = torch.tensor([1.3], dtype=torch.float64)
    scaled = scale_motion_batch(batch, s)
    on_scaled = bivariate_gaussian_nll(params, scaled.fut)
    back = scale_motion_output(ModelOutput(gaussian=params), batch, s).gaussian
    assert back is not None
    ok = batch.fut_valid
    on_original = bivariate_gaussian_nll(back, batch.fut)
    torch.testing.assert_close(on_original[ok], on_scaled[ok] - 2 * math.log(1.3))


def test_random_speed_factors_are_log_uniform_in_range() -> None:
    batch = random_batch(8, [1] * 4000)
    f = random_speed_factors(batch, 1.5, torch.Generator().manual_seed(8))
    assert f.shape == (4000,)
    assert float(f.min()) >= 1 / 1.5 - 1e-6 and float(f.max()) <= 1.5 + 1e-6
    # log f is uniform on [-log 1.5, log 1.5]: mean 0, variance (log 1.5)^2 / 3.
    log_f = f.log().double()
    assert abs(float(log_f.mean())) < 0.01
    assert float(log_f.var()) == pytest.approx(math.log(1.5) ** 2 / 3, rel=0.05)
    torch.testing.assert_close(random_speed_factors(batch, 1.0), torch.ones(4000))


@pytest.mark.parametrize("name", ["v-lstm", "cs-lstm", "vae"])
def test_models_predict_speed_scaled_windows_while_training(name: str) -> None:
    """In training the output is the prediction on the scaled window, mapped back; in
    evaluation the window is not scaled."""
    batch = random_batch(9, [3, 2])
    context = ModelContext(WindowSpec(0.4, batch.hist.shape[1], batch.fut.shape[1]), "toy")
    torch.manual_seed(0)
    model = build_model(name, {"augment_speed": 1.5}, context)
    factors = torch.full((2,), 1 / 1.5)  # torch.rand -> 0 gives the smallest factor
    with mock.patch("torch.rand", lambda n, **kw: torch.zeros(n)):
        model.train()
        torch.manual_seed(1)
        augmented = model(batch)
    model.config.augment_speed = 1.0
    torch.manual_seed(1)
    want = scale_motion_output(model(scale_motion_batch(batch, factors)), batch, factors)
    assert augmented.gaussian is not None and want.gaussian is not None
    torch.testing.assert_close(augmented.gaussian, want.gaussian)
    model.eval()
    model.config.augment_speed = 1.5
    with torch.no_grad():
        plain = model(batch).gaussian
        model.config.augment_speed = 1.0
        torch.testing.assert_close(model(batch).gaussian, plain)


def test_speed_factor_below_one_is_refused() -> None:
    context = ModelContext(WindowSpec(0.4, 8, 12), "toy")
    with pytest.raises(ConfigError, match="augment_speed must be >= 1"):
        build_model("cs-lstm", {"augment_speed": 0.9}, context)
