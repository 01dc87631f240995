"""The graph VAE (Kipf & Welling, 2016) on dense, masked, batched graphs.

Encoder: graph convolutions ``H' = Â H W + b`` with ``Â = D^-1/2 (A + I) D^-1/2``
(as :func:`cftraj.graph.normalize_adjacency`, applied without forming it), ReLU between
layers, and two GCN heads giving every node's posterior ``q(z_u) = N(μ_u, diag σ²_u)``.

Decoder: an edge logit for every node pair from their latents, ``z_u · z_v + b``
(``inner``) or ``z_u^T W z_v + b`` with a learned symmetric ``W`` (``bilinear``, which can
also express the indefinite forms an inner product cannot, such as "u approaches v").
A pair MLP would need ``(N, H, K, K, hidden)`` activations, 16x the size of the latents
themselves at ``K = 16``, so it is not offered.

Reconstruction target: the closest-approach weights ``A`` (1/s, in ``[0, 1/min_time]``,
exactly 0 for pairs not approaching) mapped to ``a = τA / (1 + τA) = τ / (τ + t_c)`` in
``[0, 1)``, with ``τ = edge_time`` seconds (``t_c = τ`` gives 0.5).  The loss is the
Bernoulli cross-entropy with these soft targets minus the targets' own entropy, i.e.
``KL(Bern(a) || Bern(σ(logit)))`` per pair: a proper scoring rule whose minimiser is
``σ(logit) = a`` exactly, zero at a perfect reconstruction, bounded gradients
(``σ(logit) - a``), and the zero-inflation (half the pairs move apart) is simply
``a = 0``.  Why not the raw weights: scaled to ``[0, 1]`` by ``min_time`` the usual
1-10 s encounters become targets of 0.01-0.1, whose cross-entropy gains are a few
millinats per pair, less than the KL price of any information, and the VAE collapses to
its prior.  Why no positive weighting: it moves the minimiser away from ``a``, and
approaching pairs are not rare here as edges are in citation graphs.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = [
    "DecoderKind",
    "DenseGCNLayer",
    "GCNGraph",
    "EdgeDecoder",
    "GCNEncoder",
    "edge_targets",
    "edge_kl_loss",
    "kl_standard_normal",
]

DecoderKind = Literal["inner", "bilinear"]

#: Range of the encoder's log-variance: exp(-12) to exp(8), far wider than any posterior
#: needs, only there so that exp() cannot overflow early in training.
_LOGVAR_RANGE = (-12.0, 8.0)


class GCNGraph(NamedTuple):
    """A batch of dense graphs ready for propagation with ``Â = D^-1/2 (A + I) D^-1/2``.

    ``Â`` itself is never formed: with ``d = valid / sqrt(deg)`` and ``deg`` the row sums
    of ``A + I``, ``Â X = d ⊙ (A (d ⊙ X) + d ⊙ X)``, which is what
    :func:`cftraj.graph.normalize_adjacency` gives, without its ``(..., K, K)`` passes.

    Attributes:
        adj: ``(..., K, K)`` weights, zero in invalid rows and columns.
        d: ``(..., K)`` ``deg^-1/2`` at valid nodes, 0 at invalid ones.
        valid: ``(..., K)`` bool.
    """

    adj: Tensor
    d: Tensor
    valid: Tensor

    @classmethod
    def build(cls, adj: Tensor, valid: Tensor) -> GCNGraph:
        """``adj`` must be zero in invalid rows/columns, as
        :func:`~cftraj.graph.closest_approach_adjacency` returns it."""
        deg = adj.sum(-1) + 1.0
        return cls(adj, torch.where(valid, deg.rsqrt(), 0.0), valid)

    def propagate(self, x: Tensor) -> Tensor:
        """``Â X`` for ``x`` ``(..., K, F)``; rows of invalid nodes are 0."""
        y = self.d[..., None] * x
        return self.d[..., None] * (torch.matmul(self.adj, y) + y)

    def mean_row(self) -> Tensor:
        """``(..., 1, K)`` ``m^T Â / n``: the mean over the ``n`` valid nodes of ``Â``'s rows
        (0 where no node is valid)."""
        d = self.d[..., None, :]
        n = self.valid.sum(-1).clamp_min(1).to(d.dtype)[..., None, None]
        return d * (torch.matmul(d, self.adj) + d) / n


class DenseGCNLayer(nn.Module):
    """``Â X W + b`` on a batch of dense graphs (the Kipf & Welling propagation rule).

    ``(Â X) W`` and ``Â (X W)`` are equal; the cheaper order (propagate the narrower side)
    is used.
    """

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.lin = nn.Linear(in_dim, out_dim, bias=False)
        self.bias = nn.Parameter(torch.zeros(out_dim))

    def forward(self, graph: GCNGraph, x: Tensor) -> Tensor:
        """``x`` ``(..., K, in)`` → ``(..., K, out)``."""
        if self.lin.in_features < self.lin.out_features:
            return F.linear(graph.propagate(x), self.lin.weight, self.bias)
        return graph.propagate(self.lin(x)) + self.bias

    def pooled(self, graph: GCNGraph, x: Tensor) -> Tensor:
        """Masked mean over the valid nodes of :meth:`forward`, ``(..., out)``, without
        computing it per node: ``mean_u (Â X W + b)_u = ((m^T Â / n) X) W + b``."""
        return F.linear(torch.matmul(graph.mean_row(), x)[..., 0, :], self.lin.weight, self.bias)


class GCNEncoder(nn.Module):
    """``n_layers`` ReLU GCN layers, then GCN heads for ``μ`` and ``log σ²`` per node."""

    def __init__(self, in_dim: int, hidden_dim: int, latent_dim: int, n_layers: int = 1) -> None:
        super().__init__()
        if n_layers < 1:
            raise ValueError(f"n_layers must be >= 1, got {n_layers}")
        dims = [in_dim] + [hidden_dim] * n_layers
        self.layers = nn.ModuleList(
            DenseGCNLayer(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True)
        )
        self.mu = DenseGCNLayer(hidden_dim, latent_dim)
        self.logvar = DenseGCNLayer(hidden_dim, latent_dim)

    def hidden(self, x: Tensor, adj: Tensor, valid: Tensor) -> tuple[GCNGraph, Tensor]:
        """The graph and the last hidden layer ``(..., K, hidden)``.

        ``adj`` must be zero in invalid rows/columns.  Invalid nodes' hidden rows are not
        zero, but ``Â`` is zero in their columns, so they never reach a valid node.
        """
        graph = GCNGraph.build(adj, valid)
        h = x
        for layer in self.layers:
            h = torch.relu_(layer(graph, h))
        return graph, h

    def forward(
        self, x: Tensor, adj: Tensor, valid: Tensor, nodes: bool = True
    ) -> tuple[Tensor, Tensor | None, Tensor | None]:
        """Pooled and per-node posterior means, and per-node log-variances.

        Args:
            x: ``(..., K, F)`` node features (0 at invalid nodes).
            adj: ``(..., K, K)`` non-negative edge weights (1/s), zero in invalid rows and
                columns.
            valid: ``(..., K)`` bool.
            nodes: also return the per-node ``μ`` and ``log σ²`` (training needs them).

        Returns:
            ``z`` ``(..., D)``, the mean of ``μ`` over the valid nodes (0 where none is)
            computed without the per-node head, then ``μ`` and ``log σ²`` ``(..., K, D)``
            or ``None``.  Per-node values at invalid nodes are meaningless (not zeroed:
            every use masks them).
        """
        graph, h = self.hidden(x, adj, valid)
        z = torch.where(valid.any(-1, keepdim=True), self.mu.pooled(graph, h), 0.0)
        if not nodes:
            return z, None, None
        return z, self.mu(graph, h), self.logvar(graph, h).clamp(*_LOGVAR_RANGE)


class EdgeDecoder(nn.Module):
    """Edge logits ``(..., K, K)`` from node latents ``(..., K, D)``; symmetric in u, v."""

    def __init__(self, kind: DecoderKind, latent_dim: int) -> None:
        super().__init__()
        if kind not in ("inner", "bilinear"):
            raise ValueError(f"unknown edge decoder {kind!r}; expected 'inner' or 'bilinear'")
        self.kind = kind
        self.bias = nn.Parameter(torch.zeros(()))
        if kind == "bilinear":
            # Starts as the inner product scaled to unit variance for unit latents.
            self.weight = nn.Parameter(torch.eye(latent_dim) / math.sqrt(latent_dim))

    def forward(self, z: Tensor) -> Tensor:
        if self.kind == "inner":
            return torch.matmul(z, z.transpose(-1, -2)) + self.bias
        w = 0.5 * (self.weight + self.weight.T)
        return torch.matmul(torch.matmul(z, w), z.transpose(-1, -2)) + self.bias


def edge_targets(adj: Tensor, edge_time: float = 1.0) -> Tensor:
    """Closest-approach weights ``A`` (1/s) → targets ``τA / (1 + τA)`` in ``[0, 1)``.

    Args:
        adj: ``(...)`` non-negative weights, 1/s.
        edge_time: ``τ`` in seconds (> 0): a pair ``τ`` seconds from closest approach maps
            to 0.5; pairs not approaching (weight 0) map to 0.
    """
    if not edge_time > 0:
        raise ValueError(f"edge_time must be > 0 seconds, got {edge_time}")
    ta = edge_time * adj
    return ta / (1.0 + ta)


def edge_kl_loss(logits: Tensor, target: Tensor) -> Tensor:
    """``KL(Bern(target) || Bern(sigmoid(logits)))`` elementwise, nats, >= 0.

    The binary cross-entropy with soft targets minus the targets' entropy: same gradient
    as the cross-entropy, but 0 at a perfect reconstruction.
    """
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    entropy = -(torch.xlogy(target, target) + torch.xlogy(1.0 - target, 1.0 - target))
    return bce - entropy


def kl_standard_normal(mu: Tensor, logvar: Tensor) -> Tensor:
    """``KL(N(μ, diag σ²) || N(0, I))`` summed over the last dim, nats.

    ``0.5 Σ_d (μ² + σ² - 1 - log σ²)``; ``mu``, ``logvar`` ``(..., D)`` → ``(...)``.
    """
    return 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).sum(-1)
