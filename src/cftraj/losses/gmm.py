"""Gaussian mixtures with diagonal covariances: log densities, NLL and KL divergences.

Conventions shared by every function here:

* A mixture with M components in D dims is ``(w, mu, var)`` with weights ``w`` of shape
  ``(..., M)``, means ``mu`` and *variances* (not standard deviations) ``var`` of shape
  ``(..., M, D)``. Any leading batch dims are allowed; ``(B, ...)`` is the usual case.
* Weights are probabilities, not log-weights: non-negative and summing to 1 over the last
  dim (e.g. ``softmax(logits)``). This is not checked, because checking would force a
  device sync. Exact zeros are allowed and mean "no such component": they contribute
  nothing, and ``0 * log 0`` is taken as 0, with a finite (zero) gradient.
* Results are in nats. Units of ``x`` and ``mu`` are those of the latent space, ``var`` in
  their square.
"""

from __future__ import annotations

import math
from typing import Literal, overload

import torch
from torch import Tensor

_LOG_2PI = math.log(2.0 * math.pi)


def _log_weights(w: Tensor) -> Tensor:
    """``log w`` with exact zeros mapped to ``-inf`` and a zero (not NaN) gradient there."""
    positive = w > 0
    return torch.where(positive, torch.log(torch.where(positive, w, 1.0)), -math.inf)


def _check_mixture(w: Tensor, mu: Tensor, var: Tensor, name: str) -> None:
    if mu.shape != var.shape or mu.ndim < 2 or w.shape != mu.shape[:-1]:
        raise ValueError(
            f"{name}: expected w (..., M), mu and var (..., M, D); got w {tuple(w.shape)}, "
            f"mu {tuple(mu.shape)}, var {tuple(var.shape)}"
        )


def diag_gaussian_log_prob(x: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """Log density of ``N(mu, diag(var))`` at ``x``.

    Args:
        x, mu, var: ``(..., D)``, broadcastable against each other; ``var > 0``.

    Returns:
        ``(...)`` log density in nats (relative to the Lebesgue measure in D dims).
    """
    sq = (x - mu).square() / var
    return -0.5 * (sq + torch.log(var) + _LOG_2PI).sum(-1)


def mixture_log_prob(x: Tensor, w: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """Log density of the mixture ``sum_m w_m N(mu_m, diag(var_m))`` at ``x``.

    Combined with logsumexp over components, so it stays finite in 64 dims where every
    component density alone under- or overflows.

    Args:
        x: ``(..., D)`` points.
        w: ``(..., M)`` weights, summing to 1 (see the module docstring).
        mu, var: ``(..., M, D)`` component means and variances (> 0).

    Returns:
        ``(...)`` log density in nats.
    """
    _check_mixture(w, mu, var, "mixture_log_prob")
    comp = diag_gaussian_log_prob(x[..., None, :], mu, var)  # (..., M)
    return torch.logsumexp(_log_weights(w) + comp, dim=-1)


def mixture_nll(x: Tensor, w: Tensor, mu: Tensor, var: Tensor) -> Tensor:
    """Negative log-likelihood of ``x`` under the mixture, per sample (no reduction).

    Shapes as in :func:`mixture_log_prob`; returns ``(...)`` in nats.
    """
    return -mixture_log_prob(x, w, mu, var)


def kl_diag_gaussians(mu_p: Tensor, var_p: Tensor, mu_q: Tensor, var_q: Tensor) -> Tensor:
    """Closed-form ``KL(N(mu_p, diag(var_p)) || N(mu_q, diag(var_q)))``.

    ``0.5 * sum_d [log(var_q / var_p) + (var_p + (mu_p - mu_q)²) / var_q - 1]``.

    Args:
        mu_p, var_p, mu_q, var_q: ``(..., D)``, broadcastable; variances > 0.

    Returns:
        ``(...)`` KL divergence in nats, summed over the last dim.
    """
    # Difference of logs rather than log of the ratio: the ratio of two extreme variances
    # (1e-6 vs 1e6) is still fine, but the log-difference keeps full relative precision.
    log_ratio = torch.log(var_q) - torch.log(var_p)
    return 0.5 * (log_ratio + (var_p + (mu_p - mu_q).square()) / var_q - 1.0).sum(-1)


def pairwise_kl(mu_p: Tensor, var_p: Tensor, mu_q: Tensor, var_q: Tensor) -> Tensor:
    """KL divergence between every component of P and every component of Q.

    Args:
        mu_p, var_p: ``(..., M_P, D)`` components of P.
        mu_q, var_q: ``(..., M_Q, D)`` components of Q.

    Returns:
        ``(..., M_Q, M_P)`` with entry ``[..., i, j] = KL(p_j || q_i)`` in nats.
    """
    if mu_p.shape != var_p.shape or mu_q.shape != var_q.shape:
        raise ValueError(
            f"pairwise_kl: means and variances must match, got mu_p {tuple(mu_p.shape)}, "
            f"var_p {tuple(var_p.shape)}, mu_q {tuple(mu_q.shape)}, var_q {tuple(var_q.shape)}"
        )
    return kl_diag_gaussians(
        mu_p[..., None, :, :], var_p[..., None, :, :], mu_q[..., :, None, :], var_q[..., :, None, :]
    )


def _safe_log_softmax(s: Tensor, dim: int) -> Tensor:
    """log_softmax that maps an all ``-inf`` group to all ``-inf`` instead of NaN.

    Such groups belong to zero-weight components, whose joint weights are 0 whatever the
    conditional is.
    """
    lse = torch.logsumexp(s, dim=dim, keepdim=True)
    return s - torch.where(torch.isfinite(lse), lse, 0.0)


@overload
def gmm_kl_upper_bound(
    w_p: Tensor,
    mu_p: Tensor,
    var_p: Tensor,
    w_q: Tensor,
    mu_q: Tensor,
    var_q: Tensor,
    n_iter: int = ...,
    return_alpha_beta: Literal[False] = ...,
) -> Tensor: ...


@overload
def gmm_kl_upper_bound(
    w_p: Tensor,
    mu_p: Tensor,
    var_p: Tensor,
    w_q: Tensor,
    mu_q: Tensor,
    var_q: Tensor,
    n_iter: int = ...,
    *,
    return_alpha_beta: Literal[True],
) -> tuple[Tensor, Tensor, Tensor]: ...


def gmm_kl_upper_bound(
    w_p: Tensor,
    mu_p: Tensor,
    var_p: Tensor,
    w_q: Tensor,
    mu_q: Tensor,
    var_q: Tensor,
    n_iter: int = 10,
    return_alpha_beta: bool = False,
) -> Tensor | tuple[Tensor, Tensor, Tensor]:
    """Variational upper bound on ``KL(P || Q)`` between two mixtures (Hershey & Olsen, 2007).

    With ``P = sum_j ω_j p_j`` and ``Q = sum_i λ_i q_i``, for any joint weights ``α, β``
    with ``sum_i α_ij = ω_j`` and ``sum_j β_ij = λ_i``,

        KL(P || Q) <= L(α, β) = sum_ij α_ij KL(p_j || q_i) + sum_ij α_ij log(α_ij / β_ij).

    Starting from ``α_ij = β_ij = λ_i ω_j`` (where L is the convexity bound
    ``sum_ij λ_i ω_j KL(p_j || q_i)``), each iteration applies the two closed-form block
    minimisers ``α_ij ∝ ω_j β_ij exp(-KL(p_j || q_i))`` (normalised over i) and then
    ``β_ij ∝ λ_i α_ij`` (normalised over j), so L never increases. The iterations run in
    log space without gradient. L is then evaluated with the *conditionals*
    ``α_ij / ω_j`` and ``β_ij / λ_i`` held fixed, so the gradient reaches the weights as
    well as the means and variances of P (and of Q, if they require grad). At convergence
    this is the exact gradient of the optimised bound (envelope theorem: the conditionals'
    feasible set does not depend on the parameters). Every returned value is a valid upper
    bound, converged or not, because the constraints hold exactly.

    Args:
        w_p: ``(..., M_P)`` weights ω of P, summing to 1.
        mu_p, var_p: ``(..., M_P, D)`` means and variances (> 0) of P.
        w_q: ``(..., M_Q)`` weights λ of Q, summing to 1; ``M_Q`` may differ from ``M_P``.
        mu_q, var_q: ``(..., M_Q, D)`` means and variances (> 0) of Q.
        n_iter: number of (α-update, β-update) rounds, >= 0.
        return_alpha_beta: also return the final α and β (detached).

    Returns:
        ``(...)`` the bound in nats; with ``return_alpha_beta`` also α and β, each
        ``(..., M_Q, M_P)`` indexed ``[..., i, j]`` like :func:`pairwise_kl`.
    """
    _check_mixture(w_p, mu_p, var_p, "gmm_kl_upper_bound (P)")
    _check_mixture(w_q, mu_q, var_q, "gmm_kl_upper_bound (Q)")
    if n_iter < 0:
        raise ValueError(f"n_iter must be >= 0, got {n_iter}")

    kl = pairwise_kl(mu_p, var_p, mu_q, var_q)  # (..., M_Q, M_P)
    log_wp = _log_weights(w_p)[..., None, :]  # (..., 1, M_P)
    log_wq = _log_weights(w_q)[..., :, None]  # (..., M_Q, 1)

    with torch.no_grad():
        # log_a = log(α_ij / ω_j), columns over i sum to 1;
        # log_b = log(β_ij / λ_i), rows over j sum to 1.
        kl_d, lwp, lwq = kl.detach(), log_wp.detach(), log_wq.detach()
        log_a = lwq.expand_as(kl_d)
        log_b = lwp.expand_as(kl_d)
        for _ in range(n_iter):
            log_a = _safe_log_softmax(lwq + log_b - kl_d, dim=-2)
            log_b = _safe_log_softmax(lwp + log_a, dim=-1)
        # α_ij > 0 exactly where this holds, and then β_ij > 0 too, so every log below is
        # finite on the support; off it the term is 0 * log 0 := 0.
        support = torch.isfinite(log_a) & torch.isfinite(lwp)
        a = torch.exp(log_a)

    def on_support(t: Tensor) -> Tensor:
        return torch.where(support, t, 0.0)

    # Finite stand-ins for log 0 so that no gradient path sees inf; masked off anyway.
    log_wp_g = torch.where(torch.isfinite(log_wp), log_wp, 0.0)
    log_wq_g = torch.where(torch.isfinite(log_wq), log_wq, 0.0)
    alpha = w_p[..., None, :] * a
    log_ratio = log_wp_g + on_support(log_a) - log_wq_g - on_support(log_b)  # log(α / β)
    bound = on_support(alpha * (kl + log_ratio)).sum(dim=(-2, -1))

    if not return_alpha_beta:
        return bound
    beta = w_q.detach()[..., :, None] * torch.exp(log_b)
    return bound, alpha.detach(), beta
