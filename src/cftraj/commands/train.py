"""``cftraj train MODEL``: train any learned model (the teacher included) on a dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cftraj.errors import CftrajError


def _devices(value: str) -> int | str:
    if value == "auto":
        return value
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--devices takes a number or 'auto', not {value!r}"
        ) from None
    if n < 1:
        raise argparse.ArgumentTypeError("--devices must be >= 1")
    return n


#: The budget options ``train`` and ``benchmark`` share (``--max-steps`` sets
#: ``train.max_steps``, and so on).
BUDGET_KEYS = ("max_epochs", "max_steps", "max_time", "val_every_steps", "patience")


def add_budget_arguments(p: argparse.ArgumentParser) -> None:
    """``--max-epochs``, ``--max-steps``, ``--max-time``, ``--val-every-steps`` and
    ``--patience``; each left out keeps the model's packaged value."""
    p.add_argument("--max-epochs", type=_positive, default=None, help="epoch budget")
    p.add_argument("--max-steps", type=_positive, default=None, help="optimiser-step budget")
    p.add_argument(
        "--max-time",
        default=None,
        help="wall-clock budget, DD:HH:MM:SS or seconds (Lightning's max_time)",
    )
    p.add_argument(
        "--val-every-steps",
        type=_positive,
        default=None,
        help="validate every N training batches (default: once per epoch)",
    )
    p.add_argument(
        "--patience",
        type=_positive,
        default=None,
        help="validations without improvement before stopping early",
    )


def _positive(value: str) -> int:
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, not {value!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, not {n}")
    return n


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "train",
        help="train a model (teacher, cf-lstm or a baseline) and save it to a run folder",
        description="Train a model with its packaged defaults (cftraj/configs/MODEL.yaml), "
        "optionally overridden by --config FILE and --set KEY=VALUE. Running the same "
        "command again resumes an interrupted run.",
    )
    p.add_argument(
        "model",
        help="teacher, cf-lstm, v-lstm, s-lstm, cs-lstm, s-gan, vae, mfp, matf-gan, cvgmm-vim, "
        "gail-gru or ps-gail",
    )
    p.add_argument("--dataset", required=True)
    p.add_argument("--data-dir", required=True, type=Path)
    p.add_argument("--split", default=None, help="dataset split (e.g. the ETH/UCY test scene)")
    p.add_argument("--out", required=True, type=Path, help="run folder")
    p.add_argument(
        "--teacher", type=Path, default=None, help="trained teacher run folder (cf-lstm)"
    )
    p.add_argument("--config", type=Path, default=None, help="YAML with model: and train: sections")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one setting, e.g. --set train.lr=3e-3 --set model.pooling=social",
    )
    p.add_argument("--seed", type=int, default=None, help="shortcut for --set train.seed=S")
    add_budget_arguments(p)
    p.add_argument("--accelerator", default="cpu", help="cpu, gpu or auto (Lightning)")
    p.add_argument("--devices", type=_devices, default=1, help="processes/devices (Lightning)")
    p.add_argument("--strategy", default="auto", help="e.g. ddp for several devices")
    p.add_argument("--num-nodes", type=int, default=1)
    p.add_argument(
        "--profile",
        action="store_true",
        help="time the run's phases (data, forward, backward, optimiser, validation, "
        "checkpointing...) into RUN/profile.json",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cftraj.commands._checks import check_accelerator
    from cftraj.config import merge, parse_overrides
    from cftraj.io import check_output_folder
    from cftraj.train.run import train

    overrides = parse_overrides(args.set)
    if args.seed is not None:
        overrides = merge(overrides, {"train": {"seed": args.seed}})
    for key in BUDGET_KEYS:
        if getattr(args, key) is not None:
            overrides = merge(overrides, {"train": {key: getattr(args, key)}})
    if args.num_nodes < 1:
        raise CftrajError("--num-nodes must be >= 1")
    check_accelerator(args.accelerator)
    check_output_folder(args.out, inputs=[args.data_dir, args.teacher])
    out = train(
        args.model,
        args.dataset,
        args.data_dir,
        args.out,
        split=args.split,
        config_file=args.config,
        overrides=overrides,
        teacher=args.teacher,
        accelerator=args.accelerator,
        devices=args.devices,
        strategy=args.strategy,
        num_nodes=args.num_nodes,
        progress=sys.stderr.isatty(),
        profile=args.profile,
    )
    print(f"run folder: {out}")
    return 0
