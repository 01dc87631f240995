"""A training run's folder: what it holds, whether it is finished, and whether a new
command describes the run it holds.

A run folder holds::

    config.yaml          the effective configuration (defaults + file + --set overrides):
                         model, dataset, split, data_dir, teacher, model_config, sample,
                         train
    run.json             versions, seed, data fingerprint, best validation loss
    checkpoints/         the trainer's checkpoints (to resume, and the best)
    logs/version_N/      metrics.csv: losses and validation metrics (one folder per attempt)
    model.safetensors    the best weights, with model.json: what `evaluate` loads

``model.safetensors`` is written last, so its presence means the run finished.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml

from cftraj.errors import CftrajError
from cftraj.io import atomic_path
from cftraj.models.learned import WEIGHTS_FILE
from cftraj.sampling import split_old_keys

__all__ = [
    "CONFIG_FILE",
    "RESUMABLE_BUDGET",
    "RUN_DIR_BYTES",
    "as_today",
    "check_same_run",
    "is_finished",
    "read_run",
    "resolved",
    "saved_config",
    "write_config",
]

CONFIG_FILE = "config.yaml"

#: Disk estimate of one run folder (best and last checkpoints with optimizer state,
#: exported weights, logs) for the packaged model sizes, with a margin.
RUN_DIR_BYTES = 50_000_000

#: Settings a resumed run may change: its budget (a run can be given more time or steps,
#: or cut short), its stopping rule and the metric that selects its checkpoint.  The
#: cosine schedule follows the new step budget from the resume on (a run resumed with a
#: budget a little past its step anneals its learning rate over the rest); a new
#: metric's best and stopping rule start from the resume.  ``cosine_steps`` fixes the
#: cosine's length instead: a run resumed past it with the same value keeps the schedule
#: it had and trains on at the final rate.
RESUMABLE_BUDGET = (
    "max_epochs",
    "max_steps",
    "cosine_steps",
    "max_time",
    "patience",
    "stop",
    "stop_rel",
    "monitor",
)


def resolved(path: str | Path) -> str:
    """``path`` as saved in a run config: absolute, ``~`` expanded, links resolved."""
    return str(Path(path).expanduser().resolve())


def is_finished(out: Path) -> bool:
    """Whether the run in ``out`` finished (its weights are written last)."""
    return (out / WEIGHTS_FILE).is_file()


def write_config(out: Path, run_cfg: dict[str, Any]) -> None:
    """``config.yaml``, written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / CONFIG_FILE) as tmp:
        tmp.write_text(yaml.safe_dump(run_cfg, sort_keys=False))


def saved_config(out: Path) -> Any:
    """The run config ``out`` holds, as today's (None: none saved): its paths resolved
    (folders written before paths were saved resolved hold them as typed, relative to
    where training ran), its sample settings in ``sample`` (those written before it
    held them in ``model_config``)."""
    path = out / CONFIG_FILE
    if not path.is_file():
        return None
    return as_today(yaml.safe_load(path.read_text()))


def as_today(saved: Any) -> Any:
    """A saved run config in today's form (see :func:`saved_config`)."""
    if not isinstance(saved, dict):
        return saved
    out = dict(saved)
    if isinstance(out.get("model_config"), dict) and "sample" not in out:
        model, sample = split_old_keys(out["model_config"])
        out.update(model_config=model, sample=sample)
    for key in ("data_dir", "teacher"):
        if isinstance(out.get(key), str):
            out[key] = resolved(out[key])
    return out


def check_same_run(
    out: Path, saved: Any, run_cfg: dict[str, Any], *, resuming: bool = True
) -> None:
    """Refuse ``run_cfg`` for ``out`` where it holds a different run's settings; a
    budget may differ (and is reported when ``resuming``)."""

    def without_budget(cfg: Any) -> Any:
        if not isinstance(cfg, dict) or not isinstance(cfg.get("train"), dict):
            return cfg
        train = {k: v for k, v in cfg["train"].items() if k not in RESUMABLE_BUDGET}
        return {**cfg, "train": train}

    if without_budget(saved) != without_budget(run_cfg):
        differ = [
            k
            for k in ("model", "dataset", "split", "data_dir", "teacher", "model_config", "sample")
            if not isinstance(saved, dict) or saved.get(k) != run_cfg.get(k)
        ] or ["train"]
        held = saved.get("model") if isinstance(saved, dict) else None
        raise CftrajError(
            f"{out} holds a different run ({held or 'unknown'} model; its config.yaml "
            f"differs in {', '.join(differ)}); use a new --out or delete the folder"
        )
    changed = [k for k in RESUMABLE_BUDGET if saved["train"].get(k) != run_cfg["train"].get(k)]
    if changed and resuming:
        text = ", ".join(
            f"{k} {saved['train'].get(k)} -> {run_cfg['train'].get(k)}" for k in changed
        )
        print(f"{out}: resuming with a new budget ({text})")


def read_run(out: str | Path) -> dict[str, Any]:
    """``run.json`` of a finished run."""
    path = Path(out) / "run.json"
    if not path.is_file():
        raise CftrajError(f"{out}: no run.json (training not finished?)")
    return json.loads(path.read_text())
