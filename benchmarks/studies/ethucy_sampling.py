"""How the samples are drawn, on the five ETH/UCY leave-one-out scenes: best-of-K per
agent and joint, and the joint samples' collision rate, for each sampling design.

    python benchmarks/studies/ethucy_sampling.py --runs /tmp/eth_cf --out /tmp/eth_sampling \
        [--models cf-lstm cv-sampled s-gan] [--parts val test] [--samples 20] \
        [--designs window:sobol ...] [--spreads 0.8 1.0 ...] \
        [--shapes gaussian polar polar-window] [--means selected network] [--test-chosen]

A design is a coupling (``agent``: independent draws per agent; ``window``: a window's
agents share them), a draw (``iid`` or ``sobol``) and a spread (a factor on the draws:
``--sample-spread``; S-GAN takes none), and for the models that sample their predicted
Gaussians a shape (``gaussian``; ``polar``: the mean's motion turned and stretched;
``polar-window``: the same with one angle and speed spread per window) and the mean
drawn around (the joint selection's ``selected``, or the ``network``'s
own); see docs/baselines.md, *How the samples are drawn*.  Each model is evaluated
on each scene with each design it takes (S-GAN: the couplings only), on the
validation windows of the split's training scenes
(``val``, where a design is chosen) and on the test scene (``test``).  Trained models
come from ``RUNS/MODEL/SCENE`` (``benchmarks/studies/ethucy_baselines.py``'s layout; several
``--runs`` folders are searched in order); ``cv-sampled`` needs none.  The five scenes'
numbers are averaged (the ETH/UCY convention) and written to ``OUT/sampling.json`` and
``OUT/sampling.md``, which ends with each model's design chosen on ``val`` (the least
sum of per-agent and joint minADE) and its ``test`` numbers (``--test-chosen``: the
only design evaluated on ``test``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from cftraj.bench.ethucy_runs import trained_predictor
from cftraj.data.registry import get_dataset
from cftraj.evaluate import evaluate_splits, set_sampling
from cftraj.io import atomic_path, write_json_atomic
from cftraj.results import average_results
from cftraj.sampling import EVAL_MEANS, EVAL_SHAPES

DESIGNS = (("agent", "iid"), ("window", "iid"), ("agent", "sobol"), ("window", "sobol"))


#: The models whose samples are their predicted Gaussians': they also take a shape and
#: the mean drawn around (``--sample-shape``, ``--sample-mean``).
GAUSSIAN_MODELS = ("cf-lstm", "cs-lstm", "v-lstm", "s-lstm")


def _designs(model: str, args: argparse.Namespace) -> list[dict]:
    if model == "s-gan":  # its own noise: the couplings only
        couplings = dict.fromkeys(c for c, _ in args.designs)
        return [{"coupling": c, "draws": "iid", "spread": None} for c in couplings]
    designs = [
        {"coupling": c, "draws": d, "spread": s} for c, d in args.designs for s in args.spreads
    ]
    if model not in GAUSSIAN_MODELS:
        return designs
    return [
        {**design, "shape": shape, "mean": mean}
        for design in designs
        for shape in args.shapes
        for mean in args.means
    ]


def _design(text: str) -> tuple[str, str]:
    coupling, _, draws = text.partition(":")
    if (coupling, draws) not in DESIGNS:
        raise argparse.ArgumentTypeError(f"a design is COUPLING:DRAWS, one of {DESIGNS}")
    return coupling, draws


def _score(entry: dict) -> float:
    m = entry["average"]["metrics"]
    return m["min_ade"] + m["joint_min_ade"]


def _row(entry: dict) -> str:
    m = entry["average"]["metrics"]
    spread = "-" if entry["spread"] is None else f"{entry['spread']:g}"
    shape = entry.get("shape") or "-"
    mean = entry.get("mean") or "-"
    return (
        f"| {entry['model']} | {entry['part']} | {entry['coupling']} | {entry['draws']} | "
        f"{spread} | {shape} | {mean} | {m['min_ade']:.3f} / {m['min_fde']:.3f} | "
        f"{m['joint_min_ade']:.3f} / {m['joint_min_fde']:.3f} | "
        f"{100 * m['collision_rate_samples']['pred_pred']:.2f} |"
    )


def _chosen(results: list[dict], header: str) -> str:
    """Each model's design with the least validation score, and its test row."""
    key = ("model", "coupling", "draws", "spread", "shape", "mean")
    test = {tuple(r.get(k) for k in key): r for r in results if r["part"] == "test"}
    rows = []
    for model in dict.fromkeys(r["model"] for r in results):
        val = [r for r in results if r["model"] == model and r["part"] == "val"]
        if val:
            best = min(val, key=_score)
            rows.append(_row(best))
            if tuple(best.get(k) for k in key) in test:
                rows.append(_row(test[tuple(best.get(k) for k in key)]))
    if not rows:
        return ""
    title = "\nChosen on validation (least per-agent + joint minADE), with its test numbers:\n\n"
    return title + header + "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data-dir", type=Path, default=Path("../shared/data/ethucy"))
    ap.add_argument("--runs", type=Path, nargs="+", default=[], help="ethucy_baselines outputs")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--models", nargs="+", default=["cf-lstm", "cv-sampled"])
    ap.add_argument("--parts", nargs="+", choices=("val", "test"), default=["val", "test"])
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument(
        "--designs", nargs="+", type=_design, default=list(DESIGNS), help="COUPLING:DRAWS"
    )
    ap.add_argument("--spreads", nargs="+", type=float, default=[1.0])
    ap.add_argument(
        "--test-chosen",
        action="store_true",
        help="evaluate on test only each model's design chosen on val (with --parts val test)",
    )
    ap.add_argument(
        "--shapes",
        nargs="+",
        choices=EVAL_SHAPES,
        default=["gaussian"],
        help="the Gaussian models' sample shapes (--sample-shape)",
    )
    ap.add_argument(
        "--means",
        nargs="+",
        choices=EVAL_MEANS,
        default=["selected"],
        help="the means the Gaussian models' samples are drawn around (--sample-mean)",
    )
    args = ap.parse_args()
    if any(not s > 0 for s in args.spreads):
        ap.error("--spreads must be > 0")
    torch.set_num_threads(1)
    info = get_dataset("ethucy")
    scenes = list(info.splits)
    results, lines = [], []

    def run(model: str, part: str, design: dict) -> None:
        t0 = time.perf_counter()
        entries = []
        for scene in scenes:
            predictor = trained_predictor(model, scene, args.runs)
            set_sampling(
                predictor,
                design["spread"],
                design["coupling"],
                None if model == "s-gan" else design["draws"],
                design.get("shape"),
                design.get("mean"),
            )
            entries += evaluate_splits(
                predictor, info, args.data_dir, [scene], samples=args.samples, part=part
            )
        entry = {"model": model, "part": part, **design, "scenes": entries}
        results.append({**entry, "average": average_results(entries)})
        lines.append(_row(results[-1]))
        print(f"{lines[-1]}  ({time.perf_counter() - t0:.0f} s)", flush=True)

    for model in args.models:
        designs = _designs(model, args)
        for part in sorted(set(args.parts), key=("val", "test").index):  # val chooses first
            if part == "test" and args.test_chosen and "val" in args.parts:
                val = [r for r in results if r["model"] == model and r["part"] == "val"]
                best = min(val, key=_score)
                designs = [{k: best[k] for k in designs[0]}]
            for design in designs:
                run(model, part, design)
    header = (
        f"| model | part | coupling | draws | spread | shape | around | best of {args.samples} "
        f"per agent | best of {args.samples} joint | samples % |\n"
        "|---|---|---|---|---|---|---|---:|---:|---:|\n"
    )
    write_json_atomic(args.out / "sampling.json", results)
    with atomic_path(args.out / "sampling.md") as tmp:
        tmp.write_text(header + "\n".join(lines) + "\n" + _chosen(results, header))
    print(f"wrote {args.out / 'sampling.md'}")


if __name__ == "__main__":
    main()
