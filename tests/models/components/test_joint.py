"""Test-time joint selection: coherent samples, collision counts, and the choice."""

from __future__ import annotations

import numpy as np
import torch

from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.components import (
    choose_joint,
    coherent_samples,
    joint_collisions,
    last_heading,
    polar_samples,
)
from cftraj.models.learned import ModelContext
from tests.models.components._batches import batch_from_rows, random_batch

DISCS = CollisionGeometry("circle", 0.5)


def test_coherent_samples_have_the_gaussians_spread() -> None:
    gaussian = torch.tensor([[[1.0, 2.0, 0.5, 2.0, 0.6], [3.0, 4.0, 1.0, 1.0, -0.3]]])
    gen = torch.Generator().manual_seed(0)
    samples, score = coherent_samples(gaussian.double(), 200_000, gen)
    for t in range(2):
        x = samples[0, :, t].numpy()
        mu, sx, sy, rho = gaussian[0, t, :2].numpy(), *gaussian[0, t, 2:].tolist()
        want = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
        np.testing.assert_allclose(x.mean(0), mu, atol=0.02)
        np.testing.assert_allclose(np.cov(x.T), want, atol=0.03)
    # One draw per sample, shared by the steps: step 1 is step 0 shifted and rescaled.
    z_x = (samples[0, :, 0, 0] - 1.0) / 0.5
    torch.testing.assert_close((samples[0, :, 1, 0] - 3.0) / 1.0, z_x)
    assert bool((score <= 0).all()) and float(score.max()) > -1e-4


def _crossing_window() -> tuple:
    """Two agents; candidate 0 runs them head-on, candidate 1 keeps them 3 m apart."""
    hist = np.array([[[-2.0, 0.0], [-1.0, 0.0]], [[2.0, 0.0], [1.0, 0.0]]])
    batch = batch_from_rows(hist, [2])
    meet = torch.tensor(
        [[[-0.5, 0.0], [0.0, 0.0], [0.5, 0.0]], [[0.5, 0.0], [0.0, 0.0], [-0.5, 0.0]]]
    )
    apart = meet.clone()
    apart[0, :, 1] = 1.5
    apart[1, :, 1] = -1.5
    return batch, torch.stack([meet, apart], dim=1)  # (N=2, K=2, F=3, 2)


def test_joint_collisions_count_the_colliding_agents() -> None:
    batch, candidates = _crossing_window()
    assert joint_collisions(batch, candidates, DISCS).tolist() == [[2, 0]]
    batch.extent[:] = torch.tensor([4.0, 2.0])
    assert joint_collisions(batch, candidates, CollisionGeometry("box")).tolist() == [[2, 0]]


def test_the_collision_free_joint_sample_is_chosen() -> None:
    batch, candidates = _crossing_window()
    # The colliding candidate is the more likely one ...
    scores = torch.tensor([[0.0, -3.0], [0.0, -3.0]])
    assert choose_joint(batch, candidates, scores, DISCS, weight=100.0).tolist() == [1]
    # ... and is kept when collisions cost nothing, or cost less than the likelihood.
    assert choose_joint(batch, candidates, scores, DISCS, weight=0.0).tolist() == [0]
    assert choose_joint(batch, candidates, scores, DISCS, weight=1.0).tolist() == [0]


def test_a_model_keeps_its_mean_where_it_does_not_collide() -> None:
    grid = GridSpec.metric(5, 3, 2.0)
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=grid, collision=CollisionGeometry("circle", 0.1))
    torch.manual_seed(0)
    plain = build_model("v-lstm", {"hidden_dim": 16}, ctx)
    joint = build_model("v-lstm", {"hidden_dim": 16, "joint_samples": 8, "eval_samples": 5}, ctx)
    joint.load_state_dict(plain.state_dict())
    batch = random_batch(4, [3, 4])
    a, b = plain.predict(batch), joint.predict(batch)
    assert a.samples is None and b.samples is not None and b.samples.shape == (7, 5, 3, 2)
    hits = joint_collisions(batch, a.mean[:, None], ctx.collision)[:, 0]
    for w in range(batch.num_windows):
        rows = batch.window == w
        if int(hits[w]) == 0:  # a collision-free mean is its own best joint sample
            torch.testing.assert_close(b.mean[rows], a.mean[rows])
    torch.testing.assert_close(b.gaussian[..., 2:], a.gaussian[..., 2:])


def test_grouped_samples_share_draws_and_keep_each_rows_distribution() -> None:
    gaussian = torch.tensor(
        [
            [[1.0, 2.0, 0.5, 2.0, 0.6]],
            [[-1.0, 0.0, 1.5, 0.5, -0.4]],
            [[0.0, 5.0, 1.0, 1.0, 0.0]],
        ]
    ).double()
    index = torch.tensor([0, 0, 1])
    gen = torch.Generator().manual_seed(1)
    samples, score = coherent_samples(gaussian, 100_000, gen, groups=(index, 2))
    # The standardised x draw of rows 0 and 1 (one window) is the same, row 2's is not.
    zx = (samples[..., 0, 0] - gaussian[:, 0, 0:1]) / gaussian[:, 0, 2:3]
    torch.testing.assert_close(zx[0], zx[1])
    assert float(np.corrcoef(zx[0].numpy(), zx[2].numpy())[0, 1]) < 0.02
    torch.testing.assert_close(score[0], score[1])
    for i in range(3):  # each row's own samples still follow its Gaussian
        x = samples[i, :, 0].numpy()
        mu, sx, sy, rho = gaussian[i, 0, :2].numpy(), *gaussian[i, 0, 2:].tolist()
        want = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
        np.testing.assert_allclose(x.mean(0), mu, atol=0.02)
        np.testing.assert_allclose(np.cov(x.T), want, atol=0.04)


def test_a_models_eval_coupling_and_spread_shape_its_samples() -> None:
    grid = GridSpec.metric(5, 3, 2.0)
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=grid)
    torch.manual_seed(0)
    cfg = {"hidden_dim": 16, "eval_samples": 6}
    agent = build_model("v-lstm", cfg, ctx).eval()
    window = build_model("v-lstm", {**cfg, "eval_coupling": "window"}, ctx).eval()
    tight = build_model("v-lstm", {**cfg, "eval_spread": 0.25}, ctx).eval()
    window.load_state_dict(agent.state_dict())
    tight.load_state_dict(agent.state_dict())
    batch = random_batch(4, [3, 4])
    a, w, t = agent.predict(batch), window.predict(batch), tight.predict(batch)
    g = a.gaussian

    def z_x(p):  # noqa: ANN001, ANN202 - standardised x draw at step 0, (N, K)
        return (p.samples[:, :, 0, 0] - g[:, None, 0, 0]) / g[:, None, 0, 2]

    za = z_x(a)
    assert not torch.allclose(za[0], za[1])  # agent coupling: each row its own draws
    # Window coupling: the window's shared draws, in each agent's heading frame.
    gen = torch.Generator().manual_seed(int(batch.window_index[0]) + 1)
    want, _ = coherent_samples(
        g, 6, gen, groups=(batch.window, batch.num_windows), headings=last_heading(batch)
    )
    torch.testing.assert_close(w.samples, want)
    # The same draws (same seed, agent coupling), a quarter as far from the means.
    torch.testing.assert_close(z_x(t), 0.25 * za)


def test_heading_frame_draws_keep_the_covariance_and_turn_with_the_agent() -> None:
    theta = 0.9
    c, s = np.cos(theta), np.sin(theta)
    rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    sx, sy, rho = 0.5, 2.0, 0.6
    cov = torch.tensor([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]], dtype=torch.float64)
    cov2 = rot @ cov @ rot.T  # row 1: row 0 turned by theta, heading included
    s2x, s2y = cov2[0, 0].sqrt(), cov2[1, 1].sqrt()
    g = torch.tensor(
        [
            [[0.0, 0.0, sx, sy, rho]],
            [[3.0, 1.0, float(s2x), float(s2y), float(cov2[0, 1] / (s2x * s2y))]],
        ],
        dtype=torch.float64,
    )
    headings = torch.tensor([[1.0, 0.0], [c, s]], dtype=torch.float64)
    gen = torch.Generator().manual_seed(3)
    samples, _ = coherent_samples(
        g, 100_000, gen, groups=(torch.tensor([0, 0]), 1), headings=headings
    )
    off0, off1 = samples[0, :, 0], samples[1, :, 0] - torch.tensor([3.0, 1.0], dtype=torch.float64)
    torch.testing.assert_close(off1, off0 @ rot.T)  # the shared draw, turned with the agent
    for off, want in ((off0, cov), (off1, cov2)):
        np.testing.assert_allclose(np.cov(off.numpy().T), want.numpy(), atol=0.05)
        np.testing.assert_allclose(off.mean(0).numpy(), 0.0, atol=0.02)


def _straight(length: float, along: float, across: float, steps: int = 4) -> torch.Tensor:
    """(1, steps, 5) Gaussians of a mean walking straight from the origin, heading 30
    degrees, ``length`` metres at the last step, with ``along`` / ``across`` spreads
    there (in the scene's axes)."""
    theta = np.pi / 6
    c, s = np.cos(theta), np.sin(theta)
    t = torch.arange(1, steps + 1, dtype=torch.float64) / steps
    mean = torch.stack([length * c * t, length * s * t], dim=-1)
    rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float64)
    cov = rot @ torch.diag(torch.tensor([along**2, across**2], dtype=torch.float64)) @ rot.T
    sx, sy = cov[0, 0].sqrt(), cov[1, 1].sqrt()
    rho = cov[0, 1] / (sx * sy) if along * across > 0 else torch.zeros(())
    spreads = torch.tensor([float(sx), float(sy), float(rho)], dtype=torch.float64)
    return torch.cat([mean, (spreads * t[:, None] ** 0).expand(steps, 3)], -1)[None]


def test_polar_samples_turn_and_stretch_the_means_motion() -> None:
    length, along, across = 10.0, 0.05, 0.08
    g = _straight(length, along, across)
    last = torch.zeros(1, 2, dtype=torch.float64)
    gen = torch.Generator().manual_seed(3)
    samples, score = polar_samples(g, last, 100_000, gen)
    # Every sample is the mean's path turned and stretched about the last position:
    # its steps stay on one line through the last position, at the mean's proportions.
    end = samples[0, :, -1]
    for step in range(3):
        frac = (step + 1) / 4
        torch.testing.assert_close(samples[0, :, step], frac * end)
    # At the horizon, across and along the mean's motion, the offsets' spreads are the
    # Gaussian's (to first order: here the spreads are small against the length).
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    rel = end.numpy() - g[0, -1, :2].numpy()
    a = rel @ np.array([c, s])
    x = rel @ np.array([-s, c])
    np.testing.assert_allclose([a.std(), x.std()], [along, across], rtol=0.02)
    np.testing.assert_allclose([a.mean(), x.mean()], [0.0, 0.0], atol=1e-3)
    # The score is the draw's log-density, highest for the draw nearest the mean.
    nearest = int(np.argmin(np.hypot(a, x)))
    assert float(score[0, nearest]) > float(score[0].quantile(0.99))


def test_polar_samples_keep_a_standing_mean_still_and_stay_finite() -> None:
    still = _straight(0.0, 0.3, 0.3)  # no motion, some spread
    none = _straight(0.0, 0.0, 0.0)  # no motion, no spread: 0 / 0 nowhere
    g = torch.cat([still, none])
    last = torch.tensor([[2.0, -1.0], [0.0, 0.0]], dtype=torch.float64)
    g[0, :, :2] += last[0]
    samples, score = polar_samples(g, last, 50, torch.Generator().manual_seed(0))
    assert torch.isfinite(samples).all() and torch.isfinite(score).all()
    torch.testing.assert_close(samples, last[:, None, None].expand_as(samples))


def test_polar_samples_clip_the_speed_factor_and_share_a_windows_draws() -> None:
    g = torch.cat([_straight(1.0, 5.0, 0.1), _straight(3.0, 0.3, 0.3)])
    last = torch.zeros(2, 2, dtype=torch.float64)
    gen = torch.Generator().manual_seed(1)
    samples, _ = polar_samples(g, last, 4000, gen, groups=(torch.tensor([0, 0]), 1))
    # Row 0's speed spread is capped at 1: a factor below 0 is clipped, the sample stands.
    reach = samples[0, :, -1].norm(dim=-1)
    assert float((reach == 0).double().mean()) > 0.1 and float(reach.max()) < 6.0
    # One window: both rows turn by the draw's quantile of their own angle spread.
    turn0 = torch.atan2(samples[0, :, -1, 1], samples[0, :, -1, 0]) - np.pi / 6
    turn1 = torch.atan2(samples[1, :, -1, 1], samples[1, :, -1, 0]) - np.pi / 6
    moving = reach > 0
    a0, a1 = np.arctan(0.1 / 1.0), np.arctan(0.3 / 3.0)
    torch.testing.assert_close(turn0[moving] / a0, turn1[moving] / a1)


def test_polar_samples_with_shared_spreads_turn_a_window_alike() -> None:
    # Two walkers of one window, 4 m and 1 m of motion with their own spreads, and a
    # walker of another window; the shared spreads are the window's sums' (numpy).
    rows = [(4.0, 0.4, 0.3), (1.0, 0.5, 0.6), (2.0, 0.2, 0.1)]
    g = torch.cat([_straight(*r) for r in rows])
    last = torch.zeros(3, 2, dtype=torch.float64)
    window = (torch.tensor([0, 0, 1]), 2)
    gen = torch.Generator().manual_seed(5)
    samples, _ = polar_samples(g, last, 20_000, gen, groups=window, spread_groups=window)
    end, mean_end = samples[:, :, -1], g[:, None, -1, :2]
    turn = torch.atan2(end[..., 1], end[..., 0]) - torch.atan2(mean_end[..., 1], mean_end[..., 0])
    stretch = end.norm(dim=-1) / mean_end.norm(dim=-1)
    # Shared draws and shared spreads: both rows of window 0 turn and stretch alike.
    torch.testing.assert_close(turn[0], turn[1])
    torch.testing.assert_close(stretch[0], stretch[1])
    a = np.arctan2(0.3 + 0.6, 4.0 + 1.0)
    v = (0.4 + 0.5) / max(4.0 + 1.0, 0.4 + 0.5)
    np.testing.assert_allclose([turn[0].std(), stretch[0].std()], [a, v], rtol=0.03)
    # A window of one row keeps that row's own spreads: as without spread_groups.
    gen = torch.Generator().manual_seed(5)
    own, _ = polar_samples(g, last, 20_000, gen, groups=window)
    torch.testing.assert_close(samples[2], own[2])
    assert not torch.allclose(samples[0], own[0])


def test_a_models_eval_shape_and_mean_choose_its_samples() -> None:
    grid = GridSpec.metric(5, 3, 2.0)
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=grid, collision=CollisionGeometry("circle", 0.3))
    torch.manual_seed(0)
    cfg = {"hidden_dim": 16, "eval_samples": 6, "joint_samples": 16, "joint_collision_weight": 1e3}
    base = build_model("v-lstm", cfg, ctx).eval()
    polar = build_model("v-lstm", {**cfg, "eval_shape": "polar"}, ctx).eval()
    windowed = build_model("v-lstm", {**cfg, "eval_shape": "polar-window"}, ctx).eval()
    network = build_model("v-lstm", {**cfg, "eval_mean": "network"}, ctx).eval()
    plain = build_model("v-lstm", {"hidden_dim": 16}, ctx).eval()
    for m in (polar, windowed, network, plain):
        m.load_state_dict(base.state_dict())
    # Two crowded windows: agents within a few metres of each other.
    batch = random_batch(4, [3, 4])
    batch.hist[:] = batch.hist * 0.1
    b, p, n, own = (m.predict(batch) for m in (base, polar, network, plain))
    moved = (b.mean - own.mean).abs().amax(dim=(1, 2)) > 0  # rows the selection moved
    assert moved.any(), "the constructed scene must make the selection move some rows"
    gen = torch.Generator().manual_seed(int(batch.window_index[0]) + 1)
    want, _ = polar_samples(b.gaussian, batch.hist[:, -1], 6, gen)
    torch.testing.assert_close(p.samples, want)  # around the selected mean, polar
    gen = torch.Generator().manual_seed(int(batch.window_index[0]) + 1)
    shared = (batch.window, batch.num_windows)
    want, _ = polar_samples(b.gaussian, batch.hist[:, -1], 6, gen, spread_groups=shared)
    torch.testing.assert_close(windowed.predict(batch).samples, want)  # one spread per window
    gen = torch.Generator().manual_seed(int(batch.window_index[0]) + 1)
    want, _ = coherent_samples(own.gaussian, 6, gen)
    torch.testing.assert_close(n.samples, want)  # around the network's own mean
    torch.testing.assert_close(n.mean, b.mean)  # the point prediction is still the choice
