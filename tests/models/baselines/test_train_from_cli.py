"""MFP, MATF GAN and C-VGMM + VIM from the command line: ``cftraj train`` on the
synthetic benchmark's format and on prepared NGSIM data, and ``cftraj benchmark
--models``, with every metric in the entries."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cftraj.bench.runner import Benchmark, Budget
from cftraj.cli import main
from cftraj.data.ngsim import prepare_ngsim
from cftraj.data.registry import DatasetInfo
from cftraj.models import available_models
from tests.data.test_ngsim import random_period, write_txt

MODELS = [m for m in ("mfp", "matf-gan", "cvgmm-vim") if m in available_models()]

#: Small networks and a few steps: these tests check the plumbing, not the learning.
SMALL = {
    "mfp": ["model.encoder_dim=16", "model.decoder_dim=16", "model.att_dim=8"],
    "matf-gan": ["model.encoder_dim=16", "model.decoder_dim=16", "model.eval_samples=4"],
    "cvgmm-vim": [],
}


@pytest.fixture(scope="module")
def ngsim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ngsim")
    rows = random_period(np.random.default_rng(5), 25, 320)
    write_txt(root / "in" / "trajectories-0750am-0805am.txt", rows)
    prepare_ngsim([root / "in"], root / "out")
    return root / "out"


@pytest.fixture(scope="module")
def synthetic_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The session's tiny synthetic dataset, half its test clips relabelled ``val`` (it
    has none: training needs a validation part)."""
    from tests.sim._tiny import tiny_dataset

    root = tmp_path_factory.mktemp("synthetic") / "data"
    shutil.copytree(tiny_dataset(), root)
    manifest = json.loads((root / "manifest.json").read_text())
    test = [c for c in manifest["clips"] if c["part"] == "test"]
    for clip in test[: len(test) // 2]:
        clip["part"] = "val"
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def _train(model: str, dataset: str, data_dir: Path, out: Path) -> dict:
    sets = [x for s in SMALL[model] for x in ("--set", s)]
    args = ["--threads", "1", "train", model, "--dataset", dataset, "--data-dir", str(data_dir)]
    args += ["--out", str(out), "--max-steps", "4", "--val-every-steps", "2", *sets]
    args += ["--set", "train.batch_size=8"]
    assert main(args) == 0
    assert (out / "model.safetensors").is_file()
    return json.loads((out / "run.json").read_text())


@pytest.mark.parametrize("model", MODELS)
def test_trains_from_the_cli_on_ngsim(model: str, ngsim_dir: Path, tmp_path: Path) -> None:
    _train(model, "ngsim", ngsim_dir, tmp_path / "run")
    out = tmp_path / "eval.json"
    args = ["evaluate", "--checkpoint", str(tmp_path / "run"), "--dataset", "ngsim"]
    assert main([*args, "--data-dir", str(ngsim_dir), "--out", str(out)]) == 0
    metrics = json.loads(out.read_text())[0]["metrics"]
    assert {"rmse", "ade", "fde", "collision_rate", "min_ade", "joint_min_ade"} <= set(metrics)


@pytest.mark.parametrize("model", MODELS)
def test_trains_from_the_cli_on_synthetic(model: str, synthetic_dir: Path, tmp_path: Path) -> None:
    _train(model, "synthetic", synthetic_dir, tmp_path / "run")


def test_benchmark_runs_the_new_models(tmp_path: Path, toy_dataset: DatasetInfo) -> None:
    bench = Benchmark(
        dataset="toy",
        data_dir=tmp_path,
        out=tmp_path / "bm",
        models=MODELS,
        seeds=[0],
        ablations=(),
        budget=Budget(max_steps=3),
        log=lambda s: None,
    )
    entries = {e["variant"]: e["metrics"] for e in bench.run()}
    assert set(entries) == set(MODELS)
    for name, m in entries.items():
        assert {"ade", "fde", "rmse", "collision_rate"} <= set(m), name
        assert set(m["collision_rate"]) == {"pred_pred", "pred_gt", "gt"}
        # Every one of them samples: best-of-K per agent and joint.
        assert {"min_ade", "min_fde", "joint_min_ade", "joint_min_fde"} <= set(m), name
    assert "nll" in entries["mfp"] and "nll" not in entries["matf-gan"]
