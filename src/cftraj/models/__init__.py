"""Predictors behind one interface: CV and the learned models, in one registry."""

from cftraj.models.base import Prediction, Predictor, register_model
from cftraj.models.registry import (
    available_models,
    available_predictors,
    build_model,
    create_predictor,
    get_predictor,
    is_trainable,
    load_model,
    load_predictor,
    missing_extra,
    model_class,
)

__all__ = [
    "Prediction",
    "Predictor",
    "available_models",
    "available_predictors",
    "build_model",
    "create_predictor",
    "get_predictor",
    "is_trainable",
    "load_model",
    "load_predictor",
    "missing_extra",
    "model_class",
    "register_model",
]
