"""``cftraj predict``: futures of every agent at the last frame of your own tracks file."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "predict",
        help="predict every agent present at the last frame of a tracks CSV/parquet",
        description="Reads a long table (frame, agent_id, x, y [, type, length, width, "
        "heading]; metres), takes the history at the model's time step and writes one "
        "row per agent and future step (x, y in metres; sigma_x, sigma_y, rho where the "
        "model gives a Gaussian).",
    )
    p.add_argument("--checkpoint", type=Path, default=None, help="run folder of a trained model")
    p.add_argument(
        "--model",
        default=None,
        help="cv or cv-sampled, or with --pretrained a packaged model's name",
    )
    p.add_argument(
        "--pretrained",
        action="store_true",
        help="use the packaged weights of --model (trained on the synthetic benchmark)",
    )
    p.add_argument("--input", required=True, type=Path, help="tracks .csv/.tsv/.parquet")
    p.add_argument(
        "--dt",
        required=True,
        type=float,
        help="seconds between consecutive frames of the input (on its frame grid)",
    )
    p.add_argument(
        "--frame-step",
        type=int,
        default=None,
        help="frame ids per time step (default: the most common step between an agent's "
        "consecutive frame ids; a frame id off that grid is an error)",
    )
    p.add_argument("--out", required=True, type=Path, help="predictions .csv or .parquet")
    add_window_arguments(p)
    p.set_defaults(func=run)


def add_window_arguments(p: argparse.ArgumentParser) -> None:
    """``--history`` and ``--horizon``: the window of an untrained model on a tracks file."""
    p.add_argument(
        "--history",
        type=float,
        default=None,
        help="seconds of history an untrained model (cv, cv-sampled) reads (default 3, "
        "in whole steps of --dt)",
    )
    p.add_argument(
        "--horizon",
        type=float,
        default=None,
        help="seconds an untrained model predicts (default 5, in whole steps of --dt); a "
        "trained one predicts its own",
    )


def run(args: argparse.Namespace) -> int:
    from cftraj.commands._checks import model_inputs
    from cftraj.data.table import check_dt, last_frame_agents, load_tracks
    from cftraj.errors import CftrajError
    from cftraj.io import check_output_file
    from cftraj.models import get_predictor
    from cftraj.models.learned import LearnedPredictor
    from cftraj.predict import (
        check_scene_size,
        predict_scene,
        prediction_table,
        write_predictions,
    )

    check_dt(args.dt, "--dt")
    if args.frame_step is not None and args.frame_step < 1:
        raise CftrajError(f"--frame-step must be >= 1, got {args.frame_step}")
    check_output_file(args.out, inputs=[args.input, *model_inputs(args)])
    if args.checkpoint is None and args.model is None:
        raise CftrajError(
            "give --checkpoint RUN_DIR, or --model NAME (--pretrained for a trained one)"
        )
    predictor = get_predictor(args.model, args.checkpoint, args.pretrained)
    if isinstance(predictor, LearnedPredictor):
        if args.history is not None or args.horizon is not None:
            raise CftrajError(
                f"--history and --horizon are for the untrained models (cv, cv-sampled); "
                f"{predictor.name} reads its own ({predictor.context.n_hist} points, "
                f"{predictor.context.n_fut} steps of {predictor.context.dt:g} s)"
            )
        spec = predictor.context.window
    else:
        spec = untrained_window(args)
    # A scene too large for the model is refused before the file is parsed whole.
    n_agents = last_frame_agents(args.input)
    if n_agents is not None:
        check_scene_size(predictor, n_agents, str(args.input))
    scene = load_tracks(args.input, dt=args.dt, frame_step=args.frame_step)
    ids, pred = predict_scene(predictor, scene, spec)
    write_predictions(prediction_table(ids, pred, spec.dt), args.out)
    print(
        f"predicted {len(ids)} agents x {spec.n_fut} steps ({spec.n_fut * spec.dt:.1f} s) -> "
        f"{args.out}"
    )
    return 0


def untrained_window(args: argparse.Namespace) -> Any:
    """The window of an untrained model (constant velocity): ``--history`` and
    ``--horizon`` seconds at the input's ``--dt`` (``predict`` and ``view``)."""
    from cftraj.data.windows import WindowSpec
    from cftraj.errors import CftrajError

    # By default 3 s and 5 s, in whole steps of the input's --dt.
    history = args.dt * math.floor(3.0 / args.dt + 1e-9) if args.history is None else args.history
    horizon = args.dt * math.floor(5.0 / args.dt + 1e-9) if args.horizon is None else args.horizon
    for flag, value in (("--history", history), ("--horizon", horizon)):
        if not (value >= args.dt and value <= 3600):
            raise CftrajError(
                f"{flag} must be from --dt ({args.dt:g}) to 3600 seconds, got {value}"
            )
    try:
        return WindowSpec.from_seconds(history, horizon, args.dt)
    except ValueError as exc:
        raise CftrajError(f"--history/--horizon at --dt {args.dt:g}: {exc}") from None
