"""Tiny hand-built SceneBatches for the component tests."""

from __future__ import annotations

import numpy as np
import torch

from cftraj.data.batch import SceneBatch


def batch_from_rows(
    hist: np.ndarray | list,
    counts: list[int],
    hist_valid: np.ndarray | None = None,
    n_fut: int = 3,
    extras: dict[str, torch.Tensor] | None = None,
) -> SceneBatch:
    """A SceneBatch with the given ``(N, H, 2)`` history and ``counts`` rows per window."""
    h = torch.as_tensor(np.asarray(hist, dtype=np.float32))
    n, n_hist = h.shape[:2]
    assert sum(counts) == n
    valid = (
        torch.ones(n, n_hist, dtype=torch.bool)
        if hist_valid is None
        else torch.as_tensor(np.asarray(hist_valid, dtype=bool))
    )
    counts_t = torch.as_tensor(counts, dtype=torch.int64)
    ptr = torch.zeros(len(counts) + 1, dtype=torch.int64)
    ptr[1:] = counts_t.cumsum(0)
    return SceneBatch(
        hist=h,
        hist_vel=torch.zeros_like(h),
        hist_valid=valid,
        fut=torch.zeros(n, n_fut, 2),
        fut_valid=torch.ones(n, n_fut, dtype=torch.bool),
        focal=valid.all(dim=1),
        agent_type=torch.zeros(n, dtype=torch.int64),
        extent=torch.zeros(n, 2),
        window=torch.repeat_interleave(torch.arange(len(counts)), counts_t),
        window_ptr=ptr,
        window_index=torch.arange(len(counts)),
        dt=0.4,
        extras=extras or {},
    )


def two_point_history(last: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """``(N, 2, 2)`` history from previous and last positions ``(N, 2)``."""
    return np.stack([prev, last], axis=1)


def random_batch(seed: int, counts: list[int], n_hist: int = 4) -> SceneBatch:
    """Agents scattered over 30 m x 30 m, a few standing still or with no previous step."""
    rng = np.random.default_rng(seed)
    n = sum(counts)
    last = rng.uniform(-15.0, 15.0, size=(n, 2))
    step = rng.normal(0.0, 1.0, size=(n, 2))
    step[rng.random(n) < 0.15] = 0.0  # standing still
    hist = last[:, None, :] - step[:, None, :] * np.arange(n_hist - 1, -1, -1)[None, :, None]
    valid = np.ones((n, n_hist), dtype=bool)
    late = rng.random(n) < 0.2  # appeared at the last observed step
    valid[late, :-1] = False
    hist[~valid] = 0.0
    return batch_from_rows(hist, counts, valid)
