"""Time to a trained model: the packaged training command against new defaults, side by
side on the same data and CPU, each to its stopping rule.

    python benchmarks/perf/time_to_model.py --model cs-lstm --data-dir DATA --out DIR \
        [--set KEY=VALUE ...] [--threads 1] [--teacher RUN] [--table-out FILE.json]
        [--max-steps N]

* **packaged command**: the command that trained the packaged weights (their
  ``provenance.json``), on ``DATA`` (the default dataset, ``cftraj simulate --out DATA``)
  into ``DIR/MODEL-packaged-command``;
* **new defaults**: ``cftraj train MODEL --dataset synthetic --data-dir DATA --split all``
  with the package's defaults (``cftraj/configs/MODEL.yaml``) and each ``--set``, into
  ``DIR/MODEL-new-defaults``.

Both start at once, ``--threads`` each (on a 2-core machine, one core each: the same
load for both), and each is timed from its process's start to its end.  Then both, and
the packaged weights themselves, are evaluated on the test part of ``DATA``; the table
gives each one's steps, wall time, ADE (the mean of the four scenarios') and RMSE at
5 s (their average), and each ratio to the packaged command's or weights'.  A run whose
``DIR/.../wall.json`` is there is not trained again; evaluations are kept in
``DIR/cache.json``.  ``--max-steps`` caps both runs' budgets (a quick check of the
script, not a measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from cftraj.bench.tables import Table
from cftraj.bench.timing import cpu_model
from cftraj.bench.training import packaged_train_argv, run_train
from cftraj.bench.unseen import SPLITS, EvaluationCache, publish
from cftraj.io import write_json_atomic
from cftraj.models import get_predictor, load_predictor


def train_both(args: argparse.Namespace, runs: dict[str, list[str]]) -> dict[str, float]:
    """Each run's wall seconds, the runs without ``wall.json`` trained at once."""
    todo = {
        name: argv for name, argv in runs.items() if not (args.out / name / "wall.json").is_file()
    }
    running = {
        name: (time.perf_counter(), run_train(argv, args.threads)) for name, argv in todo.items()
    }
    while running:  # each timed to its own end, whichever ends first
        time.sleep(1.0)
        for name, (t0, proc) in list(running.items()):
            if proc.poll() is None:
                continue
            if proc.returncode != 0:
                raise SystemExit(f"{name}: its training failed (rc {proc.returncode})")
            write_json_atomic(args.out / name / "wall.json", {"wall_s": time.perf_counter() - t0})
            del running[name]
    return {
        name: json.loads((args.out / name / "wall.json").read_text())["wall_s"] for name in runs
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="cs-lstm")
    ap.add_argument("--data-dir", type=Path, required=True, help="the default dataset's folder")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting of the new defaults beyond the package's")  # fmt: skip
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--teacher", type=Path, default=None, help="a teacher run (cf-lstm)")
    ap.add_argument("--table-out", type=Path, default=None)
    ap.add_argument("--max-steps", type=int, default=None, help="cap both budgets (a check)")
    args = ap.parse_args()
    cpu = cpu_model()
    print(f"CPU: {cpu}; load average before: {os.getloadavg()[0]:.2f}", flush=True)
    m = args.model
    old, new = f"{m}-packaged-command", f"{m}-new-defaults"
    teacher = ["--teacher", str(args.teacher)] if args.teacher is not None else []
    runs = {
        old: packaged_train_argv(m, args.data_dir, args.out / old, args.teacher),
        new: [
            m,
            "--dataset",
            "synthetic",
            "--data-dir",
            str(args.data_dir),
            "--split",
            "all",
            "--out",
            str(args.out / new),
            *teacher,
            *(a for kv in args.set for a in ("--set", kv)),
        ],  # fmt: skip
    }
    if args.max_steps is not None:
        runs = {name: [*argv, "--max-steps", str(args.max_steps)] for name, argv in runs.items()}
    walls = train_both(args, runs)
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    cache = EvaluationCache(args.out / "cache.json")
    got = {"packaged weights": cache.metrics(get_predictor(m, pretrained=True), args.data_dir)}
    for name in runs:
        got[name] = cache.metrics(load_predictor(args.out / name), args.data_dir)

    def ade(r: dict) -> float:
        return sum(r["ade"][s] for s in SPLITS) / len(SPLITS)

    ref = got["packaged weights"]
    rows = []
    for name, r in got.items():
        if name in runs:
            info = json.loads((args.out / name / "run.json").read_text())
            steps = f"{info['steps']:,} (best {info['best_step']:,})"
            wall = f"{walls[name]:,.0f}"
            ratio = f"{walls[name] / walls[old]:.2f}×"
        else:
            steps, wall, ratio = "", "", ""
        rows.append((name.removeprefix(f"{m}-").replace("-", " "), steps, wall, ratio,
                     f"{ade(r):.3f}", f"{ade(r) / ade(ref):.3f}",
                     f"{r['rmse5']:.3f}", f"{r['rmse5'] / ref['rmse5']:.3f}"))  # fmt: skip
    sets = " ".join(f"--set {kv}" for kv in args.set)
    table = Table(
        columns=(
            "training",
            "steps",
            "wall (s)",
            "÷ packaged command",
            "test ADE (m)",
            "÷ packaged weights",
            "RMSE 5 s (m)",
            "÷ packaged weights",
        ),  # fmt: skip
        align="lrrrrrrr",
        rows=tuple(rows),
        about=f"{m} on the default dataset's test part, both trained at once with "
        f"{args.threads} thread(s) each on {cpu}",
        command=f"python benchmarks/perf/time_to_model.py --model {m} --data-dir DATA --out DIR"
        + (f" {sets}" if sets else ""),
    )
    publish(table, args.table_out)


if __name__ == "__main__":
    main()
