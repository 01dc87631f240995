"""LSTM encoder of observed tracks, shared by focal agents and neighbours."""

from __future__ import annotations

from torch import Tensor, nn

__all__ = ["HistoryEncoder"]


class HistoryEncoder(nn.Module):
    """Linear embedding + LeakyReLU(0.1) + one-layer LSTM over the ``H`` observed steps.

    Run it once on all ``N`` rows of a batch: the same weights encode focal agents and
    neighbours, as in S-LSTM and CS-LSTM.

    Missing steps (an agent that appeared during the history, or a gap) arrive from
    :func:`~cftraj.models.components.frames.relative_history` as ``(0, 0)`` with flag
    ``0`` and are fed through the LSTM like any other step, rather than packing
    variable-length sequences: it keeps the encoder one dense call, handles gaps
    anywhere (packing only handles a missing tail), and the flag channel lets the
    network tell "no data" from "at the current position".  Every row is valid at the
    last step, which the encoding ends on.

    Args:
        in_dim: input channels per step (3: ``dx, dy, valid``).
        embed_dim: width of the per-step embedding.
        hidden_dim: LSTM hidden size, the size of the encoding.
    """

    def __init__(self, in_dim: int = 3, embed_dim: int = 32, hidden_dim: int = 128) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.hidden_dim = hidden_dim
        self.embed = nn.Linear(in_dim, embed_dim)
        self.act = nn.LeakyReLU(0.1)
        self.lstm = nn.LSTM(embed_dim, hidden_dim, num_layers=1, batch_first=True)

    def forward(self, x: Tensor) -> Tensor:
        """Encode tracks.

        Args:
            x: ``(N, H, in_dim)``, e.g. ``relative_history(batch)`` (metres, flag).

        Returns:
            ``(N, hidden_dim)`` final LSTM hidden state.
        """
        if x.ndim != 3 or x.shape[-1] != self.in_dim:
            raise ValueError(f"expected (N, H, {self.in_dim}), got {tuple(x.shape)}")
        _, (h_n, _) = self.lstm(self.act(self.embed(x)))
        return h_n[-1]
