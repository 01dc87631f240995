"""S-LSTM (Alahi et al. 2016): social pooling of neighbour hidden states on a grid.

The :class:`~cftraj.models.social.SocialLSTM` family with ``social`` pooling: the
encodings of the neighbours in each cell of a grid around a row are summed, flattened
and embedded (:class:`~cftraj.models.components.SocialPooling`), and the decoder reads
``[own dynamics, pooled features]``.  As in the rest of the family the grid is pooled
once, after the observed steps, rather than at every step as in the original (which
pools again inside its recurrence); predictions are bivariate Gaussians per step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from cftraj.models.base import register_model
from cftraj.models.social import SocialLSTM, SocialLSTMConfig

__all__ = ["SLSTM", "SLSTMConfig"]


@dataclass
class SLSTMConfig(SocialLSTMConfig):
    """S-LSTM hyperparameters (the encoder/decoder ones are inherited).

    Attributes:
        pooling: ``social`` (S-LSTM's grid pooling; the only choice).
        pool_cell_dim: width each neighbour's encoding is projected to (one Linear
            shared by all cells) before it is summed into its cell; None sums the
            encodings themselves, as in the original.  On the synthetic grid (13 x 7
            cells, encodings of 128) the original embedding alone has 1.49 M weights,
            which memorise the training scenes' neighbour layouts
            (docs/training.md, *S-LSTM on the highway*).
        pool_dropout: dropout on the flattened social tensor in training.
        pool_detach: pool the neighbours' encodings without the pooling's gradient
            reaching the encoder.
        pool_norm: pool the neighbours' encodings layer-normalised.
    """

    pooling: Literal["social"] = "social"
    pool_cell_dim: int | None = None
    pool_dropout: float = 0.0
    pool_detach: bool = False
    pool_norm: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.pool_cell_dim is not None and self.pool_cell_dim < 1:
            raise ValueError(f"pool_cell_dim must be >= 1 or null, got {self.pool_cell_dim}")
        if not 0.0 <= self.pool_dropout < 1.0:
            raise ValueError(f"pool_dropout must be in [0, 1), got {self.pool_dropout}")


@register_model("s-lstm")
class SLSTM(SocialLSTM):
    """Social LSTM: encoder, social pooling, Gaussian LSTM decoder."""

    Config = SLSTMConfig
    config: SLSTMConfig

    def pool_options(self) -> dict[str, Any]:
        """The pooling's options from the config."""
        c = self.config
        return {
            "cell_dim": c.pool_cell_dim,
            "dropout": c.pool_dropout,
            "detach": c.pool_detach,
            "normalize": c.pool_norm,
        }
