"""Inference on a user's tracks file: every agent at the last frame, from Python and the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from cftraj.cli import main
from cftraj.data.batch import scene_batch
from cftraj.data.registry import DatasetInfo
from cftraj.data.table import load_tracks
from cftraj.data.windows import WindowSpec
from cftraj.models import create_predictor
from cftraj.predict import predict_scene

from .conftest import toy_scene


def write_tracks(tmp_path: Path) -> Path:
    df = toy_scene(7, n_agents=5, n_frames=20)
    df.loc[len(df)] = (19, 99, 0.0, 0.0)  # appears only at the last frame
    path = tmp_path / "tracks.csv"
    df.to_csv(path, index=False)
    return path


def test_scene_batch_takes_the_last_frames(tmp_path: Path) -> None:
    scene = load_tracks(write_tracks(tmp_path), dt=0.2)  # decimated x2 for dt=0.4
    batch = scene_batch(scene, WindowSpec(dt=0.4, n_hist=8, n_fut=12))
    present = scene.valid[:, -1]
    assert batch.num_rows == int(present.sum()) and not batch.fut_valid.any()
    rows = np.nonzero(present)[0]
    # Last observed point is the last frame; the one before is two source frames back.
    np.testing.assert_allclose(batch.hist[:, -1].numpy(), scene.positions[rows, -1])
    ok = batch.hist_valid[:, -2].numpy()
    np.testing.assert_allclose(batch.hist[ok, -2].numpy(), scene.positions[rows[ok], -3])
    assert batch.hist_valid[-1].sum() == 1  # agent 99 has only the current point
    ids, pred = predict_scene(create_predictor("cv"), scene, WindowSpec(dt=0.4, n_hist=8, n_fut=12))
    assert list(ids) == list(scene.agent_ids[present]) and pred.mean.shape == (len(ids), 12, 2)


def test_cli_predict_and_python_api(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo
) -> None:
    run = vlstm_run
    tracks = write_tracks(tmp_path)
    out = tmp_path / "pred.csv"
    assert (
        main(
            [
                "predict",
                "--checkpoint",
                str(run),
                "--input",
                str(tracks),
                "--dt",
                "0.4",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    table = pd.read_csv(out)
    assert set(table.columns) >= {"agent_id", "step", "t", "x", "y", "sigma_x", "sigma_y", "rho"}
    assert table.groupby("agent_id").size().eq(12).all()
    assert np.isfinite(table[["x", "y"]].to_numpy()).all()
    import cftraj

    pred = cftraj.load_predictor(run).predict(load_tracks(tracks, dt=0.4))
    assert pred.mean.shape[1:] == (12, 2) and torch.isfinite(pred.mean).all()


def test_cli_predict_bad_input(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,agent,x,y\n0,1,0,0\n")
    run = vlstm_run
    assert (
        main(
            [
                "predict",
                "--checkpoint",
                str(run),
                "--input",
                str(bad),
                "--dt",
                "0.4",
                "--out",
                str(tmp_path / "p.csv"),
            ]
        )
        == 2
    )
    assert "missing required column 'agent_id'" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


def _predict(run: Path, tracks: Path, out: Path, *extra: str) -> int:
    return main(
        ["predict", "--checkpoint", str(run), "--input", str(tracks), "--out", str(out), *extra]
    )


def test_cli_predict_refuses_nan_weights_and_writes_nothing(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    from safetensors.torch import load_file, save_file

    weights = vlstm_run / "model.safetensors"
    state = load_file(str(weights))
    key = sorted(state)[-1]
    state[key] = torch.full_like(state[key], float("nan"))
    save_file(state, str(weights))
    out = tmp_path / "p.csv"
    assert _predict(vlstm_run, write_tracks(tmp_path), out, "--dt", "0.4") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"weight '{key}' holds NaN or inf" in err
    assert not out.exists()


@pytest.mark.parametrize("dt", ["1e-300", "1e300", "nan"])
def test_cli_predict_bounds_the_time_step(
    dt: str, vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo, capsys
) -> None:
    assert _predict(vlstm_run, write_tracks(tmp_path), tmp_path / "p.csv", "--dt", dt) == 2
    err = capsys.readouterr().err
    assert err.startswith("cftraj: error: --dt: dt must be a positive number of seconds")
    assert err.count("\n") == 1


def test_cli_predict_warns_once_about_millimetres_and_takes_a_frame_step(
    vlstm_run: Path, tmp_path: Path, toy_dataset: DatasetInfo, capsys
) -> None:
    df = toy_scene(7, n_agents=5, n_frames=20)
    df["frame"] *= 5
    df[["x", "y"]] *= 1000
    tracks = tmp_path / "mm.csv"
    df.to_csv(tracks, index=False)
    out = tmp_path / "p.csv"
    assert _predict(vlstm_run, tracks, out, "--dt", "0.4", "--frame-step", "5") == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"cftraj: warning: {tracks}: the agents move at")
    assert "millimetres" in err[0] and out.is_file()
