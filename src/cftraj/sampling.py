"""How a predictor draws its samples and chooses among them: one config beside the model.

A model's config describes the model; what it does at prediction time with its
distribution (how many samples, how they are drawn, whether a joint selection moves its
point prediction away from collisions) is a :class:`SamplingConfig`, saved beside it
(``model.json``'s ``sampling``, the ``sample:`` section of a YAML config) and changed
with :func:`update` (``dataclasses.replace`` under the predictor's checks).  Every
predictor declares which settings it reads (:class:`SamplingSupport`); a setting it
does not read is refused by name rather than ignored.

This module is torch-free: the command line's parsers take its choices.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, get_args

__all__ = [
    "COUPLINGS",
    "DRAWS",
    "EVAL_MEANS",
    "EVAL_SHAPES",
    "MAX_SAMPLES",
    "OLD_KEYS",
    "Coupling",
    "Draws",
    "EvalMean",
    "EvalShape",
    "SamplingConfig",
    "SamplingSupport",
    "configure",
    "split_old_keys",
    "update",
]

#: A row's K standard normal draws: independent, or a shifted Sobol set.
Draws = Literal["iid", "sobol"]
#: How the draws of a scene window's agents relate: independent, or shared.
Coupling = Literal["agent", "window"]
#: How the samples of the predicted Gaussians are shaped.
EvalShape = Literal["gaussian", "polar", "polar-window"]
#: The mean those samples are drawn around.
EvalMean = Literal["selected", "network"]

#: The most samples per row (K) or joint candidates a config asks for; beyond, the
#: samples alone of one batch need tens of gigabytes.
MAX_SAMPLES = 10_000

DRAWS: tuple[str, ...] = get_args(Draws)
COUPLINGS: tuple[str, ...] = get_args(Coupling)
EVAL_SHAPES: tuple[str, ...] = get_args(EvalShape)
EVAL_MEANS: tuple[str, ...] = get_args(EvalMean)


@dataclass(frozen=True)
class SamplingConfig:
    """What a predictor does at prediction time with the distribution it predicts.

    Attributes:
        samples: K, the samples per row for best-of-K metrics (0: none, for the models
            whose samples are optional: the Gaussian ones draw them from their
            predicted Gaussians).
        spread: a factor on the samples' standard normal draws (below 1, nearer the
            mean; ``cv-sampled``: on its angle and speed spreads).
        coupling: ``agent`` (independent draws) or ``window`` (a window's agents share
            each draw, read in each agent's heading frame, so joint sample ``k`` puts
            every agent at the same quantile; each agent's own samples are distributed
            the same either way).
        draws: ``iid`` or ``sobol`` (a randomly shifted Sobol set: each draw still
            exactly standard normal, the K draws of a row covering the Gaussian evenly).
        shape: the Gaussian models' samples as their Gaussians' own (``gaussian``), or
            the mean's motion turned and stretched by angle and speed spreads read off
            its Gaussian at the horizon (``polar``), with one angle and one speed spread
            per scene window (``polar-window``).
        mean: the Gaussian models' samples drawn around the joint selection's choice
            (``selected``) or the network's own mean (``network``).
        seed: seed of the draws (with each batch's first window, so an evaluation is
            reproducible batch by batch).
        joint_samples: the test-time joint selection: draw this many joint samples of
            each window (the model's own samples where it has them, else coherent
            samples of its Gaussians) and predict the one with the best likelihood less
            ``joint_collision_weight`` per colliding agent, the mean included (0: no
            selection; S-GAN, whose samples are equally likely, takes any positive value
            as "select the least colliding of its own samples").
        joint_collision_weight: the cost of one colliding agent, against a joint
            sample's log-density (nats).
        joint_spread: the joint candidates' standard normal draws are scaled by this.
        refine_steps: the test-time joint refinement: at most this many batched
            gradient steps that push the agents of a window whose futures (after any
            selection) collide apart, each in its own predicted covariance's metric,
            until none of them collides (:mod:`cftraj.models.components.refine`;
            0: none).
        refine_weight: the push per step, a factor on the covariance times the
            overlap's gradient.
        refine_after: seconds of the future left as predicted: an overlap that near is
            one the history already commits the agents to.
        refine_move: the most one step moves a point, metres (``refine_steps`` times it
            bounds how far a future is moved).
        refine_samples: the samples (for best-of-K metrics) refined too, each joint
            sample of a window (sample ``k`` of every agent) as one scene, in the
            metric of the Gaussians they are drawn from.
        refine_keep: a conflict scorer's file
            (:class:`~cftraj.models.components.conflicts.ConflictScorer`): the rows of a
            colliding pair of the means it judges a real conflict are left as
            predicted by the refinement, in the means and in every refined joint sample
            ("": none).  A scorer of the ``predicted+cv`` pairs also judges the pairs
            whose constant-velocity futures collide; the rows of those it keeps that
            the means do not bring together are predicted at constant velocity.
        refine_keep_at: the scorer's probability from which a conflict is kept.
    """

    samples: int = 0
    spread: float = 1.0
    coupling: Coupling = "agent"
    draws: Draws = "iid"
    shape: EvalShape = "gaussian"
    mean: EvalMean = "selected"
    seed: int = 0
    joint_samples: int = 0
    joint_collision_weight: float = 100.0
    joint_spread: float = 1.0
    refine_steps: int = 0
    refine_weight: float = 1.0
    refine_after: float = 0.0
    refine_move: float = 0.1
    refine_samples: bool = False
    refine_keep: str = ""
    refine_keep_at: float = 0.5

    def __post_init__(self) -> None:
        if not (0 <= self.samples <= MAX_SAMPLES and 0 <= self.joint_samples <= MAX_SAMPLES):
            raise ValueError(
                f"samples and joint_samples must be from 0 to {MAX_SAMPLES:,}, got "
                f"{self.samples}, {self.joint_samples}"
            )
        if not self.spread > 0:
            raise ValueError(f"spread must be > 0, got {self.spread}")
        if not self.joint_spread > 0 or not self.joint_collision_weight >= 0:
            raise ValueError("joint_spread must be > 0 and joint_collision_weight >= 0")
        if not 0 <= self.refine_steps <= 1_000 or not self.refine_weight > 0:
            raise ValueError("refine_steps must be from 0 to 1,000 and refine_weight > 0")
        if not self.refine_move > 0:
            raise ValueError(f"refine_move must be > 0 metres, got {self.refine_move}")
        if self.refine_samples and self.refine_steps == 0:
            raise ValueError("refine_samples needs refine_steps > 0 (the refinement's budget)")
        if self.refine_keep and self.refine_steps == 0:
            raise ValueError("refine_keep needs refine_steps > 0 (the refinement it spares)")
        if self.refine_keep and not Path(self.refine_keep).is_file():
            raise ValueError(f"refine_keep: no conflict scorer file {self.refine_keep}")
        if not 0 < self.refine_keep_at <= 1:
            raise ValueError(f"refine_keep_at must be in (0, 1], got {self.refine_keep_at}")
        if not self.refine_after >= 0:
            raise ValueError(f"refine_after must be >= 0 seconds, got {self.refine_after}")
        for name, choices in (
            ("coupling", COUPLINGS),
            ("draws", DRAWS),
            ("shape", EVAL_SHAPES),
            ("mean", EVAL_MEANS),
        ):
            if getattr(self, name) not in choices:
                raise ValueError(
                    f"{name} must be {' or '.join(choices)}, got {getattr(self, name)!r}"
                )


@dataclass(frozen=True)
class SamplingSupport:
    """What a kind of predictor reads of its :class:`SamplingConfig`.

    Attributes:
        options: the fields it reads; the others must keep its class's defaults.
        why: why it reads no others (for the error that refuses them).
        min_samples: the fewest samples it can draw (1 for the models that always
            sample: their point prediction is one of them).
    """

    options: frozenset[str] = field(default_factory=frozenset)
    why: str = "it draws no samples"
    min_samples: int = 0


class Sampled(Protocol):
    """A predictor as this module sees it."""

    name: str
    sampling: SamplingConfig
    sampling_support: SamplingSupport


#: The model-config keys of the sampling settings before they had a config of their own.
OLD_KEYS: dict[str, str] = {
    "eval_samples": "samples",
    "eval_spread": "spread",
    "eval_coupling": "coupling",
    "eval_draws": "draws",
    "eval_shape": "shape",
    "eval_mean": "mean",
    "eval_seed": "seed",
    "joint_seed": "seed",
    "joint_samples": "joint_samples",
    "joint_collision_weight": "joint_collision_weight",
    "joint_spread": "joint_spread",
}


def split_old_keys(model: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A model config of any age as ``(model config, sample settings)``: the sampling
    keys models once held (:data:`OLD_KEYS`, and S-GAN's ``joint_select``) move to the
    sample settings under their new names.  A model that held both ``eval_seed`` and
    ``joint_seed`` (the VAE) drew its samples with the first, which is kept."""
    rest: dict[str, Any] = {}
    sample: dict[str, Any] = {}
    for key, value in model.items():
        new = OLD_KEYS.get(key)
        if key == "joint_select":  # S-GAN's switch: on means "select among my samples"
            new, value = "joint_samples", int(value in (True, "true", "True", 1))
        if new is None:
            rest[key] = value
        elif not (key == "joint_seed" and "eval_seed" in model):
            sample[new] = value
    return rest, sample


def check(predictor: Sampled, sampling: SamplingConfig) -> None:
    """Refuse ``sampling`` for ``predictor`` where it sets what the predictor does not
    read, or fewer samples than it draws.

    Raises:
        ValueError: naming the setting, the predictor and why.
    """
    support = type(predictor).sampling_support
    defaults = type(predictor).sampling
    name = predictor.name or type(predictor).__name__
    unread = [
        f.name
        for f in dataclasses.fields(sampling)
        if f.name not in support.options and getattr(sampling, f.name) != getattr(defaults, f.name)
    ]
    if unread:
        settings = " and ".join(f"sample.{u}" for u in unread)
        raise ValueError(f"{settings} set for {name}, which does not read it: {support.why}")
    if sampling.samples < support.min_samples:
        raise ValueError(
            f"sample.samples must be at least {support.min_samples} for {name} (its point "
            f"prediction is one of its samples), got {sampling.samples}"
        )


def configure(predictor: Sampled, sampling: SamplingConfig) -> None:
    """Give ``predictor`` the sampling config ``sampling``, checked (:func:`check`)."""
    check(predictor, sampling)
    predictor.sampling = sampling


def update(predictor: Sampled, **changes: Any) -> SamplingConfig:
    """``dataclasses.replace`` of the predictor's sampling config with ``changes``,
    checked like a config, given to it and returned."""
    sampling = dataclasses.replace(predictor.sampling, **changes)
    configure(predictor, sampling)
    return sampling
