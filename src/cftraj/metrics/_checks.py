"""Argument checks shared by the metric modules.

Every check raises :class:`ValueError` with the offending shapes or dtypes in the message,
so a wrong call fails at the metric boundary instead of broadcasting silently.
"""

from __future__ import annotations

import torch
from torch import Tensor


def shape_str(x: Tensor) -> str:
    return str(tuple(x.shape))


def check_points(name: str, x: Tensor, ndim: int | None = None) -> None:
    """Require a floating ``(..., 2)`` tensor of points (with exactly ``ndim`` dims if given)."""
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim < 1 or x.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) with x, y last, got {shape_str(x)}")
    if ndim is not None and x.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dims, got shape {shape_str(x)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating tensor, got dtype {x.dtype}")


def check_same_shape(name_a: str, a: Tensor, name_b: str, b: Tensor) -> None:
    if a.shape != b.shape:
        raise ValueError(
            f"{name_a} and {name_b} must have the same shape, "
            f"got {name_a} {shape_str(a)} and {name_b} {shape_str(b)}"
        )


def mask_or_all(
    name: str, mask: Tensor | None, shape: torch.Size | tuple[int, ...], like: Tensor
) -> Tensor:
    """Return ``mask`` after checking it is bool with ``shape``; ``None`` means all valid."""
    shape = tuple(shape)
    if mask is None:
        return torch.ones(shape, dtype=torch.bool, device=like.device)
    if not isinstance(mask, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor or None, got {type(mask).__name__}")
    if mask.dtype != torch.bool:
        # A float or int mask is usually a bug upstream (weights, not validity); refuse it.
        raise ValueError(f"{name} must be a bool tensor, got dtype {mask.dtype}")
    if tuple(mask.shape) != shape:
        raise ValueError(f"{name} must have shape {shape}, got {shape_str(mask)}")
    return mask


def check_positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
