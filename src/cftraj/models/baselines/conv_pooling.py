"""Convolutional social pooling computed only where a grid is occupied.

The module lives in :mod:`cftraj.models.components.pooling` (every model of the
encoder–pooling–decoder family uses it); this name is kept for imports.
"""

from cftraj.models.components.pooling import OccupiedSocialConvPooling, occupied_variant

__all__ = ["OccupiedSocialConvPooling", "occupied_variant"]
