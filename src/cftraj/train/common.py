"""What the trainers share: loading a checkpoint safely."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from cftraj.errors import CftrajError

__all__ = ["safe_load_checkpoint"]


def safe_load_checkpoint(path: Path) -> dict[str, Any]:
    """``torch.load(weights_only=True)``: plain tensors and containers only, so a file
    crafted to run code when unpickled is refused instead of executed."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises several types here
        raise CftrajError(
            f"{path}: refusing to load: not a plain-tensor checkpoint ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0]})"
        ) from None
    if not isinstance(data, dict) or "state_dict" not in data:
        raise CftrajError(f"{path}: refusing to load: not a cftraj training checkpoint")
    return data
