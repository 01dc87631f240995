"""Models shipped with the package: converged weights, checked before they are loaded.

``cftraj/pretrained/<name>/`` holds a run's exported ``model.safetensors`` and
``model.json`` and its ``provenance.json`` (the command that trained it, the data's
digests, its steps and time, and the metrics it scored on a small dataset that anyone
can simulate again).  ``cftraj/pretrained/manifest.json`` records the SHA-256 of every
file; a file whose digest differs is refused before anything is read from it.
"""

from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path
from typing import Any

from cftraj.errors import CftrajError

__all__ = [
    "MANIFEST",
    "available_pretrained",
    "pretrained_provenance",
    "pretrained_root",
    "verify_pretrained",
]

MANIFEST = "manifest.json"


def pretrained_root() -> Path:
    """The folder of the packaged models, inside the installed package."""
    return Path(str(resources.files("cftraj") / "pretrained"))


def _root(root: str | Path | None) -> Path:
    return pretrained_root() if root is None else Path(root)


def _manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    if not path.is_file():
        return {"models": {}}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CftrajError(f"{path}: not a readable manifest of packaged models: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("models"), dict):
        raise CftrajError(f"{path}: not a manifest of packaged models")
    return data


def available_pretrained(root: str | Path | None = None) -> list[str]:
    """Names of the packaged models (``cftraj.load_predictor(NAME, pretrained=True)``)."""
    return sorted(_manifest(_root(root))["models"])


def verify_pretrained(name: str, root: str | Path | None = None) -> Path:
    """The folder of packaged model ``name`` after checking each of its files against
    the SHA-256 the manifest records.

    Raises:
        CftrajError: no such packaged model, a file missing, or a digest mismatch.
    """
    root = _root(root)
    models = _manifest(root)["models"]
    if name not in models:
        known = ", ".join(sorted(models)) or "none"
        raise CftrajError(f"no packaged model {name!r}; packaged: {known}")
    folder = root / name
    for file, want in sorted(models[name]["sha256"].items()):
        path = folder / file
        if not path.is_file():
            raise CftrajError(f"packaged model {name!r}: {path} is missing")
        got = hashlib.sha256(path.read_bytes()).hexdigest()
        if got != want:
            raise CftrajError(
                f"packaged model {name!r}: {path} has SHA-256 {got[:16]}..., the manifest "
                f"records {want[:16]}...; the file is damaged or was replaced, reinstall "
                "cftraj"
            )
    return folder


def pretrained_provenance(name: str, root: str | Path | None = None) -> dict[str, Any]:
    """The packaged model's ``provenance.json`` (checked like its weights)."""
    folder = verify_pretrained(name, root)
    return json.loads((folder / "provenance.json").read_text())
