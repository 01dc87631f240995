"""The predictor interface every model implements, and the one registry of models.

A predictor observes a :class:`~cftraj.data.batch.SceneBatch` and returns a
:class:`Prediction` for *every* row (focal agents and neighbours), because collision
metrics compare each prediction with the other agents' predictions.  Adding a model
means one module with a ``@register_model`` line, and its import in
:mod:`cftraj.models.registry`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import torch
from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.errors import CftrajError
from cftraj.sampling import SamplingConfig, SamplingSupport


@dataclass
class Prediction:
    """Predicted futures for all ``N`` rows of a batch, absolute metres.

    Attributes:
        mean: ``(N, F, 2)`` point prediction.
        gaussian: optional ``(N, F, 5)`` bivariate Gaussian per step
            (mu_x, mu_y, sigma_x, sigma_y, rho), sigmas in metres.
        samples: optional ``(N, K, F, 2)`` samples for best-of-k metrics.
    """

    mean: Tensor
    gaussian: Tensor | None = None
    samples: Tensor | None = None


class Predictor(ABC):
    """Observe a batch, predict every row's future."""

    #: registry name, set by :func:`register_model`.
    name: str = ""
    #: What it reads of its sampling config (nothing, unless a subclass says).
    sampling_support: ClassVar[SamplingSupport] = SamplingSupport()
    #: How it samples at prediction time: its class's defaults, until
    #: :func:`cftraj.sampling.configure` gives an instance its own.
    sampling: SamplingConfig = SamplingConfig()

    @abstractmethod
    def predict(self, batch: SceneBatch) -> Prediction:
        """Predict ``batch.fut.shape[1]`` future steps for every row of ``batch``."""

    @property
    def rows_independent(self) -> bool:
        """Whether each row's prediction depends on that row alone (no pooling over
        neighbours, no joint selection, no draws shared by a batch), so that a scene's
        rows may be predicted in parts, and its cost grows with the agents, not their
        square.  False unless a predictor says otherwise."""
        return False


def check_prediction(batch: SceneBatch, prediction: Prediction, model: str = "") -> None:
    """Refuse NaN/inf where predictions leave a model, naming the window and row.

    Raises:
        CftrajError: ``model 'v-lstm' predicted NaN or inf for window W (row R of the
            batch, agent slot S) ...``.
    """
    for name in ("mean", "gaussian", "samples"):
        x = getattr(prediction, name)
        if x is None or x.numel() == 0:
            continue
        bad = ~torch.isfinite(x).flatten(1).all(1)
        if bool(bad.any()):
            row = int(torch.nonzero(bad)[0, 0])
            window = int(batch.window_index[batch.window[row]])
            who = f"model {model!r}" if model else "the model"
            raise CftrajError(
                f"{who} predicted NaN or inf for window {window} (row {row} of the batch, "
                f"agent slot {int(batch.slot()[row])}) in its {name}; its weights may hold "
                "NaN/inf (a diverged training), or the input is extreme"
            )


C = TypeVar("C", bound=type)

#: Every model by name: untrained predictors (CV) and trainable models alike.  Filled by
#: the ``@register_model`` lines of the model modules; :mod:`cftraj.models.registry`
#: imports them all and answers the lookups.
REGISTRY: dict[str, type] = {}


def register_model(name: str) -> Callable[[C], C]:
    """Class decorator: make a model available by ``name`` (``--model``, ``cftraj train``)."""

    def deco(cls: C) -> C:
        if name in REGISTRY:
            raise ValueError(f"model {name!r} registered twice")
        REGISTRY[name] = cls
        cls.name = name  # type: ignore[attr-defined]
        return cls

    return deco
