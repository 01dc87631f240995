"""The small-data protocol on real pedestrians: ETH/UCY with short training recordings.

    python benchmarks/studies/ethucy_small.py --data-dir path/to/ethucy --out /tmp/eth_small \
        [--fraction 0.25] [--models cs-lstm cf-lstm] [--jobs 2] [--threads 1] [--seed 0] \
        [--table-out FILE.json]

1. Writes ``OUT/data``: the ETH/UCY copy with every training and validation recording
   cut to its first ``--fraction`` of time, the test recordings whole
   (:func:`cftraj.data.small_data.slice_ethucy`), and prints each leave-one-out split's
   training windows and trajectories beside the full copy's.
2. Trains and evaluates ``--models`` on the five splits with the settings of the
   documented ETH/UCY runs (docs/ethucy.md: at most 2,000 steps, validation every 200,
   the last-third stopping rule; CF-LSTM's teacher 1,000 steps) through
   ``benchmarks/studies/ethucy_baselines.py`` into ``OUT/runs`` (resumable).
3. Prints, and writes with ``--table-out``, each model's ADE / FDE per test scene and on
   average beside constant velocity's, and the average ADE over constant velocity's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from cftraj.bench.tables import Table, write_table
from cftraj.data.registry import get_dataset
from cftraj.data.small_data import slice_ethucy

SCENES = ("eth", "hotel", "univ", "zara1", "zara2")
#: The documented ETH/UCY runs' budget flags (docs/ethucy.md).
BUDGET = ["--max-epochs", "100", "--set", "train.max_steps=2000", "--set",
          "train.val_every_steps=200", "--set", "train.stop=last-third",
          "--teacher-steps", "1000"]  # fmt: skip


def sizes(data_dir: Path) -> dict[str, tuple[int, int]]:
    """Per split, the training windows and trajectories."""
    info = get_dataset("ethucy")
    out = {}
    for scene in SCENES:
        ws = info.load(data_dir, scene, "train")
        out[scene] = (ws.num_windows, int(ws.focal.sum()))
    return out


def cell(metrics: dict) -> str:
    return f"{metrics['ade']:.3f} / {metrics['fde']:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--fraction", type=float, default=0.25)
    ap.add_argument("--models", nargs="+", default=["cs-lstm", "cf-lstm"])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--table-out", type=Path, default=None)
    args = ap.parse_args()
    data = args.out / "data"
    if not data.is_dir():
        slice_ethucy(args.data_dir, data, args.fraction)
    kept = json.loads((data / "slice.json").read_text())["fraction"]
    if kept != args.fraction:
        raise SystemExit(f"{data} holds a slice of {kept}, not {args.fraction}; use another --out")
    full, small = sizes(args.data_dir), sizes(data)
    for scene in SCENES:
        print(f"{scene}: training {small[scene][0]:,} windows, {small[scene][1]:,} trajectories"
              f" (full copy {full[scene][0]:,}, {full[scene][1]:,})")  # fmt: skip
    script = Path(__file__).with_name("ethucy_baselines.py")
    cmd = [sys.executable, str(script), "--data-dir", str(data), "--out", str(args.out / "runs"),
           "--models", *args.models, "--jobs", str(args.jobs), "--threads", str(args.threads),
           "--seed", str(args.seed), *BUDGET]  # fmt: skip
    print("$ " + " ".join(cmd[1:]), flush=True)
    if subprocess.run(cmd).returncode != 0:
        raise SystemExit(f"ethucy_baselines.py failed; its runs' logs are in {args.out / 'runs'}")
    summary = json.loads((args.out / "runs" / "summary.json").read_text())
    cv = {e["split"]: e["metrics"] for e in summary["cv"]}
    rows = [("cv", *(cell(cv[s]) for s in (*SCENES, "average")), "1.000")]
    for model in args.models:
        got = {e["split"]: e["metrics"] for e in summary["models"][model]}
        ratio = got["average"]["ade"] / cv["average"]["ade"]
        rows.append((model, *(cell(got[s]) for s in (*SCENES, "average")), f"{ratio:.3f}"))
    command = (
        f"python benchmarks/studies/ethucy_small.py --data-dir {args.data_dir} --out "
        f"{args.out} --fraction {args.fraction} --models {' '.join(args.models)} --seed {args.seed}"
    )
    counts = ", ".join(f"{s} {small[s][0]:,} windows / {small[s][1]:,} trajectories"
                       for s in SCENES)  # fmt: skip
    table = Table(
        columns=("model", *SCENES, "average", "average ADE ÷ CV"),
        align="l" + "r" * 7,
        rows=tuple(rows),
        about=f"ADE / FDE (m), trained on the first {args.fraction:g} of each training "
        f"recording ({counts}), seed {args.seed}",
        command=command,
    )
    print(table.markdown())
    print("$ " + command)
    if args.table_out is not None:
        write_table(args.table_out, table)


if __name__ == "__main__":
    main()
