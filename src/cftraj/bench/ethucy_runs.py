"""What the ETH/UCY studies share (``benchmarks/studies/ethucy_sampling.py``,
``ethucy_selection.py``): the predictor of a model trained on one leave-one-out split by
``ethucy_baselines.py`` (``ROOT/MODEL/SCENE``), or constant velocity's, which needs none.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from cftraj.models import create_predictor, load_predictor

#: The models that need no training: created, never loaded.
UNTRAINED = ("cv", "cv-sampled")


def trained_predictor(model: str, scene: str, roots: Sequence[Path]):  # noqa: ANN201
    """``model``'s predictor for ``scene``'s split: created where it needs no training,
    else loaded from the first of ``roots`` holding ``MODEL/SCENE/model.safetensors``;
    exits naming the roots searched where none does."""
    if model in UNTRAINED:
        return create_predictor(model)
    for root in roots:
        run = root / model / scene
        if (run / "model.safetensors").is_file():
            return load_predictor(run)
    sys.exit(f"no trained {model} for {scene} under {', '.join(map(str, roots))}")
