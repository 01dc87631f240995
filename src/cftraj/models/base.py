"""The predictor interface every model implements, and the registry by name.

A predictor observes a :class:`~cftraj.data.batch.SceneBatch` and returns a
:class:`Prediction` for *every* row (focal agents and neighbours), because collision
metrics compare each prediction with the other agents' predictions.  Adding a model
means one module and one ``@register_predictor`` line.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from torch import Tensor

from cftraj.data.batch import SceneBatch
from cftraj.errors import CftrajError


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

    #: registry name, set by :func:`register_predictor`.
    name: str = ""

    @abstractmethod
    def predict(self, batch: SceneBatch) -> Prediction:
        """Predict ``batch.fut.shape[1]`` future steps for every row of ``batch``."""


P = TypeVar("P", bound=Callable[..., Predictor])

_REGISTRY: dict[str, Callable[..., Predictor]] = {}


def register_predictor(name: str) -> Callable[[P], P]:
    """Class decorator: make a predictor available as ``--model name``."""

    def deco(factory: P) -> P:
        if name in _REGISTRY:
            raise ValueError(f"predictor {name!r} registered twice")
        _REGISTRY[name] = factory
        if isinstance(factory, type):
            factory.name = name  # type: ignore[attr-defined]
        return factory

    return deco


def available_predictors() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def create_predictor(name: str, **kwargs: Any) -> Predictor:
    """Instantiate a registered predictor."""
    _load_builtin()
    if name not in _REGISTRY:
        from cftraj.models.learned import available_models

        if name in available_models():
            raise CftrajError(f"model {name!r} is trained: pass --checkpoint RUN_DIR")
        raise CftrajError(f"unknown model {name!r}; available: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name](**kwargs)


def _load_builtin() -> None:
    # Importing the model modules runs their @register_predictor lines.
    from cftraj.models import cv  # noqa: F401
