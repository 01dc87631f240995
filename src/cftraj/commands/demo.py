"""``cftraj demo``: the method's claim on a laptop, in one command.

Generates a small synthetic safety-critical dataset (all four scenarios) with SUMO,
trains the teacher, CF-LSTM (and the same network without matching) and the
baselines briefly, evaluates them beside the packaged models (converged on the
default dataset, evaluated as they are: ``NAME packaged``), and writes a report
folder: ``results.json``, ``report.md`` and ``figures/``.  ``--fast`` is a smoke run of
a few minutes.

The demo simulates with seed 1 by default: the packaged models were trained on the
default dataset of seed 0, and a dataset of another seed shares no simulation run with
it, so their numbers here are on futures they have never seen.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class DemoSize:
    """Embedded defaults: dataset size and training budget of the demo."""

    clips: int
    max_epochs: int
    teacher_epochs: int
    limit_train_batches: float
    models: tuple[str, ...]


FULL = DemoSize(
    clips=600,
    max_epochs=10,
    teacher_epochs=5,
    limit_train_batches=1.0,
    models=("cv", "v-lstm", "s-lstm", "cs-lstm", "s-gan", "vae", "cf-lstm"),
)
FAST = DemoSize(
    clips=120,
    max_epochs=1,
    teacher_epochs=1,
    limit_train_batches=1.0,
    models=("cv", "cs-lstm", "s-gan", "cf-lstm"),
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="simulate a small benchmark, train every model briefly, write a report",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, default=Path("cftraj-report"), help="report folder")
    p.add_argument("--fast", action="store_true", help="a smoke run of a few minutes")
    p.add_argument(
        "--seed",
        type=int,
        default=1,
        help="simulation and training seed (default 1; the packaged models saw seed 0)",
    )
    p.add_argument("--workers", type=int, default=2, help="parallel simulations (default 2)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cftraj.bench.report import summary_lines, write_report
    from cftraj.bench.runner import ABLATIONS, Benchmark, Budget
    from cftraj.commands._checks import packaged_models_here
    from cftraj.commands.simulate import BYTES_PER_CLIP
    from cftraj.io import check_output_folder
    from cftraj.models import available_models
    from cftraj.models.pretrained import available_pretrained
    from cftraj.progress import progress_bar
    from cftraj.results import with_averages
    from cftraj.sim.generate import generate_dataset, pending_runs

    size = FAST if args.fast else FULL
    check_output_folder(args.out, size.clips * BYTES_PER_CLIP, "the demo's data")
    t0 = time.perf_counter()
    data = args.out / "data"
    print(f"[1/3] simulating about {size.clips} clips with SUMO into {data}")
    todo = len(pending_runs(data, size.clips, None, args.seed))
    with progress_bar("simulate", total=todo) as advance:
        generate_dataset(
            data,
            n_clips=size.clips,
            seed=args.seed,
            workers=args.workers,
            progress=lambda _summary: advance(1),
        )
    if args.seed == 0 and not args.fast:
        print(
            "cftraj: warning: seed 0 simulates runs of the packaged models' training data; "
            "their numbers in this report may include futures they were trained on",
            file=sys.stderr,
        )
    packaged = [] if args.fast else [m for m in available_pretrained() if m != "teacher"]
    packaged = packaged_models_here(packaged)
    known = set(available_models()) | {"cv"}
    models = [m for m in size.models if m in known]
    ablations = [v for v in ABLATIONS if v.label == "cf-lstm matching=none"]
    bench = Benchmark(
        dataset="synthetic",
        data_dir=data,
        out=args.out,
        models=models,
        seeds=[args.seed],
        ablations=ablations if "cf-lstm" in models else (),
        pretrained=packaged,
        budget=Budget(
            max_epochs=size.max_epochs,
            teacher_epochs=size.teacher_epochs,
            limit_train_batches=size.limit_train_batches,
            patience=3,
        ),
    )
    print(f"[2/3] training and evaluating {len(bench.units())} model variants")
    with progress_bar("train + evaluate", total=len(bench.units())) as advance:
        entries = bench.run(progress=advance)
    print("[3/3] writing the report")
    command = "cftraj " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = write_report(bench, entries, command, time.perf_counter() - t0)
    print("\n".join(summary_lines(with_averages(entries))))
    print(f"\nreport: {report} ({(time.perf_counter() - t0) / 60:.1f} min)")
    return 0
