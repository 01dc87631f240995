"""The flagship's test-time joint selection on ETH/UCY: its spread and collision weight
chosen on validation.

    python benchmarks/studies/ethucy_selection.py --runs /tmp/eth_cf --out /tmp/eth_selection \
        [--spreads 0.1 0.15 0.25] [--weights 0.5 1 2] [--model cf-lstm]

CF-LSTM's prediction is the joint sample of each window with the best likelihood less
``joint_collision_weight`` per colliding agent, among ``joint_samples`` candidates drawn
at ``joint_spread`` (docs/collisions.md, *Test-time joint selection*); the packaged
values (0.25, 2) were set on the synthetic benchmark.  For each pair of the grid, and
for no selection at all (the network's mean), the trained runs ``RUNS/MODEL/SCENE``
(``benchmarks/studies/ethucy_baselines.py``'s layout) are evaluated on the validation windows
of each split's training scenes, and constant velocity beside them.  The pair chosen
is the one with the fewest pred-pred collisions whose validation ADE is no worse than
constant velocity's (at no loss of accuracy); it, the packaged pair and no selection
are then evaluated on the test scenes.  Five-scene averages (the ETH/UCY convention)
go to ``OUT/selection.json`` and ``OUT/selection.md``.  Best-of-K samples are not drawn
(``eval_samples`` 0): the selection changes the point prediction only.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

from cftraj.bench.ethucy_runs import trained_predictor
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits, set_selection
from cftraj.io import atomic_path, write_json_atomic
from cftraj.results import average_results
from cftraj.sampling import update

#: ``None``: no selection (``joint_samples`` 0), the network's mean.
Setting = tuple[float, float] | None


def _evaluate(args: argparse.Namespace, setting: Setting | str, part: str) -> dict:
    info = get_dataset("ethucy")
    entries = []
    for scene in info.splits:
        predictor = trained_predictor("cv" if setting == "cv" else args.model, scene, [args.runs])
        if setting != "cv":
            update(predictor, samples=0)
            if setting is None:
                update(predictor, joint_samples=0)
            else:
                set_selection(predictor, *setting)
        entries += evaluate_splits(predictor, info, args.data_dir, [scene], part=part)
    return average_results(entries)["metrics"]


def _name(setting: Setting | str) -> str:
    if setting is None:
        return "no selection (the mean)"
    if setting == "cv":
        return "constant velocity"
    return f"spread {setting[0]:g}, weight {setting[1]:g}"


def _row(setting: Setting | str, part: str, m: dict) -> str:
    coll = m["collision_rate"]
    return (
        f"| {_name(setting)} | {part} | {m['ade']:.3f} / {m['fde']:.3f} | "
        f"{100 * coll['pred_pred']:.2f} | {100 * coll['pred_gt']:.2f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--runs", type=Path, required=True, help="an ethucy_baselines output")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", default="cf-lstm")
    ap.add_argument("--spreads", nargs="+", type=float, default=[0.1, 0.15, 0.25])
    ap.add_argument("--weights", nargs="+", type=float, default=[0.5, 1.0, 2.0])
    args = ap.parse_args()
    if any(not s > 0 for s in args.spreads) or any(w < 0 for w in args.weights):
        ap.error("spreads must be > 0 and weights >= 0")
    torch.set_num_threads(1)
    grid: list[Setting | str] = ["cv", None]
    grid += [(s, w) for s in args.spreads for w in args.weights]
    results, lines = [], []

    def run(setting: Setting | str, part: str) -> dict:
        t0 = time.perf_counter()
        m = _evaluate(args, setting, part)
        results.append({"setting": setting, "part": part, "metrics": m})
        lines.append(_row(setting, part, m))
        print(f"{lines[-1]}  ({time.perf_counter() - t0:.0f} s)", flush=True)
        return m

    val = {setting: run(setting, "val") for setting in grid}
    bound = val["cv"]["ade"]
    allowed = [s for s in grid[2:] if val[s]["ade"] <= bound]
    chosen = min(allowed, key=lambda s: val[s]["collision_rate"]["pred_pred"], default=None)
    packaged = (0.25, 2.0)
    for setting in dict.fromkeys(["cv", None, packaged, chosen]):  # chosen None: none qualifies
        run(setting, "test")
    header = (
        "| selection | part | ADE / FDE (m) | pred-pred % | pred-gt % |\n|---|---|---:|---:|---:|\n"
    )
    verdict = (
        f"\nChosen on validation (fewest pred-pred collisions at a validation ADE no worse "
        f"than constant velocity's {bound:.3f} m): "
        + (_name(chosen) if chosen is not None else "none of the grid qualifies")
        + ".\n"
    )
    write_json_atomic(
        args.out / "selection.json",
        {"command": " ".join(sys.argv), "chosen": chosen, "results": results},
    )
    with atomic_path(args.out / "selection.md") as tmp:
        tmp.write_text(header + "\n".join(lines) + "\n" + verdict)
    print(verdict)


if __name__ == "__main__":
    main()
