"""The names of the evaluation-sampling settings, in one place and without torch.

The models validate their configs against these tuples, ``cftraj.evaluate`` names them
in its errors, and the command line offers them as choices; the command line's parsers
import nothing heavy, hence this module of plain tuples.
"""

from __future__ import annotations

__all__ = ["COUPLINGS", "DRAWS", "EVAL_MEANS", "EVAL_SHAPES"]

#: A row's K standard normal draws: independent, or a shifted Sobol set (``eval_draws``).
DRAWS: tuple[str, ...] = ("iid", "sobol")
#: How the draws of a scene window's agents relate: independent, or shared.
COUPLINGS: tuple[str, ...] = ("agent", "window")
#: How the evaluation samples of the predicted Gaussians are shaped (``eval_shape``).
EVAL_SHAPES: tuple[str, ...] = ("gaussian", "polar")
#: The mean those samples are drawn around (``eval_mean``).
EVAL_MEANS: tuple[str, ...] = ("selected", "network")
