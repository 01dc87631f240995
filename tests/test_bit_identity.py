"""Every model trains and evaluates to the same bits as the recorded reference.

A restructuring of the code must leave what it computes alone.  On a small fixed
dataset every trainable model is trained for a few optimiser steps from its packaged
defaults (``configs/<name>.yaml``), its weights hashed, and it is evaluated under each
sampling and selection setting the command line offers; the untrained predictors and
the packaged weights predict a fixed scene.  The digests and metrics must equal those
in ``tests/golden/models.json``, recorded by::

    python -m tests.test_bit_identity --record

The digests are only comparable on the CPU kernels they were recorded with (torch's
``get_cpu_capability``: AVX2, AVX512, ...); on other kernels the metrics are compared
to a relative 1e-3 instead, and the test says so.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch

GOLDEN = Path(__file__).parent / "golden" / "models.json"
#: A run folder written before the restructuring (a small CS-LSTM with sampling and joint
#: selection settings in its model config): it must load and evaluate unchanged.
OLD_RUN = Path(__file__).parent / "golden" / "old-run-cs-lstm"

#: A few steps of each model: enough for every loss term and the weight average to act.
TRAIN = {"max_steps": 4, "val_every_steps": 2, "batch_size": 8, "max_epochs": 2}
#: GAIL's rounds are rollouts in the driving environment: one round, small networks.
GAIL_SMALL = {
    "n_scenes": 4,
    "n_steps": 32,
    "demo_batch_size": 128,
    "ppo_batch_size": 128,
    "gru_dim": 16,
    "hidden_dim": 16,
    "disc_hidden": 32,
    "demo_windows": 40,
    "val_windows": 4,
    "eval_samples": 2,
}
#: Model settings beyond the packaged defaults: CS-LSTM samples its Gaussians, so that
#: the sampling settings below have samples to act on.
MODEL = {"cs-lstm": {"eval_samples": 2}}
#: Evaluation settings per model: (label, sampling keywords, selection keywords).
SETTINGS: dict[str, list[tuple[str, dict[str, Any], dict[str, Any]]]] = {
    "cs-lstm": [
        ("default", {}, {}),
        ("spread-window-sobol", {"spread": 0.5, "coupling": "window", "draws": "sobol"}, {}),
        ("polar", {"shape": "polar"}, {}),
        ("polar-window", {"shape": "polar-window", "coupling": "window"}, {}),
    ],
    "cf-lstm": [
        ("default", {}, {}),
        ("selection", {"mean": "network"}, {"spread": 0.5, "weight": 4.0}),
        ("polar", {"shape": "polar", "draws": "sobol"}, {}),
    ],
    "vae": [("default", {}, {}), ("spread-window", {"spread": 0.7, "coupling": "window"}, {})],
    "s-gan": [("default", {}, {}), ("window", {"coupling": "window"}, {})],
    "cv-sampled": [
        ("default", {}, {}),
        ("spread-window-sobol", {"spread": 0.5, "coupling": "window", "draws": "sobol"}, {}),
    ],
}


def digest(tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the tensors' names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().contiguous().cpu()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    return h.hexdigest()


def prediction_digest(pred: Any) -> str:
    parts = {k: getattr(pred, k) for k in ("mean", "gaussian", "samples")}
    return digest({k: v for k, v in parts.items() if v is not None})


def fixed_scene(dt: float) -> Any:
    """Twelve vehicles in three lanes, 60 frames ``dt`` apart, some changing speed."""
    from cftraj.data.scene import scene_from_table

    rng = np.random.default_rng(3)
    rows = []
    for a in range(12):
        lane, x, v = a % 3, a * 9.0 + rng.uniform(0, 4), rng.uniform(8, 14)
        acc = rng.uniform(-1, 1)
        for f in range(60):
            rows.append((f, a, x, 3.6 * lane + 0.02 * f * (a % 2), 4.5, 1.8))
            x, v = x + v * dt, max(0.0, v + acc * dt)
    table = pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y", "length", "width"])
    return scene_from_table(table, dt)


def _apply(predictor: Any, sampling: dict[str, Any], selection: dict[str, Any]) -> None:
    from cftraj.evaluate import set_sampling, set_selection

    set_sampling(predictor, **sampling)
    set_selection(predictor, **selection)


def _evaluate(name: str, load: Callable[[], Any], info: Any, data_dir: Path) -> dict[str, Any]:
    from cftraj.evaluate import evaluate_splits

    out = {}
    for label, sampling, selection in SETTINGS.get(name, [("default", {}, {})]):
        predictor = load()
        _apply(predictor, sampling, selection)
        entries = evaluate_splits(predictor, info, data_dir, info.splits[:1], samples=3)
        out[label] = entries[0]["metrics"]
    return out


def _trained(name: str, dataset: str, data_dir: Path, out: Path, teacher: Path | None) -> Path:
    from cftraj.train.run import train

    model: dict[str, Any] = dict(MODEL.get(name, {}))
    train_cfg: dict[str, Any] = dict(TRAIN)
    if name in ("gail-gru", "ps-gail"):
        model = {**GAIL_SMALL, "agents_per_scene": 1 if name == "gail-gru" else 2}
        train_cfg = {"max_steps": 1, "val_every_steps": 1}
    return train(
        name,
        dataset,
        data_dir,
        out,
        teacher=teacher,
        overrides={"train": train_cfg, "model": model},
        progress=False,
    )


def record(tmp: Path) -> dict[str, Any]:
    """Everything the test compares, computed by the code as it is."""
    from safetensors.torch import load_file

    from cftraj.data import registry
    from cftraj.data.registry import get_dataset
    from cftraj.models import available_models, create_predictor, load_predictor, model_class
    from cftraj.models.pretrained import available_pretrained
    from tests.conftest import TOY

    assert registry.DATASETS.get("toy") is TOY, "register the toy dataset first"
    weights: dict[str, str] = {}
    metrics: dict[str, Any] = {}
    runs: dict[str, Path] = {}
    # The project's own models (tests register stand-ins of their own).
    ours = [m for m in available_models() if model_class(m).__module__.startswith("cftraj.")]
    order = ["teacher", *[m for m in ours if m != "teacher"]]
    gail = [m for m in order if m in ("gail-gru", "ps-gail")]
    ngsim = _ngsim_dir(tmp) if gail and _has_rl() else None
    for name in order:
        if name in gail and ngsim is None:
            continue
        dataset, data_dir = ("ngsim", ngsim) if name in gail else ("toy", tmp)
        teacher = runs.get("teacher") if name == "cf-lstm" else None
        run = _trained(name, dataset, data_dir, tmp / name, teacher)  # type: ignore[arg-type]
        runs[name] = run
        weights[name] = digest(load_file(str(run / "model.safetensors")))
        if name != "teacher":
            metrics[name] = _evaluate(
                name, lambda r=run: load_predictor(r), get_dataset(dataset), data_dir
            )
    for name in ("cv", "cv-sampled"):
        metrics[name] = _evaluate(name, lambda n=name: create_predictor(n), TOY, tmp)
    packaged: dict[str, str] = {}
    for name in sorted(available_pretrained()):
        if name == "teacher":
            continue
        predictor = load_predictor(name, pretrained=True)
        packaged[name] = prediction_digest(predictor.predict(fixed_scene(predictor.context.dt)))
    metrics["old-run"] = _evaluate("cs-lstm", lambda: load_predictor(OLD_RUN), TOY, tmp)
    return {"weights": weights, "metrics": metrics, "packaged": packaged}


def _has_rl() -> bool:
    try:
        import imitation  # noqa: F401
        import sb3_contrib  # noqa: F401
    except ImportError:
        return False
    return True


def _ngsim_dir(tmp: Path) -> Path:
    from cftraj.data.ngsim import prepare_ngsim
    from tests.data.test_ngsim import random_period, write_txt

    rows = random_period(np.random.default_rng(5), 25, 320)
    write_txt(tmp / "ngsim-in" / "trajectories-0750am-0805am.txt", rows)
    prepare_ngsim([tmp / "ngsim-in"], tmp / "ngsim")
    return tmp / "ngsim"


def capability() -> str:
    return f"torch {torch.__version__.split('+')[0]} {torch.backends.cpu.get_cpu_capability()}"


def _numbers(tree: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _numbers(v, f"{path}/{k}")
    else:
        yield path, tree


def close(a: Any, b: Any, rel: float = 1e-3) -> list[str]:
    """The leaves of two result trees that differ (numbers by more than ``rel``)."""
    left, right = dict(_numbers(a)), dict(_numbers(b))
    wrong = [f"{k}: missing on one side" for k in sorted(set(left) ^ set(right))]
    for k in sorted(set(left) & set(right)):
        x, y = left[k], right[k]
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=rel, abs_tol=1e-9):
                wrong.append(f"{k}: {x} != {y}")
        elif x != y:
            wrong.append(f"{k}: {x!r} != {y!r}")
    return wrong


@pytest.mark.filterwarnings("ignore")
def test_every_model_trains_and_evaluates_to_the_recorded_bits(
    tmp_path: Path, toy_dataset: Any
) -> None:
    golden = json.loads(GOLDEN.read_text())
    now = record(tmp_path)
    reference = golden.get(capability())
    if reference is not None:
        if not _has_rl():
            for part in ("weights", "metrics"):
                for name in ("gail-gru", "ps-gail"):
                    reference[part].pop(name, None)
        assert now["weights"] == reference["weights"]
        assert now["packaged"] == reference["packaged"]
        wrong = close(now["metrics"], reference["metrics"], rel=0.0)
        assert not wrong, "\n".join(wrong[:20])
    else:
        # Other CPU kernels round differently: the same numbers to 1e-3, not the same bits.
        any_ref = next(iter(golden.values()))
        wrong = close(now["metrics"], any_ref["metrics"])
        assert not wrong, "\n".join(wrong[:20])
        pytest.skip(f"no digests recorded for {capability()}; metrics matched to 1e-3")


def main() -> None:
    import tempfile

    from cftraj.data import registry
    from tests.conftest import TOY

    if sys.argv[1:] != ["--record"]:
        raise SystemExit("usage: python -m tests.test_bit_identity --record")
    registry.DATASETS["toy"] = TOY
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        now = record(Path(tmp))
    golden = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    golden[capability()] = now
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(f"recorded {capability()} in {GOLDEN}")


if __name__ == "__main__":
    main()
