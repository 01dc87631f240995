"""The names of the evaluation-sampling settings, in one place and without torch.

Each setting is a ``Literal`` type, which the models' config dataclasses use as the
annotation that ``cftraj.config`` validates, and the tuple of its values, which
``cftraj.evaluate`` names in its errors and the command line offers as choices.  The
command line's parsers import nothing heavy, hence this module of plain types.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = [
    "COUPLINGS",
    "DRAWS",
    "EVAL_MEANS",
    "EVAL_SHAPES",
    "Coupling",
    "Draws",
    "EvalMean",
    "EvalShape",
]

#: A row's K standard normal draws: independent, or a shifted Sobol set (``eval_draws``).
Draws = Literal["iid", "sobol"]
#: How the draws of a scene window's agents relate: independent, or shared.
Coupling = Literal["agent", "window"]
#: How the evaluation samples of the predicted Gaussians are shaped (``eval_shape``).
EvalShape = Literal["gaussian", "polar", "polar-window"]
#: The mean those samples are drawn around (``eval_mean``).
EvalMean = Literal["selected", "network"]

DRAWS: tuple[str, ...] = get_args(Draws)
COUPLINGS: tuple[str, ...] = get_args(Coupling)
EVAL_SHAPES: tuple[str, ...] = get_args(EvalShape)
EVAL_MEANS: tuple[str, ...] = get_args(EvalMean)
