"""Streaming (accumulating) versions of the metrics, as ``torchmetrics.Metric`` subclasses.

Every state is a sum or a count reduced with ``dist_reduce_fx="sum"``, so the result under
multi-process evaluation equals a single pass over all the data; ratios are only formed in
``compute``. Formulas live in the pure functions; these classes only add up their outputs.
Float sums are kept in float64 so that long evaluations do not drift; results are float64.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor
from torchmetrics import Metric

from cftraj.metrics._checks import check_positive_int
from cftraj.metrics.collisions import collision_confusion, collision_rate
from cftraj.metrics.displacement import (
    ade_per_agent,
    fde_per_agent,
    joint_min_ade_per_agent,
    joint_min_fde_per_agent,
    min_ade_per_agent,
    min_fde_per_agent,
    rmse_from_sums,
    squared_error_sums,
)
from cftraj.metrics.nll import masked_nll_sum

__all__ = [
    "ADE",
    "FDE",
    "CollisionConfusion",
    "CollisionRate",
    "GaussianNLL",
    "JointMinADE",
    "JointMinFDE",
    "MinADE",
    "MinFDE",
    "RMSEPerStep",
]


class _SumCountMetric(Metric):
    """A mean kept as (float64 sum, int64 count); NaN until something valid was seen."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    total: Tensor
    count: Tensor

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_state(
            "total", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum"
        )
        self.add_state("count", default=torch.tensor(0, dtype=torch.long), dist_reduce_fx="sum")

    def _add(self, total: Tensor, count: Tensor) -> None:
        self.total += total.detach().to(torch.float64)
        self.count += count.to(torch.long)

    def _add_valid(self, values: Tensor, valid: Tensor) -> None:
        self._add(torch.where(valid, values.detach().to(torch.float64), 0.0).sum(), valid.sum())

    def compute(self) -> Tensor:
        return self.total / self.count


class RMSEPerStep(Metric):
    """Per-step RMSE (metres) accumulated over batches; see :func:`rmse_per_step`.

    ``update(pred (N, T, 2), gt (N, T, 2), mask (N, T) | None)``; ``compute() -> (T,)``,
    NaN at steps that never had a valid sample.
    """

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    sum_sq: Tensor
    count: Tensor

    def __init__(self, n_steps: int, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        check_positive_int("n_steps", n_steps)
        self.n_steps = n_steps
        self.add_state(
            "sum_sq", default=torch.zeros(n_steps, dtype=torch.float64), dist_reduce_fx="sum"
        )
        self.add_state(
            "count", default=torch.zeros(n_steps, dtype=torch.long), dist_reduce_fx="sum"
        )

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> None:
        if pred.ndim != 3 or pred.shape[1] != self.n_steps:
            raise ValueError(
                f"RMSEPerStep({self.n_steps}) expects pred (N, {self.n_steps}, 2), "
                f"got {tuple(pred.shape)}"
            )
        sum_sq, count = squared_error_sums(pred.detach(), gt.detach(), mask)
        self.sum_sq += sum_sq.to(torch.float64)
        self.count += count

    def compute(self) -> Tensor:
        return rmse_from_sums(self.sum_sq, self.count)


class ADE(_SumCountMetric):
    """Mean per-agent ADE (metres) over batches; see :func:`ade`.

    ``update(pred (N, T, 2), gt (N, T, 2), mask (N, T) | None)``.
    """

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> None:
        self._add_valid(*ade_per_agent(pred, gt, mask))


class FDE(_SumCountMetric):
    """Mean FDE (metres) over agents valid at the last step; see :func:`fde`.

    ``update(pred (N, T, 2), gt (N, T, 2), mask (N, T) | None)``.
    """

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> None:
        self._add_valid(*fde_per_agent(pred, gt, mask))


class MinADE(_SumCountMetric):
    """Mean best-of-K ADE (metres), minimum per agent; see :func:`min_ade`.

    ``update(pred (N, K, T, 2), gt (N, T, 2), mask (N, T) | None)``.
    """

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> None:
        self._add_valid(*min_ade_per_agent(pred, gt, mask))


class MinFDE(_SumCountMetric):
    """Mean best-of-K FDE (metres), minimum per agent; see :func:`min_fde`.

    ``update(pred (N, K, T, 2), gt (N, T, 2), mask (N, T) | None)``.
    """

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None = None) -> None:
        self._add_valid(*min_fde_per_agent(pred, gt, mask))


class JointMinADE(_SumCountMetric):
    """Mean joint best-of-K ADE (metres), one sample per window; see :func:`joint_min_ade`.

    ``update(pred (N, K, T, 2), gt (N, T, 2), mask (N, T) | None, window_ptr (W + 1,))``;
    each update holds whole windows.
    """

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None, window_ptr: Tensor) -> None:
        self._add_valid(*joint_min_ade_per_agent(pred, gt, mask, window_ptr))


class JointMinFDE(_SumCountMetric):
    """Mean joint best-of-K FDE (metres); see :func:`joint_min_fde`."""

    def update(self, pred: Tensor, gt: Tensor, mask: Tensor | None, window_ptr: Tensor) -> None:
        self._add_valid(*joint_min_fde_per_agent(pred, gt, mask, window_ptr))


class GaussianNLL(_SumCountMetric):
    """Mean bivariate-Gaussian NLL (nats) over valid positions; see :func:`masked_mean_nll`.

    ``update(params (..., 5), target (..., 2), mask (...) | None)``.
    """

    def update(self, params: Tensor, target: Tensor, mask: Tensor | None = None) -> None:
        self._add(*masked_nll_sum(params.detach(), target.detach(), mask))


class CollisionRate(Metric):
    """Fraction of focal agents that collide, over batches; see :func:`collision_rate`.

    ``update(colliding (..., N) bool, focal (..., N) bool | None)``; ``compute()`` is a
    float64 scalar in [0, 1], NaN before any focal agent was seen.
    """

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    n_colliding: Tensor
    n_focal: Tensor

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.add_state("n_colliding", default=torch.tensor(0), dist_reduce_fx="sum")
        self.add_state("n_focal", default=torch.tensor(0), dist_reduce_fx="sum")

    def update(self, colliding: Tensor, focal: Tensor | None = None) -> None:
        n_colliding, n_focal = collision_rate(colliding, focal)
        self.n_colliding += n_colliding
        self.n_focal += n_focal

    def compute(self) -> Tensor:
        return self.n_colliding.to(torch.float64) / self.n_focal


class CollisionConfusion(Metric):
    """How predicted collisions meet true ones, over batches; see
    :func:`collision_confusion`.

    ``update(predicted (..., N) bool, true (..., N) bool, focal (..., N) bool | None)``;
    ``compute()`` is ``{"recall", "false_rate"}``, float64 scalars (recall NaN where no
    scored agent truly collides); ``counts()`` the integer counts behind them.
    """

    is_differentiable = False
    full_state_update = False

    n_agents: Tensor
    n_true: Tensor
    n_caught: Tensor
    n_false: Tensor

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        for name in ("n_agents", "n_true", "n_caught", "n_false"):
            self.add_state(name, default=torch.tensor(0), dist_reduce_fx="sum")

    def update(self, predicted: Tensor, true: Tensor, focal: Tensor | None = None) -> None:
        n_agents, n_true, n_caught, n_false = collision_confusion(predicted, true, focal)
        self.n_agents += n_agents
        self.n_true += n_true
        self.n_caught += n_caught
        self.n_false += n_false

    def compute(self) -> dict[str, Tensor]:
        return {
            "recall": self.n_caught.to(torch.float64) / self.n_true,
            "false_rate": self.n_false.to(torch.float64) / self.n_agents,
        }

    def counts(self) -> dict[str, int]:
        """``agents``, ``true``, ``caught`` and ``false``: the sums so far."""
        return {
            "agents": int(self.n_agents),
            "true": int(self.n_true),
            "caught": int(self.n_caught),
            "false": int(self.n_false),
        }
