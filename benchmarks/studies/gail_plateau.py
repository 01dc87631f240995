"""Where the GAIL policies plateau: their training curves, and their kept weights on
unseen seeds against constant velocity.

    python benchmarks/studies/gail_plateau.py --runs LABEL=RUN [LABEL=RUN ...] \
        --train-data syn_s0 --data-dir syn_s22 syn_s23 [--figure docs/figures/gail-curves.png] \
        [--tables-out docs/results/tables/gail --name NAME] [--cache gail-cache.json]

For every run folder (``cftraj train gail-gru|ps-gail``, finished or stopped), from its
``metrics.csv``:
rounds and environment steps, training time, the best validation ADE and its round,
the first round within 1 % of that best (where the curve plateaued), the validation
ADE's mean and spread over the last third of the validations, and the last third's
discriminator accuracy and training-episode endings.  Constant velocity's ADE on the
same validation windows (those a run of the same seed scores) is the reference.

Then each finished run's kept weights and constant velocity on every split of each
``--data-dir``'s test part: RMSE at 5 s over constant velocity's (average of the four
scenarios) and every scenario's ADE over constant velocity's, as mean ± std over the
datasets.  ``--figure`` draws the curves (``cftraj plot curves``' figure, with the
reference); ``--tables-out`` writes the two tables as the docs' table files.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

import numpy as np
import yaml

from cftraj.bench.tables import Table, write_table
from cftraj.bench.unseen import SPLITS, EvaluationCache, dataset_seeds, ratio_cells
from cftraj.data.registry import get_dataset
from cftraj.models import get_predictor, load_predictor
from cftraj.train.gail import validation_ade, validation_windows
from cftraj.train.logs import read_curves
from cftraj.viz.curves import plot_learning_curves


def cv_validation_ade(run: Path, train_data: Path) -> float:
    """Constant velocity's ADE on the validation windows run ``run`` scored."""
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    val_ws = get_dataset(cfg["dataset"]).load(train_data, cfg["split"], "val")
    n = int(cfg["model_config"]["val_windows"])
    windows = validation_windows(val_ws, n, int(cfg["train"]["seed"]))
    return validation_ade(get_predictor("cv"), val_ws, windows)


def run_row(label: str, run: Path) -> tuple[str, ...]:
    """The training table's row of one run (module docstring)."""
    curves = read_curves(run)
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    model = cfg["model_config"]
    per_round = model["n_steps"] * model["n_scenes"] * model["agents_per_scene"]
    done, _, _ = curves.train["disc_acc"][-1]
    seconds = max(t for _, t, _ in curves.train["disc_acc"])
    val = curves.val["val_ade"]
    rounds = np.array([s for s, _, _ in val])
    ade = np.array([v for _, _, v in val])
    best = int(np.argmin(ade))
    plateau = int(rounds[np.argmax(ade <= ade[best] * 1.01)])
    third = slice(len(ade) * 2 // 3, None)
    last = int(rounds[-1]) * 2 // 3

    def tail(key: str) -> float:
        points = [v for s, _, v in curves.train[key] if s > last]
        return float(np.mean(points))

    return (
        label,
        cfg["model"],
        f"{done:,} ({done * per_round:,})",
        f"{seconds / 60:.0f} min",
        f"{ade[best]:.2f} (round {int(rounds[best])})",
        f"{plateau}",
        f"{ade[third].mean():.2f} ± {ade[third].std(ddof=1):.2f}"
        if len(ade[third]) > 1
        else f"{ade[third].mean():.2f} (one validation)",
        f"{tail('disc_acc'):.2f}",
        f"{100 * tail('offroad_rate'):.0f} % / {100 * tail('collision_rate'):.0f} %",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, metavar="LABEL=RUN")
    ap.add_argument("--train-data", required=True, type=Path, help="the runs' training data")
    ap.add_argument("--data-dir", nargs="*", default=[], type=Path, help="unseen test datasets")
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--tables-out", type=Path, default=None)
    ap.add_argument("--name", default="plateau", help="table files NAME-runs.json, NAME-test.json")
    ap.add_argument("--cache", type=Path, default=None, help="JSON of test evaluations kept")
    args = ap.parse_args()
    runs = {}
    for item in args.runs:
        label, sep, path = item.partition("=")
        if not sep or not (Path(path) / "config.yaml").is_file():
            raise SystemExit(f"--runs {item!r}: give LABEL=RUN, RUN a GAIL run folder")
        runs[label] = Path(path)
    command = "python benchmarks/studies/gail_plateau.py " + " ".join(
        ["--runs", *(shlex.quote(f"{k}={v.parent.name}/{v.name}") for k, v in runs.items()),
         "--train-data",
         args.train_data.name, "--data-dir", *(d.name for d in args.data_dir)]
    )  # fmt: skip
    cv_val = cv_validation_ade(next(iter(runs.values())), args.train_data)
    training = Table(
        ("run", "model", "rounds (env steps)", "time", "best val ADE (m)",
         "plateau: first round within 1 %", "last third's val ADE (m)", "disc. accuracy",
         "episodes off road / collided"),
        "llrrrrrrr",
        tuple(run_row(label, run) for label, run in runs.items()),
        about=f"GAIL runs' curves; constant velocity's val ADE on the same windows {cv_val:.2f} m",
        command=command,
    )  # fmt: skip
    print(training.markdown())
    print(f"constant velocity on the same validation windows: {cv_val:.2f} m")
    if args.figure is not None:
        curves = {label: read_curves(run) for label, run in runs.items()}
        plot_learning_curves(curves, args.figure, reference={"constant velocity": cv_val})
        print(f"wrote {args.figure}")
    cache = EvaluationCache(args.cache)
    rows = []
    if args.data_dir:
        cv = [cache.metrics(get_predictor("cv"), d) for d in args.data_dir]
        for label, run in runs.items():
            if not (run / "model.json").is_file():
                continue  # stopped before it exported weights: its curves only
            got = [cache.metrics(load_predictor(run), d) for d in args.data_dir]
            rows.append((label, *ratio_cells(got, cv)))
        seeds = dataset_seeds(args.data_dir)
        test = Table(
            ("run", "RMSE 5 s ÷ CV", *(f"ADE ÷ CV: {s}" for s in SPLITS), "worst ADE ÷ CV"),
            "lrrrrrr",
            tuple(rows),
            about=f"GAIL kept weights on the test parts of seeds {seeds}, mean ± std",
            command=command,
        )
        print(test.markdown())
    if args.tables_out is not None:
        write_table(args.tables_out / f"{args.name}-runs.json", training)
        if rows:
            write_table(args.tables_out / f"{args.name}-test.json", test)


if __name__ == "__main__":
    main()
