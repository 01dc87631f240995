"""Building blocks shared by CF-LSTM and the baselines: frames, encoder, grids,
pooling, decoder."""

from cftraj.models.components.decoder import (
    RHO_SCALE,
    SIGMA_FLOOR,
    GaussianHead,
    LSTMDecoder,
    gaussian_activation,
)
from cftraj.models.components.encoder import HistoryEncoder
from cftraj.models.components.frames import (
    HEADING_MIN_STEP,
    RowFrame,
    gaussian_to_absolute,
    last_heading,
    last_position,
    relative_history,
    rotate_gaussian,
    rotate_points,
    to_absolute,
)
from cftraj.models.components.grid import (
    LANE_GRID_CELL_KEY,
    LANE_GRID_SHAPE,
    GridKind,
    GridPairs,
    GridSpec,
    grid_pairs,
)
from cftraj.models.components.pooling import (
    NoPooling,
    OccupiedSocialConvPooling,
    Pooling,
    PoolingKind,
    SocialConvPooling,
    SocialPooling,
    build_pooling,
    occupied_variant,
    social_tensor,
)

__all__ = [
    "HEADING_MIN_STEP",
    "LANE_GRID_CELL_KEY",
    "LANE_GRID_SHAPE",
    "RHO_SCALE",
    "RowFrame",
    "SIGMA_FLOOR",
    "GaussianHead",
    "GridKind",
    "GridPairs",
    "GridSpec",
    "HistoryEncoder",
    "LSTMDecoder",
    "NoPooling",
    "OccupiedSocialConvPooling",
    "Pooling",
    "PoolingKind",
    "SocialConvPooling",
    "SocialPooling",
    "build_pooling",
    "gaussian_activation",
    "gaussian_to_absolute",
    "grid_pairs",
    "last_heading",
    "last_position",
    "occupied_variant",
    "relative_history",
    "rotate_gaussian",
    "rotate_points",
    "social_tensor",
    "to_absolute",
]
