"""Encoder–pooling–decoder predictors: V-LSTM, and the core CF-LSTM and S-/CS-LSTM share.

One LSTM encoder (shared by focal agents and neighbours) reads every row's relative
history; a pooling module (social-conv as in CS-LSTM, social as in S-LSTM, or none)
summarises the neighbours on a grid around each row; an LSTM decoder turns
``[own dynamics, pooled social features]`` into a bivariate Gaussian per future step.
Which pooling is a config value, so an ablation is a config change.

All rows of a batch are predicted (collision metrics need every agent's prediction);
the loss is the bivariate Gaussian NLL over rows and valid future steps.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal

import torch
from torch import Tensor, nn

from cftraj.data.batch import SceneBatch
from cftraj.data.registry import CollisionGeometry
from cftraj.losses.collision import soft_overlap_penalty
from cftraj.losses.nce import info_nce
from cftraj.losses.point import masked_mean_distance, masked_mean_sq_error, window_weights
from cftraj.metrics.nll import masked_mean_nll
from cftraj.models.base import register_model
from cftraj.models.components import (
    AugmentConfig,
    ConflictScorer,
    FrameConfig,
    FramedModel,
    GridPairs,
    GridSpec,
    HistoryEncoder,
    LSTMDecoder,
    NCEHeads,
    augmented_forward,
    build_pooling,
    choose_joint,
    coherent_samples,
    constant_velocity,
    grid_pairs,
    judge_conflicts,
    last_heading,
    last_position,
    nce_locations,
    occupied_variant,
    overlap_geometry,
    polar_samples,
    refine_apart,
)
from cftraj.models.learned import LearnedPredictor, ModelContext, ModelOutput
from cftraj.sampling import SamplingConfig, SamplingSupport


@dataclass
class SocialLSTMConfig(FrameConfig, AugmentConfig):
    """Hyperparameters of the encoder–pooling–decoder family.

    Attributes:
        embed_dim: input embedding width.
        hidden_dim: encoder LSTM hidden size (128 as in the method).
        dyn_dim: embedding of a row's own encoding before the decoder.
        decoder_dim: decoder LSTM hidden size (128).
        pooling: ``social-conv`` (CS-LSTM), ``social`` (S-LSTM) or ``none`` (V-LSTM).
        grid: overrides the dataset's neighbour grid.
        residual, frame, pos_scale: see :class:`~cftraj.models.components.FrameConfig`.
        augment_rotation, augment_mirror, augment_speed: see
            :class:`~cftraj.models.components.AugmentConfig`.
        train_rows: rows trained on: ``all`` (every agent, the default), ``focal``
            (agents observed over the whole history) or ``ego`` (each window's first
            row, as NGSIM's reference loaders do).  Every row is still encoded (its
            encoding is its neighbours' social input), but only these rows are pooled
            and decoded, which makes training several times faster in dense scenes.
            Prediction always covers every row.
        precision: ``fp32``, or ``bf16`` to run the encoder, the pooling and the
            decoder LSTM under bfloat16 autocast (several times faster on CPUs with AMX
            or AVX-512 BF16) while the Gaussian head, the positions and the losses stay
            in float32: a bfloat16 mean would be off by up to 0.4 % of its value, half
            a metre at highway distances.
        mse_weight: weight of the means' squared error added to the NLL (its
            minimiser is the conditional mean; the reference CS-LSTM pretrains on it).
        ade_weight: weight of the means' mean Euclidean distance (the ADE as a loss)
            added to the NLL; its minimiser is the spatial median, the point the ADE
            rewards, which stays nearer the common case when a few agents stop or turn.
        collision_weight: weight of the soft overlap of each trained row's predicted
            future with the other rows' predicted futures
            (:func:`cftraj.losses.collision.soft_overlap_penalty`, the metric's discs or
            boxes at its interpolated sub-steps).
        collision_gt_weight: weight of the same penalty against the other rows'
            ground-truth futures.
        collision_margin: clearance, metres, below which the penalty starts.
        collision_temperature: softness of its hinge, metres.
        residual_growth: with ``residual``, the decoded offsets from constant velocity
            are scaled by ``(t / F) ** p`` at step ``t`` of ``F``: ``constant`` (p = 0),
            ``linear`` (1) or ``quadratic`` (2).  A constant acceleration leaves constant
            velocity as ``t ** 2``, so under ``quadratic`` a constant output is a
            constant acceleration, and the first steps, where constant velocity is
            nearly exact, cannot be thrown off by the decoder's noise.
        nce_weight: weight of Social-NCE's contrastive loss on the decoder context
            (:func:`cftraj.losses.nce.info_nce`): its positive the row's own future
            location, its negatives beside the neighbours' future locations.
        nce_steps: how many future steps, evenly spread over the horizon, it uses.
        nce_radius: metres from a neighbour's location to its negatives (None: the
            collision distance, twice the disc radius, or 2 m for vehicles).
        nce_temperature: the temperature of its similarities.
        nll_trains_means: the NLL's gradient reaches the predicted means (the classic
            likelihood training).  With ``false`` the NLL sees the means detached: it
            trains the spreads and correlations around them, and only the point losses
            (``ade_weight``, ``mse_weight``) train the means.  A likelihood pulls a mean
            by its error over the variance, so the variances grown to explain the
            large, unpredictable errors of a few agents leave the means of the many
            predictable ones with almost no gradient (docs/training.md).
        balance: how the losses average over a batch: ``rows`` (every valid agent-step
            counts the same, so windows of dense crowds dominate) or ``windows`` (each
            window's mean counts the same, :func:`cftraj.losses.window_weights`).  On
            ETH/UCY the two crowded UNIV recordings hold 71 % of zara1's training rows
            but 32 % of its windows, and their walkers slow down more.
    """

    embed_dim: int = 32
    hidden_dim: int = 128
    dyn_dim: int = 32
    decoder_dim: int = 128
    pooling: Literal["social-conv", "social", "none"] = "social-conv"
    grid: GridSpec | None = None
    residual_growth: Literal["constant", "linear", "quadratic"] = "constant"
    train_rows: Literal["all", "focal", "ego"] = "all"
    precision: Literal["fp32", "bf16"] = "fp32"
    mse_weight: float = 0.0
    ade_weight: float = 0.0
    balance: Literal["rows", "windows"] = "rows"
    nll_trains_means: bool = True
    collision_weight: float = 0.0
    collision_gt_weight: float = 0.0
    collision_margin: float = 0.0
    collision_temperature: float = 0.1
    nce_weight: float = 0.0
    nce_steps: int = 4
    nce_radius: float | None = None
    nce_temperature: float = 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.nll_trains_means and self.mse_weight == 0 and self.ade_weight == 0:
            raise ValueError(
                "nll_trains_means=false needs a point loss to train the means: set "
                "ade_weight or mse_weight > 0"
            )
        if min(self.collision_weight, self.collision_gt_weight, self.collision_margin) < 0:
            raise ValueError("collision weights and margin must be >= 0")
        if self.nce_weight < 0 or self.nce_steps < 1 or not self.nce_temperature > 0:
            raise ValueError("nce_weight must be >= 0, nce_steps >= 1, nce_temperature > 0")
        if self.collision_temperature < 0:
            raise ValueError("collision_temperature must be >= 0")
        if min(self.mse_weight, self.ade_weight) < 0:
            raise ValueError(
                f"mse_weight and ade_weight must be >= 0, got {self.mse_weight}, {self.ade_weight}"
            )


class SocialLSTM(FramedModel, LearnedPredictor):
    """The shared encoder–pooling–decoder; subclasses fix the registry name and defaults."""

    Config = SocialLSTMConfig
    #: Every sampling setting applies: its samples are its Gaussians'.
    sampling_support = SamplingSupport(frozenset(f.name for f in fields(SamplingConfig)), "")

    def __init__(self, config: SocialLSTMConfig, context: ModelContext) -> None:
        super().__init__(config, context)
        self.grid = config.grid or context.grid or GridSpec.metric(13, 3, 4.6)
        self._scorer: tuple[str, ConflictScorer] | None = None  # refine_keep's, loaded once
        self.encoder = HistoryEncoder(3, config.embed_dim, config.hidden_dim)
        self.pool = occupied_variant(
            build_pooling(config.pooling, config.hidden_dim, self.grid, **self.pool_options())
        )
        self.dyn = nn.Sequential(nn.Linear(config.hidden_dim, config.dyn_dim), nn.LeakyReLU(0.1))
        self.context_dim = config.dyn_dim + self.pool.out_dim
        self.decoder = LSTMDecoder(self.context_dim, config.decoder_dim, context.n_fut)
        if config.nce_weight > 0:
            self.nce = NCEHeads(self.context_dim)

    @property
    def rows_independent(self) -> bool:
        """No pooling, no joint selection, no samples (their draws are the batch's)."""
        sc = self.sampling
        alone = sc.joint_samples == 0 and sc.samples == 0 and sc.refine_steps == 0
        return self.config.pooling == "none" and alone

    def to_scene(self, batch: SceneBatch, rel: Tensor, rows: Tensor | None = None) -> Tensor:
        """Decoder Gaussians ``(N, ..., F, 5)`` in the local frame → absolute scene
        metres, with the constant-velocity offsets added if ``residual``.  With
        ``rows`` (indices), ``rel`` holds those rows only."""
        frame = self.row_frame(batch)
        if rows is not None:
            frame = frame.select(rows)
        if self.config.residual:
            n_fut = rel.shape[-2]
            cv = self.local_cv_offsets(batch, frame, n_fut, rows)
            cv = cv.reshape(cv.shape[0], *([1] * (rel.ndim - 3)), n_fut, 2)
            rel = torch.cat([rel[..., :2] * self.growth(n_fut, rel) + cv, rel[..., 2:]], dim=-1)
        return frame.gaussian_to_scene(rel)

    def pool_options(self) -> dict[str, Any]:
        """Further constructor arguments of the pooling module (none here; a subclass
        with pooling options of its own returns them)."""
        return {}

    def growth(self, n_fut: int, like: Tensor) -> Tensor | float:
        """``(F, 1)`` factors ``(t / F) ** p`` of the decoded offsets at steps
        ``t = 1..F`` (``residual_growth``; 1 for ``constant``)."""
        power = {"constant": 0, "linear": 1, "quadratic": 2}[self.config.residual_growth]
        if power == 0:
            return 1.0
        t = torch.arange(1, n_fut + 1, dtype=like.dtype, device=like.device) / n_fut
        return t[:, None] ** power

    def encode(
        self, batch: SceneBatch, rows: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Encoding ``(R, hidden)``, pooled social features ``(R, pool_dim)`` and decoder
        context ``(R, context_dim)`` of ``rows`` (indices; all ``N`` rows if None).
        Every row is encoded either way: the pooled features read the neighbours'."""
        hidden = self.encoder(self.row_frame(batch).history(batch))
        if self.config.pooling == "none":  # nothing to pool: no pairwise work at all
            none = torch.zeros(0, dtype=torch.int64, device=hidden.device)
            pairs = GridPairs(none, none, none)
        else:
            pairs = grid_pairs(batch, self.grid)
        if rows is None:
            social = self.pool(hidden, batch, pairs)
            return hidden, social, _cat(self.dyn(hidden), social)
        member = torch.zeros(batch.num_rows, dtype=torch.bool, device=hidden.device)
        member[rows] = True
        keep = member[pairs.focal]
        compact = torch.cumsum(member, 0) - 1
        sub = GridPairs(compact[pairs.focal[keep]], pairs.neighbour[keep], pairs.cell[keep])
        social = self.pool(hidden, batch, sub, n_rows=len(rows))
        own = hidden[rows]
        return own, social, _cat(self.dyn(own), social)

    def autocast(self, like: Tensor) -> torch.autocast:
        """bfloat16 autocast if ``precision`` is ``bf16`` (a no-op context otherwise)."""
        return torch.autocast(
            like.device.type, dtype=torch.bfloat16, enabled=self.config.precision == "bf16"
        )

    def decode_local(self, inputs: Tensor, n_fut: int) -> Tensor:
        """The decoder on ``(R, in)`` → ``(R, F, 5)`` in the local frame; under ``bf16``
        only its LSTM is (the Gaussian head stays float32)."""
        if self.config.precision == "fp32":
            return self.decoder(inputs, n_fut)
        with self.autocast(inputs):
            # Cast before expanding: autocast would otherwise cast all F copies.
            steps = inputs.to(torch.bfloat16)[:, None, :].expand(-1, n_fut, -1)
            out, _ = self.decoder.lstm(steps)
        return self.decoder.head(out.float())

    def decode(self, batch: SceneBatch, context: Tensor, rows: Tensor | None = None) -> ModelOutput:
        """Absolute bivariate Gaussians ``(N, F, 5)`` from the decoder context of
        ``rows`` (all if None).  Rows not decoded get a placeholder (standing still,
        unit sigmas) and ``aux["decoded"]`` marks the decoded ones for the loss."""
        n_fut = batch.fut.shape[1]
        gaussian = self.to_scene(batch, self.decode_local(context, n_fut), rows)
        if rows is None:
            return ModelOutput(mean=gaussian[..., :2], gaussian=gaussian)
        still = batch.hist[:, -1:, :].expand(-1, n_fut, -1)
        unit = still.new_tensor([1.0, 1.0, 0.0]).expand(batch.num_rows, n_fut, 3)
        full = torch.cat([still, unit], dim=-1).index_copy(0, rows, gaussian)
        decoded = torch.zeros(batch.num_rows, dtype=torch.bool, device=full.device)
        decoded[rows] = True
        return ModelOutput(mean=full[..., :2], gaussian=full, aux={"decoded": decoded})

    def loss_rows(self, batch: SceneBatch) -> Tensor | None:
        """Indices of the rows trained on (``train_rows``), or None for all of them."""
        if self.config.train_rows == "all":
            return None
        if self.config.train_rows == "focal":
            return batch.focal.nonzero(as_tuple=True)[0]
        return batch.window_ptr[:-1]

    def forward(self, batch: SceneBatch) -> ModelOutput:
        """:meth:`_forward`, under the config's augmentations while training."""
        return augmented_forward(self._forward, batch, self.config, self.training)

    def refine(self, batch: SceneBatch, out: ModelOutput) -> ModelOutput:
        """At prediction, under its :class:`~cftraj.sampling.SamplingConfig`: with
        ``joint_samples``, the kept joint sample (:meth:`select_joint`); with
        ``samples`` and no samples of the model's own, samples of the predicted
        Gaussians (for best-of-K metrics)."""
        sc = self.sampling
        network = out
        around = out.gaussian  # what the samples are drawn from
        if sc.joint_samples > 0:
            out = self.select_joint(batch, out)
        kept = None  # the rows of the conflicts judged real, left as predicted
        if sc.refine_steps > 0:
            assert out.gaussian is not None
            geometry = self.collision_geometry("refinement")
            kept, out = self.kept_conflicts(batch, out, geometry)
            out = self.refine_scene(batch, out, kept)
        if sc.samples > 0 and out.samples is None and out.gaussian is not None:
            around = (network if sc.mean == "network" else out).gaussian
            assert around is not None
            out = ModelOutput(out.mean, out.gaussian, self.draw_samples(batch, around), out.aux)
        if sc.refine_samples and out.samples is not None and around is not None:
            samples = refine_apart(
                batch, around, self.collision_geometry("refinement"),
                candidates=out.samples, kept=kept, **self.refine_settings(),
            )  # fmt: skip
            out = ModelOutput(out.mean, out.gaussian, samples, out.aux)
        return out

    def collision_geometry(self, what: str) -> CollisionGeometry:
        """The dataset's collision geometry, which ``what`` (a test-time step) needs."""
        if self.context.collision is None:
            raise ValueError(f"joint {what} needs the dataset's collision geometry")
        return self.context.collision

    def refine_settings(self) -> dict[str, Any]:
        """:func:`~cftraj.models.components.refine_apart`'s settings from the sampling
        config's ``refine_*``."""
        sc = self.sampling
        return {
            "steps": sc.refine_steps,
            "weight": sc.refine_weight,
            "keep_first": int(round(sc.refine_after / self.context.dt)),
            "max_move": sc.refine_move,
        }

    def draw_samples(self, batch: SceneBatch, gaussian: Tensor) -> Tensor:
        """``(N, K, F, 2)`` samples of the Gaussians ``gaussian`` ``(N, F, 5)`` under the
        sampling config's ``samples``, ``spread``, ``coupling``, ``draws`` and
        ``shape``, seeded by its ``seed`` and the batch's first window."""
        sc = self.sampling
        gen = torch.Generator(device=gaussian.device)
        first = int(batch.window_index[0]) if batch.num_windows else 0
        gen.manual_seed(sc.seed * 1_000_003 + first + 1)
        window = sc.coupling == "window"
        groups = (batch.window, batch.num_windows) if window else None
        kw = {"spread": sc.spread, "groups": groups, "draws": sc.draws}
        if sc.shape in ("polar", "polar-window"):
            per_window = sc.shape == "polar-window"
            spread_groups = (batch.window, batch.num_windows) if per_window else None
            samples, _ = polar_samples(
                gaussian, last_position(batch), sc.samples, gen, spread_groups=spread_groups, **kw
            )
        else:
            headings = last_heading(batch) if window else None
            samples, _ = coherent_samples(gaussian, sc.samples, gen, headings=headings, **kw)
        return samples

    def refine_scene(
        self, batch: SceneBatch, out: ModelOutput, kept: Tensor | None = None
    ) -> ModelOutput:
        """The means moved apart where the agents overlap, the spreads kept, the rows
        ``kept`` left as predicted (the sampling config's ``refine_*``;
        :func:`~cftraj.models.components.refine_apart`)."""
        assert out.gaussian is not None
        geometry = self.collision_geometry("refinement")
        mean = refine_apart(batch, out.gaussian, geometry, kept=kept, **self.refine_settings())
        gaussian = torch.cat([mean, out.gaussian[..., 2:]], dim=-1)
        return ModelOutput(mean=mean, gaussian=gaussian, samples=out.samples, aux=out.aux)

    def kept_conflicts(
        self, batch: SceneBatch, out: ModelOutput, geometry: CollisionGeometry
    ) -> tuple[Tensor | None, ModelOutput]:
        """``(N,)`` bool, the rows of the conflicts of ``out``'s means that the sampling
        config's ``refine_keep`` scorer judges real (None without one), and ``out``
        with the rows it commits to a conflict predicted at constant velocity, their
        spreads kept (:func:`~cftraj.models.components.conflicts.judge_conflicts`)."""
        sc = self.sampling
        if not sc.refine_keep:
            return None, out
        if self._scorer is None or self._scorer[0] != sc.refine_keep:
            self._scorer = (sc.refine_keep, ConflictScorer.load(sc.refine_keep))
        assert out.gaussian is not None
        scorer = self._scorer[1].to(out.gaussian.device)
        mean = out.gaussian[..., :2].detach()
        kept, committed = judge_conflicts(batch, mean, geometry, scorer, sc.refine_keep_at)
        if bool(committed.any()):
            mean = torch.where(committed[:, None, None], constant_velocity(batch).to(mean), mean)
            gaussian = torch.cat([mean, out.gaussian[..., 2:]], dim=-1)
            out = ModelOutput(mean=mean, gaussian=gaussian, samples=out.samples, aux=out.aux)
        return kept, out

    def select_joint(self, batch: SceneBatch, out: ModelOutput) -> ModelOutput:
        """The window's joint sample with the best likelihood less the collision cost
        (the sampling config's ``joint_*``) as the prediction: the means move to it,
        the spreads stay, the model's own samples (if any) too; ``aux["joint_index"]``
        holds the choice per window (0: the mean)."""
        assert out.mean is not None and out.gaussian is not None
        sc = self.sampling
        geometry = self.collision_geometry("selection")
        if out.samples is not None:
            drawn, score = out.samples, None
        else:
            gen = torch.Generator(device=out.mean.device)
            first = int(batch.window_index[0]) if batch.num_windows else 0
            gen.manual_seed(sc.seed * 1_000_003 + first)
            drawn, score = coherent_samples(
                out.gaussian, sc.joint_samples, gen, spread=sc.joint_spread
            )
            score = torch.cat([score.new_zeros(score.shape[0], 1), score], dim=1)
        candidates = torch.cat([out.mean[:, None], drawn], dim=1)
        index = choose_joint(batch, candidates, score, geometry, sc.joint_collision_weight)
        rows = torch.arange(batch.num_rows, device=index.device)
        mean = candidates[rows, index[batch.window]]
        gaussian = torch.cat([mean, out.gaussian[..., 2:]], dim=-1)
        return ModelOutput(
            mean=mean, gaussian=gaussian, samples=out.samples, aux={**out.aux, "joint_index": index}
        )

    def _forward(self, batch: SceneBatch) -> ModelOutput:
        rows = self.loss_rows(batch) if self.training else None
        with self.autocast(batch.hist):
            hidden, social, context = self.encode(batch, rows)
        hidden, social, context = hidden.float(), social.float(), context.float()
        aux: dict[str, Tensor] = {"hidden": hidden, "social": social, "context": context}
        out = self.decode(batch, self.decoder_input(aux), rows)
        out.aux.update(aux)
        if rows is not None:
            out.aux["rows"] = rows
        return out

    def decoder_input(self, aux: dict[str, Tensor]) -> Tensor:
        """What the decoder reads, from the encodings in ``aux`` (``hidden``, ``social``,
        ``context``, one row per decoded row): the context; a subclass may add to it,
        and store what it computed in ``aux``."""
        return aux["context"]

    def loss_mask(self, batch: SceneBatch, out: ModelOutput) -> Tensor:
        """``(N, F)`` the valid future steps of the decoded rows (see :meth:`decode`)."""
        decoded = out.aux.get("decoded")
        return batch.fut_valid if decoded is None else batch.fut_valid & decoded[:, None]

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """The NLL of the decoded rows, plus the point losses ``mse_weight`` and
        ``ade_weight`` ask for."""
        assert out.gaussian is not None and out.mean is not None
        mask = self.loss_mask(batch, out)
        rows = self.row_weights(batch, mask)
        nll = masked_mean_nll(self.nll_params(out.gaussian), batch.fut, mask, rows)
        losses = {"nll": nll.detach()}
        total = nll + self.point_losses(out.mean, batch.fut, mask, losses, rows)
        total = total + self.collision_losses(batch, out, losses)
        losses["loss"] = total + self.nce_loss(batch, out, losses)
        return losses

    def nce_loss(
        self, batch: SceneBatch, out: ModelOutput, log: dict[str, Tensor]
    ) -> Tensor | float:
        """``nce_weight`` x Social-NCE's loss on the decoder context of the decoded rows
        (0 without the weight); logged before its weight as ``nce``."""
        cfg = self.config
        if cfg.nce_weight == 0:
            return 0.0
        context = out.aux["context"]
        rows = out.aux.get("rows")
        rows = torch.arange(batch.num_rows, device=context.device) if rows is None else rows
        n_fut = batch.fut.shape[1]
        steps = torch.linspace(0, n_fut - 1, cfg.nce_steps + 1, device=context.device)
        steps = steps[1:].round().long().unique()
        radius = cfg.nce_radius
        if radius is None:
            geom = self.context.collision or CollisionGeometry()
            radius = 2 * geom.radius if geom.kind != "box" else 2.0
        frame = self.row_frame(batch).select(rows)
        pos, pos_ok, neg, neg_ok = nce_locations(batch, frame, rows, steps, radius)
        when = (steps + 1).to(context.dtype) / n_fut
        term = info_nce(
            self.nce.query(context),
            self.nce.keys(pos, when),
            self.nce.keys(neg, when),
            pos_ok,
            neg_ok,
            cfg.nce_temperature,
        )
        log["nce"] = term.detach()
        return cfg.nce_weight * term

    def collision_losses(
        self, batch: SceneBatch, out: ModelOutput, log: dict[str, Tensor]
    ) -> Tensor | float:
        """``collision_weight`` x the predictions' soft overlap with each other, and
        ``collision_gt_weight`` x their overlap with the other rows' ground truth,
        averaged over the decoded rows (0 if both weights are 0); each term before its
        weight is added to ``log`` as ``coll_pp`` / ``coll_pg``."""
        cfg = self.config
        if cfg.collision_weight == 0 and cfg.collision_gt_weight == 0:
            return 0.0
        geom = self.context.collision
        if geom is None:
            raise ValueError(
                "collision losses need the dataset's collision geometry "
                "(ModelContext.collision); this model's context has none"
            )
        assert out.mean is not None
        decoded = out.aux.get("decoded")
        rows = torch.ones_like(batch.focal) if decoded is None else decoded
        n_fut = out.mean.shape[1]
        pred = batch.padded(out.mean)
        pred_ok = batch.padded(rows, False)[..., None].expand(-1, -1, n_fut)
        kw: dict[str, Any] = {
            **overlap_geometry(batch, geom),
            "margin": cfg.collision_margin,
            "temperature": cfg.collision_temperature,
        }
        total: Tensor | float = 0.0
        picked = batch.padded(rows, False)
        for key, weight, others in (
            ("coll_pp", cfg.collision_weight, None),
            ("coll_pg", cfg.collision_gt_weight, batch.padded(batch.fut)),
        ):
            if weight == 0:
                continue
            extra = {} if others is None else {
                "others": others, "others_valid": batch.padded(batch.fut_valid, False)
            }  # fmt: skip
            penalty = soft_overlap_penalty(pred, pred_ok, **kw, **extra)
            term = penalty[picked].mean() if bool(picked.any()) else penalty.sum() * 0
            total = total + weight * term
            log[key] = term.detach()
        return total

    def nll_params(self, gaussian: Tensor) -> Tensor:
        """The Gaussians the NLL is taken of: as predicted, or with the means detached
        (``nll_trains_means: false``) so that only the point losses move the means."""
        if self.config.nll_trains_means:
            return gaussian
        return torch.cat([gaussian[..., :2].detach(), gaussian[..., 2:]], dim=-1)

    def row_weights(self, batch: SceneBatch, mask: Tensor) -> Tensor | None:
        """``(N,)`` loss weights of the rows under ``balance`` (None: all equal)."""
        if self.config.balance == "rows":
            return None
        return window_weights(mask, batch.window, batch.num_windows)

    def point_losses(
        self,
        mean: Tensor,
        fut: Tensor,
        mask: Tensor,
        log: dict[str, Tensor],
        rows: Tensor | None = None,
    ) -> Tensor | float:
        """``mse_weight · MSE + ade_weight · ADE`` of the means over ``mask`` (0 if both
        weights are 0), rows weighted by ``rows`` if given; each term before its
        weight is added to ``log``, detached, as ``mse`` and ``dist`` (not ``ade``:
        ``val_ade`` is the validation metric)."""
        total: Tensor | float = 0.0
        for key, weight, fn in (
            ("mse", self.config.mse_weight, masked_mean_sq_error),
            ("dist", self.config.ade_weight, masked_mean_distance),
        ):
            if weight > 0:
                term = fn(mean, fut, mask, rows)
                total = total + weight * term
                log[key] = term.detach()
        return total


def _cat(a: Tensor, b: Tensor) -> Tensor:
    return a if b.shape[-1] == 0 else torch.cat([a, b], dim=-1)


@dataclass
class VanillaLSTMConfig(SocialLSTMConfig):
    """V-LSTM has no pooling."""

    pooling: Literal["none"] = "none"


@register_model("v-lstm")
class VanillaLSTM(SocialLSTM):
    """V-LSTM: encoder–decoder on each agent's own history only."""

    Config = VanillaLSTMConfig
    config: VanillaLSTMConfig
