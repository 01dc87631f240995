"""Reading what a training run logged: its learning curves.

Lightning's CSV logger writes ``logs/version_N/metrics.csv`` under a run folder, one
version per attempt (a resumed run adds one).  Training rows carry ``step``,
``train_loss_step``, ``lr`` and ``time_s``; validation rows the ``val_*`` metrics and
``val_time_s`` (seconds of training so far).  The GAIL trainer logs one row per round in
the same form (``disc_acc``, ``collision_rate``, ``offroad_rate``... and ``val_ade``).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

from cftraj.errors import CftrajError

__all__ = ["Curves", "read_curves"]


@dataclass
class Curves:
    """One run's learning curves, each a list of ``(steps, seconds, value)`` sorted by
    steps: the optimiser steps done when the value was logged (Lightning's 0-based
    ``step`` column plus one), and the seconds of training by then.

    Attributes:
        train: metric name → points (``train_loss_step``, ``lr``, a GAIL round's
            ``disc_acc``...).
        val: metric name → points (``val_loss``, ``val_ade``...).
    """

    train: dict[str, list[tuple[int, float, float]]] = field(default_factory=dict)
    val: dict[str, list[tuple[int, float, float]]] = field(default_factory=dict)


def _num(text: str | None) -> float | None:
    if text is None or text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _metric_rows(path: Path) -> list[dict[str, str]]:
    """The rows of one ``metrics.csv``, or a :class:`CftrajError` naming the file when it
    is no CSV text (binary, not UTF-8)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return [{str(k): str(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    except (UnicodeDecodeError, csv.Error) as exc:
        raise CftrajError(
            f"{path}: not a metrics.csv cftraj wrote (not CSV text: {exc}); was the run "
            "folder's log replaced?"
        ) from None


def read_curves(run: str | Path) -> Curves:
    """The curves of run folder ``run``, its attempts joined (where two attempts logged
    the same step, the later one's value is kept: a resume repeats steps it lost)."""
    run = Path(run)
    files = sorted(
        (run / "logs").glob("version_*/metrics.csv"), key=lambda p: int(p.parent.name[8:])
    )
    if not files:
        raise CftrajError(f"{run}: no logs/version_*/metrics.csv (not a cftraj training run?)")
    train: dict[str, dict[int, tuple[float, float]]] = {}
    val: dict[str, dict[int, tuple[float, float]]] = {}
    for path in files:
        for row in _metric_rows(path):
            step = _num(row.get("step"))
            if step is None:
                continue
            t_train, t_val = _num(row.get("time_s")), _num(row.get("val_time_s"))
            for key, text in row.items():
                value = _num(text)
                if value is None or key in ("step", "epoch", "time_s", "val_time_s"):
                    continue
                done = int(step) + 1
                if key.startswith("val_"):
                    val.setdefault(key, {})[done] = (t_val or math.nan, value)
                else:  # train_loss_step, lr; the GAIL rounds' disc_acc, offroad_rate...
                    train.setdefault(key, {})[done] = (t_train or math.nan, value)

    def points(table: dict[str, dict[int, tuple[float, float]]]) -> dict:
        return {k: [(s, t, v) for s, (t, v) in sorted(d.items())] for k, d in table.items()}

    return Curves(train=points(train), val=points(val))
