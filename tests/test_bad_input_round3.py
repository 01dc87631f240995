"""Bad input, round three: outputs kept out of every input, finished runs checked,
resource bounds decided before allocation, devices checked, and the smaller things a
user meets (constant velocity on a CSV, evaluate's list, --threads anywhere, hints)."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from cftraj.cli import main
from cftraj.data.registry import DatasetInfo
from cftraj.errors import CftrajError


def _one_error(capsys: pytest.CaptureFixture[str], pattern: str) -> None:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("cftraj: error: "), err
    assert pattern in err[0], err[0]


def _tracks(path: Path, n_agents: int = 3, n_frames: int = 12) -> Path:
    rows = [(f, a, 0.4 * f, 3.0 * a) for a in range(n_agents) for f in range(n_frames)]
    pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"]).to_csv(path, index=False)
    return path


def test_outputs_inside_what_a_command_reads_are_refused(
    vlstm_run: Path, tmp_path: Path, ethucy_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "eth"
    shutil.copytree(ethucy_dir, data)
    zara = data / "all_data" / "crowds_zara01.txt"
    before = {p: p.read_bytes() for p in (zara, vlstm_run / "model.safetensors")}
    ev = ["evaluate", "--model", "cv", "--dataset", "ethucy", "--data-dir", str(data)]
    assert main([*ev, "--split", "zara1", "--out", str(zara)]) == 2
    _one_error(capsys, "is inside the input folder")
    tracks = _tracks(tmp_path / "tracks.csv")
    pr = ["predict", "--checkpoint", str(vlstm_run), "--input", str(tracks), "--dt", "0.4"]
    assert main([*pr, "--out", str(vlstm_run / "model.safetensors")]) == 2
    _one_error(capsys, "which the command reads")
    curves = ["plot", "curves", str(vlstm_run), "--out"]
    assert main([*curves, str(vlstm_run / "logs" / "version_0" / "metrics.csv")]) == 2
    _one_error(capsys, "which the command reads")
    assert {p: p.read_bytes() for p in before} == before


def test_predict_runs_constant_velocity_on_a_users_csv(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tracks = _tracks(tmp_path / "tracks.csv")
    out = tmp_path / "pred.csv"
    for extra in ([], ["--pretrained"]):
        args = ["predict", "--model", "cv", *extra, "--input", str(tracks), "--dt", "0.4"]
        assert main([*args, "--history", "1.2", "--horizon", "2", "--out", str(out)]) == 0
        pred = pd.read_csv(out)
        assert len(pred) == 3 * 5 and pred["t"].max() == pytest.approx(2.0)
        # At 1 m/s along x, 0.4 s steps: the last point 4.4 m, then 0.4 m a step.
        first = pred[(pred.agent_id == 0) & (pred.step == 1)].iloc[0]
        assert (first.x, first.y) == pytest.approx((4.8, 0.0))
    assert main(["predict", "--model", "cv", "--input", str(tracks), "--dt", "0.4",
                 "--horizon", "0.1", "--out", str(out)]) == 2  # fmt: skip
    _one_error(capsys, "--horizon must be from --dt")


def test_scenes_too_large_are_refused_before_the_model_and_parts_give_the_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import cftraj.predict as predict_mod
    from cftraj.data.table import load_tracks
    from cftraj.data.windows import WindowSpec
    from cftraj.models import build_model, create_predictor
    from cftraj.models.learned import ModelContext

    scene = load_tracks(_tracks(tmp_path / "t.csv", n_agents=7), dt=0.4)
    spec = WindowSpec(dt=0.4, n_hist=4, n_fut=3)
    vlstm = build_model("v-lstm", {"hidden_dim": 8}, ModelContext(spec))
    slstm = build_model("s-lstm", {"hidden_dim": 8}, ModelContext(spec))
    assert vlstm.rows_independent and not slstm.rows_independent
    _, whole = predict_mod.predict_scene(vlstm, scene, spec)
    monkeypatch.setattr(predict_mod, "ROW_CHUNK", 2)
    _, parts = predict_mod.predict_scene(vlstm, scene, spec)
    # The same numbers but for float rounding (matrix products of other sizes).
    torch.testing.assert_close(parts.mean, whole.mean, rtol=0, atol=1e-5)
    torch.testing.assert_close(parts.gaussian, whole.gaussian, rtol=0, atol=1e-5)
    monkeypatch.setattr(predict_mod, "MAX_POOLED_AGENTS", 6)
    start = time.perf_counter()
    with pytest.raises(CftrajError, match="7 agents at the last frame, more than s-lstm"):
        predict_mod.predict_scene(slstm, scene, spec)
    assert time.perf_counter() - start < 1.0
    predict_mod.predict_scene(create_predictor("cv"), scene, spec)  # cv has no pairs


def test_devices_and_accelerators_are_checked_first(
    tmp_path: Path, toy_dataset: DatasetInfo, capsys: pytest.CaptureFixture[str]
) -> None:
    ev = ["evaluate", "--model", "cv", "--dataset", "toy", "--data-dir", str(tmp_path)]
    assert main([*ev, "--device", "foo"]) == 2
    _one_error(capsys, "'foo' is not a torch device")
    if not torch.cuda.is_available():
        assert main([*ev, "--device", "cuda"]) == 2
        _one_error(capsys, "no CUDA device")
        run = tmp_path / "run"
        tr = ["train", "v-lstm", "--dataset", "toy", "--data-dir", str(tmp_path)]
        assert main([*tr, "--out", str(run), "--accelerator", "gpu"]) == 2
        _one_error(capsys, "--accelerator gpu")
        assert not run.exists()  # nothing left behind
    assert main(["train", "v-lstm", "--dataset", "toy", "--data-dir", str(tmp_path),
                 "--out", str(tmp_path / "r"), "--accelerator", "tpuu"]) == 2  # fmt: skip
    _one_error(capsys, "choose from cpu, gpu")


def test_bounds_are_decided_before_the_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = ["simulate", "--out", str(tmp_path / "s")]
    for extra, pattern in (
        (["--seed", "-1"], "--seed must be from 0"),
        (["--clips", "1000000000"], "--clips must be from 1 to 1,000,000"),
        (["--clips", "0"], "--clips must be from 1"),
    ):
        start = time.perf_counter()
        assert main([*sim, *extra]) == 2
        assert time.perf_counter() - start < 2.0
        _one_error(capsys, pattern)
    assert not (tmp_path / "s").exists()
    assert main(["--threads", "100000", "stats", str(tmp_path)]) == 2
    _one_error(capsys, "--threads must be from 1 to")
    ev = ["evaluate", "--model", "cv-sampled", "--dataset", "ethucy", "--data-dir", str(tmp_path)]
    assert main([*ev, "--samples", "100000000"]) == 2
    _one_error(capsys, "--samples must be from 1 to 10,000")


def test_sample_memory_is_checked_before_a_batch_is_sampled() -> None:
    from cftraj.evaluate import check_sample_memory
    from cftraj.models import create_predictor
    from cftraj.sampling import SamplingConfig

    predictor = create_predictor("cv-sampled", sampling=SamplingConfig(samples=10_000))
    check_sample_memory(predictor, 100, 12)  # 0.4 GB: fine
    with pytest.raises(CftrajError, match="lower --samples or --batch-size"):
        check_sample_memory(predictor, 2_000, 50)


def test_threads_after_the_command_too(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    try:
        assert main(["stats", str(tmp_path), "--threads", "2"]) == 2  # no dataset there
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(1)


def test_damaged_project_files_are_named(
    vlstm_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "syn"
    data.mkdir()
    (data / "manifest.json").write_text("[1, 2]")
    assert main(["stats", str(data)]) == 2
    _one_error(capsys, "manifest.json: not a cftraj synthetic dataset manifest: expected a JSON")
    (vlstm_run / "logs" / "version_0" / "metrics.csv").write_bytes(b"\x00\xff\xfe\x00 binary")
    assert main(["plot", "curves", str(vlstm_run), "--out", str(tmp_path / "c.png")]) == 2
    _one_error(capsys, "metrics.csv: not a metrics.csv cftraj wrote")


def test_hints_that_fit(tmp_path: Path) -> None:
    from cftraj.data.ngsim.raw import match_columns
    from cftraj.data.table import load_tracks

    semi = tmp_path / "semi.csv"
    semi.write_text("frame;agent_id;x;y\n0;1;0;0\n")
    with pytest.raises(CftrajError, match="looks semicolon-separated"):
        load_tracks(semi, dt=0.1)
    header = ["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y"]
    wanted = {"id": "Vehicle_ID", "frame": "Frame_ID", "lane": "Lane_ID"}
    with pytest.raises(CftrajError) as info:
        match_columns(tmp_path / "x.csv", header, wanted)
    assert "missing column 'Lane_ID'" in str(info.value) and "did you mean" not in str(info.value)
    with pytest.raises(CftrajError, match="did you mean 'Lane_IDs'"):
        match_columns(tmp_path / "x.csv", [*header, "Lane_IDs"], wanted)
    tracks = tmp_path / "t.csv"
    tracks.write_text("frame,agentid,x,y\n0,1,0,0\n")
    with pytest.raises(CftrajError, match="did you mean 'agentid'"):
        load_tracks(tracks, dt=0.1)


def test_the_agents_at_the_last_frame_are_counted_before_the_file_is_parsed(
    tmp_path: Path,
) -> None:
    from cftraj.data.table import last_frame_agents

    tracks = _tracks(tmp_path / "t.csv", n_agents=5)
    df = pd.read_csv(tracks)
    df = df[~((df.agent_id == 4) & (df.frame == df.frame.max()))]  # one gone at the end
    df.rename(columns={"frame": "Frame"}).to_csv(tracks, index=False)
    assert last_frame_agents(tracks) is None  # other spelling: the full load decides
    df.to_csv(tracks, index=False)
    assert last_frame_agents(tracks) == 4
    df.to_parquet(tmp_path / "t.parquet")
    assert last_frame_agents(tmp_path / "t.parquet") == 4
    df.to_csv(tmp_path / "t.tsv", sep="\t", index=False)
    assert last_frame_agents(tmp_path / "t.tsv") == 4
    (tmp_path / "t16.csv").write_bytes(df.to_csv(index=False).encode("utf-16"))
    assert last_frame_agents(tmp_path / "t16.csv") is None
    assert last_frame_agents(tmp_path / "missing.csv") is None
