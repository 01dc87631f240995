"""Typed batches of windows, gathered without per-sample Python loops.

A :class:`SceneBatch` holds ``B`` windows with ``N`` agent rows in total (focal agents
and neighbours).  Every model consumes it; :func:`to_padded` turns row tensors into
``(B, A_max, ...)`` tensors for pairwise work (collisions, pooling).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, fields, replace

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset

from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSet, WindowSpec, last_frame_windows
from cftraj.errors import DataError


@dataclass
class SceneBatch:
    """``B`` windows, ``N`` rows, ``H`` observed and ``F`` future steps.

    Positions are absolute scene coordinates in metres; models choose their own frame.

    Attributes:
        hist: ``(N, H, 2)`` observed positions, the current one last.
        hist_vel: ``(N, H, 2)`` m/s.
        hist_valid: ``(N, H)`` bool.
        fut: ``(N, F, 2)`` ground-truth future (targets; zero where invalid).
        fut_valid: ``(N, F)`` bool.
        focal: ``(N,)`` bool, rows present over the whole window (evaluated).
        agent_type: ``(N,)`` int64 codes.
        extent: ``(N, 2)`` (length, width) metres, 0 where unknown.
        window: ``(N,)`` int64 local window id of each row, 0..B-1, non-decreasing.
        window_ptr: ``(B + 1,)`` int64 row ranges.
        window_index: ``(B,)`` int64 index of each window in its WindowSet.
        dt: seconds per step.
        extras: per-row tensors ``(N, ...)`` from :attr:`WindowSet.extras`.
    """

    hist: Tensor
    hist_vel: Tensor
    hist_valid: Tensor
    fut: Tensor
    fut_valid: Tensor
    focal: Tensor
    agent_type: Tensor
    extent: Tensor
    window: Tensor
    window_ptr: Tensor
    window_index: Tensor
    dt: float
    extras: dict[str, Tensor] = field(default_factory=dict)

    @property
    def num_windows(self) -> int:
        return int(self.window_ptr.numel() - 1)

    @property
    def num_rows(self) -> int:
        return int(self.window.numel())

    @property
    def max_agents(self) -> int:
        counts = self.window_ptr[1:] - self.window_ptr[:-1]
        return int(counts.max()) if counts.numel() else 0

    def to(self, device: torch.device | str, non_blocking: bool = False) -> SceneBatch:
        """A copy with every tensor on ``device``."""
        moved = {
            f.name: getattr(self, f.name).to(device, non_blocking=non_blocking)
            for f in fields(self)
            if isinstance(getattr(self, f.name), Tensor)
        }
        extras = {k: v.to(device, non_blocking=non_blocking) for k, v in self.extras.items()}
        return replace(self, **moved, extras=extras)

    def check_finite(self) -> None:
        """Refuse NaN/inf at the model boundary, naming the window and agent row.

        Raises:
            DataError: ``window W (row R of the batch): hist contains NaN/inf``.
        """
        for name in ("hist", "hist_vel", "fut", "extent"):
            x = getattr(self, name)
            bad = ~torch.isfinite(x).flatten(1).all(1)
            if bool(bad.any()):
                row = int(torch.nonzero(bad)[0, 0])
                window = int(self.window_index[self.window[row]])
                raise DataError(
                    f"window {window} (row {row} of the batch, agent slot "
                    f"{int(self.slot()[row])}): {name} contains NaN or inf"
                )

    def slot(self) -> Tensor:
        """``(N,)`` position of each row within its window (0..A_max-1)."""
        return torch.arange(self.num_rows, device=self.window.device) - self.window_ptr[self.window]

    def padded(self, x: Tensor, fill: float | bool = 0) -> Tensor:
        """Row tensor ``(N, ...)`` → ``(B, A_max, ...)``, padding with ``fill``."""
        return to_padded(x, self.window, self.slot(), self.num_windows, self.max_agents, fill)

    def agent_mask(self) -> Tensor:
        """``(B, A_max)`` bool, True at real rows."""
        ones = torch.ones(self.num_rows, dtype=torch.bool, device=self.window.device)
        return self.padded(ones, False)


def to_padded(
    x: Tensor,
    window: Tensor,
    slot: Tensor,
    num_windows: int,
    max_agents: int,
    fill: float | bool = 0,
) -> Tensor:
    """Scatter rows ``(N, ...)`` into ``(num_windows, max_agents, ...)``."""
    out = torch.full((num_windows, max_agents, *x.shape[1:]), fill, dtype=x.dtype, device=x.device)
    out[window, slot] = x
    return out


def collate_windows(ws: WindowSet, windows: np.ndarray | list[int]) -> SceneBatch:
    """Gather windows of ``ws`` into one :class:`SceneBatch` (vectorised index gather)."""
    windows = np.asarray(windows, dtype=np.int64)
    rows, local, ptr = ws.rows_of(windows)
    h = ws.spec.n_hist
    pos, vel, valid = ws.pos[rows], ws.vel[rows], ws.valid[rows]
    t = torch.from_numpy
    return SceneBatch(
        hist=t(pos[:, :h]),
        hist_vel=t(vel[:, :h]),
        hist_valid=t(valid[:, :h]),
        fut=t(pos[:, h:]),
        fut_valid=t(valid[:, h:]),
        focal=t(ws.focal[rows]),
        agent_type=t(ws.agent_type[rows].astype(np.int64)),
        extent=t(ws.extent[rows]),
        window=t(local),
        window_ptr=t(ptr),
        window_index=t(windows.copy()),
        dt=float(ws.spec.dt),
        extras={k: t(np.ascontiguousarray(v[rows])) for k, v in ws.extras.items()},
    )


def iter_batches(ws: WindowSet, batch_size: int) -> Iterator[SceneBatch]:
    """Consecutive windows in batches of ``batch_size`` windows."""
    for start in range(0, ws.num_windows, batch_size):
        yield collate_windows(ws, np.arange(start, min(start + batch_size, ws.num_windows)))


class WindowDataset(Dataset[SceneBatch]):
    """Map-style dataset over the windows of a :class:`WindowSet`.

    It implements ``__getitems__``, so a ``DataLoader(ds, batch_size=B,
    collate_fn=identity_collate)`` gathers each batch in one vectorised call.
    """

    def __init__(self, windows: WindowSet) -> None:
        self.windows = windows

    def __len__(self) -> int:
        return self.windows.num_windows

    def __getitem__(self, index: int) -> SceneBatch:
        return collate_windows(self.windows, [index])

    def __getitems__(self, indices: list[int]) -> SceneBatch:
        return collate_windows(self.windows, indices)


def identity_collate(batch: SceneBatch) -> SceneBatch:
    """``collate_fn`` for :class:`WindowDataset`: the batch is already collated."""
    return batch


def scene_batch(scene: Scene, spec: WindowSpec) -> SceneBatch:
    """The :class:`SceneBatch` to predict every agent at the scene's last frame, with
    ``spec``'s time step, history and future points."""
    ws = last_frame_windows(scene, spec)
    return collate_windows(ws, [0])
