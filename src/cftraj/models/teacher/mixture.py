"""The congestion mixtures Q(o): a deep (amortised) one per observation, and a global one.

Both are diagonal Gaussian mixtures over the teacher's ``D``-dim latent space, held as a
:class:`Mixture` ``(w, mu, var)`` with the conventions of :mod:`cftraj.losses.gmm`
(weights are probabilities; variances, not standard deviations).

* :class:`DeepMixtureHead`: a GRU (or a mean-and-last summary) reads the frame latents
  ``z_1..z_H`` of an observation and a linear head maps the summary to ``M`` weights
  (softmax); the components are the global mixture's (``shared``) or also predicted
  (``free``).  Trained by the mixture NLL of the frame latents.
* :func:`fit_global_gmm` / :class:`OnlineGMM`: one mixture for all observations, fitted by
  (stochastic) EM.  Mini-batch EM keeps running averages of the sufficient statistics
  ``s = (E[r], E[r x], E[r x²])`` with step sizes ``γ_k = (k + 1)^-κ`` (Cappé & Moulines,
  2009) and re-solves the M-step after each batch; with the whole data as one batch and
  ``γ = 1`` it is classic EM.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.losses.gmm import diag_gaussian_log_prob, mixture_nll

__all__ = [
    "ComponentsKind",
    "DeepMixtureHead",
    "Mixture",
    "OnlineGMM",
    "SummaryKind",
    "em_m_step",
    "em_statistics",
    "fit_global_gmm",
    "kmeans_pp_init",
    "mixture_frame_nll",
    "responsibilities",
]


class Mixture(NamedTuple):
    """A diagonal Gaussian mixture per row.

    Attributes:
        w: ``(..., M)`` weights, summing to 1.
        mu: ``(..., M, D)`` means (latent units).
        var: ``(..., M, D)`` variances (> 0).
    """

    w: Tensor
    mu: Tensor
    var: Tensor


def responsibilities(x: Tensor, w: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """Posterior component probabilities ``r_m ∝ w_m N(x | mu_m, var_m)``.

    Args:
        x: ``(..., D)`` points; ``w`` ``(..., M)``, ``mu``, ``var`` ``(..., M, D)``
            broadcastable against ``x[..., None, :]``.

    Returns:
        ``(..., M)`` summing to 1 (log-space, safe in 64 dims).
    """
    log_w = torch.log(w.clamp_min(torch.finfo(w.dtype).tiny))
    joint = log_w + diag_gaussian_log_prob(x[..., None, :], mu, var)
    return torch.softmax(joint, dim=-1)


SummaryKind = Literal["gru", "mean-last"]
ComponentsKind = Literal["shared", "free"]


class DeepMixtureHead(nn.Module):
    """``(z_1..z_H, valid)`` → a :class:`Mixture` per row.

    The observation is summarised either by a GRU over ``[z_t, valid_t]`` (its last state;
    ``z_t = 0`` at frames with no graph node, and the flag shows the gap) or, about 10x
    cheaper on CPU, by ``[mean_t z_t, z_H]`` through one ReLU layer (the order-free
    mean suits a target that is the frames' empirical distribution, the last frame adds
    the current state; ``z_H`` always exists since every row is present at the last
    observed frame).  A linear head gives the weights (softmax).

    Components:

    * ``shared``: the components are given (the global EM mixture's means and
      variances), so only the weights depend on the observation.  Component ``m`` then
      means the same congestion pattern for every observation, and trained by the NLL of
      the observation's frames the weights are amortised EM: their optimum is the mean
      responsibility of the frames.
    * ``free``: linear heads also give per-observation means and variances
      (``softplus + var_floor``).  The NLL of an observation's own few, similar frame
      latents is then best served by one component placed on them, so the weights
      degenerate to one-hot on an arbitrary index (kept for the ablation).
    """

    def __init__(
        self,
        latent_dim: int,
        hidden_dim: int,
        n_components: int,
        var_floor: float,
        summary: SummaryKind = "gru",
        components: ComponentsKind = "shared",
    ) -> None:
        super().__init__()
        if summary not in ("gru", "mean-last"):
            raise ValueError(f"unknown summary {summary!r}; expected 'gru' or 'mean-last'")
        if components not in ("shared", "free"):
            raise ValueError(f"unknown components {components!r}; expected 'shared' or 'free'")
        self.latent_dim, self.n_components, self.var_floor = latent_dim, n_components, var_floor
        self.summary, self.components = summary, components
        if summary == "gru":
            self.gru = nn.GRU(latent_dim + 1, hidden_dim, batch_first=True)
        else:
            self.mlp = nn.Sequential(nn.Linear(2 * latent_dim, hidden_dim), nn.ReLU())
        self.logits = nn.Linear(hidden_dim, n_components)
        if components == "free":
            self.mean = nn.Linear(hidden_dim, n_components * latent_dim)
            self.raw_var = nn.Linear(hidden_dim, n_components * latent_dim)

    def params(self, h: Tensor, shared: Mixture | None = None) -> Mixture:
        """Mixture from summaries ``h`` ``(N, hidden)``; ``shared`` ``(mu, var (M, D))``
        supplies the components in ``shared`` mode."""
        w = torch.softmax(self.logits(h), dim=-1)
        n = h.shape[0]
        if self.components == "shared":
            if shared is None:
                raise ValueError("a shared-components head needs the shared components")
            return Mixture(w, shared.mu.expand(n, -1, -1), shared.var.expand(n, -1, -1))
        shape = (n, self.n_components, self.latent_dim)
        return Mixture(
            w,
            self.mean(h).reshape(shape),
            F.softplus(self.raw_var(h)).reshape(shape) + self.var_floor,
        )

    def encode(self, z: Tensor, valid: Tensor) -> Tensor:
        """``(N, hidden)`` summary of the frame latents ``z`` ``(N, H, D)``."""
        z = torch.where(valid[..., None], z, 0.0)
        if self.summary == "gru":
            out, _ = self.gru(torch.cat([z, valid[..., None].to(z.dtype)], -1))
            return out[:, -1]
        count = valid.sum(1, keepdim=True).clamp_min(1).to(z.dtype)
        return self.mlp(torch.cat([z.sum(1) / count, z[:, -1]], -1))

    def forward(self, z: Tensor, valid: Tensor, shared: Mixture | None = None) -> Mixture:
        """``z`` ``(N, H, D)`` frame latents, ``valid`` ``(N, H)`` → Q(o) ``(N, M[, D])``."""
        return self.params(self.encode(z, valid), shared)


# -- EM ------------------------------------------------------------------------------------


def em_statistics(x: Tensor, w: Tensor, mu: Tensor, var: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """E-step: normalised sufficient statistics of points ``x`` under the mixture.

    Args:
        x: ``(P, D)`` points; ``w`` ``(M,)``, ``mu``, ``var`` ``(M, D)``.

    Returns:
        ``(E[r] (M,), E[r x] (M, D), E[r x²] (M, D))``, averages over the ``P`` points of the
        responsibilities ``r`` times ``1``, ``x``, ``x²``.
    """
    r = responsibilities(x, w, mu, var)  # (P, M)
    p = x.shape[0]
    return r.mean(0), r.T @ x / p, r.T @ x.square() / p


def em_m_step(s0: Tensor, s1: Tensor, s2: Tensor, var_floor: float) -> Mixture:
    """M-step from sufficient statistics (see :func:`em_statistics`); variances are
    floored at ``var_floor`` and an empty component keeps a zero weight."""
    mass = s0.clamp_min(torch.finfo(s0.dtype).tiny)
    mu = s1 / mass[:, None]
    var = (s2 / mass[:, None] - mu.square()).clamp_min(var_floor)
    return Mixture(s0 / s0.sum(), mu, var)


def kmeans_pp_init(
    x: Tensor, n_components: int, generator: torch.Generator, var_floor: float
) -> Mixture:
    """k-means++ seeding: means are data points, each drawn with probability proportional
    to its squared distance from the means so far; weights uniform; every component
    starts with the data's per-dimension variance.  ``x`` ``(P, D)``."""
    p = x.shape[0]
    first = torch.randint(p, (1,), generator=generator, device="cpu").to(x.device)
    centres = [x[first[0]]]
    d2 = (x - centres[0]).square().sum(-1)
    for _ in range(1, n_components):
        total = d2.sum()
        if not total > 0:  # fewer distinct points than components
            idx = torch.randint(p, (1,), generator=generator, device="cpu").to(x.device)[0]
        else:
            idx = torch.multinomial((d2 / total).cpu(), 1, generator=generator).to(x.device)[0]
        centres.append(x[idx])
        d2 = torch.minimum(d2, (x - x[idx]).square().sum(-1))
    mu = torch.stack(centres)
    var = x.var(0, unbiased=False).clamp_min(var_floor).expand_as(mu).clone()
    w = torch.full((n_components,), 1.0 / n_components, dtype=x.dtype, device=x.device)
    return Mixture(w, mu, var)


def fit_global_gmm(
    latents: Tensor,
    n_components: int,
    n_iter: int = 100,
    seed: int = 0,
    batch_size: int | None = None,
    var_floor: float = 1e-6,
    kappa: float = 0.6,
) -> Mixture:
    """Fit one diagonal GMM to points by (mini-batch stochastic) EM.

    Args:
        latents: ``(P, D)`` points (latent units), ``P >= 1``.
        n_components: ``M``.
        n_iter: EM iterations, one (mini-)batch each.
        seed: seeds the k-means++ initialisation and the mini-batch order.
        batch_size: points per iteration; ``None`` (or ``>= P``) is classic batch EM.
        var_floor: lower bound on every variance.
        kappa: step-size exponent, ``γ_k = (k + 1)^-κ`` with ``0.5 < κ <= 1`` (Robbins-Monro);
            unused by batch EM (``γ = 1``).

    Returns:
        :class:`Mixture` ``(w (M,), mu (M, D), var (M, D))`` in the dtype of ``latents``;
        computed in float64.
    """
    if latents.ndim != 2 or latents.shape[0] < 1:
        raise ValueError(f"latents must have shape (P >= 1, D), got {tuple(latents.shape)}")
    if n_components < 1 or n_iter < 0:
        raise ValueError("n_components must be >= 1 and n_iter >= 0")
    if not 0.5 < kappa <= 1.0:
        raise ValueError(f"kappa must be in (0.5, 1], got {kappa}")
    x = latents.detach().to(torch.float64)
    p = x.shape[0]
    gen = torch.Generator().manual_seed(seed)
    mix = kmeans_pp_init(x, n_components, gen, var_floor)
    full = batch_size is None or batch_size >= p
    stats: tuple[Tensor, Tensor, Tensor] | None = None
    order, pos = torch.randperm(p, generator=gen), 0
    for k in range(n_iter):
        if full:
            batch, gamma = x, 1.0
        else:
            assert batch_size is not None
            if pos + batch_size > p:
                order, pos = torch.randperm(p, generator=gen), 0
            batch = x[order[pos : pos + batch_size].to(x.device)]
            pos += batch_size
            gamma = (k + 1.0) ** -kappa
        new = em_statistics(batch, *mix)
        if stats is None:
            stats = new
        else:
            stats = _blend(stats, new, gamma)
        mix = em_m_step(*stats, var_floor=var_floor)
    return Mixture(*(t.to(latents.dtype) for t in mix))


def _blend(
    old: tuple[Tensor, Tensor, Tensor], new: tuple[Tensor, Tensor, Tensor], gamma: float
) -> tuple[Tensor, Tensor, Tensor]:
    """Stochastic-approximation step ``s + γ (ŝ - s)`` on each sufficient statistic."""
    return (
        old[0] + gamma * (new[0] - old[0]),
        old[1] + gamma * (new[1] - old[1]),
        old[2] + gamma * (new[2] - old[2]),
    )


#: A component of the online mixture whose weight falls below this / M is re-seeded.
_DEAD_WEIGHT = 0.01


class OnlineGMM(nn.Module):
    """A global mixture in buffers (saved with the weights), fitted by online EM.

    :meth:`update` applies one stochastic EM step to a batch of points; the first call
    seeds the mixture with k-means++ on that batch.  Latents move while the VAE trains,
    and a component can end up with no mass; one whose weight falls below ``0.01 / M``
    is re-seeded on the current batch.  Before any update the mixture is ``M``
    equal-weight standard normals at 0.
    """

    def __init__(
        self, n_components: int, dim: int, var_floor: float, kappa: float = 0.6, seed: int = 0
    ) -> None:
        super().__init__()
        if not 0.5 < kappa <= 1.0:
            raise ValueError(f"kappa must be in (0.5, 1], got {kappa}")
        self.var_floor, self.kappa, self.seed = var_floor, kappa, seed
        m = n_components
        self.register_buffer("w", torch.full((m,), 1.0 / m))
        self.register_buffer("mu", torch.zeros(m, dim))
        self.register_buffer("var", torch.ones(m, dim))
        self.register_buffer("s0", torch.zeros(m))
        self.register_buffer("s1", torch.zeros(m, dim))
        self.register_buffer("s2", torch.zeros(m, dim))
        self.register_buffer("steps", torch.zeros((), dtype=torch.int64))

    def mixture(self) -> Mixture:
        return Mixture(self.w, self.mu, self.var)

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        """One online EM step on points ``x`` ``(P, D)`` (nothing happens if ``P = 0``)."""
        if x.shape[0] == 0:
            return
        x = x.detach().to(self.mu.dtype)
        k = int(self.steps)
        if k == 0:
            gen = torch.Generator().manual_seed(self.seed)
            self._assign(kmeans_pp_init(x, self.w.shape[0], gen, self.var_floor))
        new = em_statistics(x, self.w, self.mu, self.var)
        s0, s1, s2 = _blend((self.s0, self.s1, self.s2), new, (k + 1.0) ** -self.kappa)
        mix = em_m_step(s0, s1, s2, self.var_floor)
        dead = mix.w < _DEAD_WEIGHT / mix.w.shape[0]
        if bool(dead.any()):
            # Re-seed each dead component at a k-means++ draw from this batch with the
            # batch's variance and an average component's mass (seeded by the step, so a
            # resumed run draws the same).
            gen = torch.Generator().manual_seed(self.seed + 1 + k)
            d2 = (x[:, None, :] - mix.mu[~dead][None]).square().sum(-1).amin(1)
            var = x.var(0, unbiased=False).clamp_min(self.var_floor)
            mass = s0.mean()
            for m in torch.nonzero(dead).squeeze(1).tolist():
                p = d2 / d2.sum() if bool(d2.sum() > 0) else torch.ones_like(d2) / len(d2)
                idx = int(torch.multinomial(p.cpu(), 1, generator=gen))
                s0[m], s1[m], s2[m] = mass, mass * x[idx], mass * (var + x[idx].square())
                d2 = torch.minimum(d2, (x - x[idx]).square().sum(-1))
            mix = em_m_step(s0, s1, s2, self.var_floor)
        self.s0.copy_(s0)
        self.s1.copy_(s1)
        self.s2.copy_(s2)
        self._assign(mix)
        self.steps.add_(1)

    def _assign(self, mix: Mixture) -> None:
        self.w.copy_(mix.w)
        self.mu.copy_(mix.mu)
        self.var.copy_(mix.var)

    @torch.no_grad()
    def set(self, mix: Mixture) -> None:
        """Replace the mixture (e.g. by an offline :func:`fit_global_gmm` after training);
        the running statistics restart from it."""
        self._assign(mix)
        self.s0.copy_(mix.w)
        self.s1.copy_(mix.w[:, None] * mix.mu)
        self.s2.copy_(mix.w[:, None] * (mix.var + mix.mu.square()))
        self.steps.fill_(max(int(self.steps), 1))


def mixture_frame_nll(z: Tensor, valid: Tensor, mix: Mixture) -> Tensor:
    """Mean NLL (nats) of the valid frame latents ``z`` ``(N, H, D)`` (``valid`` ``(N, H)``)
    under each row's mixture ``(w (N, M), mu, var (N, M, D))``; 0 if no frame is valid."""
    nll = mixture_nll(z, mix.w[:, None], mix.mu[:, None], mix.var[:, None])  # (N, H)
    nll = torch.where(valid, nll, 0.0)
    return nll.sum() / valid.sum().clamp_min(1)
