"""``cftraj predict``: futures of every agent at the last frame of your own tracks file."""

from __future__ import annotations

import argparse
from pathlib import Path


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
    p.add_argument("--model", default=None, help="with --pretrained: a packaged model's name")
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cftraj.data.table import check_dt, load_tracks
    from cftraj.errors import CftrajError
    from cftraj.io import check_output_file
    from cftraj.models import get_predictor
    from cftraj.models.learned import LearnedPredictor
    from cftraj.predict import predict_scene, prediction_table, write_predictions

    check_dt(args.dt, "--dt")
    if args.frame_step is not None and args.frame_step < 1:
        raise CftrajError(f"--frame-step must be >= 1, got {args.frame_step}")
    check_output_file(args.out, inputs=[args.input])
    if args.checkpoint is None and not args.pretrained:
        raise CftrajError("give --checkpoint RUN_DIR, or --model NAME --pretrained")
    predictor = get_predictor(args.model, args.checkpoint, args.pretrained)
    if not isinstance(predictor, LearnedPredictor):
        raise CftrajError(f"model {predictor.name!r} has no time step to read tracks at")
    scene = load_tracks(args.input, dt=args.dt, frame_step=args.frame_step)
    c = predictor.context
    ids, pred = predict_scene(predictor, scene, c.window)
    write_predictions(prediction_table(ids, pred, c.dt), args.out)
    print(f"predicted {len(ids)} agents x {c.n_fut} steps ({c.n_fut * c.dt:.1f} s) -> {args.out}")
    return 0
