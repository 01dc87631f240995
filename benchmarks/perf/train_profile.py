"""Where a packaged training run's time goes, phase by phase, from start to finish.

    python benchmarks/perf/train_profile.py --data-dir DATA --out DIR \
        [--models cs-lstm] [--threads 1] [--teacher RUN] [--table-out FILE.json]

For each of ``--models`` it runs the command that trained the packaged weights (their
``provenance.json``: the same settings, budget and stopping rule) on ``DATA`` (the
default dataset, ``cftraj simulate --out DATA``) into ``DIR/MODEL`` with
``cftraj train ... --profile`` (:mod:`cftraj.train.profile`), then prints each phase's
wall time, its share of the run and its milliseconds per optimiser step.  A model whose
``DIR/MODEL/profile.json`` is there is not trained again.  CF-LSTM's command reads a
teacher: ``--teacher RUN`` (its packaged teacher's run folder, or one trained with the
teacher's packaged command).

The shares are the point; the seconds depend on the CPU and on what else runs on it,
which the script prints (CPU and load average, before and after).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from cftraj.bench.tables import Table
from cftraj.bench.timing import cpu_model
from cftraj.bench.training import packaged_train_argv, run_train
from cftraj.bench.unseen import publish
from cftraj.train.profile import PHASES


def profiled(args: argparse.Namespace, model: str) -> dict:
    """``DIR/MODEL/profile.json``, the packaged command run with ``--profile`` first
    where it is not there."""
    run = args.out / model
    if not (run / "profile.json").is_file():
        argv = packaged_train_argv(model, args.data_dir, run, args.teacher)
        if run_train([*argv, "--profile"], args.threads).wait() != 0:
            sys.exit(f"{model}: its training failed")
    return json.loads((run / "profile.json").read_text())


def table(reports: dict[str, dict], cpu: str) -> Table:
    """Phase by phase: seconds, share of the run and milliseconds per step, per model."""
    columns = ["phase"]
    for model in reports:
        columns += [f"{model} (s)", "share", "ms / step"]
    rows = []
    for phase in (*PHASES, "whole run"):
        row = [phase if phase != "whole run" else "**whole run**"]
        for rep in reports.values():
            s = rep["wall_s"] if phase == "whole run" else rep["phases_s"][phase]
            row += [f"{s:,.1f}", f"{100 * s / rep['wall_s']:.1f} %",
                    f"{1000 * s / rep['steps']:.1f}"]  # fmt: skip
        rows.append(tuple(row))
    counts = ["steps, validations"]
    for rep in reports.values():
        counts += [f"{rep['steps']:,}, {rep['validations']}", "", ""]
    rows.append(tuple(counts))
    return Table(
        columns=tuple(columns),
        align="l" + "rrr" * len(reports),
        rows=tuple(rows),
        about=f"the packaged training commands profiled on {cpu}",
        command="python benchmarks/perf/train_profile.py --data-dir DATA --out DIR --models "
        + ",".join(reports),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, required=True, help="the default dataset's folder")
    ap.add_argument("--out", type=Path, required=True, help="where the runs go")
    ap.add_argument("--models", default="cs-lstm")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--teacher", type=Path, default=None, help="a teacher run (cf-lstm)")
    ap.add_argument("--table-out", type=Path, default=None)
    args = ap.parse_args()
    cpu = cpu_model()
    print(f"CPU: {cpu}; load average before: {os.getloadavg()[0]:.2f}", flush=True)
    reports = {m: profiled(args, m) for m in args.models.split(",")}
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    publish(table(reports, cpu), args.table_out)


if __name__ == "__main__":
    main()
