"""``cftraj plot mixture``: the figure is written, and bad arguments fail cleanly."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
import torch

from cftraj.commands import plot
from cftraj.data.batch import collate_windows
from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError
from cftraj.models import build_model
from cftraj.models.learned import ModelContext, save_model
from cftraj.viz.mixture import mixture_figure, save_figure

SMALL = {"latent_dim": 8, "hidden_dim": 16, "gru_dim": 16, "max_agents": 6, "n_components": 3}


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="cftraj")
    plot.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@pytest.fixture
def teacher_dir(tmp_path: Path, toy_dataset: DatasetInfo) -> Path:
    torch.manual_seed(0)
    model = build_model("teacher", SMALL, ModelContext(WindowSpec(0.4, 8, 12), dataset="toy"))
    batch = collate_windows(toy_dataset.load(tmp_path, "main", "train"), list(range(16)))
    model.train()
    model.loss(batch, model(batch))  # seeds the global mixture
    model.eval()
    save_model(model, tmp_path / "teacher")
    return tmp_path / "teacher"


def base_args(tmp_path: Path, teacher_dir: Path, *extra: str) -> list[str]:
    return [
        "plot",
        "mixture",
        "--teacher",
        str(teacher_dir),
        "--dataset",
        "toy",
        "--data-dir",
        str(tmp_path / "teacher"),  # the toy dataset reads no files
        "--out",
        str(tmp_path / "fig.png"),
        *extra,
    ]


@pytest.mark.parametrize(
    "extra", [["--clip", "3"], ["--clip", "toy201", "--mixture", "global", "--future"]]
)
def test_plot_mixture_writes_a_png(tmp_path: Path, teacher_dir: Path, extra: list[str]) -> None:
    args = parse(base_args(tmp_path, teacher_dir, *extra))
    assert args.func is plot.run and args.kind == "mixture"
    assert args.func(args) == 0
    out = tmp_path / "fig.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert not list(tmp_path.glob(".fig.png.*.tmp"))  # written atomically, nothing left over


def test_plot_mixture_errors(tmp_path: Path, teacher_dir: Path) -> None:
    for extra, message in (
        (["--clip", "nope"], "no clip of that name"),
        (["--clip", "99999"], "not a window index"),
        (["--clip", "0", "--agent", "12345"], "not in window 0"),
    ):
        args = parse(base_args(tmp_path, teacher_dir, *extra))
        with pytest.raises(CftrajError, match=message):
            args.func(args)
    with pytest.raises(SystemExit):
        parse(["plot"])  # a kind is required


def test_resolve_window_prefers_clip_names() -> None:
    names, index = ["a", "7", "b"], np.array([0, 0, 2, 1, 1])
    assert plot.resolve_window(names, index, 5, "b") == 2
    assert plot.resolve_window(names, index, 5, "7") == 3  # a clip named "7", not window 7
    assert plot.resolve_window(names, index, 5, "4") == 4


def test_figure_has_both_panels(tmp_path: Path) -> None:
    hist = np.cumsum(np.ones((3, 8, 2)), axis=1) * [[[1.0, 0.5]], [[0.5, 1.0]], [[-1, 0.2]]]
    valid = np.ones((3, 8), dtype=bool)
    valid[2, :3] = False
    resp = np.full((8, 2), 0.5)
    fig = mixture_figure(hist, valid, 0, ["a", "b", "c"], resp, valid[2], np.array([0.3, 0.7]), 0.4)
    tracks, resp_ax, weights_ax = fig.axes
    assert tracks.get_aspect() == 1.0 and resp_ax.get_ylim() == (0.0, 1.0)
    assert [t.get_text() for t in tracks.texts] == ["b", "c", "a"]
    assert save_figure(fig, tmp_path / "f.png").stat().st_size > 0
