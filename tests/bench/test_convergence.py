"""benchmarks/studies/convergence.py: the ``cftraj train`` command it builds per model."""

from __future__ import annotations

import argparse
from pathlib import Path

from tests._benchmarks import load_benchmark

convergence = load_benchmark("convergence")


def _args(sets: list[str]) -> argparse.Namespace:
    return argparse.Namespace(
        threads=1,
        dataset="synthetic",
        data_dir=Path("/d"),
        out=Path("/o"),
        max_steps=100,
        val_every_steps=10,
        patience=5,
        seed=0,
        rel=0.01,
        set=sets,
    )


def test_cf_lstm_trains_against_the_studys_teacher():
    cmd = convergence.train_command(_args(["cf-lstm:train.lr=1e-3", "vae:model.x=1"]), "cf-lstm")
    assert cmd[cmd.index("--teacher") + 1] == str(Path("/o/teacher"))
    sets = [cmd[i + 1] for i, c in enumerate(cmd) if c == "--set"]
    assert "train.lr=1e-3" in sets and "model.x=1" not in sets


def test_matching_none_gets_no_teacher():
    # cftraj train refuses --teacher for matching none, so the ablation must not pass one.
    cmd = convergence.train_command(_args(["cf-lstm:model.matching=none"]), "cf-lstm")
    assert "--teacher" not in cmd
    assert cmd[cmd.index("model.matching=none") - 1] == "--set"
    # Spelt as the packaged provenance spells it (a quoted YAML string), likewise.
    quoted = convergence.train_command(_args(['cf-lstm:model.matching="none"']), "cf-lstm")
    assert "--teacher" not in quoted


def test_other_models_get_no_teacher():
    assert "--teacher" not in convergence.train_command(_args([]), "v-lstm")
