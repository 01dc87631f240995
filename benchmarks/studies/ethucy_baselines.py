"""Train and evaluate every learned baseline on the five ETH/UCY leave-one-out scenes.

    python benchmarks/studies/ethucy_baselines.py --out runs/ethucy [--models s-gan cs-lstm]
        [--scenes eth hotel] [--max-epochs 8] [--limit-train-batches 1.0]
        [--jobs 2] [--threads 1] [--set model.k=20 ...] [--teacher-steps 2500]

Each (model, scene) is one ``cftraj train MODEL --dataset ethucy --split SCENE`` run in
``OUT/MODEL/SCENE`` with the packaged defaults (``cftraj/configs/MODEL.yaml``), budget
flags on top, then ``cftraj evaluate --checkpoint`` on that scene's test set.  CF-LSTM
first gets its teacher, trained on the same split in ``OUT/teacher/SCENE`` with the
teacher's packaged defaults (``--teacher-steps`` its step budget; the ``--set`` and
epoch flags are the students' only).  The five
scenes' metrics are averaged per model (the ETH/UCY convention) next to constant
velocity's, and written to ``OUT/summary.json`` and ``OUT/summary.md``, with each run's
validation ADE at the checkpoint it kept (``val ADE``: the number model selection sees).

Runs are independent processes (``--jobs`` at a time, ``--threads`` intra-op threads
each: on a small shared machine one thread per process is much faster than several).
Everything resumes: a finished run or evaluation is not redone, an unfinished training
run continues from its last checkpoint.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from cftraj.data.registry import get_dataset
from cftraj.errors import CftrajError
from cftraj.io import atomic_path, folder_lock, write_json_atomic
from cftraj.results import average_results

MODELS = ("s-gan", "cs-lstm", "s-lstm", "v-lstm", "vae", "cf-lstm")


def _run(cmd: list[str], log: Path, threads: int) -> tuple[int, float]:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    with open(log, "a") as fh:
        fh.write("$ " + " ".join(cmd) + "\n")
        fh.flush()
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env).returncode
    return rc, time.perf_counter() - t0


def train_teacher(scene: str, args: argparse.Namespace) -> tuple[Path, float]:
    """The teacher of ``scene``'s split (trained once, then reused) and its seconds."""
    run = args.out / "teacher" / scene
    run.mkdir(parents=True, exist_ok=True)
    if (run / "model.safetensors").is_file():
        return run, 0.0
    cmd = [sys.executable, "-m", "cftraj.cli", "train", "teacher", "--dataset", "ethucy",
           "--data-dir", str(args.data_dir), "--split", scene, "--out", str(run),
           "--seed", str(args.seed), "--max-steps", str(args.teacher_steps)]  # fmt: skip
    rc, seconds = _run(cmd, run / "bench.log", args.threads)
    if rc != 0:
        raise RuntimeError(f"teacher for {scene}: exit {rc}, see {run / 'bench.log'}")
    return run, seconds


def train_and_evaluate(model: str, scene: str, args: argparse.Namespace) -> dict:
    run = args.out / model / scene
    run.mkdir(parents=True, exist_ok=True)
    # Beside the run folder: evaluate refuses to write into the folder it reads.
    result = args.out / model / f"{scene}.eval.json"
    if not result.is_file() and (run / "eval.json").is_file():  # a layout of before
        result = run / "eval.json"
    log = run / "bench.log"
    timing = {"train_s": 0.0, "eval_s": 0.0}
    # A finished training run (its weights exported, run.json written) is kept.
    finished = run / "run.json"
    trained = (run / "model.safetensors").is_file() and finished.is_file()
    if trained:
        seconds = json.loads(finished.read_text()).get("train_seconds", 0.0)
        timing = {**timing, "train_s": seconds}
        if (run / "timing.json").is_file():
            timing = json.loads((run / "timing.json").read_text())
    if not result.is_file():
        if not trained:
            cmd = [sys.executable, "-m", "cftraj.cli", "train", model, "--dataset", "ethucy",
                   "--data-dir", str(args.data_dir), "--split", scene, "--out", str(run),
                   "--seed", str(args.seed)]  # fmt: skip
            if model == "cf-lstm":
                try:
                    teacher, timing["teacher_s"] = train_teacher(scene, args)
                except RuntimeError as err:
                    return {"model": model, "scene": scene, "error": str(err)}
                cmd += ["--teacher", str(teacher)]
            if args.max_epochs is not None:
                cmd += ["--max-epochs", str(args.max_epochs)]
            if args.limit_train_batches is not None:
                cmd += ["--set", f"train.limit_train_batches={args.limit_train_batches}"]
            for item in args.set:
                cmd += ["--set", item]
            rc, timing["train_s"] = _run(cmd, log, args.threads)
            if rc != 0:
                return {"model": model, "scene": scene, "error": f"train exit {rc}, see {log}"}
            write_json_atomic(run / "timing.json", timing)
        cmd = [sys.executable, "-m", "cftraj.cli", "evaluate", "--checkpoint", str(run),
               "--dataset", "ethucy", "--data-dir", str(args.data_dir), "--split", scene,
               "--out", str(result)]  # fmt: skip
        rc, timing["eval_s"] = _run(cmd, log, args.threads)
        if rc != 0:
            return {"model": model, "scene": scene, "error": f"evaluate exit {rc}, see {log}"}
        write_json_atomic(run / "timing.json", timing)
    entry = json.loads(result.read_text())
    if isinstance(entry, list):  # cftraj evaluate writes one entry per split
        entry = next(e for e in entry if e["split"] == scene)
    timing_file = run / "timing.json"
    entry["timing"] = json.loads(timing_file.read_text()) if timing_file.is_file() else timing
    if finished.is_file():
        meta = json.loads(finished.read_text())
        entry["epochs"] = meta.get("epochs")
        entry["val_ade"] = kept_val_ade(run, meta.get("monitor", "val_loss"))
    return entry


def kept_val_ade(run: Path, monitor: str) -> float | None:
    """The validation ADE of the epoch whose checkpoint the run kept (the lowest
    ``monitor``), from its logs (every attempt's, for a resumed run)."""
    rows = []
    for path in sorted((run / "logs").glob("version_*/metrics.csv")):
        with open(path) as fh:
            rows += [r for r in csv.DictReader(fh) if r.get(monitor) and r.get("val_ade")]
    return float(min(rows, key=lambda r: float(r[monitor]))["val_ade"]) if rows else None


def cv_results(args: argparse.Namespace) -> list[dict]:
    out = args.out / "cv.json"
    if not out.is_file():
        cmd = [sys.executable, "-m", "cftraj.cli", "evaluate", "--model", "cv"]
        cmd += ["--dataset", "ethucy", "--data-dir", str(args.data_dir), "--split", "all"]
        cmd += ["--out", str(out)]
        _run(cmd, args.out / "cv.log", args.threads)
    return json.loads(out.read_text())


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def summarise(entries: dict[str, list[dict]], cv: list[dict], scenes: list[str]) -> str:
    lines = [
        "| model | scene | epochs | val ADE | ADE | FDE | minADE@K | minFDE@K | "
        "joint minADE@K | joint minFDE@K | K | coll. pred-pred % | "
        "coll. best-of-K pred-pred % | coll. samples pred-pred % | train min |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = [("cv", [e for e in cv if e["split"] in scenes or e["split"] == "average"])]
    rows += list(entries.items())
    for model, items in rows:
        for e in items:
            m = e["metrics"]
            best = m.get("collision_rate_best_of_k", {}).get("pred_pred")
            drawn = m.get("collision_rate_samples", {}).get("pred_pred")
            coll = m["collision_rate"]["pred_pred"]
            train_min = e.get("timing", {}).get("train_s")
            lines.append(
                f"| {model} | {e['split']} | {e.get('epochs', '-')} | {_fmt(e.get('val_ade'))} | "
                f"{_fmt(m['ade'])} | "
                f"{_fmt(m['fde'])} | {_fmt(m.get('min_ade'))} | {_fmt(m.get('min_fde'))} | "
                f"{_fmt(m.get('joint_min_ade'))} | {_fmt(m.get('joint_min_fde'))} | "
                f"{m.get('k', '-')} | {_fmt(None if coll is None else 100 * coll)} | "
                f"{_fmt(None if best is None else 100 * best)} | "
                f"{_fmt(None if drawn is None else 100 * drawn)} | "
                f"{'-' if train_min is None else f'{train_min / 60:.1f}'} |"
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    scenes = get_dataset("ethucy").splits
    ap.add_argument("--scenes", nargs="+", default=list(scenes), choices=scenes)
    ap.add_argument("--max-epochs", type=int, default=None, help="override every model's")
    ap.add_argument("--limit-train-batches", type=float, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--teacher-steps", type=int, default=2500, help="CF-LSTM's teachers' step budget"
    )
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time")
    ap.add_argument("--threads", type=int, default=1, help="intra-op threads per run")
    args = ap.parse_args()
    try:
        with folder_lock(args.out, "an ETH/UCY benchmark"):
            run_all(args, scenes)
    except CftrajError as e:
        sys.exit(f"error: {e}")


def run_all(args: argparse.Namespace, scenes: tuple[str, ...]) -> None:
    """Train and evaluate every model on every scene, then write the summaries."""
    jobs = [(m, s) for m in args.models for s in args.scenes]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        done = list(pool.map(lambda ms: train_and_evaluate(*ms, args), jobs))
    wall = time.perf_counter() - t0
    cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
    errors = [d for d in done if "error" in d]
    for e in errors:
        print(f"{e['model']}/{e['scene']}: {e['error']}", file=sys.stderr)
    entries: dict[str, list[dict]] = {}
    for d in done:
        if "error" not in d:
            entries.setdefault(d["model"], []).append(d)
    for items in entries.values():
        if len(items) == len(args.scenes) == len(scenes):
            avg = average_results(items)
            avg["timing"] = {"train_s": sum(e["timing"]["train_s"] for e in items)}
            vals = [e.get("val_ade") for e in items]
            avg["val_ade"] = None if None in vals else sum(vals) / len(vals)
            items.append(avg)
    cv = cv_results(args)
    table = summarise(entries, cv, args.scenes)
    with atomic_path(args.out / "summary.md") as tmp:
        tmp.write_text(table)
    summary = {"models": entries, "cv": cv, "wall_s": wall,
               "cpu_s": cpu.ru_utime + cpu.ru_stime, "argv": sys.argv}  # fmt: skip
    write_json_atomic(args.out / "summary.json", summary)
    print(table)
    print(f"wall {wall / 60:.1f} min, CPU (this call's processes) {summary['cpu_s'] / 60:.1f} min")
    sys.exit(1 if errors else 0)


if __name__ == "__main__":
    main()
