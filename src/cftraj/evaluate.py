"""Evaluate a predictor on a window set: displacement errors, NLL and collision rates.

The result follows one JSON schema used by ``cftraj evaluate`` and every report (a list
of these entries in ``cftraj evaluate --out``, one per split and the average, whether
one split was evaluated or several; earlier versions wrote one split's entry
alone)::

    {"model", "dataset", "split", "n_trajectories",
     "metrics": {"ade", "fde", "rmse": {"1.0": ...}, "nll", "min_ade", "min_fde",
                 "joint_min_ade", "joint_min_fde",
                 "collision_rate": {"pred_pred", "pred_gt", "gt"},
                 "collision_recall": {"pred_pred", "pred_gt"},
                 "collision_false_rate": {"pred_pred", "pred_gt"},
                 "collision_counts": {"pred_pred": {"agents", "true", "caught", "false"},
                                      "pred_gt": {...}},
                 "collision_rate_best_of_k": {...},
                 "collision_rate_samples": {"pred_pred"},
                 "collision_rate_joint_best": {"pred_pred"}}}

Displacements are metres; collision rates are fractions (0..1) of the evaluated
(agent, window) trajectories; ``collision_recall`` is, of the trajectories whose true
future collides (the ``gt`` kind), the fraction whose prediction collides too
(``pred_pred``: with the other predictions; ``pred_gt``: with the others' true futures),
null where none truly collides; ``collision_false_rate`` the fraction of all evaluated
trajectories whose prediction collides while their true future does not;
``collision_counts`` holds the counts behind both, so that an average over splits pools
their trajectories (:func:`cftraj.results.average_results`); NLL is nats per (agent,
step).  Keys that do not apply (NLL for a point predictor, best-of-k without samples)
are omitted.
``collision_rate_best_of_k`` (models with samples) checks every agent's per-agent
best-of-k sample (lowest ADE) instead of its mean prediction.  ``joint_min_ade`` /
``joint_min_fde`` choose one sample per window (Social-GAN's evaluation);
``collision_rate_samples`` is the pred-vs-pred rate of the joint samples (sample ``k`` of
every agent of a window), averaged over the ``K`` samples, and
``collision_rate_joint_best`` that of the sample the joint minADE keeps.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from cftraj.config import from_dict, to_dict
from cftraj.data.batch import SceneBatch, iter_batches
from cftraj.data.registry import CollisionGeometry, DatasetInfo
from cftraj.data.windows import WindowSet
from cftraj.errors import CftrajError, DataError
from cftraj.metrics import (
    ADE,
    FDE,
    CollisionConfusion,
    CollisionRate,
    GaussianNLL,
    JointMinADE,
    JointMinFDE,
    MinADE,
    MinFDE,
    RMSEPerStep,
    best_of_k_index,
    first_collision_step,
    first_collision_step_boxes,
    headings_from_motion,
    joint_best_index,
    rmse_at_horizons,
)
from cftraj.models.base import Prediction, Predictor, check_prediction
from cftraj.models.components import sample_collisions
from cftraj.results import collision_rates_of_counts
from cftraj.sampling import (
    COUPLINGS,
    DRAWS,
    EVAL_MEANS,
    EVAL_SHAPES,
    MAX_SAMPLES,
    SamplingConfig,
    configure,
    update,
)

COLLISION_KINDS = ("pred_pred", "pred_gt", "gt")
#: The kinds whose collisions are a prediction's (``gt`` is the reference).
PREDICTED_KINDS = ("pred_pred", "pred_gt")


def batch_collisions(
    batch: SceneBatch, pred: Tensor, geometry: CollisionGeometry, steps: int | None = None
) -> dict[str, Tensor]:
    """Per-row collision flags of one batch, each kind ``(N,)`` bool: a collision within
    the first ``steps`` future steps (all of them if None); see :func:`first_collisions`."""
    n_fut = pred.shape[1] if steps is None else steps
    return {k: first < n_fut for k, first in first_collisions(batch, pred, geometry).items()}


#: The collision kinds :func:`first_collisions` reports.
COLLISION_KINDS: tuple[str, ...] = ("pred_pred", "pred_gt", "gt")


def first_collisions(
    batch: SceneBatch,
    pred: Tensor,
    geometry: CollisionGeometry,
    kinds: Sequence[str] = COLLISION_KINDS,
) -> dict[str, Tensor]:
    """Per-row first collision step of one batch, each kind ``(N,)`` int64 (``F`` where
    a row never collides; ``first < k`` is a collision within the first ``k`` steps).

    ``pred_pred``: a row's prediction against the other rows' predictions;
    ``pred_gt``: against the other rows' ground-truth futures (where those are valid);
    ``gt``: the ground-truth futures among themselves, the reference rate.
    Predictions exist for every row over the whole horizon.  ``kinds`` picks which are
    computed (all by default).
    """
    unknown = set(kinds) - set(COLLISION_KINDS)
    if unknown:
        raise ValueError(f"unknown collision kinds {sorted(unknown)}; known: {COLLISION_KINDS}")
    slot = batch.slot()
    mask = batch.agent_mask()  # (B, A)
    n_fut = pred.shape[1]
    pad = lambda x, fill=0: batch.padded(x, fill)  # noqa: E731
    p, g = pad(pred), pad(batch.fut)
    p_ok = mask[..., None].expand(-1, -1, n_fut)
    g_ok = pad(batch.fut_valid, False)
    pairs = {
        "pred_pred": (p, p_ok, p, p_ok),
        "pred_gt": (p, p_ok, g, g_ok),
        "gt": (g, g_ok, g, g_ok),
    }
    if geometry.kind == "box":
        length, width = pad(batch.extent[:, 0]), pad(batch.extent[:, 1])
        heading0 = pad(headings_from_motion(batch.hist, batch.hist_valid)[:, -1])
    out: dict[str, Tensor] = {}
    for kind in kinds:
        a, a_ok, b, b_ok = pairs[kind]
        # Agents against each other: no partners given, so they are prepared once.
        others = {} if b is a else {"others": b, "others_valid": b_ok}
        if geometry.kind == "circle":
            first = first_collision_step(a, a_ok, geometry.radius, **others)
        else:
            first = first_collision_step_boxes(a, a_ok, length, width, heading0=heading0, **others)
        out[kind] = first[batch.window, slot]
    return out


class Evaluator:
    """Streaming accumulation of every metric over batches (exact sums and counts)."""

    def __init__(
        self,
        n_fut: int,
        dt: float,
        horizons: Sequence[float],
        geometry: CollisionGeometry,
        collision_horizons: Sequence[float] = (),
    ):
        self.dt, self.horizons, self.geometry = dt, tuple(horizons), geometry
        # Collision rates over the first k steps only: how they grow with the horizon.
        self.collision_steps = {
            f"{h:.1f}": int(round(h / dt)) for h in collision_horizons if round(h / dt) <= n_fut
        }
        self.collisions_at = {
            h: {k: CollisionRate() for k in COLLISION_KINDS} for h in self.collision_steps
        }
        self.rmse = RMSEPerStep(n_fut)
        self.ade, self.fde = ADE(), FDE()
        self.nll = GaussianNLL()
        self.min_ade, self.min_fde = MinADE(), MinFDE()
        self.joint_min_ade, self.joint_min_fde = JointMinADE(), JointMinFDE()
        # Pred-vs-pred collisions of every joint sample (averaged over K), and of the
        # window's joint-best sample (the one the joint minADE keeps).
        self.collisions_samples, self.collisions_joint_best = CollisionRate(), CollisionRate()
        self.collisions = {k: CollisionRate() for k in COLLISION_KINDS}
        # How the prediction's collisions meet the true ones, by kind of prediction.
        self.confusion = {k: CollisionConfusion() for k in PREDICTED_KINDS}
        self.collisions_best = {k: CollisionRate() for k in COLLISION_KINDS}
        self.n_trajectories = 0
        self.has_gaussian = self.has_samples = False
        self.k: int | None = None

    def update(self, batch: SceneBatch, prediction: Prediction) -> None:
        f = batch.focal
        gt, gt_ok = batch.fut[f], batch.fut_valid[f]
        mean = prediction.mean
        check_prediction(batch, prediction)
        self.n_trajectories += int(f.sum())
        self.rmse.update(mean[f], gt, gt_ok)
        self.ade.update(mean[f], gt, gt_ok)
        self.fde.update(mean[f], gt, gt_ok)
        if prediction.gaussian is not None:
            self.has_gaussian = True
            self.nll.update(prediction.gaussian[f], gt, gt_ok)
        if prediction.samples is not None:
            self.has_samples = True
            self.k = int(prediction.samples.shape[1])
            self.min_ade.update(prediction.samples[f], gt, gt_ok)
            self.min_fde.update(prediction.samples[f], gt, gt_ok)
            # Every row at its own best sample (rows without a valid future step: 0).
            best = best_of_k_index(prediction.samples, batch.fut, batch.fut_valid)
            picked = prediction.samples[torch.arange(batch.num_rows), best]
            for kind, hit in batch_collisions(batch, picked, self.geometry).items():
                self.collisions_best[kind].update(hit, f)
            self._update_joint(batch, prediction.samples)
        # Each row's first collision once; every horizon's rate follows from it.
        n_fut = mean.shape[1]
        firsts = first_collisions(batch, mean, self.geometry)
        for kind, first in firsts.items():
            self.collisions[kind].update(first < n_fut, f)
            for h, k in self.collision_steps.items():
                self.collisions_at[h][kind].update(first < k, f)
        for kind in PREDICTED_KINDS:
            self.confusion[kind].update(firsts[kind] < n_fut, firsts["gt"] < n_fut, f)

    def _update_joint(self, batch: SceneBatch, samples: Tensor) -> None:
        """Joint best-of-K over each window's focal rows, and the joint samples'
        collisions (sample ``k`` of every row of the window)."""
        f = batch.focal
        counts = torch.zeros(batch.num_windows, dtype=torch.int64, device=f.device)
        counts = counts.index_add(0, batch.window, f.to(torch.int64))
        ptr = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
        gt, gt_ok = batch.fut[f], batch.fut_valid[f]
        self.joint_min_ade.update(samples[f], gt, gt_ok, ptr)
        self.joint_min_fde.update(samples[f], gt, gt_ok, ptr)
        hits = sample_collisions(batch, samples, self.geometry)  # (N, K)
        self.collisions_samples.update(hits[f].reshape(-1))
        best = joint_best_index(samples[f], gt, gt_ok, ptr)
        rows = torch.arange(int(f.sum()), device=f.device)
        self.collisions_joint_best.update(hits[f][rows, best])

    def compute(self) -> dict[str, Any]:
        rmse_steps = self.rmse.compute()
        metrics: dict[str, Any] = {
            "ade": _num(self.ade.compute()),
            "fde": _num(self.fde.compute()),
            "rmse": {
                f"{h:.1f}": _num(v)
                for h, v in rmse_at_horizons(rmse_steps, self.dt, self.horizons).items()
            },
        }
        if self.has_gaussian:
            metrics["nll"] = _num(self.nll.compute())
        if self.has_samples:
            metrics["min_ade"] = _num(self.min_ade.compute())
            metrics["min_fde"] = _num(self.min_fde.compute())
            metrics["k"] = self.k
            metrics["best_of_k"] = "per agent"
            metrics["collision_rate_best_of_k"] = {
                k: _num(m.compute()) for k, m in self.collisions_best.items()
            }
            metrics["joint_min_ade"] = _num(self.joint_min_ade.compute())
            metrics["joint_min_fde"] = _num(self.joint_min_fde.compute())
            metrics["collision_rate_samples"] = {
                "pred_pred": _num(self.collisions_samples.compute())
            }
            metrics["collision_rate_joint_best"] = {
                "pred_pred": _num(self.collisions_joint_best.compute())
            }
        metrics["collision_rate"] = {k: _num(m.compute()) for k, m in self.collisions.items()}
        counts = {k: c.counts() for k, c in self.confusion.items()}
        metrics.update(collision_rates_of_counts(counts))
        metrics["collision_counts"] = counts
        if self.collisions_at:
            metrics["collision_rate_at"] = {
                h: {k: _num(m.compute()) for k, m in rates.items()}
                for h, rates in self.collisions_at.items()
            }
        return metrics


def _num(x: Tensor | float) -> float | None:
    """JSON-safe float: an undefined metric (no valid sample) becomes null, not NaN."""
    v = float(x)
    return None if math.isnan(v) else v


@torch.no_grad()
def evaluate_windows(
    predictor: Predictor,
    ws: WindowSet,
    *,
    horizons: Sequence[float],
    geometry: CollisionGeometry,
    batch_size: int = 128,
    device: str | torch.device = "cpu",
    progress: Any = None,
    collision_horizons: Sequence[float] = (),
) -> tuple[int, dict[str, Any]]:
    """Run ``predictor`` over all windows; returns (n_trajectories, metrics dict).

    ``progress`` is an optional callable taking the number of windows just done;
    ``collision_horizons`` (seconds) adds ``collision_rate_at`` over those prefixes.
    """
    ev = Evaluator(ws.spec.n_fut, ws.spec.dt, horizons, geometry, collision_horizons)
    for batch in iter_batches(ws, batch_size):
        check_sample_memory(predictor, batch.num_rows, ws.spec.n_fut)
        batch = batch.to(device)
        ev.update(batch, _to_cpu(predictor.predict(batch)))
        if progress is not None:
            progress(batch.num_windows)
    return ev.n_trajectories, ev.compute()


#: The most bytes the samples of one batch may take (with the copies the metrics make).
MAX_SAMPLE_BYTES = 4e9


def check_sample_memory(predictor: Predictor, rows: int, n_fut: int) -> None:
    """Refuse, before the allocation, a batch whose samples alone would need more than
    :data:`MAX_SAMPLE_BYTES` (K samples of every row and step, a few copies)."""
    k = max(predictor.sampling.samples, predictor.sampling.joint_samples)
    need = 4 * rows * k * n_fut * 2 * 4  # float32 (x, y), about four copies
    if need > MAX_SAMPLE_BYTES:
        raise CftrajError(
            f"{k:,} samples of a batch's {rows:,} trajectories need about {need / 1e9:,.0f} "
            f"GB; lower --samples or --batch-size (at most {MAX_SAMPLE_BYTES / 1e9:.0f} GB)"
        )


def _to_cpu(p: Prediction) -> Prediction:
    return Prediction(
        mean=p.mean.float().cpu(),
        gaussian=None if p.gaussian is None else p.gaussian.float().cpu(),
        samples=None if p.samples is None else p.samples.float().cpu(),
    )


def set_samples(predictor: Predictor, k: int | None) -> None:
    """Make a predictor that samples draw ``k`` samples at evaluation (its sampling
    config's ``samples``); predictors that draw none (``samples`` 0: the Gaussian
    models without samples asked for, constant velocity), and ``None``, leave it."""
    if k is None:
        return
    if not 1 <= k <= MAX_SAMPLES:
        raise CftrajError(f"--samples must be from 1 to {MAX_SAMPLES:,}, got {k:,}")
    if predictor.sampling.samples > 0 and "samples" in predictor.sampling_support.options:
        update(predictor, samples=k)


def set_sampling(
    predictor: Predictor,
    spread: float | None = None,
    coupling: str | None = None,
    draws: str | None = None,
    shape: str | None = None,
    mean: str | None = None,
) -> None:
    """How a predictor that samples draws its samples: its
    :class:`~cftraj.sampling.SamplingConfig`'s ``spread`` (a factor on the standard
    normal draws of the models that sample their predicted Gaussians or, the VAE, its
    latent, and on ``cv-sampled``'s fitted angle and speed spreads), ``coupling``
    (``agent`` or ``window``: whether a window's agents share their draws; S-GAN's
    noise), ``draws`` (``iid`` or ``sobol``,
    :func:`cftraj.models.components.normal_draws`), and for the Gaussian models
    ``shape`` (``gaussian``, ``polar`` or ``polar-window``) and ``mean`` (``selected``
    or ``network``).  ``None`` leaves a setting as it is.

    Raises:
        CftrajError: a setting given for a predictor that does not read it, or a bad
            value.
    """
    given = {"spread": spread, "coupling": coupling, "draws": draws, "shape": shape, "mean": mean}
    asked = {option: value for option, value in given.items() if value is not None}
    if not asked:
        return
    if spread is not None and not spread > 0:
        raise CftrajError(f"--sample-spread must be > 0, got {spread}")
    for option, choices in (
        ("coupling", COUPLINGS),
        ("draws", DRAWS),
        ("shape", EVAL_SHAPES),
        ("mean", EVAL_MEANS),
    ):
        if option in asked and asked[option] not in choices:
            raise CftrajError(
                f"--sample-{option} must be {' or '.join(choices)}, got {asked[option]!r}"
            )
    support = predictor.sampling_support
    name = predictor.name or type(predictor).__name__
    if not support.options & {"spread", "coupling", "draws"}:
        raise CftrajError(
            "--sample-spread, --sample-coupling and --sample-draws apply to cv-sampled, "
            "s-gan (coupling) and the models that sample their predicted Gaussians "
            f"or their latent (cs-lstm, cf-lstm, v-lstm, s-lstm, vae); {name} draws its samples "
            "otherwise"
        )
    refused = [f"--sample-{option}" for option in asked if option not in support.options]
    if refused:
        raise CftrajError(f"{' and '.join(refused)}: {support.why}")
    update(predictor, **asked)


def set_sample_fields(predictor: Predictor, settings: dict[str, Any]) -> None:
    """Any :class:`~cftraj.sampling.SamplingConfig` fields of ``predictor``
    (``--sample KEY=VALUE``: ``refine_steps=40``...), checked as a config is and against
    what the predictor reads.

    Raises:
        CftrajError: an unknown field (with the nearest as a hint), a bad value, or a
            field the predictor does not read.
    """
    if not settings:
        return
    fields = from_dict(
        SamplingConfig, {**to_dict(predictor.sampling), **settings}, where="--sample"
    )
    try:
        configure(predictor, fields)
    except ValueError as exc:
        raise CftrajError(f"--sample: {exc}") from None


def set_selection(
    predictor: Predictor, spread: float | None = None, weight: float | None = None
) -> None:
    """The test-time joint selection's settings of a predictor that has one (its
    sampling config's ``joint_samples`` > 0, the packaged CF-LSTM): ``spread`` scales
    the candidate joint samples' draws (``joint_spread``), ``weight`` is the cost of one
    colliding agent (``joint_collision_weight``).  ``None`` leaves a setting as it is.

    Raises:
        CftrajError: a setting given for a predictor without the selection, or a bad
            value.
    """
    if spread is None and weight is None:
        return
    if spread is not None and not spread > 0:
        raise CftrajError(f"--joint-spread must be > 0, got {spread}")
    if weight is not None and not weight >= 0:
        raise CftrajError(f"--joint-weight must be >= 0, got {weight}")
    options = predictor.sampling_support.options
    if predictor.sampling.joint_samples <= 0 or "joint_spread" not in options:
        name = predictor.name or type(predictor).__name__
        raise CftrajError(
            f"--joint-spread and --joint-weight apply to a model with test-time joint "
            f"selection (sample joint_samples > 0, e.g. the packaged cf-lstm); {name} has none"
        )
    changes = {"joint_spread": spread, "joint_collision_weight": weight}
    update(predictor, **{k: v for k, v in changes.items() if v is not None})


def evaluate_splits(
    predictor: Predictor,
    info: DatasetInfo,
    data_dir: str | Path,
    splits: Sequence[str],
    *,
    batch_size: int = 128,
    device: str | torch.device = "cpu",
    collision_horizons: Sequence[float] = (),
    progress: Callable[[str, int], AbstractContextManager[Callable[[int], None]]] | None = None,
    require_windows: bool = False,
    samples: int | None = None,
    part: str = "test",
) -> list[dict[str, Any]]:
    """One result entry per split of ``info`` (its test part), in the schema of the
    module docstring; averaging over splits is :func:`cftraj.results.with_averages`.

    A predictor with a ``fit(windows)`` method (``cv-sampled``) is fitted first on the
    training part of the split's training split (the split itself under leave-one-out,
    else the dataset's pooled one), never on what it is evaluated on.

    ``samples`` sets how many samples a model that samples draws (:func:`set_samples`).

    ``part`` is ``test`` (the default) or ``val``: the validation windows of the split's
    training data, to choose evaluation settings (such as :func:`set_sampling`'s)
    without looking at the test scene; its entries say ``"part": "val"``.

    ``progress(split, n_windows)``, if given, is entered around each split's evaluation
    and yields a callable taking the number of windows just done.

    Raises:
        DataError: with ``require_windows``, a split without a single window (whose
            entry would say n = 0 and hold no metric).
    """
    if part not in ("test", "val"):
        raise CftrajError(f"part must be test or val, got {part!r}")
    set_samples(predictor, samples)
    entries = []
    fitted: str | None = None
    for split in splits:
        fit = getattr(predictor, "fit", None)
        train_split = info.train_split or split
        if callable(fit) and fitted != train_split:
            fit(info.load(Path(data_dir), train_split, "train"))
            fitted = train_split
        ws = info.load(Path(data_dir), split, part)
        if require_windows and ws.num_windows == 0:
            sp = ws.spec
            raise DataError(
                f"{data_dir}: no {info.name}/{split} {part} window to evaluate (a window needs "
                f"at least {max(sp.min_focal, 1)} agent(s) present in all "
                f"{sp.n_hist + sp.n_fut} frames, {sp.dt:g} s apart)"
            )
        with progress(split, ws.num_windows) if progress else nullcontext(None) as advance:
            n, metrics = evaluate_windows(
                predictor,
                ws,
                horizons=info.horizons,
                geometry=info.collision,
                batch_size=batch_size,
                device=device,
                progress=advance,
                collision_horizons=collision_horizons,
            )
        entry: dict[str, Any] = {"model": predictor.name, "dataset": info.name, "split": split}
        if part != "test":
            entry["part"] = part
        entries.append({**entry, "n_trajectories": n, "metrics": metrics})
    return entries
