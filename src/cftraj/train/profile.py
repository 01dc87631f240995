"""Where a training run's time goes: Lightning's hook timings grouped into phases.

``cftraj train ... --profile`` runs Lightning's ``SimpleProfiler`` beside the run and
writes ``profile.json`` into the run folder: the wall time of each phase of
:data:`PHASES`, which add up to the run's wall time, the step and validation counts,
and every profiled action's calls and seconds.  :func:`phases` does the grouping, on
the profiler's ``recorded_durations`` (an action's name to its durations).

The phases:

* **setup**: from the trainer's start to the fit's (reading the data, cutting windows,
  building the model and Lightning's trainer);
* **data**: drawing training and validation batches from their loaders and moving
  them to the device;
* **forward** and **backward**: the training step's forward pass (its loss and its
  logging calls included) and its backward pass;
* **optimiser**: the optimiser's step, gradient clipping, zeroing the gradients and the
  learning-rate schedule's step;
* **weight average**: the weight-averaging callback (its update after each step and its
  swaps around each validation);
* **validation**: the validation steps and their hooks;
* **checkpointing**: the checkpoint callbacks (writing ``best.ckpt`` and ``last.ckpt``);
* **loop and hooks**: the rest of the fit, what Lightning's loop does between the
  timed actions and the other callbacks;
* **export**: from the fit's end to the run's (``run.json``, ``model.safetensors``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

__all__ = ["PHASES", "phases", "profile_report"]

PHASES = (
    "setup",
    "data",
    "forward",
    "backward",
    "optimiser",
    "weight average",
    "validation",
    "checkpointing",
    "loop and hooks",
    "export",
)

# (phase, pattern) in order: an action goes to the first phase whose pattern it matches.
# Actions that run inside another timed action are left out (``save_checkpoint`` runs
# inside the checkpoint callbacks, ``transfer_batch_to_device`` inside
# ``batch_to_device``), except the optimiser step's closure, subtracted below.
_RULES: tuple[tuple[str, re.Pattern[str]], ...] = tuple(
    (phase, re.compile(pattern))
    for phase, pattern in (
        ("data", r"^\[_TrainingEpochLoop\]\.train_dataloader_next$"),
        ("data", r"^\[_EvaluationLoop\]\.val_next$"),
        ("data", r"^\[Strategy\]\w+\.batch_to_device$"),
        ("forward", r"^\[Strategy\]\w+\.training_step$"),
        ("backward", r"^\[Strategy\]\w+\.backward$"),
        ("optimiser", r"^\[LightningModule\]\w+\.optimizer_step$"),
        ("optimiser", r"^\[LightningModule\]\w+\.optimizer_zero_grad$"),
        ("optimiser", r"^\[LightningModule\]\w+\.lr_scheduler_step$"),
        ("weight average", r"^\[Callback\]WeightAveraging\."),
        ("checkpointing", r"^\[Callback\]ModelCheckpoint"),
        ("validation", r"^\[Strategy\]\w+\.validation_step$"),
        ("validation", r"^\[(Callback\]\w+|LightningModule\]\w+|Strategy\]\w+)"
         r"(\{.*\})?\.on_validation_"),
    )
)  # fmt: skip


def _seconds(durations: Sequence[float]) -> float:
    return math.fsum(durations)


def phases(
    durations: Mapping[str, Sequence[float]], *, setup_s: float, fit_s: float, export_s: float
) -> dict[str, float]:
    """Seconds per phase of :data:`PHASES`: ``durations`` (Lightning's
    ``recorded_durations``) grouped by :data:`_RULES`, the fit's remainder as "loop and
    hooks", and the measured ``setup_s`` and ``export_s``; the values add up to
    ``setup_s + fit_s + export_s``.  The optimiser step's action times the training
    step and the backward pass too (they run in its closure), so they are taken out of
    the optimiser's share."""
    out = dict.fromkeys(PHASES, 0.0)
    for name, ds in durations.items():
        phase = next((p for p, rule in _RULES if rule.search(name)), None)
        if phase is not None:
            out[phase] += _seconds(ds)
    out["optimiser"] -= out["forward"] + out["backward"]
    timed = math.fsum(v for k, v in out.items() if k not in ("setup", "export"))
    out["loop and hooks"] = fit_s - timed
    out["setup"], out["export"] = setup_s, export_s
    return out


def profile_report(
    durations: Mapping[str, Sequence[float]],
    *,
    setup_s: float,
    fit_s: float,
    export_s: float,
    steps: int,
) -> dict[str, object]:
    """``profile.json``'s content: the run's wall time, its ``steps`` and its
    validations (the module's ``on_validation_start`` calls), the seconds of each phase
    and every action's calls and seconds."""
    validations = sum(
        len(ds) for name, ds in durations.items()
        if name.startswith("[LightningModule]") and name.endswith(".on_validation_start")
    )  # fmt: skip
    return {
        "wall_s": setup_s + fit_s + export_s,
        "steps": steps,
        "validations": validations,
        "phases_s": phases(durations, setup_s=setup_s, fit_s=fit_s, export_s=export_s),
        "actions": {
            name: {"calls": len(ds), "seconds": _seconds(ds)}
            for name, ds in sorted(durations.items(), key=lambda kv: -_seconds(kv[1]))
        },
    }
