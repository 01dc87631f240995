"""What the commands check before any work: the inputs an output must stay out of, and
the device a request names."""

from __future__ import annotations

import argparse
from pathlib import Path

from cftraj.errors import CftrajError


def model_inputs(args: argparse.Namespace) -> list[Path]:
    """The model files a command reads: its ``--checkpoint`` run folder, or with
    ``--pretrained`` the packaged models' folder."""
    inputs = [args.checkpoint] if getattr(args, "checkpoint", None) is not None else []
    if getattr(args, "pretrained", False):
        from cftraj.models.pretrained import pretrained_root

        inputs.append(pretrained_root())
    return inputs


def check_device(name: str, flag: str = "--device") -> str:
    """``name`` if it is a torch device this torch can use (``cpu``, ``cuda``,
    ``cuda:1``, ``mps``...), else a :class:`CftrajError` saying what there is."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise CftrajError(
            f"{flag} {name!r} is not a torch device; use cpu, cuda, cuda:N or mps"
        ) from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            why = "a CPU build" if torch.version.cuda is None else "no GPU is visible"
            raise CftrajError(f"{flag} {name}: this torch has no CUDA device ({why}); use cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise CftrajError(
                f"{flag} {name}: there are {torch.cuda.device_count()} CUDA devices (0 to "
                f"{torch.cuda.device_count() - 1})"
            )
    elif device.type == "mps" and not torch.backends.mps.is_available():
        raise CftrajError(f"{flag} {name}: this torch has no MPS device; use cpu")
    elif device.type not in ("cpu", "cuda", "mps"):
        raise CftrajError(f"{flag} {name}: cftraj runs on cpu, cuda or mps")
    return name


#: Lightning's accelerator names and the torch device each one needs.
_ACCELERATORS = {"cpu": "cpu", "gpu": "cuda", "cuda": "cuda", "mps": "mps", "auto": None}


def check_accelerator(name: str) -> str:
    """``name`` if Lightning can train on it here (``auto`` always), else a
    :class:`CftrajError`."""
    if name not in _ACCELERATORS:
        raise CftrajError(
            f"--accelerator {name!r}: choose from {', '.join(_ACCELERATORS)} (Lightning's names)"
        )
    device = _ACCELERATORS[name]
    if device is not None:
        check_device(device, f"--accelerator {name}:")
    return name


def packaged_models_here(names: list[str]) -> list[str]:
    """``names`` (packaged models) less those whose optional install is missing here,
    which a note on stderr names with the command that adds it (the demo and
    ``benchmark --pretrained all`` evaluate what they can rather than fail)."""
    import sys

    from cftraj.models import missing_extra

    missing: dict[str, list[str]] = {}
    for name in names:
        extra = missing_extra(name)
        if extra is not None:
            missing.setdefault(extra, []).append(name)
    for extra, skipped in missing.items():
        print(
            f"cftraj: note: the packaged {', '.join(skipped)} need the {extra} extra, which "
            f"is not installed; skipped (pip install 'cftraj[{extra}]' adds them)",
            file=sys.stderr,
        )
    return [n for n in names if not any(n in s for s in missing.values())]
