"""cftraj view without a browser: what the page holds, against the hand-worked scene of
``_scenes.py``, the window picker's order, the page's size and its refusals."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from cftraj.cli import main
from cftraj.data.batch import collate_windows
from cftraj.data.registry import CollisionGeometry
from cftraj.data.table import load_tracks
from cftraj.data.windows import WindowSpec, make_windows
from cftraj.models.base import Prediction
from cftraj.viz.scene_view import WindowScore, _model_view, rank_windows
from cftraj.viz.view_page import page_html
from tests.viz._scenes import AGENT_A, AGENT_B, COLLISION_STEP, DT, head_on_tracks


def _page_data(path: Path) -> dict:
    text = path.read_text()
    return json.loads(re.search(r'id="cftraj-data">(.*?)</script>', text, re.S).group(1))


@pytest.fixture
def head_on_page(tmp_path: Path) -> Path:
    tracks = head_on_tracks(tmp_path / "tracks.csv")
    out = tmp_path / "scene.html"
    assert main(["view", "--model", "cv", "--input", str(tracks), "--dt", str(DT),
                 "--out", str(out)]) == 0  # fmt: skip
    return out


def test_the_page_holds_the_hand_worked_collisions_and_errors(head_on_page: Path) -> None:
    data = _page_data(head_on_page)
    assert (data["n_hist"], data["n_fut"], data["dt"]) == (7, 10, DT)
    assert data["geometry"] == {"kind": "circle", "radius": 0.1}
    (window,) = data["windows"]
    ids = [a["id"] for a in window["agents"]]
    a, b = ids.index(AGENT_A), ids.index(AGENT_B)
    cv = window["models"]["cv"]
    by_kind = {(c["kind"], c["agent"]): c for c in cv["collisions"]}
    # Both predictions meet at x = 0, 4 s after the last observed frame: step 7.
    for agent in (a, b):
        hit = by_kind[("pred_pred", agent)]
        assert (hit["step"], hit["x"], hit["y"]) == (COLLISION_STEP, 0.0, 0.0)
    # B's straight prediction meets A's true (straight) future; A's never meets B's
    # true future, which turns away; the true futures never collide.
    assert ("pred_gt", b) in by_kind and ("pred_gt", a) not in by_kind
    assert not any(kind == "gt" for kind, _ in by_kind)
    assert window["pred_pred"] == {"cv": 2}
    # A walks straight: constant velocity is exact. B's error at 5 s: it turned away
    # 2.5 m sideways (0.5 m/s for 5 s).
    assert cv["ade"][a] == 0.0 and cv["fde"][b] == pytest.approx(2.5, abs=0.01)
    assert window["agents"][a]["speed"] == pytest.approx(1.0, abs=0.01)
    assert window["agents"][a]["hist"][-1] == [-4.0, 0.0]


def test_the_page_fetches_nothing(head_on_page: Path) -> None:
    text = head_on_page.read_text()
    assert not re.search(r"https?://|//cdn|<link|<script src|<img src|@import", text)


def test_data_cannot_end_the_script_element() -> None:
    text = page_html({"title": "</script><script>alert(1)</script>", "windows": []})
    assert text.count("</script>") == 2  # the data's and the viewer's own
    assert "&lt;/script&gt;" in text.split("<style>")[0]  # the <title>


def test_the_picker_orders_by_collisions_then_error() -> None:
    scores = [
        WindowScore(0, collisions=0, ade=3.0, agents=9),
        WindowScore(1, collisions=2, ade=1.0, agents=2),
        WindowScore(2, collisions=2, ade=2.0, agents=4),
        WindowScore(3, collisions=0, ade=float("nan"), agents=5),
    ]
    assert [s.window for s in rank_windows(scores, "collisions", 3)] == [2, 1, 0]
    assert [s.window for s in rank_windows(scores, "errors", 4)] == [0, 2, 1, 3]
    assert [s.window for s in rank_windows(scores, "agents", 2)] == [0, 3]
    with pytest.raises(ValueError, match="pick must be one of"):
        rank_windows(scores, "nearest", 1)


def test_a_window_of_50_agents_and_three_models_is_far_under_10_mb(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rows = [(f, i, i * 3.0 + 1.2 * f * 0.2 + rng.normal(0, 0.05), rng.normal(0, 0.05) + i % 5)
            for f in range(41) for i in range(50)]  # fmt: skip
    tracks = tmp_path / "t.csv"
    np.savetxt(tracks, rows, delimiter=",", header="frame,agent_id,x,y", comments="", fmt="%.4f")
    scene = load_tracks(tracks, dt=0.2)
    ws = make_windows(scene, WindowSpec(dt=0.2, n_hist=16, n_fut=25))
    batch = collate_windows(ws, [0])
    n = batch.num_rows
    gen = torch.Generator().manual_seed(0)
    pred = Prediction(
        mean=batch.fut + 0.5,
        gaussian=torch.cat(
            [batch.fut, torch.rand(n, 25, 2, generator=gen) + 0.1, torch.zeros(n, 25, 1)], -1
        ),  # fmt: skip
        samples=batch.fut[:, None] + torch.randn(n, 20, 25, 2, generator=gen),
    )
    model = _model_view(batch, pred, CollisionGeometry("box"), samples=20)
    agents = [{"id": i, "hist": [[1.0, 2.0]] * 16, "fut": [[1.0, 2.0]] * 25} for i in range(n)]
    window = {"label": "w", "agents": agents, "models": {"a": model, "b": model, "c": model}}
    size = len(page_html({"title": "t", "windows": [window]}).encode())
    assert n == 50 and size < 10 * 2**20 and size > 100_000  # samples at centimetres


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--out", "{tmp}/v.png"], "name it .html"),
        (["--dataset", "ethucy", "--out", "{tmp}/v.html"], "or --input tracks.csv"),
        (["--window", "5", "--out", "{tmp}/v.html"], "windows 0 to 0"),
        (["--clip", "7", "--out", "{tmp}/v.html"], "--clip 7: no window of that clip"),
        (["--windows", "0", "--out", "{tmp}/v.html"], "--windows must be from 1 to 50"),
        (["--samples", "101", "--out", "{tmp}/v.html"], "--samples must be from 0 to 100"),
    ],
)
def test_bad_requests_are_refused_by_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    tracks = head_on_tracks(tmp_path / "tracks.csv")
    argv = ["view", "--model", "cv", "--input", str(tracks), "--dt", str(DT)]
    argv += [e.format(tmp=tmp_path) for e in extra]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.glob("v.*"))


def test_compare_refuses_a_name_twice_and_a_model_beside_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tracks = head_on_tracks(tmp_path / "tracks.csv")
    base = ["view", "--input", str(tracks), "--dt", str(DT), "--out", str(tmp_path / "v.html")]
    assert main([*base, "--compare", "cv,cv"]) == 2
    assert "--compare names cv twice" in capsys.readouterr().err
    assert main([*base, "--compare", "cv", "--model", "cv"]) == 2
    assert "not both" in capsys.readouterr().err


def test_the_ethucy_form_and_the_picker(tmp_path: Path) -> None:
    ethucy = Path(__file__).resolve().parents[3] / "shared" / "data" / "ethucy"
    if not ethucy.is_dir():
        pytest.skip(f"no ETH/UCY data at {ethucy}")
    out = tmp_path / "v.html"
    argv = ["view", "--model", "cv", "--dataset", "ethucy", "--data-dir", str(ethucy),
            "--split", "zara1", "--windows", "3", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    windows = _page_data(out)["windows"]
    counts = [w["pred_pred"]["cv"] for w in windows]
    assert len(windows) == 3 and counts == sorted(counts, reverse=True) and counts[0] > 0


@pytest.mark.parametrize(("asked", "shown"), [(0, None), (3, 3), (50, 50)])
def test_the_page_holds_the_samples_asked_for(
    tmp_path: Path, asked: int, shown: int | None
) -> None:
    # cv-sampled always samples (at least one): with 0 asked the page shows none.
    tracks = head_on_tracks(tmp_path / "tracks.csv")
    out = tmp_path / "v.html"
    argv = ["view", "--model", "cv-sampled", "--input", str(tracks), "--dt", str(DT),
            "--samples", str(asked), "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    samples = _page_data(out)["windows"][0]["models"]["cv-sampled"]["samples"]
    assert (None if samples is None else len(samples[0])) == shown


def test_an_untrained_model_reads_the_window_predict_reads(tmp_path: Path) -> None:
    # --history and --horizon as in cftraj predict: 2 s and 3 s at 0.5 s.
    tracks = head_on_tracks(tmp_path / "tracks.csv")
    out = tmp_path / "v.html"
    argv = ["view", "--model", "cv", "--input", str(tracks), "--dt", str(DT), "--history",
            "2", "--horizon", "3", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    data = _page_data(out)
    assert (data["n_hist"], data["n_fut"]) == (5, 6)
