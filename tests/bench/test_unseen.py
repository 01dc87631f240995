"""Ratios to constant velocity over unseen seeds, and the evaluation cache behind them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import cftraj.bench.unseen as unseen
from cftraj.bench.unseen import SPLITS, EvaluationCache, dataset_seeds, mean_std, ratio_cells
from cftraj.data.synthetic_format import FORMAT, FORMAT_VERSION
from cftraj.errors import DataError
from tests._benchmarks import load_benchmark


def _m(rmse5: float, ade: float, min_ade: float | None = None) -> dict:
    got = {"rmse5": rmse5, "ade": {s: ade * (i + 1) for i, s in enumerate(SPLITS)}}
    if min_ade is not None:
        got["min_ade"] = {s: min_ade for s in SPLITS}
    return got


def test_ratios_are_taken_per_dataset_then_averaged() -> None:
    cv = [_m(10.0, 1.0), _m(20.0, 2.0)]
    got = [_m(5.0, 0.5, 0.25), _m(15.0, 2.0, 1.0)]
    cells = ratio_cells(got, cv)
    assert cells[0] == mean_std([0.5, 0.75]) == "0.625 ± 0.177"
    assert cells[1:5] == (mean_std([0.5, 1.0]),) * 4  # every scenario scales alike here
    assert cells[5] == mean_std([0.5, 1.0])
    best = ratio_cells(got, cv, "min_ade")
    # minADE over CV's ADE of each scenario: the highway's CV ADE is 1 and 2.
    assert best[1] == mean_std([0.25, 0.5])
    assert best[5] == best[1]  # the worst scenario is the one with CV's smallest ADE
    assert mean_std([3.0]) == "3.000 ± 0.000"
    assert np.isclose(float(mean_std([1.0, 2.0, 3.0]).split(" ± ")[1]), 1.0)


def test_the_cache_keys_on_data_and_weights(tmp_path: Path, monkeypatch) -> None:
    calls = []

    def fake(predictor, info, data_dir, splits, part="test"):  # noqa: ANN001
        calls.append(predictor.name if part == "test" else f"{predictor.name}:{part}")
        metrics = {"ade": 1.0, "rmse": {"5.0": 2.0}}
        return [
            {"model": "lin", "dataset": "synthetic", "split": s, "n_trajectories": 3,
             "metrics": metrics}
            for s in splits
        ]  # fmt: skip

    monkeypatch.setattr(unseen, "evaluate_splits", fake)
    data = tmp_path / "syn"
    data.mkdir()
    (data / "manifest.json").write_text('{"seed": 5}')
    model = torch.nn.Linear(2, 2)
    model.name = "lin"
    cache = EvaluationCache(tmp_path / "cache.json")
    assert cache.metrics(model, data)["rmse5"] == 2.0
    assert EvaluationCache(tmp_path / "cache.json").metrics(model, data)["ade"]["local"] == 1.0
    assert calls == ["lin"]  # the second came from the file
    with torch.no_grad():
        model.weight.add_(1.0)
    cache.metrics(model, data)
    (data / "manifest.json").write_text('{"seed": 6}')
    cache.metrics(model, data)
    assert calls == ["lin"] * 3  # new weights, then new data: evaluated again
    cache.metrics(model, data, "val")
    cache.metrics(model, data, "val")
    assert calls == ["lin"] * 3 + ["lin:val"]  # the validation part is kept apart


def test_unseen_seeds_refuses_a_run_that_is_not_a_run_folder(tmp_path: Path, monkeypatch) -> None:
    script = load_benchmark("unseen_seeds")
    for bad in ("no-equals-sign", f"label={tmp_path}"):
        argv = ["unseen_seeds.py", "--seeds", "22", "--data-root", str(tmp_path), "--runs", bad]
        monkeypatch.setattr(sys, "argv", argv)
        with pytest.raises(SystemExit, match="expected LABEL=RUN_DIR"):
            script.main()


def test_dataset_seeds_read_each_folders_manifest(tmp_path) -> None:
    dirs = []
    for name, seed in (("a", 21), ("b", 3)):
        (tmp_path / name).mkdir()
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "seed": seed}
        (tmp_path / name / "manifest.json").write_text(json.dumps(manifest))
        dirs.append(tmp_path / name)
    assert dataset_seeds(dirs) == "21, 3"
    with pytest.raises(DataError, match="no manifest.json"):
        dataset_seeds([tmp_path])
