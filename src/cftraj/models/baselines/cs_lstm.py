"""CS-LSTM (Deo & Trivedi 2018): convolutional social pooling, optional maneuvers.

The :class:`~cftraj.models.social.SocialLSTM` family with ``social-conv`` pooling, at
the reference implementation's size (encoder 64, decoder 128, embeddings 32, convs
64 and 16).  With ``use_maneuvers`` the decoder is maneuver-conditioned, as in the
paper: softmax heads on the context give 3 lateral (keep lane, left, right) and 2
longitudinal (normal, braking) classes, and the decoder reads the context
concatenated with the one-hot maneuvers.

* Training feeds the **ground-truth** maneuver (teacher forcing) and adds the
  maneuvers' cross-entropy to the NLL.  Labels come from ``batch.extras
  ["lat_maneuver"]``/``["lon_maneuver"]`` (NGSIM's, ``-1`` where unknown) or, where
  those are missing, from the row's own trajectory
  (:func:`maneuvers_from_trajectory`); see ``maneuver_labels``.
* Prediction (eval mode) feeds the **predicted** maneuver, the most likely class of
  each head, and never reads the labels or the future.  Only that maneuver is decoded
  (the reference decodes all six and then picks the same one).

``train_rows: ego`` trains on the first row of each window only, as the reference does
on NGSIM (its loss is on the ego; neighbours, which have no grid of their own on the
lane grid, are only encoded), and ``focal`` on the focal rows only; either decodes only
those rows while training.  Prediction always covers every row.

As in the rest of the family, ``residual`` (default true) makes the decoded means
offsets from the constant-velocity extrapolation; ``residual: false`` is the published
parameterisation (offsets from the last observed position).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.models.base import register_model
from cftraj.models.components.maneuvers import (
    LAT_CLASSES,
    LON_CLASSES,
    MANEUVER_KEYS,
    maneuver_labels,
    maneuvers_from_trajectory,
)
from cftraj.models.learned import ModelContext, ModelOutput
from cftraj.models.social import SocialLSTM, SocialLSTMConfig

__all__ = [
    "LAT_CLASSES",
    "LON_CLASSES",
    "MANEUVER_KEYS",
    "CSLSTM",
    "CSLSTMConfig",
    "maneuvers_from_trajectory",
]


@dataclass
class CSLSTMConfig(SocialLSTMConfig):
    """CS-LSTM hyperparameters (the encoder/pooling/decoder ones are inherited).

    Attributes:
        hidden_dim: encoder LSTM size, 64 as in the reference implementation.
        pooling: ``social-conv`` (the only choice).
        use_maneuvers: maneuver-conditioned decoder (off by default).
        maneuver_labels: where training labels come from: ``extras`` (NGSIM's; an
            error if the batch has none; rows labelled -1 get no cross-entropy and are
            decoded with their predicted maneuver), ``trajectory`` (always
            :func:`maneuvers_from_trajectory`) or ``auto`` (extras where present and
            known, the trajectory elsewhere).
        maneuver_weight: weight of the maneuver cross-entropy against the NLL.
        lane_change_m: lateral displacement (metres, across the last heading) by the
            end of the future that counts as a left/right maneuver when labels are
            derived from the trajectory (about half a lane).
        brake_ratio: braking when the mean future speed is below this fraction of the
            mean observed speed (NGSIM's 0.8).
        train_rows: rows in the loss: ``all``, ``focal`` or ``ego`` (each window's
            first row; see the module docstring).
        precision: as the family's (``fp32`` or ``bf16``).
    """

    hidden_dim: int = 64
    pooling: Literal["social-conv"] = "social-conv"
    use_maneuvers: bool = False
    maneuver_labels: Literal["auto", "extras", "trajectory"] = "auto"
    maneuver_weight: float = 1.0
    lane_change_m: float = 1.8
    brake_ratio: float = 0.8
    train_rows: Literal["all", "focal", "ego"] = "all"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.maneuver_weight < 0 or not self.lane_change_m > 0 or not self.brake_ratio > 0:
            raise ValueError("maneuver_weight must be >= 0, lane_change_m and brake_ratio > 0")


@register_model("cs-lstm")
class CSLSTM(SocialLSTM):
    """Convolutional Social LSTM, optionally maneuver-conditioned."""

    Config = CSLSTMConfig
    config: CSLSTMConfig

    def __init__(self, config: CSLSTMConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        if config.use_maneuvers:
            self.lat_head = nn.Linear(self.context_dim, LAT_CLASSES)
            self.lon_head = nn.Linear(self.context_dim, LON_CLASSES)
            # The decoder also reads the one-hot maneuvers, so it replaces the parent's.
            self.decoder = type(self.decoder)(
                self.context_dim + LAT_CLASSES + LON_CLASSES, config.decoder_dim, context.n_fut
            )

    def maneuver_targets(self, batch: SceneBatch) -> tuple[Tensor, Tensor]:
        """Training labels ``(N,)`` lateral and longitudinal, ``-1`` where unknown."""
        cfg = self.config
        return maneuver_labels(
            batch,
            cfg.maneuver_labels,
            cfg.lane_change_m,
            cfg.brake_ratio,
            model="cs-lstm",
            hint=", or model.use_maneuvers=false",
        )

    def _forward(self, batch: SceneBatch) -> ModelOutput:
        # While training under train_rows, only the trained rows are pooled, given
        # maneuvers and decoded (every row is still encoded: it is a neighbour's input);
        # their encodings, logits and maneuvers in ``aux`` are of ``aux["rows"]`` only.
        rows = self.loss_rows(batch) if self.training else None
        with self.autocast(batch.hist):
            hidden, social, context = self.encode(batch, rows)
        hidden, social, context = hidden.float(), social.float(), context.float()
        aux = {"hidden": hidden, "social": social, "context": context}
        decoder_in = context
        if self.config.use_maneuvers:
            lat_logits, lon_logits = self.lat_head(context), self.lon_head(context)
            lat, lon = lat_logits.argmax(dim=-1), lon_logits.argmax(dim=-1)
            if self.training:
                # Teacher forcing where a label is known; prediction never gets here.
                lat_t, lon_t = self.row_targets(batch, rows)
                lat = torch.where(lat_t >= 0, lat_t, lat)
                lon = torch.where(lon_t >= 0, lon_t, lon)
            onehot = [F.one_hot(lat, LAT_CLASSES), F.one_hot(lon, LON_CLASSES)]
            decoder_in = torch.cat([context, *(o.to(context.dtype) for o in onehot)], dim=-1)
            aux.update(
                lat_logits=lat_logits, lon_logits=lon_logits, lat_maneuver=lat, lon_maneuver=lon
            )
        # The family's decoding of the trained rows only (placeholders elsewhere).
        out = self.decode(batch, decoder_in, rows)
        out.aux.update(aux)
        if rows is not None:
            out.aux["rows"] = rows
        return out

    def row_targets(self, batch: SceneBatch, rows: Tensor | None) -> tuple[Tensor, Tensor]:
        """:meth:`maneuver_targets` of ``rows`` (indices; all rows if None)."""
        lat, lon = self.maneuver_targets(batch)
        return (lat, lon) if rows is None else (lat[rows], lon[rows])

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """The family's loss (NLL and point losses) plus the maneuver cross-entropy."""
        losses = super().loss(batch, out)
        if self.config.use_maneuvers:
            # The logits are of the decoded rows only (aux["rows"]) under train_rows.
            lat_t, lon_t = self.row_targets(batch, out.aux.get("rows"))
            ce = _masked_ce(out.aux["lat_logits"], lat_t) + _masked_ce(out.aux["lon_logits"], lon_t)
            losses["loss"] = losses["loss"] + self.config.maneuver_weight * ce
            losses["maneuver_ce"] = ce.detach()
        return losses


def _masked_ce(logits: Tensor, target: Tensor) -> Tensor:
    """Mean cross-entropy over rows with a label (``target >= 0``); 0 if there are none."""
    known = target >= 0
    ce = F.cross_entropy(logits, target.clamp_min(0), reduction="none")
    return torch.where(known, ce, 0.0).sum() / known.sum().clamp_min(1)
