"""Tests for cftraj.graph: hand-worked pairs, a numpy double loop, masks and gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cftraj.graph import closest_approach_adjacency, normalize_adjacency


def _t(x: list[list[float]]) -> torch.Tensor:
    return torch.tensor(x, dtype=torch.float64)


def _numpy_adjacency(
    pos: np.ndarray, vel: np.ndarray, valid: np.ndarray, min_time: float
) -> np.ndarray:
    """The definition, pair by pair: t_c = max(-(dp.dv)/|dv|^2, 0), w = 1/max(t_c, min_time)."""
    n = pos.shape[0]
    out = np.zeros((n, n))
    for u in range(n):
        for v in range(n):
            if u == v or not (valid[u] and valid[v]):
                continue
            dp = pos[u] - pos[v]
            dv = vel[u] - vel[v]
            speed_sq = float(dv @ dv)
            if speed_sq == 0.0:
                continue
            t_c = max(-float(dp @ dv) / speed_sq, 0.0)
            if t_c > 0.0:
                out[u, v] = 1.0 / max(t_c, min_time)
    return out


def _numpy_normalize(adj: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Kipf & Welling on the valid sub-graph, embedded back into zeros."""
    idx = np.flatnonzero(valid)
    sub = adj[np.ix_(idx, idx)] + np.eye(idx.size)
    d = np.diag(1.0 / np.sqrt(sub.sum(axis=1)))
    out = np.zeros_like(adj)
    out[np.ix_(idx, idx)] = d @ sub @ d
    return out


# ---------------------------------------------------------------- hand-worked pairs


def test_head_on_pair_meets_after_five_seconds() -> None:
    # 10 m apart, closing at 2 m/s: t_c = 5 s, weight 1/5 s^-1.
    adj = closest_approach_adjacency(_t([[0, 0], [10, 0]]), _t([[1, 0], [-1, 0]]))
    torch.testing.assert_close(adj, _t([[0, 0.2], [0.2, 0]]))


def test_crossing_pair_hand_worked() -> None:
    # dp = (-4, -3), dv = (2, 1) - (0, -1) = (2, 2): t_c = 14 / 8 = 1.75 s.
    adj = closest_approach_adjacency(_t([[0, 0], [4, 3]]), _t([[2, 1], [0, -1]]))
    assert adj[0, 1].item() == pytest.approx(1 / 1.75)


def test_parallel_same_velocity_has_no_edge() -> None:
    adj = closest_approach_adjacency(_t([[0, 0], [0, 1]]), _t([[1.3, 0.2], [1.3, 0.2]]))
    assert torch.all(adj == 0)


def test_diverging_pair_has_no_edge() -> None:
    adj = closest_approach_adjacency(_t([[0, 0], [10, 0]]), _t([[-1, 0], [1, 0]]))
    assert torch.all(adj == 0)


def test_coincident_agents_have_no_edge_and_finite_gradient() -> None:
    pos = _t([[2, 3], [2, 3]]).requires_grad_()
    vel = _t([[1, 0], [0, 1]]).requires_grad_()
    adj = closest_approach_adjacency(pos, vel)
    assert torch.all(adj == 0)
    adj.sum().backward()
    assert pos.grad is not None and vel.grad is not None
    assert torch.isfinite(pos.grad).all() and torch.isfinite(vel.grad).all()


def test_min_time_clamps_imminent_encounters() -> None:
    # 0.1 m apart closing at 2 m/s: t_c = 0.05 s, below min_time = 0.1 s.
    pos, vel = _t([[0, 0], [0.1, 0]]), _t([[1, 0], [-1, 0]])
    assert closest_approach_adjacency(pos, vel)[0, 1].item() == pytest.approx(10.0)
    assert closest_approach_adjacency(pos, vel, min_time=0.5)[0, 1].item() == pytest.approx(2.0)
    assert closest_approach_adjacency(pos, vel, min_time=0.01)[0, 1].item() == pytest.approx(20.0)


def test_min_time_must_be_positive() -> None:
    with pytest.raises(ValueError, match="min_time"):
        closest_approach_adjacency(torch.zeros(2, 2), torch.zeros(2, 2), min_time=0.0)


# ---------------------------------------------------------------- structure


def _random_scene(gen: torch.Generator, *batch: int, n: int = 7) -> tuple[torch.Tensor, ...]:
    pos = 10 * torch.rand(*batch, n, 2, generator=gen, dtype=torch.float64)
    vel = 2 * torch.randn(*batch, n, 2, generator=gen, dtype=torch.float64)
    valid = torch.rand(*batch, n, generator=gen) > 0.3
    return pos, vel, valid


def test_masked_agents_have_zero_rows_and_columns_even_with_nan() -> None:
    gen = torch.Generator().manual_seed(1)
    pos, vel, _ = _random_scene(gen, n=5)
    valid = torch.tensor([True, False, True, True, False])
    pos[1] = torch.nan
    vel[4] = torch.inf
    adj = closest_approach_adjacency(pos, vel, valid)
    assert torch.isfinite(adj).all()
    assert torch.all(adj[~valid] == 0) and torch.all(adj[:, ~valid] == 0)
    # Masking must not change the edges between the valid agents.
    keep = valid.nonzero().squeeze(-1)
    sub = closest_approach_adjacency(pos[keep], vel[keep])
    torch.testing.assert_close(adj[keep][:, keep], sub)


def test_symmetric_with_zero_diagonal() -> None:
    gen = torch.Generator().manual_seed(2)
    pos, vel, valid = _random_scene(gen, 4, n=9)
    adj = closest_approach_adjacency(pos, vel, valid)
    assert torch.equal(adj, adj.transpose(-1, -2))
    assert torch.all(torch.diagonal(adj, dim1=-2, dim2=-1) == 0)
    assert (adj > 0).any()  # the scene is not trivially empty


def test_batched_equals_per_item() -> None:
    gen = torch.Generator().manual_seed(3)
    pos, vel, valid = _random_scene(gen, 2, 3)
    adj = closest_approach_adjacency(pos, vel, valid, min_time=0.2)
    assert adj.shape == (2, 3, 7, 7)
    for b in range(2):
        for c in range(3):
            item = closest_approach_adjacency(pos[b, c], vel[b, c], valid[b, c], min_time=0.2)
            torch.testing.assert_close(adj[b, c], item)


@pytest.mark.parametrize("seed", range(5))
def test_matches_numpy_double_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 12
    pos = rng.uniform(-5, 5, size=(n, 2))
    vel = rng.normal(0, 1.5, size=(n, 2))
    vel[3] = vel[4]  # one parallel pair
    pos[6] = pos[7]  # one coincident pair
    pos[8], vel[8] = pos[9] + [0.05, 0], vel[9] + [-1, 0]  # one pair under min_time
    valid = rng.uniform(size=n) > 0.2
    min_time = 0.1 + 0.1 * seed
    got = closest_approach_adjacency(
        torch.from_numpy(pos), torch.from_numpy(vel), torch.from_numpy(valid), min_time
    )
    np.testing.assert_allclose(got.numpy(), _numpy_adjacency(pos, vel, valid, min_time), rtol=1e-12)


def test_gradients_finite_on_random_and_degenerate_inputs() -> None:
    gen = torch.Generator().manual_seed(4)
    pos, vel, valid = _random_scene(gen, 3, n=8)
    pos, vel = pos.float(), vel.float()
    pos[0, 1] = pos[0, 0]  # coincident
    vel[0, 2] = vel[0, 3]  # zero relative velocity
    # Relative speed 1e-20 m/s, 1e-21 m apart: 1/|dv|^2-style gradients overflow float32.
    vel[1, 0], vel[1, 1] = torch.tensor([0.0, 0.0]), torch.tensor([-1e-20, 0.0])
    pos[1, 0], pos[1, 1] = torch.tensor([0.0, 0.0]), torch.tensor([1e-21, 0.0])
    vel[2, 5] = vel[2, 4] + torch.tensor([1e-3, 0.0])  # slow approach, huge t_c
    pos[2, 5] = pos[2, 4] + torch.tensor([-100.0, 0.0])
    pos[2, 6] = torch.nan
    valid[2, 6] = False
    pos.requires_grad_()
    vel.requires_grad_()
    adj = closest_approach_adjacency(pos, vel, valid)
    assert torch.isfinite(adj).all()
    (adj * torch.rand(adj.shape, generator=gen)).sum().backward()
    assert pos.grad is not None and vel.grad is not None
    assert torch.isfinite(pos.grad).all() and torch.isfinite(vel.grad).all()


def test_gradient_matches_finite_differences() -> None:
    gen = torch.Generator().manual_seed(5)
    pos, vel, valid = _random_scene(gen, 2, n=5)
    pos.requires_grad_()
    vel.requires_grad_()
    assert torch.autograd.gradcheck(
        lambda p, v: closest_approach_adjacency(p, v, valid, min_time=0.1), (pos, vel)
    )


# ---------------------------------------------------------------- normalisation


@pytest.mark.parametrize("seed", range(3))
def test_normalize_matches_numpy_with_masks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    batch, n = 4, 6
    adj = rng.uniform(0, 3, size=(batch, n, n))
    adj = adj + adj.transpose(0, 2, 1)
    adj[0] = 0.0  # no edges: only self-loops remain
    valid = rng.uniform(size=(batch, n)) > 0.3
    valid[1] = False  # a scene with no valid agents
    valid[2] = True
    adj_t = torch.from_numpy(adj)
    adj_t[~torch.from_numpy(valid)] = torch.nan  # padding rows must be ignored
    got = normalize_adjacency(adj_t, torch.from_numpy(valid)).numpy()
    want = np.stack([_numpy_normalize(adj[b], valid[b]) for b in range(batch)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
    np.testing.assert_allclose(got, got.transpose(0, 2, 1), rtol=1e-12)


def test_normalize_without_mask_and_isolated_agent() -> None:
    # Path 0-1 with weight 1 and isolated agent 2: degrees 2, 2, 1.
    adj = _t([[0, 1, 0], [1, 0, 0], [0, 0, 0]])
    want = _t([[0.5, 0.5, 0], [0.5, 0.5, 0], [0, 0, 1]])
    torch.testing.assert_close(normalize_adjacency(adj), want)


def test_normalize_gradient_finite_with_invalid_agents() -> None:
    adj = torch.rand(2, 5, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(6))
    adj.requires_grad_()
    valid = torch.tensor([[True, True, False, True, False], [False] * 5])
    normalize_adjacency(adj, valid).sum().backward()
    assert adj.grad is not None and torch.isfinite(adj.grad).all()
    assert torch.all(adj.grad[0, 2] == 0) and torch.all(adj.grad[1] == 0)
