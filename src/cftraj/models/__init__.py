"""Predictors behind one interface: CV and the learned models."""

from cftraj.models.base import (
    Prediction,
    Predictor,
    available_predictors,
    create_predictor,
    register_predictor,
)

__all__ = [
    "Prediction",
    "Predictor",
    "available_predictors",
    "create_predictor",
    "register_predictor",
]
