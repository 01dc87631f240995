"""``cftraj evaluate``: metrics of a model on a dataset split, as a table and JSON."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cftraj.commands._checks import check_device, model_inputs
from cftraj.errors import CftrajError
from cftraj.io import check_output_file, write_json_atomic
from cftraj.sampling import COUPLINGS, DRAWS, EVAL_MEANS, EVAL_SHAPES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="evaluate a model on a dataset split and write JSON metrics",
        description="Evaluate a model on a dataset's test split: ADE/FDE, RMSE by horizon, "
        "NLL where the model gives a distribution, and collision rates (prediction vs "
        "prediction, prediction vs ground truth, and the ground truth's own rate).",
    )
    p.add_argument("--model", default=None, help="registry name, e.g. cv (or the checkpoint's)")
    p.add_argument(
        "--checkpoint", type=Path, default=None, help="run folder of a trained model (cftraj train)"
    )
    p.add_argument(
        "--pretrained",
        action="store_true",
        help="evaluate the packaged weights of --model (see cftraj.models.pretrained)",
    )
    p.add_argument("--dataset", required=True, help="dataset name, e.g. ethucy")
    p.add_argument("--data-dir", required=True, type=Path, help="folder (or file) of the data")
    p.add_argument(
        "--split", default=None, help="evaluation split; 'all' evaluates each and averages"
    )
    p.add_argument("--out", type=Path, default=None, help="write the JSON result here")
    p.add_argument("--batch-size", type=int, default=128, help="windows per batch (default 128)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument(
        "--samples",
        type=int,
        default=20,
        help="samples drawn by the models that sample, for best-of-K metrics (default 20)",
    )
    _add_sampling_options(p)
    p.add_argument(
        "--part",
        choices=("test", "val"),
        default="test",
        help="evaluate the test windows (default) or the validation windows of the split's "
        "training data, to choose settings without the test scene",
    )
    p.set_defaults(func=run)


def _add_sampling_options(p: argparse.ArgumentParser) -> None:
    """The flags that set how the model samples and selects
    (:class:`~cftraj.sampling.SamplingConfig`, through :mod:`cftraj.evaluate`)."""
    p.add_argument(
        "--sample",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="any setting of the model's sampling config, e.g. refine_steps=40 (the "
        "test-time joint refinement); repeatable",
    )
    p.add_argument(
        "--sample-spread",
        type=float,
        default=None,
        metavar="S",
        help="scale the standard normal draws of the models that sample their Gaussians or "
        "a latent (their sample.spread, default 1; cv-sampled: its fitted spreads)",
    )
    p.add_argument(
        "--sample-coupling",
        choices=COUPLINGS,
        default=None,
        help="samples drawn independently per agent, or shared by a window's agents (joint "
        "sample k puts every agent at the same quantile; sample.coupling)",
    )
    p.add_argument(
        "--sample-draws",
        choices=DRAWS,
        default=None,
        help="a row's standard normal draws independent, or a randomly shifted Sobol set "
        "that covers the distribution evenly (each draw still exactly Gaussian; sample.draws)",
    )
    p.add_argument(
        "--sample-shape",
        choices=EVAL_SHAPES,
        default=None,
        help="the Gaussian models' samples as their Gaussians' (gaussian) or as the mean's "
        "own motion turned and stretched by spreads read off them (polar), or so with one "
        "angle and one speed spread per scene window (polar-window; sample.shape)",
    )
    p.add_argument(
        "--sample-mean",
        choices=EVAL_MEANS,
        default=None,
        help="draw those samples around the joint selection's choice (selected) or the "
        "network's own mean (network; sample.mean)",
    )
    p.add_argument(
        "--joint-spread",
        type=float,
        default=None,
        metavar="S",
        help="the test-time joint selection's candidate spread, for a model that has one "
        "(its sample.joint_spread; the packaged cf-lstm: 0.25)",
    )
    p.add_argument(
        "--joint-weight",
        type=float,
        default=None,
        metavar="W",
        help="the joint selection's cost of one colliding agent against the candidates' "
        "log-likelihood (its sample.joint_collision_weight; the packaged cf-lstm: 2)",
    )


def transfer_warning(predictor: object, dataset: str, pretrained: bool) -> str | None:
    """What to say when a model trained on one kind of data is evaluated on another
    (docs/transfer.md: the synthetic models do not beat constant velocity on real
    recordings), or None where it was trained on this kind."""
    context = getattr(predictor, "context", None)
    trained = getattr(context, "dataset", None)
    if trained is None or trained == dataset:
        return None
    whose = "the packaged" if pretrained else "this"
    return (
        f"{whose} {predictor.name} was trained on {trained!r} data and is evaluated on "
        f"{dataset!r}: models do not transfer between kinds of data unchecked (the "
        "synthetic ones lose to constant velocity on real recordings, docs/transfer.md); "
        f"compare --model cv, or train on {dataset!r} (cftraj train)"
    )


def run(args: argparse.Namespace) -> int:
    from cftraj.config import parse_overrides
    from cftraj.data.registry import get_dataset
    from cftraj.evaluate import evaluate_splits, set_sample_fields, set_sampling, set_selection
    from cftraj.models import get_predictor
    from cftraj.progress import progress_bar
    from cftraj.results import with_averages
    from cftraj.viz.tables import print_results

    info = get_dataset(args.dataset)
    split = args.split or info.default_split
    splits = list(info.splits_in(args.data_dir)) if split == "all" else [split]
    for s in splits:
        if s not in info.splits:
            raise CftrajError(
                f"unknown split {s!r} for dataset {info.name}; choose from "
                f"{', '.join(info.splits)} or all"
            )
    if args.batch_size < 1:
        raise CftrajError("--batch-size must be at least 1")
    check_device(args.device)
    if args.out is not None:
        check_output_file(args.out, inputs=[args.data_dir, *model_inputs(args)])
    if not args.data_dir.exists():
        raise CftrajError(f"{args.data_dir}: no such file or folder")
    predictor = get_predictor(args.model, args.checkpoint, args.pretrained)
    warning = transfer_warning(predictor, info.name, args.pretrained)
    if warning:
        print(f"cftraj: warning: {warning}", file=sys.stderr)
    set_sampling(
        predictor,
        args.sample_spread,
        args.sample_coupling,
        args.sample_draws,
        args.sample_shape,
        args.sample_mean,
    )
    set_selection(predictor, args.joint_spread, args.joint_weight)
    set_sample_fields(predictor, parse_overrides(args.sample))
    name = predictor.name or args.model
    entries = evaluate_splits(
        predictor,
        info,
        args.data_dir,
        splits,
        batch_size=args.batch_size,
        device=args.device,
        progress=lambda s, n: progress_bar(f"{name} on {info.name}/{s}", total=n),
        samples=args.samples,
        require_windows=True,
        part=args.part,
    )
    entries = with_averages(entries)
    print_results(entries)
    if args.out is not None:
        write_json_atomic(args.out, entries)  # always a list (one entry per split, average)
        print(f"wrote {args.out}")
    return 0
