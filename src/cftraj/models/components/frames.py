"""Per-row reference frames: history relative to the last observed position, and back.

Every row of a :class:`~cftraj.data.batch.SceneBatch` is present at the last observed
step (windows are cut that way), so ``batch.hist[:, -1]`` is always a real position.
The models work in a translation-only frame centred there; no rotation is applied, so
the network sees the scene's own axes (metres).
"""

from __future__ import annotations

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch

__all__ = [
    "HEADING_MIN_STEP",
    "gaussian_to_absolute",
    "last_heading",
    "last_position",
    "relative_history",
    "to_absolute",
]

#: Last observed displacements shorter than this (metres) give no heading: the agent is
#: treated as standing still and assigned +x.  Measurement noise of a standing
#: pedestrian is of this order, so its jitter does not spin its grid around.
HEADING_MIN_STEP = 1e-3


def last_position(batch: SceneBatch) -> Tensor:
    """``(N, 2)`` last observed position of every row, metres (absolute)."""
    return batch.hist[:, -1]


def relative_history(batch: SceneBatch) -> Tensor:
    """Observed positions relative to each row's own last observed one, with a flag.

    Returns:
        ``(N, H, 3)``: channels ``(dx, dy, valid)``; ``dx, dy`` in metres are
        ``hist[:, t] - hist[:, -1]`` where the step is valid and ``0`` where it is not
        (an agent that appeared during the history, or a gap); ``valid`` is 1.0 / 0.0.
        The last step is ``(0, 0, 1)`` for every row.
    """
    valid = batch.hist_valid
    rel = batch.hist - last_position(batch)[:, None, :]
    rel = torch.where(valid[..., None], rel, torch.zeros_like(rel))
    return torch.cat([rel, valid[..., None].to(rel.dtype)], dim=-1)


def _per_row(x: Tensor, batch: SceneBatch, channels: int, what: str) -> Tensor:
    """``(N, 2)`` last positions shaped to broadcast against ``x`` ``(N, ..., channels)``."""
    n = batch.num_rows
    if x.ndim < 2 or x.shape[0] != n or x.shape[-1] != channels:
        raise ValueError(f"{what} must have shape (N={n}, ..., {channels}), got {tuple(x.shape)}")
    origin = last_position(batch).to(x.dtype)
    return origin.reshape(n, *([1] * (x.ndim - 2)), 2)


def to_absolute(rel_future: Tensor, batch: SceneBatch) -> Tensor:
    """Add each row's last observed position back.

    Args:
        rel_future: ``(N, F, 2)`` or ``(N, K, F, 2)`` (any ``(N, ..., 2)``) metres,
            relative to the row's last observed position.

    Returns:
        Same shape, absolute scene coordinates in metres.
    """
    return rel_future + _per_row(rel_future, batch, 2, "rel_future")


def gaussian_to_absolute(params: Tensor, batch: SceneBatch) -> Tensor:
    """Shift the means of bivariate Gaussians to absolute coordinates.

    Args:
        params: ``(N, ..., 5)`` = ``(mu_x, mu_y, sigma_x, sigma_y, rho)`` with means
            relative to each row's last observed position (metres).

    Returns:
        Same shape; means absolute, sigmas and rho untouched (a translation does not
        change the covariance).
    """
    origin = _per_row(params, batch, 5, "params")
    return torch.cat([params[..., :2] + origin, params[..., 2:]], dim=-1)


def last_heading(batch: SceneBatch, min_step: float = HEADING_MIN_STEP) -> Tensor:
    """``(N, 2)`` unit vector along each row's last observed displacement.

    The displacement is ``hist[:, -1] - hist[:, -2]``.  Rows with no previous point
    (fewer than two observed steps, or the previous one invalid) or a displacement
    shorter than ``min_step`` metres get ``(1, 0)`` (+x).
    """
    n = batch.num_rows
    plus_x = batch.hist.new_zeros(n, 2)
    plus_x[:, 0] = 1.0
    if batch.hist.shape[1] < 2:
        return plus_x
    step = batch.hist[:, -1] - batch.hist[:, -2]
    norm = step.norm(dim=-1, keepdim=True)
    moved = batch.hist_valid[:, -2:].all(dim=1, keepdim=True) & (norm >= min_step)
    return torch.where(moved, step / norm.clamp_min(min_step), plus_x)
