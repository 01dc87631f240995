"""Congestion graphs over the agents of one scene.

An edge says how soon two agents would be closest if both kept their current velocity:
the sooner, the heavier the edge. Positions are in metres, velocities in m/s, and edge
weights in 1/s. All functions are pure and vectorised over any leading batch dims.
"""

from __future__ import annotations

import torch
from torch import Tensor

# Pairs whose relative speed is below 1 µm/s count as not approaching. Exact zero would do
# for the forward value, but the weight's gradient grows like 1/|Δv|² as |Δv| -> 0 and
# overflows float32 for relative speeds near 1e-20 m/s; the cut-off is far below anything
# a tracker resolves, and it only drops pairs that are already within
# 1e-6 m/s * t_c of each other.
_MIN_REL_SPEED_SQ = 1e-12  # (m/s)^2


def _all_valid(like: Tensor, shape: torch.Size) -> Tensor:
    return torch.ones(shape, dtype=torch.bool, device=like.device)


def closest_approach_adjacency(
    pos: Tensor,
    vel: Tensor,
    valid: Tensor | None = None,
    min_time: float = 0.1,
) -> Tensor:
    """Edge weights ``1 / max(t_c, min_time)`` from each pair's time to closest approach.

    For agents u, v with ``Δp = p_u - p_v`` and ``Δv = v_u - v_v``, the time at which
    their distance is smallest under constant velocity is
    ``t_c = max(-(Δp·Δv) / |Δv|², 0)``. The weight is ``1 / max(t_c, min_time)`` when
    ``t_c > 0`` and 0 otherwise, i.e. pairs that move apart, move in parallel at equal
    velocity, or coincide get no edge. Relative speeds below 1e-6 m/s count as zero.

    Args:
        pos: ``(..., N, 2)`` positions in metres.
        vel: ``(..., N, 2)`` velocities in m/s.
        valid: ``(..., N)`` bool, False for padding agents; ``None`` means all valid.
            Positions and velocities of invalid agents are ignored (NaN is fine there).
        min_time: floor on ``t_c`` in seconds (> 0), so imminent encounters get a weight of
            at most ``1 / min_time`` instead of an unbounded one.

    Returns:
        ``(..., N, N)`` weights in 1/s: symmetric, zero on the diagonal and in the rows and
        columns of invalid agents. Finite, with finite gradients, for any finite input at
        valid agents.
    """
    if min_time <= 0:
        raise ValueError(f"min_time must be > 0 seconds, got {min_time}")
    if pos.shape != vel.shape or pos.ndim < 2 or pos.shape[-1] != 2:
        raise ValueError(
            f"pos and vel must both have shape (..., N, 2), got {tuple(pos.shape)} "
            f"and {tuple(vel.shape)}"
        )
    if valid is None:
        valid = _all_valid(pos, pos.shape[:-1])
    elif valid.shape != pos.shape[:-1]:
        raise ValueError(
            f"valid must have shape {tuple(pos.shape[:-1])} (pos without its last dim), "
            f"got {tuple(valid.shape)}"
        )

    # Padding often holds NaN; zeroing it here keeps it out of every branch below, forward
    # and backward (where's backward only masks the incoming gradient).
    keep = valid[..., None]
    zero = pos.new_zeros(())
    pos = torch.where(keep, pos, zero)
    vel = torch.where(keep, vel, zero)

    dp = pos[..., :, None, :] - pos[..., None, :, :]  # (..., N, N, 2)
    dv = vel[..., :, None, :] - vel[..., None, :, :]
    dot = (dp * dv).sum(-1)  # (..., N, N), m²/s
    dv2 = (dv * dv).sum(-1)  # (..., N, N), m²/s²

    pair_valid = valid[..., :, None] & valid[..., None, :]
    # With |Δv| > 0, t_c > 0 exactly when Δp·Δv < 0; the diagonal has Δp = 0 and drops out.
    approaching = pair_valid & (dv2 > _MIN_REL_SPEED_SQ) & (dot < 0)

    # 1 / max(t_c, min_time) == |Δv|² / max(-Δp·Δv, min_time |Δv|²). This form never divides
    # by |Δv|², so slow pairs cannot overflow; the untaken branch gets denominator 1 so that
    # its (discarded) gradient is finite too, instead of 0 * inf = NaN.
    denom = torch.maximum(-dot, min_time * dv2)
    denom = torch.where(approaching, denom, torch.ones_like(denom))
    return torch.where(approaching, dv2 / denom, torch.zeros_like(dv2))


def normalize_adjacency(adj: Tensor, valid: Tensor | None = None) -> Tensor:
    """Symmetric GCN normalisation ``D^-1/2 (A + I) D^-1/2`` (Kipf & Welling, 2017).

    ``D`` is the diagonal of row sums of ``A + I``. The self-loop is added only for valid
    agents; invalid agents' rows and columns are zeroed before the degrees are taken, so
    they neither receive nor contribute weight and their rows of the result are all zero.

    Args:
        adj: ``(..., N, N)`` non-negative edge weights (any unit; the result is unitless).
            For a symmetric ``adj`` the result is symmetric.
        valid: ``(..., N)`` bool, False for padding agents; ``None`` means all valid.
            Entries of ``adj`` in invalid rows/columns are ignored (NaN is fine there).

    Returns:
        ``(..., N, N)`` normalised adjacency, finite wherever ``adj`` is finite at valid
        pairs.
    """
    if adj.ndim < 2 or adj.shape[-1] != adj.shape[-2]:
        raise ValueError(f"adj must have shape (..., N, N), got {tuple(adj.shape)}")
    n = adj.shape[-1]
    if valid is None:
        valid = _all_valid(adj, adj.shape[:-1])
    elif valid.shape != adj.shape[:-1]:
        raise ValueError(
            f"valid must have shape {tuple(adj.shape[:-1])} (adj without its last dim), "
            f"got {tuple(valid.shape)}"
        )

    pair_valid = valid[..., :, None] & valid[..., None, :]
    eye = torch.eye(n, dtype=torch.bool, device=adj.device)
    a = torch.where(pair_valid, adj, adj.new_zeros(())) + (eye & pair_valid).to(adj.dtype)
    deg = a.sum(-1)  # (..., N); >= 1 for valid agents, 0 for invalid ones
    has_deg = deg > 0
    inv_sqrt = torch.where(has_deg, torch.where(has_deg, deg, 1.0).rsqrt(), 0.0)
    return inv_sqrt[..., :, None] * a * inv_sqrt[..., None, :]
