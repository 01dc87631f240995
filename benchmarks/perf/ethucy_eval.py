"""Time each stage of the CV evaluation on all five ETH/UCY scenes.

    python benchmarks/perf/ethucy_eval.py [--data-dir ../shared/data/ethucy] [--repeat 3]

Stages: reading and validating the files into Scenes, windowing (with neighbours),
prediction, and metrics (displacements and the three collision rates).  The import
of torch and the CLI start-up are reported separately; `time cftraj evaluate ...`
gives the end-to-end figure.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

t_import = time.perf_counter()
import torch  # noqa: E402

from cftraj.data import ethucy  # noqa: E402
from cftraj.data.registry import get_dataset  # noqa: E402
from cftraj.data.windows import windows_from_scenes  # noqa: E402
from cftraj.evaluate import Evaluator, iter_batches  # noqa: E402
from cftraj.models import create_predictor  # noqa: E402

t_import = time.perf_counter() - t_import


def run_once(data_dir: Path, batch_size: int) -> dict[str, float]:
    info = get_dataset("ethucy")
    cv = create_predictor("cv")
    times = dict.fromkeys(("load", "windows", "predict", "metrics"), 0.0)
    n_traj = 0
    for scene in info.splits:
        t0 = time.perf_counter()
        scenes = ethucy.load_split(data_dir, scene, "test")
        t1 = time.perf_counter()
        ws = windows_from_scenes(scenes, ethucy.SPEC)
        t2 = time.perf_counter()
        ev = Evaluator(ws.spec.n_fut, ws.spec.dt, info.horizons, info.collision)
        with torch.no_grad():
            for batch in iter_batches(ws, batch_size):
                t3 = time.perf_counter()
                pred = cv.predict(batch)
                t4 = time.perf_counter()
                ev.update(batch, pred)
                times["predict"] += t4 - t3
                times["metrics"] += time.perf_counter() - t4
        ev.compute()
        n_traj += ev.n_trajectories
        times["load"] += t1 - t0
        times["windows"] += t2 - t1
    times["n_trajectories"] = n_traj
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=128)
    args = ap.parse_args()
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, import {t_import:.2f} s")
    runs = [run_once(args.data_dir, args.batch_size) for _ in range(args.repeat)]
    print(f"{'stage':<10} {'best (s)':>9} {'mean (s)':>9}")
    for stage in ("load", "windows", "predict", "metrics"):
        vals = [r[stage] for r in runs]
        print(f"{stage:<10} {min(vals):9.3f} {sum(vals) / len(vals):9.3f}")
    total = [sum(r[s] for s in ("load", "windows", "predict", "metrics")) for r in runs]
    print(f"{'total':<10} {min(total):9.3f} {sum(total) / len(total):9.3f}")
    print(f"trajectories evaluated: {int(runs[0]['n_trajectories'])}")


if __name__ == "__main__":
    main()
