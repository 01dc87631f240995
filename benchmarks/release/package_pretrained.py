"""Package trained runs as the models shipped with cftraj (``src/cftraj/pretrained/``).

    python benchmarks/release/package_pretrained.py --runs /tmp/convergence \
        --data-dir /tmp/synthetic [--models teacher,cf-lstm,...] [--check-clips 40] [--check-seed 7]

For every model, copies the run's exported ``model.safetensors`` and ``model.json``
into ``src/cftraj/pretrained/<model>/`` and writes its ``provenance.json``: the command
that trained it (from the run's ``config.yaml``), the SHA-256 of the training data's
manifest and the run's data fingerprint, its steps and training seconds, and the
metrics it scores on a small dataset anyone can simulate again (``cftraj simulate
--clips N --seed S``, evaluated on every split of its test part).  ``manifest.json``
records each file's SHA-256, which the loader checks (:mod:`cftraj.models.pretrained`).
The test suite simulates the same small dataset and checks that every packaged model
reproduces its recorded metrics.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits
from cftraj.io import write_json_atomic
from cftraj.models import is_trainable, load_model, load_predictor
from cftraj.models.pretrained import MANIFEST

ROOT = Path(__file__).resolve().parents[2] / "src" / "cftraj" / "pretrained"
MODELS = (
    "teacher",
    "cf-lstm",
    "v-lstm",
    "s-lstm",
    "cs-lstm",
    "s-gan",
    "vae",
    "mfp",
    "matf-gan",
    "cvgmm-vim",
    "gail-gru",
    "ps-gail",
)
FILES = ("model.safetensors", "model.json", "provenance.json")


def train_command(run: Path) -> str:
    """The ``cftraj train`` command line that reproduces the run (its effective config)."""
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    parts = ["cftraj", "train", cfg["model"], "--dataset", cfg["dataset"]]
    parts += ["--data-dir", "DATA", "--split", cfg["split"], "--out", "RUN"]
    if cfg.get("teacher"):
        parts += ["--teacher", "TEACHER_RUN"]
    for section, values in (("model", cfg["model_config"]), ("train", cfg["train"])):
        for key, value in values.items():
            parts += ["--set", f"{section}.{key}={json.dumps(value)}"]
    return " ".join(parts)


def check_metrics(model: str, folder: Path, data_dir: Path) -> list[dict]:
    """The packaged model's metrics on every split of the small check dataset."""
    if not is_trainable(model) or model == "teacher":
        return []
    info = get_dataset("synthetic")
    predictor = load_predictor(folder)
    return evaluate_splits(predictor, info, data_dir, list(info.splits))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", required=True, type=Path, help="folder of run folders, one per model")
    ap.add_argument("--data-dir", required=True, type=Path, help="the data they were trained on")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--check-clips", type=int, default=40)
    ap.add_argument("--check-seed", type=int, default=7)
    args = ap.parse_args()
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    manifest_sha = hashlib.sha256((args.data_dir / "manifest.json").read_bytes()).hexdigest()
    with tempfile.TemporaryDirectory() as tmp:
        check = Path(tmp) / "check"
        subprocess.run(
            [sys.executable, "-m", "cftraj", "simulate", "--out", str(check), "--clips",
             str(args.check_clips), "--seed", str(args.check_seed), "--workers", "2"],
            check=True, capture_output=True,
        )  # fmt: skip
        check_sha = hashlib.sha256((check / "manifest.json").read_bytes()).hexdigest()
        entries = {}
        for model in models:
            run = args.runs / model
            meta = json.loads((run / "run.json").read_text())
            load_model(run)  # refuse a broken run before copying it
            folder = ROOT / model
            folder.mkdir(parents=True, exist_ok=True)
            for name in ("model.safetensors", "model.json"):
                shutil.copyfile(run / name, folder / name)
            provenance = {
                "model": model,
                "command": train_command(run),
                "data": {
                    "simulate": "cftraj simulate --out DATA (the default dataset, seed 0)",
                    "manifest_sha256": manifest_sha,
                    "windows_fingerprint": meta["data_fingerprint"],
                },
                # A run resumed with a new budget or monitor logged one version per
                # start; the command above is its final configuration.
                "starts": len(list((run / "logs").glob("version_*"))),
                "steps": meta["steps"],
                "best_step": meta.get("best_step"),
                "train_seconds": meta.get("train_seconds"),
                "monitor": meta["monitor"],
                "best_val": meta["best_val_loss"],
                "versions": meta["versions"],
                "check": {
                    "simulate": f"cftraj simulate --clips {args.check_clips} --seed "
                    f"{args.check_seed}",
                    "manifest_sha256": check_sha,
                    "entries": check_metrics(model, folder, check),
                },
            }
            write_json_atomic(folder / "provenance.json", provenance)
            entries[model] = {
                "sha256": {
                    name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in FILES
                }
            }
            size = sum((folder / n).stat().st_size for n in FILES)
            print(f"{model}: {size / 1e6:.2f} MB, {meta['steps']} steps", flush=True)
    # Packaging some models keeps the others' entries (their files are untouched).
    manifest = ROOT / MANIFEST
    kept = json.loads(manifest.read_text())["models"] if manifest.is_file() else {}
    entries = {**kept, **entries}
    write_json_atomic(manifest, {"format": "cftraj-pretrained", "version": 1, "models": entries})
    total = sum(p.stat().st_size for p in ROOT.rglob("*") if p.is_file())
    print(
        f"packaged {len(models)} models ({len(entries)} in the manifest), "
        f"{total / 1e6:.2f} MB in {ROOT}"
    )


if __name__ == "__main__":
    main()
