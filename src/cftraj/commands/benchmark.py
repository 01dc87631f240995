"""``cftraj benchmark``: the full comparison on one dataset, resumable, with a report."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from cftraj.commands.train import add_budget_arguments


def _seeds(value: str) -> list[int]:
    """``3`` means seeds 0, 1, 2; ``0,5,7`` lists them."""
    try:
        if "," in value:
            return [int(v) for v in value.split(",") if v.strip()]
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds takes N or a list like 0,1,2; got {value!r}"
        ) from None
    if n < 1:
        raise argparse.ArgumentTypeError("--seeds must be >= 1")
    return list(range(n))


def add_parser(sub: argparse._SubParsersAction) -> None:
    from cftraj.bench.runner import DEFAULT_MODELS

    p = sub.add_parser(
        "benchmark",
        help="train and evaluate every model on a dataset; tables and figures in a report",
        description="Trains and evaluates each model on the same splits with the same seeds. "
        "Resumable: the same command continues a killed run with the units already done.",
    )
    p.add_argument("--dataset", required=True, help="synthetic, ngsim, highd, ind, round or ethucy")
    p.add_argument("--data-dir", required=True, type=Path)
    p.add_argument(
        "--out", type=Path, default=None, help="report folder (default ./benchmark-DATASET)"
    )
    p.add_argument("--models", default=",".join(DEFAULT_MODELS), help="comma-separated model names")
    p.add_argument(
        "--splits", default=None, help="comma-separated evaluation splits (default: all)"
    )
    p.add_argument(
        "--seeds", type=_seeds, default=[0], help="N seeds (0..N-1) or a list (default 1)"
    )
    p.add_argument(
        "--ablations",
        default="all",
        help="CF-LSTM ablation variants: all (default), none, or a comma-separated list of "
        "labels such as 'matching=none,pooling=social'; other KEY=VALUE labels (joined "
        "by '+', teacher.KEY for the teacher) are new variants, e.g. 'l1_weight=0.1'",
    )
    add_budget_arguments(p)
    p.add_argument(
        "--teacher-epochs", type=int, default=None, help="epochs for teachers (default: packaged)"
    )
    p.add_argument(
        "--teacher-steps", type=int, default=None, help="steps for teachers (default: packaged)"
    )
    p.add_argument(
        "--limit-train-batches",
        type=float,
        default=None,
        help="fraction (<=1) or number of training batches per epoch",
    )
    p.add_argument(
        "--pretrained",
        default="",
        help="packaged models also evaluated as they are, comma-separated, or 'all'",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=20,
        help="samples drawn by the models that sample, for best-of-K metrics (default 20)",
    )
    p.add_argument("--accelerator", default="cpu", help="cpu or gpu (Lightning)")
    p.add_argument("--devices", default="1")
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS|local",
        help="run the units (train, then evaluate) as tasks on a Ray cluster (the ray "
        "extra; --out and --data-dir on paths every node sees), or on a Ray instance "
        "started here (local)",
    )
    p.add_argument("--unit-cpus", type=float, default=1.0, help="CPUs a unit asks Ray for")
    p.add_argument("--unit-gpus", type=float, default=0.0, help="GPUs a unit asks Ray for")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cftraj.bench.report import summary_lines, write_report
    from cftraj.bench.runner import ABLATIONS, Benchmark, Budget
    from cftraj.commands._checks import check_accelerator
    from cftraj.io import check_output_folder
    from cftraj.progress import progress_bar
    from cftraj.results import with_averages

    out = args.out or Path(f"benchmark-{args.dataset}")
    check_accelerator(args.accelerator)
    if args.ray is not None:
        from cftraj.cluster import ray_module
        from cftraj.errors import CftrajError

        ray_module()  # a missing extra is said before any work
        if not args.unit_cpus > 0 or args.unit_gpus < 0:
            raise CftrajError("--unit-cpus must be above 0 and --unit-gpus at least 0")
    if args.limit_train_batches is not None and not args.limit_train_batches > 0:
        from cftraj.errors import CftrajError

        raise CftrajError(
            f"--limit-train-batches must be above 0, got {args.limit_train_batches:g}: "
            "0 would train nothing"
        )
    check_output_folder(out, inputs=[args.data_dir])
    bench = Benchmark(
        dataset=args.dataset,
        data_dir=args.data_dir,
        out=out,
        models=[m.strip() for m in args.models.split(",") if m.strip()],
        seeds=args.seeds,
        splits=[s.strip() for s in args.splits.split(",")] if args.splits else None,
        ablations=_ablations(args.ablations, ABLATIONS),
        pretrained=_pretrained(args.pretrained),
        samples=args.samples,
        budget=Budget(
            max_epochs=args.max_epochs,
            max_steps=args.max_steps,
            max_time=args.max_time,
            val_every_steps=args.val_every_steps,
            patience=args.patience,
            limit_train_batches=args.limit_train_batches,
            teacher_epochs=args.teacher_epochs,
            teacher_steps=args.teacher_steps,
        ),
        accelerator=args.accelerator,
        devices=int(args.devices) if args.devices.isdigit() else args.devices,
        ray=args.ray,
        unit_cpus=args.unit_cpus,
        unit_gpus=args.unit_gpus,
    )
    t0 = time.perf_counter()
    units = bench.units()
    with progress_bar(f"benchmark {args.dataset}", total=len(units)) as advance:
        entries = bench.run(progress=advance)
    command = "cftraj " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = write_report(bench, entries, command, time.perf_counter() - t0)
    print("\n".join(summary_lines(with_averages(entries))))
    print(f"\nreport: {report}\nresults: {bench.out / 'results.json'}")
    return 0


def _ablations(text: str, known):  # noqa: ANN001, ANN202
    """``all``, ``none`` or labels like ``matching=none`` (the part after 'cf-lstm ').

    A label that is not one of the known ablations but reads ``KEY=VALUE`` (several
    joined by ``+``) is a CF-LSTM variant with those model overrides, or teacher ones
    for ``teacher.KEY``: ``l1_weight=0.1`` or ``l1_weight=1+teacher.n_components=8``.
    Keys and values are checked against the configs before anything runs.
    """
    from cftraj.bench.runner import Variant
    from cftraj.config import from_dict, merge, parse_overrides
    from cftraj.errors import CftrajError
    from cftraj.models import model_class
    from cftraj.train.config import default_config

    if text == "all":
        return known
    if text == "none":
        return ()
    by_label = {v.label.removeprefix("cf-lstm "): v for v in known}
    wanted = [t.strip() for t in text.split(",") if t.strip()]
    out = []
    for t in wanted:
        if t in by_label:
            out.append(by_label[t])
            continue
        if "=" not in t:
            raise CftrajError(
                f"unknown ablation {t!r}; known: {', '.join(by_label)}, or KEY=VALUE "
                "overrides of cf-lstm's model config (teacher.KEY=VALUE for its teacher)"
            )
        over = parse_overrides(t.split("+"))
        teacher = over.pop("teacher", {})
        for name, part in (("cf-lstm", over), ("teacher", teacher)):
            cls = model_class(name).Config
            from_dict(cls, merge(default_config(name).get("model", {}), part), f"ablation {t!r}")
        out.append(Variant(f"cf-lstm {t}", "cf-lstm", over, teacher, ablation=True))
    return out


def _pretrained(text: str) -> list[str]:
    """``all``, nothing, or a comma-separated list of packaged model names (checked)."""
    from cftraj.errors import CftrajError
    from cftraj.models.pretrained import available_pretrained

    packaged = available_pretrained()
    if text.strip() == "all":
        from cftraj.commands._checks import packaged_models_here

        return packaged_models_here(packaged)
    wanted = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in wanted if t not in packaged]
    if unknown:
        raise CftrajError(
            f"no packaged model {', '.join(unknown)}; packaged: {', '.join(packaged) or 'none'}"
        )
    return wanted
