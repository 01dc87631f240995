"""The base of every trained model, and saving its weights safely.

A learned model is an ``nn.Module`` built from a hyperparameter dataclass (``Config``)
and a :class:`ModelContext` (what it needs to know about the data).  It returns a
:class:`ModelOutput` from ``forward(batch)`` and its training losses from
``loss(batch, output)``; one Lightning module (:mod:`cftraj.train.module`) trains them
all.  Weights are saved as safetensors with a JSON sidecar, so loading never unpickles
(:func:`cftraj.models.registry.load_model` rebuilds a model by its registered name).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cftraj.config import to_dict
from cftraj.data.batch import SceneBatch
from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry, DatasetInfo
from cftraj.data.scene import Scene
from cftraj.data.windows import WindowSet, WindowSpec
from cftraj.io import atomic_path
from cftraj.losses.point import variety_loss
from cftraj.models.base import Prediction, Predictor, check_prediction
from cftraj.sampling import SamplingConfig, SamplingSupport

WEIGHTS_FILE = "model.safetensors"
META_FILE = "model.json"


@dataclass(frozen=True)
class ModelContext:
    """What a model must know about its data; saved with the weights.

    Attributes:
        window: the training windows' geometry (time step, history and future points).
        dataset: dataset registry name.
        grid: the dataset's neighbour grid (None: the model's own default).
        pos_scale: metres per network unit for this data (the dataset's
            ``pos_scale``; 1.0 in models saved before it existed, which is what they
            were trained with).
        collision: the dataset's collision geometry, for losses and selections that use
            the metric's geometry (None in models saved before it existed).
    """

    window: WindowSpec
    dataset: str = ""
    grid: GridSpec | None = None
    pos_scale: float = 1.0
    collision: CollisionGeometry | None = None

    @property
    def n_hist(self) -> int:
        """Observed points (the current one included)."""
        return self.window.n_hist

    @property
    def n_fut(self) -> int:
        """Predicted points."""
        return self.window.n_fut

    @property
    def dt(self) -> float:
        """Seconds per step."""
        return self.window.dt

    @classmethod
    def of(cls, info: DatasetInfo, windows: WindowSet) -> ModelContext:
        """The context of a model trained on ``windows`` of dataset ``info``."""
        return cls(windows.spec, info.name, info.grid, info.pos_scale, info.collision)


def context_fields(saved: Mapping[str, Any]) -> dict[str, Any]:
    """A ``model.json`` context in today's fields.  Files written before the context
    carried its objects hold ``n_hist``, ``n_fut`` and ``dt`` at the top and an empty
    mapping for a grid or geometry they did not have; they map to a ``window`` and to
    None.  Anything else is passed on for the config schema to check."""
    if not isinstance(saved, Mapping) or "window" in saved:
        return saved  # type: ignore[return-value]
    out = {k: v for k, v in saved.items() if k not in ("n_hist", "n_fut", "dt")}
    window = {k: saved[k] for k in ("dt", "n_hist", "n_fut") if k in saved}
    out["window"] = window
    for key in ("grid", "collision"):
        if key in out and out[key] == {}:
            out[key] = None
    return out


@dataclass
class ModelOutput:
    """What ``forward`` returns; positions absolute, metres.

    Attributes:
        mean: ``(N, F, 2)`` point prediction for every row (None for the teacher).
        gaussian: optional ``(N, F, 5)`` bivariate Gaussian per step.
        samples: optional ``(N, K, F, 2)``.
        aux: model-specific tensors for the losses (latents, mixtures...).
    """

    mean: Tensor | None = None
    gaussian: Tensor | None = None
    samples: Tensor | None = None
    aux: dict[str, Tensor] = field(default_factory=dict)


class LearnedModel(nn.Module):
    """Base class; subclasses set ``Config`` and implement ``forward`` and ``loss``."""

    Config: ClassVar[type]
    #: registry name, set by :func:`~cftraj.models.base.register_model`.
    name: ClassVar[str] = ""
    #: True for models trained with two optimizers in alternation (GANs); they also
    #: implement :class:`Adversarial`.
    adversarial: ClassVar[bool] = False
    #: The key of :meth:`loss` (or ``ade``/``fde``, the validation metrics of
    #: predictors) whose validation value picks the best checkpoint and stops training
    #: early (logged as ``val_<key>``).
    monitor: ClassVar[str] = "loss"
    #: The optional install this model needs (``pip install 'cftraj[EXTRA]'``) and the
    #: modules it provides, or None where the base install is enough.
    extra: ClassVar[str | None] = None
    extra_modules: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: Any, context: ModelContext) -> None:
        super().__init__()
        self.config = config
        self.context = context

    def forward(self, batch: SceneBatch) -> ModelOutput:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """Training losses; the key ``loss`` is minimised, the others are logged."""
        raise NotImplementedError  # pragma: no cover - abstract

    def optimizer_groups(self) -> list[dict[str, Any]]:
        """Parameter groups for the optimizer (default: all trainable parameters)."""
        return [{"params": [p for p in self.parameters() if p.requires_grad]}]


class LearnedPredictor(LearnedModel, Predictor):
    """A learned model that predicts trajectories (every one except the teacher)."""

    @classmethod
    def sampling_defaults(cls, config: Any) -> dict[str, Any]:
        """Sampling settings that follow the model's config where its sampling config
        does not set them (none; S-GAN's coupling follows its training noise)."""
        return {}

    def refine(self, batch: SceneBatch, out: ModelOutput) -> ModelOutput:
        """What :meth:`predict` makes of ``forward``'s output at prediction time (the
        output itself; a model may choose among its samples here).  Training and
        validation see ``forward``'s output."""
        return out

    @torch.no_grad()
    def predict(self, batch: SceneBatch | Scene) -> Prediction:
        """Predict every row of a batch, or every agent at the last frame of a Scene
        (history taken at this model's time step; see :mod:`cftraj.predict`).

        NaN/inf are refused at this boundary both ways: in the batch
        (:class:`~cftraj.errors.DataError`) and in the prediction
        (:class:`~cftraj.errors.CftrajError`), naming the window and row."""
        if isinstance(batch, Scene):
            from cftraj.data.batch import scene_batch

            batch = scene_batch(batch, self.context.window)
        batch.check_finite()
        was_training = self.training
        self.eval()
        try:
            out = self.refine(batch, self(batch))
        finally:
            self.train(was_training)
        assert out.mean is not None, f"{self.name} returned no mean prediction"
        prediction = Prediction(mean=out.mean, gaussian=out.gaussian, samples=out.samples)
        check_prediction(batch, prediction, self.name)
        return prediction


# -- saving and loading: safetensors + JSON, never pickle ---------------------------------


def save_model(
    model: LearnedModel, folder: str | Path, extra: dict[str, Any] | None = None
) -> Path:
    """Write ``model.safetensors`` and ``model.json`` into ``folder`` atomically."""
    from safetensors.torch import save_file

    folder = Path(folder)
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    meta = {
        "model": model.name,
        "config": to_dict(model.config),
        **({"sampling": to_dict(model.sampling)} if isinstance(model, Predictor) else {}),
        "context": to_dict(model.context),
        **(extra or {}),
    }
    with atomic_path(folder / WEIGHTS_FILE) as tmp:
        save_file(state, str(tmp))
    with atomic_path(folder / META_FILE) as tmp:
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
    return folder / WEIGHTS_FILE


class Adversarial(Protocol):
    """What :mod:`cftraj.train.adversarial` needs of a GAN: a sampler, its two losses,
    and which parameters are the generator's and which the discriminator's.  The
    config carries ``k``, ``d_steps``, ``g_steps``, ``l2_weight``, ``adv_weight``,
    ``g_clip`` and ``d_lr_scale`` and the augmentation fields.  :class:`AdversarialPredictor`
    implements all but ``generate`` and the discriminator's scores."""

    config: Any
    discriminator: nn.Module

    def generator_parameters(self) -> Iterator[nn.Parameter]: ...

    def generate(self, batch: SceneBatch, k: int, generator: Any = None) -> Tensor:
        """``(N, k, F, 2)`` sampled futures, absolute metres."""
        ...

    def discriminator_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor: ...

    def generator_adv_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor: ...


def check_adversarial_config(config: Any) -> None:
    """Refuse an :class:`Adversarial` model's config whose sample, step or loss fields
    (the ones the protocol names) are out of range."""
    c = config
    if c.k < 1 or c.d_steps < 0 or c.g_steps < 1:
        raise ValueError("k must be >= 1, d_steps >= 0, g_steps >= 1")
    if min(c.l2_weight, c.adv_weight, c.g_clip, c.d_lr_scale) < 0:
        raise ValueError("loss weights, g_clip and d_lr_scale must be >= 0")


class AdversarialPredictor(LearnedPredictor):
    """What the GAN baselines share around :class:`Adversarial`: the generator's
    parameters (all but ``discriminator``'s), sampling in ``forward``, the variety loss
    and the discriminator's two BCE losses.

    A subclass implements ``generate`` and ``_scores(batch, future)``, the
    discriminator's logits of the tracks whose future is ``future`` ``(N, F, 2)``.  Its
    config carries the protocol's fields plus ``real_label``.  In training ``forward``
    draws ``k`` samples per row; in eval mode the sampling config's ``samples``, the
    noise from a generator seeded by its ``seed`` and the batch's first window
    (reproducible evaluation); ``mean`` is sample 0.
    """

    adversarial = True
    discriminator: nn.Module
    sampling = SamplingConfig(samples=20)
    sampling_support = SamplingSupport(
        frozenset({"samples", "seed"}),
        "it draws its noise from its own prior, one sample as its point prediction",
        min_samples=1,
    )

    def generator_parameters(self) -> Iterator[nn.Parameter]:
        return (p for n, p in self.named_parameters() if not n.startswith("discriminator."))

    def generate(
        self, batch: SceneBatch, k: int, generator: torch.Generator | None = None
    ) -> Tensor:  # pragma: no cover - abstract
        """``(N, k, F, 2)`` sampled futures, absolute metres."""
        raise NotImplementedError

    def _scores(self, batch: SceneBatch, future: Tensor) -> Tensor:  # pragma: no cover
        """Discriminator logits of the tracks with ``future`` ``(N, F, 2)``."""
        raise NotImplementedError

    def forward(self, batch: SceneBatch) -> ModelOutput:
        if self.training:
            samples = self.generate(batch, self.config.k)
        else:
            gen = torch.Generator(device=batch.hist.device)
            first = int(batch.window_index[0]) if batch.num_windows else 0
            gen.manual_seed(self.sampling.seed * 1_000_003 + first)
            samples = self.generate(batch, self.sampling.samples, gen)
        return ModelOutput(mean=samples[:, 0], samples=samples)

    def loss(self, batch: SceneBatch, out: ModelOutput) -> dict[str, Tensor]:
        """The variety loss of ``out.samples`` (the L2 error of the best sample;
        validation monitors it)."""
        assert out.samples is not None
        variety = variety_loss(out.samples, batch.fut, batch.fut_valid)
        return {"loss": variety, "variety": variety.detach()}

    def discriminator_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor:
        """BCE of real tracks (target ``real_label``) and generated ones (target 0)."""
        real = self._scores(batch, batch.fut)
        fake = self._scores(batch, fake_future)
        return F.binary_cross_entropy_with_logits(
            real, torch.full_like(real, self.config.real_label)
        ) + F.binary_cross_entropy_with_logits(fake, torch.zeros_like(fake))

    def generator_adv_loss(self, batch: SceneBatch, fake_future: Tensor) -> Tensor:
        """BCE of generated tracks against the target 1 (fool the discriminator)."""
        fake = self._scores(batch, fake_future)
        return F.binary_cross_entropy_with_logits(fake, torch.ones_like(fake))
