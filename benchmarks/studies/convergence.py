"""The convergence study: every learned model trained until its validation metric plateaus.

    python benchmarks/studies/convergence.py --data-dir /tmp/synthetic --out /tmp/convergence \
        [--models teacher,cf-lstm,...] [--jobs 2] [--max-steps 40000] [--val-every-steps 250]

Each model is trained with its packaged configuration on the dataset's training split,
validated every ``--val-every-steps`` optimiser steps, and stopped by the ``last-third``
rule: once the monitored validation metric has improved by less than 1 % over the last
third of the validations so far (``--max-steps`` is only a ceiling).  CF-LSTM is trained
against the teacher in ``OUT/teacher`` (trained here, or a link to one already trained),
except with ``--set cf-lstm:model.matching=none``, which uses none.  Runs go through
``cftraj train`` in subprocesses, ``--jobs`` at a time with one torch thread each, and
resume where they stopped.

Writes ``summary.json`` and ``summary.md`` (per model: the step of its best validation
value, the step where the rule stopped it, training seconds and windows seen to the best
step, the best value) and ``curves.png`` (``cftraj plot curves`` of every run).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from cftraj.config import parse_overrides
from cftraj.errors import CftrajError
from cftraj.io import atomic_path, folder_lock, write_json_atomic
from cftraj.train.config import parse_duration
from cftraj.train.logs import read_curves
from cftraj.train.schedule import last_third_improvement

#: The teacher first: CF-LSTM trains against it.
MODELS = ("teacher", "cf-lstm", "v-lstm", "s-lstm", "cs-lstm", "s-gan", "vae")


def train_command(args: argparse.Namespace, model: str) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "cftraj",
        "--threads",
        str(args.threads),
        "train",
        model,
        "--dataset",
        args.dataset,
        "--data-dir",
        str(args.data_dir),
        "--out",
        str(args.out / model),
        "--max-steps",
        str(args.max_steps),
        "--val-every-steps",
        str(args.val_every_steps),
        "--max-epochs",
        "100000",
        "--patience",
        str(args.patience),
        "--seed",
        str(args.seed),
        "--set",
        "train.stop=last-third",
        "--set",
        f"train.stop_rel={args.rel}",
    ]
    overrides = [o for name, _, o in (s.partition(":") for s in args.set) if name == model]
    # CF-LSTM trains against the teacher, unless its matching is off (the claim's ablation),
    # read as cftraj train reads the overrides.
    matching = parse_overrides(overrides).get("model", {}).get("matching")
    if model == "cf-lstm" and matching != "none":
        cmd += ["--teacher", str(args.out / "teacher")]
    for override in overrides:
        cmd += ["--set", override]
    return cmd


def run_one(args: argparse.Namespace, model: str) -> float:
    """Train one model (a finished run returns at once); the seconds it took."""
    t0 = time.perf_counter()
    log = args.out / f"{model}.log"
    with open(log, "a") as fh:
        proc = subprocess.run(
            train_command(args, model),
            stdout=fh,
            stderr=subprocess.STDOUT,
            env={**os.environ, "OMP_NUM_THREADS": str(args.threads)},
        )
    if proc.returncode != 0:
        raise SystemExit(f"{model}: cftraj train failed (exit {proc.returncode}); see {log}")
    return time.perf_counter() - t0


def summarise(args: argparse.Namespace, models: list[str]) -> list[dict]:
    rows = []
    for model in models:
        run = args.out / model
        meta = json.loads((run / "run.json").read_text())
        cfg = meta["config"]["train"]
        monitor = meta["monitor"]
        curve = read_curves(run).val.get(monitor, [])
        best = min(curve, key=lambda p: p[2]) if curve else (None, None, None)
        last = curve[-1] if curve else (None, None, None)
        improvement = last_third_improvement([p[2] for p in curve])
        max_time = cfg.get("max_time")
        rows.append(
            {
                "model": model,
                "monitor": monitor,
                "best_value": best[2],
                "best_step": best[0],
                "seconds_to_best": best[1],
                "windows_to_best": None if best[0] is None else best[0] * cfg["batch_size"],
                "stop_step": last[0],
                "seconds_to_stop": last[1],
                "validations": len(curve),
                "batch_size": cfg["batch_size"],
                "last_third_improvement": improvement,
                "plateau": improvement is not None and improvement < args.rel,
                "time_budget_s": None if not max_time else parse_duration(max_time),
            }
        )
    return rows


def markdown(rows: list[dict]) -> str:
    head = (
        "| model | monitor | best | best at step | s to best | windows to best | "
        "stopped at step | s to stop | last third | plateau | time budget (s) |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|"
    )
    lines = [head]
    for r in rows:
        imp = r["last_third_improvement"]
        imp_text = "–" if imp is None else f"{100 * imp:.1f} %"
        budget = "–" if r["time_budget_s"] is None else f"{r['time_budget_s']:.0f}"
        lines.append(
            f"| {r['model']} | {r['monitor']} | {r['best_value']:.4f} | {r['best_step']} | "
            f"{r['seconds_to_best']:.0f} | {r['windows_to_best']:,} | "
            f"{r['stop_step']} | {r['seconds_to_stop']:.0f} | {imp_text} | "
            f"{'yes' if r['plateau'] else 'no'} | {budget} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", required=True, type=Path)
    ap.add_argument("--dataset", default="synthetic")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=40_000, help="a ceiling, not the budget")
    ap.add_argument("--val-every-steps", type=int, default=250)
    ap.add_argument("--patience", type=int, default=1000, help="validations (the rule stops first)")
    ap.add_argument("--rel", type=float, default=0.01, help="the rule's relative improvement")
    ap.add_argument(
        "--set", action="append", default=[], help="MODEL:KEY=VALUE, e.g. cs-lstm:train.lr=1e-3"
    )
    ap.add_argument("--summary-only", action="store_true", help="summarise finished runs")
    args = ap.parse_args()
    try:
        with folder_lock(args.out, "a convergence study"):
            study(args)
    except CftrajError as e:
        sys.exit(f"error: {e}")


def study(args: argparse.Namespace) -> None:
    """Train (or resume) the runs and write the summaries and the figure."""
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    t0 = time.perf_counter()
    if not args.summary_only:
        first = [m for m in models if m == "teacher"]
        rest = [m for m in models if m != "teacher"]
        with ThreadPoolExecutor(args.jobs) as pool:
            # The teacher runs beside the first others; CF-LSTM waits for it.
            teacher = pool.submit(run_one, args, first[0]) if first else None
            jobs = {m: pool.submit(run_one, args, m) for m in rest if m != "cf-lstm"}
            if "cf-lstm" in rest:
                if teacher is not None:
                    teacher.result()
                jobs["cf-lstm"] = pool.submit(run_one, args, "cf-lstm")
            for m, job in jobs.items():
                print(f"{m}: {job.result():.0f} s", flush=True)
    rows = summarise(args, models)
    write_json_atomic(
        args.out / "summary.json",
        {"command": " ".join(sys.argv), "wall_s": round(time.perf_counter() - t0), "runs": rows},
    )
    with atomic_path(args.out / "summary.md") as tmp:
        tmp.write_text(markdown(rows))
    # The trajectory models on one figure, by validation ADE (the teacher logs none).
    drawn = [m for m in models if "val_ade" in read_curves(args.out / m).val]
    if drawn:
        subprocess.run(
            [sys.executable, "-m", "cftraj", "plot", "curves"]
            + [str(args.out / m) for m in drawn]
            + ["--out", str(args.out / "curves.png"), "--labels", ",".join(drawn)],
            check=True,
        )
    print(markdown(rows))


if __name__ == "__main__":
    main()
