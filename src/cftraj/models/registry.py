"""Every model by name: building, loading and choosing predictors.

The model modules register their classes in :data:`cftraj.models.base.REGISTRY` (one
``@register_model`` line each); this module imports them all, so it is the layer above
every model and the one the trainer, the evaluation and the commands ask.  Adding a
model means one module and one import line below.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import torch

# Importing the model modules runs their @register_model lines.
import cftraj.models.baselines.cs_lstm
import cftraj.models.baselines.cvgmm
import cftraj.models.baselines.gail
import cftraj.models.baselines.matf
import cftraj.models.baselines.mfp
import cftraj.models.baselines.s_gan
import cftraj.models.baselines.s_lstm
import cftraj.models.baselines.vae
import cftraj.models.cf_lstm
import cftraj.models.cv
import cftraj.models.social
import cftraj.models.teacher.model  # noqa: F401
from cftraj.config import ConfigError, from_dict, to_dict
from cftraj.data.table import MAX_DT, MIN_DT
from cftraj.errors import CftrajError
from cftraj.models.base import REGISTRY, Predictor
from cftraj.models.learned import (
    META_FILE,
    WEIGHTS_FILE,
    LearnedModel,
    LearnedPredictor,
    ModelContext,
    context_fields,
)
from cftraj.models.pretrained import verify_pretrained
from cftraj.sampling import SamplingConfig, configure, split_old_keys

__all__ = [
    "available_models",
    "available_predictors",
    "build_model",
    "create_predictor",
    "get_predictor",
    "is_trainable",
    "load_model",
    "load_predictor",
    "missing_extra",
    "model_class",
]


def available_models() -> list[str]:
    """Names of the trainable models (``cftraj train NAME``)."""
    return sorted(n for n, cls in REGISTRY.items() if issubclass(cls, LearnedModel))


def available_predictors() -> list[str]:
    """Names of every model that predicts trajectories, trained or not."""
    return sorted(n for n, cls in REGISTRY.items() if issubclass(cls, Predictor))


def is_trainable(name: str) -> bool:
    """Whether ``name`` is a model that needs training (and so a run folder)."""
    cls = REGISTRY.get(name)
    return cls is not None and issubclass(cls, LearnedModel)


def model_class(name: str) -> type[LearnedModel]:
    """The class of trainable model ``name``."""
    if not is_trainable(name):
        raise CftrajError(
            f"unknown trainable model {name!r}; available: {', '.join(available_models())}"
        )
    return REGISTRY[name]


def missing_extra(name: str) -> str | None:
    """The optional install (``rl``...) that trainable model ``name`` needs and this
    environment lacks, or None when it can be built here."""
    if not is_trainable(name):
        return None
    cls = REGISTRY[name]
    if cls.extra and any(importlib.util.find_spec(m) is None for m in cls.extra_modules):
        return cls.extra
    return None


def build_model(
    name: str,
    config: Mapping[str, Any] | None,
    context: ModelContext,
    sampling: Mapping[str, Any] | None = None,
) -> LearnedModel:
    """Instantiate ``name`` from a (possibly partial) config dict and sample settings
    (:class:`~cftraj.sampling.SamplingConfig` fields over the model's defaults), both
    strictly checked.  A model config of the time before sampling had a config of its
    own holds its sample settings (``eval_samples``, ``joint_*``...): they map
    (:func:`~cftraj.sampling.split_old_keys`), the sample settings winning."""
    cls = model_class(name)
    model_cfg, old = split_old_keys(config or {})
    cfg = from_dict(cls.Config, model_cfg, where=f"model {name}")
    model = cls(cfg, context)
    given = {**old, **(sampling or {})}
    if not isinstance(model, Predictor):
        if given:
            raise ConfigError(f"sample {name}: {name} predicts no trajectories to sample")
        return model
    defaults = {**to_dict(cls.sampling), **model.sampling_defaults(cfg)}
    sample = from_dict(SamplingConfig, {**defaults, **given}, where=f"sample {name}")
    try:
        configure(model, sample)
    except ValueError as exc:
        raise ConfigError(f"sample {name}: {exc}") from None
    return model


def create_predictor(name: str, **kwargs: Any) -> Predictor:
    """Instantiate a predictor that needs no training (e.g. ``cv``)."""
    cls = REGISTRY.get(name)
    if cls is not None and issubclass(cls, LearnedModel):
        raise CftrajError(f"model {name!r} is trained: pass --checkpoint RUN_DIR")
    if cls is None or not issubclass(cls, Predictor):
        untrained = [n for n in available_predictors() if not is_trainable(n)]
        raise CftrajError(f"unknown model {name!r}; available: {', '.join(untrained)}")
    return cls(**kwargs)


def get_predictor(
    model: str | None = None, checkpoint: str | Path | None = None, pretrained: bool = False
) -> Predictor:
    """The predictor a command asks for: the trained one in run folder ``checkpoint``
    (whose model must be ``model`` if both are given), the packaged weights of ``model``
    (``pretrained``), or the registered ``model``."""
    if pretrained:
        if checkpoint is not None or model is None:
            raise CftrajError("--pretrained takes --model NAME and no --checkpoint")
        if model in REGISTRY and not is_trainable(model):
            return create_predictor(model)  # nothing trained to load (cv, cv-sampled)
        return load_predictor(model, pretrained=True)
    if checkpoint is not None:
        predictor = load_predictor(checkpoint)
        if model is not None and model != predictor.name:
            raise CftrajError(f"--model {model} but {checkpoint} holds a {predictor.name} model")
        return predictor
    if model is None:
        raise CftrajError("give --model NAME (and --checkpoint RUN_DIR for a trained model)")
    return create_predictor(model)


# -- loading: safetensors + JSON, never pickle --------------------------------------------


def _model_folder(path: str | Path) -> Path:
    path = Path(path)
    if path.is_dir():
        return path
    if path.name in (WEIGHTS_FILE, META_FILE):
        return path.parent
    if path.suffix == ".ckpt":
        raise CftrajError(
            f"{path}: pass the run folder (with {WEIGHTS_FILE} and {META_FILE}), "
            "not a Lightning .ckpt; .ckpt files are only used to resume training"
        )
    raise CftrajError(f"{path}: no such run folder or {WEIGHTS_FILE}")


#: The most steps a saved context may declare (history or future): a model.json that
#: asks for more is not one cftraj wrote.
MAX_CONTEXT_STEPS = 10_000


def _brief(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _read_context(saved: Any, where: str) -> ModelContext:
    """A saved context (either format, :func:`~cftraj.models.learned.context_fields`),
    checked for what a context saved by training always passes."""
    fields = context_fields(saved)
    window = fields.get("window") if isinstance(fields, dict) else None
    # The window's bounds first, so that a bad value is named rather than refused by
    # WindowSpec as a whole.
    for name in ("n_hist", "n_fut", "dt") if isinstance(window, dict) else ():
        value = window.get(name)
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            continue  # the schema names a value of the wrong type
        if name == "dt" and not MIN_DT <= value <= MAX_DT:
            raise CftrajError(
                f"{where}.window.dt: must be a positive number of seconds from {MIN_DT:g} to "
                f"{MAX_DT:g}, got {value}"
            )
        if name != "dt" and not 1 <= value <= MAX_CONTEXT_STEPS:
            raise CftrajError(
                f"{where}.window.{name}: must be 1 to {MAX_CONTEXT_STEPS} steps, got {value}"
            )
    context = from_dict(ModelContext, fields, where=where)
    if not (math.isfinite(context.pos_scale) and context.pos_scale > 0):
        raise CftrajError(f"{where}.pos_scale: must be a positive number, got {context.pos_scale}")
    return context


class ModelMeta(NamedTuple):
    """What a ``model.json`` describes, checked: the model's registry name, its config
    and sample settings (mappings, as :func:`build_model` takes them) and its context."""

    name: str
    config: dict[str, Any]
    context: ModelContext
    sampling: dict[str, Any]


def _json_object(path: Path) -> dict[str, Any]:
    """The JSON object in ``path``, or a :class:`CftrajError` naming what it is not."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CftrajError(
            f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); cftraj writes "
            "model.json as UTF-8 JSON"
        ) from None
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CftrajError(f"{path}: not a cftraj model description: {exc}") from None
    if not isinstance(meta, dict):
        raise CftrajError(
            f"{path}: not a cftraj model description: expected a JSON object, got "
            f"{type(meta).__name__}"
        )
    return meta


def _check_finite(obj: Any, where: str) -> None:
    """Refuse a config whose numbers a saved config never holds (not finite)."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, float) and not math.isfinite(value):
            raise CftrajError(f"{where}.{f.name}: must be a finite number, got {value}")


def read_model_meta(meta_path: Path) -> ModelMeta:
    """What a ``model.json`` describes, checked with the config schema training uses
    (:func:`cftraj.config.from_dict`) and the context's bounds.  A file written before
    sampling had a config of its own holds its sample settings in ``config``
    (:func:`~cftraj.sampling.split_old_keys`); one written since, in ``sampling``.

    Raises:
        CftrajError: naming the file and what is wrong (not UTF-8, not JSON, not an
            object, an unknown model, a bad config, sampling or context value).
    """
    meta = _json_object(meta_path)
    missing = [k for k in ("model", "config", "context") if k not in meta]
    if missing:
        raise CftrajError(f"{meta_path}: not a cftraj model description: no {', '.join(missing)}")
    name = meta["model"]
    if not isinstance(name, str) or not is_trainable(name):
        raise CftrajError(
            f"{meta_path}: unknown model {name!r}; available: {', '.join(available_models())}"
        )
    for key in ("config", "sampling"):
        if not isinstance(meta.get(key, {}), dict):
            raise CftrajError(
                f"{meta_path} {key}: expected a mapping of settings, got {_brief(meta[key])}"
            )
    context = _read_context(meta["context"], f"{meta_path} context")
    config, old = split_old_keys(meta["config"])
    sampling = {**old, **meta.get("sampling", {})}
    # The config is checked the way training checks it (unknown keys, types, ranges),
    # and for what a saved config never holds: a number that is not finite, a scale
    # that is not positive (the networks divide by it).
    cls = model_class(name)
    checked = from_dict(cls.Config, config, where=f"{meta_path} config")
    _check_finite(checked, f"{meta_path} config")
    scale = getattr(checked, "pos_scale", None)
    if scale is not None and not scale > 0:
        raise CftrajError(f"{meta_path} config.pos_scale: must be positive metres, got {scale}")
    if sampling:
        where = f"{meta_path} sampling"
        _check_finite(from_dict(SamplingConfig, sampling, where=where), where)
    return ModelMeta(name, config, context, sampling)


def _build_checked(meta: ModelMeta, where: Path) -> Any:
    try:
        return build_model(meta.name, meta.config, meta.context, meta.sampling)
    except CftrajError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, RuntimeError) as exc:
        raise CftrajError(f"{where}: the model it describes cannot be built: {exc}") from None


def load_model(
    path: str | Path, map_location: str | torch.device = "cpu", pretrained: bool = False
) -> LearnedModel:
    """Rebuild a model saved by :func:`~cftraj.models.learned.save_model` (run folder or
    its model.safetensors), or with ``pretrained`` the packaged model of that name, its
    files first checked against their recorded SHA-256 (:mod:`cftraj.models.pretrained`).

    ``model.json`` is checked like a training config, and the model it describes is
    first built on the meta device and compared with the tensor shapes in the weights'
    header, so a config that does not fit (or would allocate gigabytes) is refused before
    anything is allocated; weights holding NaN or inf are refused by name.
    """
    from safetensors import SafetensorError, safe_open
    from safetensors.torch import load_file

    folder = verify_pretrained(str(path)) if pretrained else _model_folder(path)
    meta_path, weights = folder / META_FILE, folder / WEIGHTS_FILE
    if not meta_path.is_file() or not weights.is_file():
        raise CftrajError(
            f"{folder}: no {WEIGHTS_FILE} and {META_FILE} here (is training finished?)"
        )
    meta = read_model_meta(meta_path)
    name = meta.name
    try:
        with safe_open(str(weights), framework="pt") as fh:
            shapes = {k: tuple(fh.get_slice(k).get_shape()) for k in fh.keys()}
    except (SafetensorError, OSError) as exc:
        raise CftrajError(f"{weights}: not a valid safetensors file: {exc}") from None
    with torch.device("meta"):
        skeleton = _build_checked(meta, meta_path)
    expected = {k: tuple(v.shape) for k, v in skeleton.state_dict().items()}
    missing = [k for k in expected if k not in shapes]
    unexpected = [k for k in shapes if k not in expected]
    wrong = [
        f"{k} {shapes[k]} (model: {expected[k]})"
        for k in expected
        if shapes.get(k, expected[k]) != expected[k]
    ]
    if missing or unexpected or wrong:
        raise CftrajError(
            f"{weights}: weights do not fit the {name!r} model {META_FILE} describes "
            f"(missing {missing[:3]}, unexpected {unexpected[:3]}, other shapes {wrong[:3]})"
        )
    parameters = {k for k, _ in skeleton.named_parameters()}
    del skeleton
    model = _build_checked(meta, meta_path)
    try:
        state = load_file(str(weights), device=str(map_location))
    except (SafetensorError, OSError) as exc:
        raise CftrajError(f"{weights}: not a valid safetensors file: {exc}") from None
    for key in sorted(parameters):
        if state[key].is_floating_point() and not bool(torch.isfinite(state[key]).all()):
            raise CftrajError(
                f"{weights}: weight {key!r} holds NaN or inf (saved from a diverged "
                "training?); retrain the model"
            )
    model.load_state_dict(state, strict=True)
    model.eval()
    return model


def load_predictor(
    path: str | Path, map_location: str | torch.device = "cpu", pretrained: bool = False
) -> LearnedPredictor:
    """A trained predictor from its run folder (``cftraj.load_predictor(path)``), or the
    packaged one of that name (``cftraj.load_predictor("cs-lstm", pretrained=True)``)."""
    model = load_model(path, map_location, pretrained)
    if not isinstance(model, LearnedPredictor):
        raise CftrajError(f"{path}: model {model.name!r} does not predict trajectories")
    return model
