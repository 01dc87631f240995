"""The teacher: graphs, GCN-VAE, the deep and global mixtures, training and saving."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from cftraj.config import ConfigError
from cftraj.data.batch import SceneBatch, collate_windows
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.graph import closest_approach_adjacency, normalize_adjacency
from cftraj.losses.gmm import mixture_nll
from cftraj.models import build_model, load_model
from cftraj.models.learned import ModelContext, save_model
from cftraj.models.teacher import (
    Mixture,
    Teacher,
    fit_global_gmm,
    focal_graphs,
    nearest_rows,
    node_features,
    responsibilities,
)
from cftraj.models.teacher.mixture import OnlineGMM
from cftraj.models.teacher.model import sample_rows
from cftraj.models.teacher.vae import (
    DenseGCNLayer,
    GCNGraph,
    edge_kl_loss,
    edge_targets,
    kl_standard_normal,
)
from cftraj.train.run import train
from tests._logs import logged
from tests.conftest import toy_windows
from tests.models.components._batches import batch_from_rows

#: Small enough for fast tests, large enough to learn something on the toy set.
SMALL = {"latent_dim": 8, "hidden_dim": 16, "gru_dim": 16, "max_agents": 6, "n_components": 3}
CTX = ModelContext(WindowSpec(0.4, 8, 12), dataset="toy")


def teacher(**overrides: object) -> Teacher:
    """A small teacher; biases are randomised so that padding would show if it leaked."""
    torch.manual_seed(0)
    model = build_model("teacher", {**SMALL, **overrides}, CTX)
    assert isinstance(model, Teacher)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("bias"):
                p.normal_(0.0, 0.5)
    return model.eval()


@pytest.fixture(scope="module")
def toy_ws():
    return toy_windows("train")


def window_sizes(ws) -> np.ndarray:
    return np.diff(ws.window_ptr)


def close(a: torch.Tensor, b: torch.Tensor, atol: float = 1e-5) -> bool:
    return bool(torch.allclose(a, b, atol=atol, rtol=1e-4))


def assert_same_mixture(a: Mixture, b: Mixture, atol: float = 1e-5) -> None:
    for x, y, name in zip(a, b, ("w", "mu", "var"), strict=True):
        assert close(x, y, atol), f"{name} differs by {float((x - y).abs().max())}"


# -- graphs ---------------------------------------------------------------------------------


def test_nearest_rows_by_hand() -> None:
    # Window 0: four agents at x = 0, 3, 1, 10 (last point); window 1: one agent.
    last = np.array([[0, 0], [3, 0], [1, 0], [10, 0], [50, 50]], dtype=float)
    hist = np.stack([last - [0.5, 0], last], axis=1)
    batch = batch_from_rows(hist, [4, 1])
    rows, slot_valid = nearest_rows(batch, max_agents=3)
    assert rows.tolist() == [[0, 2, 1], [1, 2, 0], [2, 0, 1], [3, 1, 2], [4, 4, 4]]
    assert slot_valid.tolist() == [[True] * 3] * 4 + [[True, False, False]]
    # K never exceeds the largest window.
    assert nearest_rows(batch, max_agents=16)[0].shape == (5, 4)


def test_focal_frame_by_hand() -> None:
    # The focal walks +y; the neighbour is 1 m to its right (+x) walking -y.
    hist = np.array([[[0.0, -1.0], [0.0, 0.0]], [[1.0, 1.0], [1.0, 0.0]]])
    vel = torch.tensor([[0.0, 1.0], [0.0, -1.0]])[:, None].expand(2, 2, 2)  # m/s
    batch = replace(batch_from_rows(hist, [2]), hist_vel=vel.contiguous())
    g = focal_graphs(batch)
    # Focal 0's frame: along +y, left is -x. Neighbour at (lon, lat) = (0, -1), velocity (-1, 0).
    assert torch.allclose(g.pos[0, -1], torch.tensor([[0.0, 0.0], [0.0, -1.0]]), atol=1e-6)
    assert torch.allclose(g.vel[0, -1], torch.tensor([[1.0, 0.0], [-1.0, 0.0]]), atol=1e-6)
    x = node_features(g)
    assert x[0, -1, 0, 4] == 1.0 and x[0, -1, 1, 4] == 0.0
    assert torch.allclose(x[0, -1, 1, :2], torch.tensor([0.0, -math.log(2.0)]), atol=1e-6)


def test_adjacency_matches_absolute_frame(toy_ws) -> None:
    batch = collate_windows(toy_ws, list(range(6)))
    g = focal_graphs(batch, max_agents=16)
    # Second way: the same graphs from absolute coordinates (t_c is frame-independent).
    pos = batch.hist[g.rows].transpose(1, 2)
    vel = batch.hist_vel[g.rows].transpose(1, 2)
    ref = closest_approach_adjacency(pos, vel, g.valid, min_time=0.1)
    assert torch.allclose(g.adj, ref, atol=1e-4, rtol=1e-4)
    assert g.adj.max() <= 10.0 + 1e-4


# -- VAE pieces -----------------------------------------------------------------------------


def test_edge_targets_and_loss_by_hand() -> None:
    adj = torch.tensor([0.0, 0.5, 1.0, 10.0])  # 1/s: never, t_c = 2 s, 1 s, 0.1 s
    a = edge_targets(adj, edge_time=1.0)
    assert torch.allclose(a, torch.tensor([0.0, 1 / 3, 0.5, 10 / 11]))
    logits = torch.tensor([-2.0, 0.3, 0.0, 1.5])
    p = torch.sigmoid(logits)
    # Bernoulli KL written out, 0 log 0 = 0.
    ref = torch.where(a > 0, a * torch.log(a / p), 0.0) + (1 - a) * torch.log((1 - a) / (1 - p))
    assert torch.allclose(edge_kl_loss(logits, a), ref, atol=1e-6)
    assert edge_kl_loss(torch.logit(a[1:]), a[1:]).abs().max() < 1e-6


def test_kl_standard_normal_matches_torch() -> None:
    g = torch.Generator().manual_seed(1)
    mu, logvar = torch.randn(5, 7, generator=g), torch.randn(5, 7, generator=g)
    ref = torch.distributions.kl_divergence(
        torch.distributions.Normal(mu, (0.5 * logvar).exp()), torch.distributions.Normal(0.0, 1.0)
    ).sum(-1)
    assert torch.allclose(kl_standard_normal(mu, logvar), ref, atol=1e-5)


def test_gcn_propagation_matches_normalize_adjacency() -> None:
    g = torch.Generator().manual_seed(2)
    valid = torch.rand(3, 5, generator=g) > 0.3
    valid[2] = False  # a graph with no node at all
    pair = valid[..., :, None] & valid[..., None, :] & ~torch.eye(5, dtype=torch.bool)
    a = torch.rand(3, 5, 5, generator=g)
    adj = torch.where(pair, a + a.transpose(1, 2), 0.0)
    graph = GCNGraph.build(adj, valid)
    a_hat = normalize_adjacency(adj, valid)  # second way: the explicit matrix
    torch.manual_seed(0)
    for in_dim, out_dim in [(4, 9), (9, 4)]:
        layer = DenseGCNLayer(in_dim, out_dim)
        with torch.no_grad():
            layer.bias.normal_()
        x = torch.randn(3, 5, in_dim, generator=g)
        direct = a_hat @ x @ layer.lin.weight.T + layer.bias
        assert torch.allclose(layer(graph, x), direct, atol=1e-5)
        m = valid.float()
        mean = (direct * m[..., None]).sum(1) / m.sum(1, keepdim=True).clamp_min(1)
        has = valid.any(1)
        assert torch.allclose(layer.pooled(graph, x)[has], mean[has], atol=1e-5)


def test_pooled_latents_equal_mean_of_node_means(toy_ws) -> None:
    model = teacher()
    batch = collate_windows(toy_ws, list(range(10)))
    fast, full = model.encode(batch), model.encode(batch, nodes=True)
    assert fast.node_mu is None and full.node_mu is not None
    valid = full.graphs.valid
    count = valid.sum(-1, keepdim=True).clamp_min(1)
    mean = torch.where(valid[..., None], full.node_mu, 0.0).sum(-2) / count
    assert torch.equal(fast.frame_valid, valid.any(-1))
    assert close(fast.z, mean) and torch.equal(fast.z, full.z)


def test_sample_rows_per_window(toy_ws) -> None:
    batch = collate_windows(toy_ws, list(range(30)))
    torch.manual_seed(0)
    rows = sample_rows(batch, 2)
    counts = torch.bincount(batch.window[rows], minlength=30)
    sizes = batch.window_ptr[1:] - batch.window_ptr[:-1]
    assert torch.equal(counts, sizes.clamp_max(2)) and torch.equal(rows, rows.sort().values)
    # A subset's graphs are those rows' graphs in the full computation.
    model = teacher()
    sub, full = model.encode(batch, focal=rows), model.encode(batch)
    assert close(sub.z, full.z[rows]) and torch.equal(sub.graphs.rows, full.graphs.rows[rows])


# -- the student's interface ----------------------------------------------------------------


@pytest.mark.parametrize(
    "kind, components", [("deep", "shared"), ("deep", "free"), ("global", "shared")]
)
def test_mixture_shapes_weights_and_floors(toy_ws, kind: str, components: str) -> None:
    model = teacher(mixture=kind, components=components, var_floor=0.05)
    batch = collate_windows(toy_ws, list(range(8)))
    model.train()
    model.loss(batch, model(batch))  # one online EM step for the global mixture
    model.eval()
    with torch.no_grad():
        w, mu, var = model.mixture(batch)
        z = model.latent(batch)
    n = batch.num_rows
    assert model.latent_dim == 8 and model.n_components == 3
    assert w.shape == (n, 3) and mu.shape == var.shape == (n, 3, 8) and z.shape == (n, 8)
    assert torch.allclose(w.sum(-1), torch.ones(n), atol=1e-6) and (w >= 0).all()
    assert (var >= 0.05 - 1e-7).all()
    assert all(torch.isfinite(t).all() for t in (w, mu, var, z))
    same_components = torch.equal(mu, mu[:1].expand_as(mu))
    assert same_components == (components == "shared")
    if components == "shared":  # the deep mixture's components are the global ones
        assert torch.equal(mu[0], model.global_gmm.mu) and torch.equal(var[0], model.global_gmm.var)
    if kind == "global":
        assert torch.equal(w, w[:1].expand_as(w))
        with pytest.raises(ValueError, match="no deep Q"):
            model.mixture(batch, kind="deep")
    r = model.responsibilities(batch)
    assert r.shape == (n, 8, 3)
    valid = model.encode(batch).frame_valid
    assert torch.allclose(r.sum(-1), valid.float(), atol=1e-5)


def test_padding_and_invalid_steps_do_not_leak(toy_ws) -> None:
    model = teacher(max_agents=16)
    sizes = window_sizes(toy_ws)
    small, big = int(np.argmin(sizes)), int(np.argmax(sizes))
    assert sizes[small] < sizes[big]
    alone = collate_windows(toy_ws, [small])
    assert not alone.hist_valid.all(), "want a row that appears during the history"
    n = alone.num_rows
    with torch.no_grad():
        ref = model.mixture(alone)
        ref_z = model.latent(alone)
        for order, rows in (([small, big], slice(0, n)), ([big, small], slice(-n, None))):
            both = collate_windows(toy_ws, order)
            got = model.mixture(both)
            assert_same_mixture(Mixture(*(t[rows] for t in got)), ref)
            assert close(model.latent(both)[rows], ref_z)
        # Whatever invalid steps hold (NaN here) changes nothing.
        bad = ~alone.hist_valid[..., None].expand_as(alone.hist)
        junk = replace(
            alone,
            hist=alone.hist.masked_fill(bad, math.nan),
            hist_vel=alone.hist_vel.masked_fill(bad, math.nan),
        )
        assert_same_mixture(model.mixture(junk), ref)


def _permute_rows(batch: SceneBatch, perm: torch.Tensor) -> SceneBatch:
    row_fields = ("hist", "hist_vel", "hist_valid", "fut", "fut_valid", "focal")
    row_fields += ("agent_type", "extent")
    return replace(batch, **{f: getattr(batch, f)[perm] for f in row_fields})


@pytest.mark.parametrize("max_agents", [16, 3])
def test_neighbour_order_does_not_matter(toy_ws, max_agents: int) -> None:
    model = teacher(max_agents=max_agents)
    batch = collate_windows(toy_ws, [0, 5, 9])
    g = torch.Generator().manual_seed(3)
    ptr = batch.window_ptr.tolist()
    perm = torch.cat(
        [a + torch.randperm(b - a, generator=g) for a, b in zip(ptr[:-1], ptr[1:], strict=True)]
    )
    shuffled = _permute_rows(batch, perm)
    with torch.no_grad():
        ref, got = model.mixture(batch), model.mixture(shuffled)
        # Row perm[i] of the original is row i of the shuffled batch.
        assert_same_mixture(Mixture(*(t[perm] for t in ref)), got)
        assert close(model.latent(batch)[perm], model.latent(shuffled))


def test_moving_the_whole_window_changes_nothing(toy_ws) -> None:
    model = teacher()
    batch = collate_windows(toy_ws, list(range(12)))
    angle = 0.7
    rot = torch.tensor([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    shift = torch.tensor([30.0, -20.0])
    moved = replace(
        batch,
        hist=torch.where(batch.hist_valid[..., None], batch.hist @ rot.T + shift, 0.0),
        hist_vel=batch.hist_vel @ rot.T,
        fut=batch.fut @ rot.T + shift,
    )
    with torch.no_grad():
        assert_same_mixture(model.mixture(moved), model.mixture(batch), atol=1e-4)
        assert close(model.latent(moved), model.latent(batch), atol=1e-4)


def test_gradients_are_finite_with_junk_padding_and_coincident_agents(toy_ws) -> None:
    model = teacher()
    model.train()
    batch = collate_windows(toy_ws, [0, 1, 2])
    hist, vel = batch.hist.clone(), batch.hist_vel.clone()
    hist[1], vel[1] = hist[0], vel[0]  # two agents on top of each other, same velocity
    bad = ~batch.hist_valid[..., None].expand_as(hist)
    batch = replace(batch, hist=hist.masked_fill(bad, math.nan), hist_vel=vel.masked_fill(bad, 1e9))
    losses = model.loss(batch, model(batch))
    assert set(losses) == {"loss", "recon", "kl", "gmm_nll"}
    losses["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(gr).all() for gr in grads)
    assert model(batch).mean is None


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError, match="did you mean 'latent_dim'"):
        build_model("teacher", {"latent_dm": 3}, CTX)
    with pytest.raises(ConfigError, match="max_agents must be >= 1"):
        build_model("teacher", {"max_agents": 0}, CTX)
    with pytest.raises(ConfigError, match="'deep', 'global'"):
        build_model("teacher", {"mixture": "local"}, CTX)


def test_save_load_round_trip(tmp_path: Path, toy_ws) -> None:
    model = teacher()
    batch = collate_windows(toy_ws, list(range(8)))
    model.train()
    for _ in range(3):
        model.loss(batch, model(batch))
    model.eval()
    save_model(model, tmp_path)
    loaded = load_model(tmp_path)
    assert isinstance(loaded, Teacher) and int(loaded.global_gmm.steps) == 3
    with torch.no_grad():
        for kind in ("deep", "global"):
            for a, b in zip(
                model.mixture(batch, kind=kind), loaded.mixture(batch, kind=kind), strict=True
            ):
                assert torch.equal(a, b)


# -- EM -------------------------------------------------------------------------------------


def _two_gaussians(n: int, seed: int) -> tuple[torch.Tensor, Mixture]:
    g = torch.Generator().manual_seed(seed)
    true = Mixture(
        torch.tensor([0.3, 0.7], dtype=torch.float64),
        torch.tensor([[-3.0, 0.0, 2.0], [3.0, 1.0, -2.0]], dtype=torch.float64),
        torch.tensor([[0.5, 1.0, 0.2], [1.0, 0.3, 0.8]], dtype=torch.float64),
    )
    comp = (torch.rand(n, generator=g, dtype=torch.float64) < true.w[1]).long()
    noise = torch.randn(n, 3, generator=g, dtype=torch.float64)
    return true.mu[comp] + noise * true.var[comp].sqrt(), true


@pytest.mark.parametrize("batch_size", [None, 256])
def test_stochastic_em_recovers_two_components(batch_size: int | None) -> None:
    x, true = _two_gaussians(4000, seed=0)
    fit = fit_global_gmm(x, 2, n_iter=200, seed=0, batch_size=batch_size)
    order = torch.argsort(fit.mu[:, 0])
    w, mu, var = (t[order] for t in fit)
    assert torch.allclose(w, true.w, atol=0.03)
    assert torch.allclose(mu, true.mu, atol=0.12)
    assert torch.allclose(var, true.var, atol=0.12)
    nll = mixture_nll(x, *fit).mean()
    one = fit_global_gmm(x, 1, n_iter=5, seed=0)
    single = mixture_nll(x, *one).mean()
    assert torch.allclose(one.mu[0], x.mean(0)) and nll < single - 0.5
    # Same seed, same fit.
    again = fit_global_gmm(x, 2, n_iter=200, seed=0, batch_size=batch_size)
    assert all(torch.equal(a, b) for a, b in zip(fit, again, strict=True))


def test_online_em_tracks_a_stream() -> None:
    x, true = _two_gaussians(6000, seed=1)
    gmm = OnlineGMM(2, 3, var_floor=1e-6, kappa=0.6).double()
    for chunk in x.split(200):
        gmm.update(chunk)
    order = torch.argsort(gmm.mu[:, 0])
    assert torch.allclose(gmm.w[order], true.w, atol=0.05)
    assert torch.allclose(gmm.mu[order], true.mu, atol=0.2)
    r = responsibilities(x[:5], *gmm.mixture())
    assert torch.allclose(r.sum(-1), torch.ones(5, dtype=torch.float64))


def test_fit_global_replaces_the_buffers(toy_ws) -> None:
    model = teacher(mixture="global")
    batch = collate_windows(toy_ws, list(range(20)))
    with torch.no_grad():
        lat = model.frame_latents(batch)
        mix = model.fit_global(lat, n_iter=20, batch_size=None)
        got = model.mixture(batch)
    assert lat.shape[1] == 8
    assert torch.equal(got.w[0], mix.w) and torch.equal(got.var[3], mix.var)


# -- training through the one trainer -------------------------------------------------------


def test_training_lowers_recon_and_gmm_nll(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    run = train(
        "teacher",
        "toy",
        tmp_path,
        tmp_path / "run",
        overrides={"model": SMALL, "train": {"max_epochs": 4, "lr": 3e-3, "batch_size": 16}},
        progress=False,
    )
    recon, nll = logged(run, "val_recon"), logged(run, "val_gmm_nll")
    assert len(recon) == 4 and recon[-1] < recon[0] and nll[-1] < nll[0]
    loaded = load_model(run)
    assert isinstance(loaded, Teacher) and int(loaded.global_gmm.steps) > 0
    batch = collate_windows(toy_dataset.load(tmp_path, "main", "test"), [0, 1])
    with torch.no_grad():
        assert torch.isfinite(loaded.mixture(batch).mu).all()


def test_online_em_reseeds_a_dead_component() -> None:
    x, _ = _two_gaussians(2000, seed=2)
    gmm = OnlineGMM(3, 3, var_floor=1e-6).double()
    gmm.update(x[:200])
    with torch.no_grad():  # starve component 2: far away, tiny mass
        gmm.mu[2] = 1e3
        gmm.s0[2], gmm.s1[2], gmm.s2[2] = 1e-12, 1e-9, 1e-6
    gmm.update(x[200:400])
    assert gmm.w.min() > 0.01 / 3 and gmm.mu.abs().max() < 20
    assert torch.allclose(gmm.w.sum(), torch.tensor(1.0, dtype=torch.float64))


def test_mixture_of_a_row_subset_equals_those_rows_of_all() -> None:
    from cftraj.models import build_model
    from cftraj.models.learned import ModelContext
    from tests.models.components._batches import random_batch

    batch = random_batch(5, [4, 2, 3])
    torch.manual_seed(0)
    teacher = build_model("teacher", {}, ModelContext(WindowSpec(0.4, 4, 3))).eval()
    rows = torch.tensor([0, 4, 6])
    with torch.no_grad():
        full, part = teacher.mixture(batch), teacher.mixture(batch, focal=rows)
        z_full, z_part = teacher.latent(batch), teacher.latent(batch, focal=rows)
    for a, b in zip(part, full, strict=True):
        torch.testing.assert_close(a, b[rows])
    torch.testing.assert_close(z_part, z_full[rows])
