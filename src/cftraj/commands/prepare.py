"""``cftraj prepare <dataset>``: raw dataset files -> the cftraj dataset cache.

One nested sub-command per dataset (``prepare ngsim``, ``prepare highd``, ``prepare ind``,
``prepare round``); adding a dataset means one more ``_add_<name>`` function here.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cftraj.errors import CftrajError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "prepare",
        help="convert a dataset's raw files into the cftraj dataset cache",
        description="Convert a dataset's raw files into windows (train/val/test .npz) "
        "and a JSON report of what was read, dropped and produced.",
    )
    datasets = p.add_subparsers(dest="dataset", required=True, metavar="DATASET")
    _add_ngsim(datasets)
    _add_drone(datasets)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _add_input_output(p: argparse.ArgumentParser, metavar: str, input_help: str) -> None:
    """Every dataset's ``--input`` (one or more paths) and ``--out``."""
    p.add_argument("--input", required=True, nargs="+", type=Path, metavar=metavar, help=input_help)
    p.add_argument("--out", required=True, type=Path, help="output folder")


def _add_window_options(
    p: argparse.ArgumentParser,
    *,
    stride_help: str,
    split_help: str,
    max_jump: float,
    max_jump_help: str,
) -> None:
    """Every dataset's ``--stride``, ``--split-method``, ``--min-track`` and
    ``--max-jump`` (the texts and the jump default are the dataset's)."""
    p.add_argument("--stride", type=_positive_float, default=1.0, help=stride_help)
    p.add_argument("--split-method", choices=("hash", "cslstm"), default="hash", help=split_help)
    p.add_argument(
        "--min-track",
        type=_positive_float,
        default=3.0,
        help="drop tracks shorter than this many seconds (default 3.0)",
    )
    p.add_argument("--max-jump", type=_positive_float, default=max_jump, help=max_jump_help)


def _add_ngsim(datasets: argparse._SubParsersAction) -> None:
    p = datasets.add_parser(
        "ngsim",
        help="NGSIM US-101 / I-80 (CSV export, per-period text files or CS-LSTM .mat)",
        description="Prepare NGSIM US-101 and I-80 under the CS-LSTM protocol: 5 Hz, "
        "3 s history, 5 s future, ego-centric windows with the 13 x 3 lane grid, a "
        "70/10/20 split by vehicle within each period file.  Feet are converted to "
        "metres.  Writes train.npz, val.npz, test.npz, tracks/<period>.parquet and "
        "report.json (last).",
    )
    _add_input_output(
        p,
        "FILE_OR_DIR",
        "the NGSIM CSV export, trajectories-<period>.txt files, folders of them, or "
        "CS-LSTM's TrainSet/ValSet/TestSet.mat",
    )
    p.add_argument(
        "--location",
        choices=("us-101", "i-80"),
        default=None,
        help="location of text files whose file or folder name does not say it",
    )
    _add_window_options(
        p,
        stride_help="seconds between window sample times, a multiple of 0.1 (default 1.0; "
        "CS-LSTM uses every frame, 0.1, which is about 10x the disk and memory)",
        split_help="hash: 70/10/20 of each period's vehicles by a hash of (period, id) "
        "(default); cslstm: CS-LSTM's vehicle id ranges",
        max_jump=25.0,
        max_jump_help="split a track where it moves more than this many metres in 0.1 s "
        "(default 25)",
    )
    p.add_argument(
        "--write-mat",
        choices=("7.3", "5"),
        default=None,
        help="also write CS-LSTM TrainSet/ValSet/TestSet.mat in this MAT-file version",
    )
    p.set_defaults(func=run)


#: The drone datasets: name -> (help, what the lanes are).
_DRONE = {
    "highd": (
        "highD highway recordings (NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv)",
        "the 13 x 3 lane grid of each driving direction, from laneId and the lane markings",
    ),
    "ind": (
        "inD intersection recordings (same files as highD, centres, no lanes)",
        "a metric neighbour grid (no lanes)",
    ),
    "round": (
        "rounD roundabout recordings (same files as highD, centres, no lanes)",
        "a metric neighbour grid (no lanes)",
    ),
}


def _add_drone(datasets: argparse._SubParsersAction) -> None:
    for name, (help_text, grid) in _DRONE.items():
        p = datasets.add_parser(
            name,
            help=help_text,
            description=f"Prepare {help_text.split(' ')[0]} under the CS-LSTM protocol as "
            "follow-ups apply it: 25 Hz decimated to 5 Hz, 3 s history, 5 s future, "
            f"ego-centric windows with {grid}, a 70/10/20 split by vehicle within each "
            "recording.  Positions become vehicle centres in a right-handed metric frame.  "
            "Writes train.npz, val.npz, test.npz, tracks/<NN>.parquet and report.json (last).",
        )
        _add_input_output(
            p,
            "DIR",
            "folders of recordings (searched recursively for NN_tracks.csv), or "
            "NN_tracks.csv files; each needs NN_tracksMeta.csv and NN_recordingMeta.csv beside it",
        )
        _add_window_options(
            p,
            stride_help="seconds between window sample times, a multiple of 0.04 (default 1.0; "
            "0.2 is every 5 Hz step, 5x the disk and memory)",
            split_help="hash: 70/10/20 of each recording's vehicles by a hash of (recording, id) "
            "(default); cslstm: CS-LSTM's id ranges within each recording",
            max_jump=10.0,
            max_jump_help="split a track where it moves more than this many metres in one 0.04 s "
            "frame (default 10)",
        )
        p.set_defaults(func=run)


def _progress_factory() -> Callable[[str, int], object]:
    from cftraj.progress import progress_bar

    @contextmanager
    def factory(stage: str, total: int) -> Iterator[Callable[[int], None]]:
        with progress_bar(stage, total=max(int(total), 1)) as advance:
            yield advance

    return factory


#: Disk estimate of the prepared windows per byte of raw NGSIM input (the windows hold
#: float32 positions of 8 s windows; a conservative upper bound).
PREPARED_PER_INPUT_BYTE = 1.5


def _input_bytes(paths: list[Path]) -> int:
    """Total size of the input files (folders counted recursively; missing paths 0, the
    pipeline names them)."""
    total = 0
    for p in paths:
        files = p.rglob("*") if p.is_dir() else [p]
        total += sum(f.stat().st_size for f in files if f.is_file())
    return total


def run(args: argparse.Namespace) -> int:
    from cftraj.io import check_output_folder, remove_stale_temporaries

    if args.dataset != "ngsim" and args.dataset not in _DRONE:  # pragma: no cover
        raise CftrajError(f"unknown dataset {args.dataset!r}")  # argparse restricts it
    need = int(PREPARED_PER_INPUT_BYTE * _input_bytes(args.input))
    check_output_folder(args.out, need, "the prepared windows", inputs=args.input)
    remove_stale_temporaries(args.out)
    if args.dataset in _DRONE:
        return _run_drone(args)
    from cftraj.data.ngsim.pipeline import prepare_ngsim

    report = prepare_ngsim(
        args.input,
        args.out,
        location=args.location,
        write_mat=args.write_mat,
        **_window_options(args),
    )
    _print_summary("NGSIM", args.out, report)
    return 0


def _run_drone(args: argparse.Namespace) -> int:
    from cftraj.data.highd.pipeline import prepare_drone

    report = prepare_drone(args.dataset, args.input, args.out, **_window_options(args))
    _print_summary(report["source"], args.out, report)
    return 0


def _window_options(args: argparse.Namespace) -> dict[str, Any]:
    """The pipelines' keywords from :func:`_add_window_options`' options, and the
    progress bars."""
    return {
        "stride_sec": args.stride,
        "split_method": args.split_method,
        "min_track_sec": args.min_track,
        "max_jump_m": args.max_jump,
        "progress": _progress_factory(),
    }


def _print_summary(title: str, out: Path, report: dict) -> None:
    samples = ", ".join(f"{k} {v}" for k, v in report["samples"].items())
    print(f"prepared {title} into {out}: windows {samples} ({report['seconds_total']:.1f} s)")
    dropped = report.get("rows_dropped")
    if dropped:
        print(
            f"rows read {report['rows_read']}, kept {report['rows_kept']}, dropped "
            + ", ".join(f"{k} {v}" for k, v in dropped.items())
        )
    print(f"wrote {out / 'report.json'}")
