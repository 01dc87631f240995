"""Evaluation glue: collision kinds, JSON schema, averaging, and the CLI's errors."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from cftraj.cli import main
from cftraj.data.grid import GridSpec
from cftraj.data.registry import CollisionGeometry
from cftraj.data.scene import scene_from_table
from cftraj.data.windows import WindowSpec, make_windows
from cftraj.evaluate import evaluate_windows
from cftraj.models import create_predictor
from cftraj.results import average_results

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ethucy"


def head_on_scene() -> pd.DataFrame:
    """Two walkers approach head-on, then both stop 1 m apart (ground truth never touches).

    Constant velocity keeps them walking, so their predictions meet at x = 5.
    A third, far away, walks in parallel and never collides.
    """
    rows = []
    for f in range(6):
        a = min(f, 4) * 1.0  # walks +x until frame 4, then stands
        rows += [(f, 1, a, 0.0), (f, 2, 9.0 - a, 0.0), (f, 3, a, 50.0)]
    return pd.DataFrame(rows, columns=["frame", "agent_id", "x", "y"])


def test_collision_kinds_on_hand_built_scene() -> None:
    scene = scene_from_table(head_on_scene(), 1.0)
    ws = make_windows(scene, WindowSpec(dt=1.0, n_hist=3, n_fut=3))  # one window, t_obs=2
    assert ws.num_windows == 1 and ws.num_focal == 3
    n, m = evaluate_windows(
        create_predictor("cv"), ws, horizons=(1.0, 3.0), geometry=CollisionGeometry("circle", 0.1)
    )
    assert n == 3
    cr = m["collision_rate"]
    # Predictions: agents 1 and 2 meet (x=2+k, x=7-k cross at k=2.5); 3 is alone.
    assert cr["pred_pred"] == pytest.approx(2 / 3)
    # Ground truth: they stop at x=4 and x=5, 1 m apart: no collision.
    assert cr["gt"] == 0.0
    # Agent 1's prediction reaches x=5 at k=3, where agent 2 really stands: and vice versa.
    assert cr["pred_gt"] == pytest.approx(2 / 3)
    assert set(m["rmse"]) == {"1.0", "3.0"}


def test_average_results_is_unweighted_mean() -> None:
    a = {
        "model": "cv",
        "dataset": "d",
        "split": "a",
        "n_trajectories": 1,
        "metrics": {"ade": 1.0, "rmse": {"1.0": 2.0}, "collision_rate": {"gt": 0.0}},
    }
    b = {
        "model": "cv",
        "dataset": "d",
        "split": "b",
        "n_trajectories": 3,
        "metrics": {"ade": 3.0, "rmse": {"1.0": 4.0}, "collision_rate": {"gt": 0.5}},
    }
    avg = average_results([a, b])
    assert avg["split"] == "average" and avg["n_trajectories"] == 4
    assert avg["metrics"] == {"ade": 2.0, "rmse": {"1.0": 3.0}, "collision_rate": {"gt": 0.25}}


@pytest.mark.skipif(not DATA.is_dir(), reason="ETH/UCY not at ../shared/data/ethucy")
def test_cli_evaluate_writes_schema(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.json"
    rc = main(
        [
            "evaluate",
            "--model",
            "cv",
            "--dataset",
            "ethucy",
            "--data-dir",
            str(DATA),
            "--split",
            "zara1",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    written = json.loads(out.read_text())
    assert isinstance(written, list) and len(written) == 1  # a list, one split or many
    res = written[0]
    assert {"model", "dataset", "split", "n_trajectories", "metrics"} <= set(res)
    assert res["split"] == "zara1" and res["n_trajectories"] > 0
    assert set(res["metrics"]["collision_rate"]) == {"pred_pred", "pred_gt", "gt"}
    assert all(v > 0 for v in res["metrics"]["rmse"].values())
    assert "zara1" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "nope", "--dataset", "ethucy", "--data-dir", "."], "unknown model 'nope'"),
        (["--model", "cv", "--dataset", "nope", "--data-dir", "."], "unknown dataset 'nope'"),
        (["--model", "cv", "--dataset", "ethucy", "--data-dir", "/nonexistent"], "no such file"),
        (
            ["--model", "cv", "--dataset", "ethucy", "--data-dir", ".", "--split", "x"],
            "unknown split 'x'",
        ),
        (["--model", "cv", "--dataset", "ethucy", "--data-dir", "."], "not an ETH/UCY folder"),
        (
            ["--model", "cv", "--dataset", "ethucy", "--data-dir", ".", "--sample-spread", "2"],
            "apply to cv-sampled, s-gan (coupling) and the models that sample",
        ),
        (
            ["--model", "cv", "--dataset", "ethucy", "--data-dir", ".", "--joint-spread", "0.2"],
            "apply to a model with test-time joint selection",
        ),
    ],
)
def test_cli_errors_are_one_line(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_collision_rate_grows_with_horizon() -> None:
    scene = scene_from_table(head_on_scene(), 1.0)
    ws = make_windows(scene, WindowSpec(dt=1.0, n_hist=3, n_fut=3))
    _, m = evaluate_windows(
        create_predictor("cv"),
        ws,
        horizons=(1.0,),
        geometry=CollisionGeometry("circle", 0.1),
        collision_horizons=(1.0, 2.0, 3.0, 9.0),
    )
    at = m["collision_rate_at"]
    # The predictions meet at k = 2.5: not within 1 or 2 steps, within 3.
    assert set(at) == {"1.0", "2.0", "3.0"}
    assert at["1.0"]["pred_pred"] == at["2.0"]["pred_pred"] == 0.0
    assert at["3.0"]["pred_pred"] == pytest.approx(m["collision_rate"]["pred_pred"])


def _ethucy_copy(tmp_path: Path, zara01: str) -> Path:
    """An ETH/UCY folder whose zara1 test file is ``zara01`` (the other parts empty)."""
    for part in ("all_data", "train", "val"):
        (tmp_path / part).mkdir()
    (tmp_path / "all_data" / "crowds_zara01.txt").write_text(zara01)
    return tmp_path


def test_a_split_without_a_window_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one_agent = "".join(f"{10 * f}.0\t1.0\t{0.5 * f:.2f}\t0.00\n" for f in range(40))
    data = _ethucy_copy(tmp_path, one_agent)
    argv = ["evaluate", "--model", "cv", "--dataset", "ethucy", "--data-dir", str(data)]
    assert main([*argv, "--split", "zara1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("cftraj: error: "), err
    assert "no ethucy/zara1 test window to evaluate (a window needs at least 2 agent(s)" in err


def test_an_off_grid_frame_is_an_error_not_an_empty_evaluation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = [f"{10 * f}.0\t{a}.0\t{0.5 * f + a:.2f}\t{a}.00\n" for f in range(30) for a in (1, 2)]
    lines[21] = "103.0\t2.0\t7.0\t2.0\n"  # one stray frame id
    data = _ethucy_copy(tmp_path, "".join(lines))
    argv = ["evaluate", "--model", "cv", "--dataset", "ethucy", "--data-dir", str(data)]
    assert main([*argv, "--split", "zara1"]) == 2
    assert "crowds_zara01.txt: line 22: frame 103 is off the" in capsys.readouterr().err


def test_nan_predictions_name_the_window() -> None:
    import torch

    from cftraj.data.batch import collate_windows
    from cftraj.errors import CftrajError
    from cftraj.evaluate import Evaluator
    from cftraj.models.base import Prediction

    scene = scene_from_table(head_on_scene(), 1.0)
    ws = make_windows(scene, WindowSpec(dt=1.0, n_hist=3, n_fut=3))
    batch = collate_windows(ws, [0])
    pred = create_predictor("cv").predict(batch)
    mean = pred.mean.clone()
    mean[1, 2, 0] = float("nan")
    ev = Evaluator(3, 1.0, (1.0,), CollisionGeometry("circle", 0.1))
    with pytest.raises(CftrajError, match=r"predicted NaN or inf for window 0 \(row 1 .*mean"):
        ev.update(batch, Prediction(mean=mean))
    assert torch.isfinite(pred.mean).all()


def test_samples_sets_what_sampling_models_draw(tmp_path: Path, toy_dataset) -> None:  # noqa: ANN001
    from cftraj.evaluate import evaluate_splits

    entries = evaluate_splits(
        create_predictor("cv-sampled"), toy_dataset, tmp_path, ["main"], samples=7
    )
    m = entries[0]["metrics"]
    assert m["k"] == 7 and m["joint_min_ade"] >= m["min_ade"]
    plain = evaluate_splits(create_predictor("cv"), toy_dataset, tmp_path, ["main"], samples=7)
    assert "min_ade" not in plain[0]["metrics"]  # a point predictor stays one


def test_sampling_settings_reach_the_model_or_are_refused(tmp_path: Path, toy_dataset) -> None:  # noqa: ANN001
    from cftraj.errors import CftrajError
    from cftraj.evaluate import evaluate_splits, set_sampling
    from cftraj.models import build_model
    from cftraj.models.learned import ModelContext

    ctx = ModelContext(WindowSpec(1.0, 3, 3), grid=GridSpec.metric(5, 3, 2.0))
    model = build_model("v-lstm", {"hidden_dim": 8}, ctx, {"samples": 4})
    set_sampling(model, 0.5, "window")
    assert (model.sampling.spread, model.sampling.coupling) == (0.5, "window")
    set_sampling(model, None, None)  # leaves them as they are
    assert (model.sampling.spread, model.sampling.coupling) == (0.5, "window")
    with pytest.raises(CftrajError, match="must be > 0"):
        set_sampling(model, 0.0)
    with pytest.raises(CftrajError, match="agent or window"):
        set_sampling(model, coupling="scene")
    with pytest.raises(CftrajError, match="iid or sobol"):
        set_sampling(model, draws="halton")
    set_sampling(model, draws="sobol")
    assert model.sampling.draws == "sobol" and model.sampling.spread == 0.5
    set_sampling(model, shape="polar", mean="network")
    assert (model.sampling.shape, model.sampling.mean) == ("polar", "network")
    with pytest.raises(CftrajError, match="gaussian or polar"):
        set_sampling(model, shape="curved")
    with pytest.raises(CftrajError, match="selected or network"):
        set_sampling(model, mean="median")
    sampled = create_predictor("cv-sampled")
    set_sampling(sampled, coupling="window", draws="sobol")
    assert (sampled.sampling.coupling, sampled.sampling.draws) == ("window", "sobol")
    set_sampling(sampled, 0.5)
    assert sampled.sampling.spread == 0.5 and sampled.sampling.coupling == "window"
    with pytest.raises(CftrajError, match="always turns and scales constant velocity"):
        set_sampling(sampled, shape="gaussian")
    vae = build_model("vae", {"hidden_dim": 8}, ctx)
    set_sampling(vae, 0.5)
    with pytest.raises(CftrajError, match="--sample-mean: vae samples its latent"):
        set_sampling(vae, mean="network")
    gan = build_model("s-gan", {"encoder_dim": 8, "decoder_dim": 8, "noise_dim": 2}, ctx)
    set_sampling(gan, coupling="window")
    assert gan.sampling.coupling == "window" and gan.config.noise_mix == "agent"
    with pytest.raises(CftrajError, match="only the coupling"):
        set_sampling(gan, draws="sobol")
    with pytest.raises(CftrajError, match="cv draws its samples otherwise"):
        set_sampling(create_predictor("cv"), coupling="window")
    set_sampling(create_predictor("cv"))  # nothing asked, nothing refused
    test = evaluate_splits(create_predictor("cv"), toy_dataset, tmp_path, ["main"])
    val = evaluate_splits(create_predictor("cv"), toy_dataset, tmp_path, ["main"], part="val")
    assert "part" not in test[0] and val[0]["part"] == "val"
    assert (
        val[0]["n_trajectories"] != test[0]["n_trajectories"]
        or val[0]["metrics"] != test[0]["metrics"]
    )
    with pytest.raises(CftrajError, match="part must be test or val"):
        evaluate_splits(create_predictor("cv"), toy_dataset, tmp_path, ["main"], part="train")


def test_selection_settings_reach_the_model_or_are_refused() -> None:
    from cftraj.errors import CftrajError
    from cftraj.evaluate import set_selection
    from cftraj.models import build_model
    from cftraj.models.learned import ModelContext

    grid = GridSpec.metric(5, 3, 2.0)
    ctx = ModelContext(WindowSpec(0.4, 4, 3), grid=grid, collision=CollisionGeometry("circle", 0.1))
    model = build_model("v-lstm", {"hidden_dim": 8}, ctx, {"joint_samples": 8})
    set_selection(model, 0.5, 3.0)
    assert (model.sampling.joint_spread, model.sampling.joint_collision_weight) == (0.5, 3.0)
    set_selection(model, None, None)  # leaves them as they are
    assert (model.sampling.joint_spread, model.sampling.joint_collision_weight) == (0.5, 3.0)
    set_selection(model, weight=0.0)  # free collisions: a legal setting
    assert model.sampling.joint_spread == 0.5 and model.sampling.joint_collision_weight == 0.0
    with pytest.raises(CftrajError, match="--joint-spread must be > 0"):
        set_selection(model, 0.0)
    with pytest.raises(CftrajError, match="--joint-weight must be >= 0"):
        set_selection(model, weight=-1.0)
    plain = build_model("v-lstm", {"hidden_dim": 8}, ctx)
    with pytest.raises(CftrajError, match="v-lstm has none"):
        set_selection(plain, 0.5)
    with pytest.raises(CftrajError, match="cv has none"):
        set_selection(create_predictor("cv"), weight=1.0)
    set_selection(create_predictor("cv"))  # nothing asked, nothing refused


def test_collision_recall_and_false_rate_against_a_direct_count() -> None:
    """Hand-built windows whose agents each stand on one of a few spots 100 m apart, in
    the truth and in the prediction: two agents collide exactly when they share a spot.
    A direct loop over rows counts the recall and the false collisions."""
    import numpy as np
    import torch

    from cftraj.evaluate import Evaluator
    from cftraj.models.base import Prediction
    from tests.models.components._batches import batch_from_rows

    rng = np.random.default_rng(4)
    counts = [int(c) for c in rng.integers(2, 6, size=40)]
    n, f = sum(counts), 3
    spots = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [100.0, 100.0], [200.0, 0.0]])
    gt_spot, pred_spot = rng.integers(0, 5, size=n), rng.integers(0, 5, size=n)
    hist = np.repeat(spots[gt_spot][:, None], 2, axis=1) + [[-1.0, 0.0], [0.0, 0.0]]
    valid = np.ones((n, 2), dtype=bool)
    valid[rng.random(n) < 0.2, 0] = False  # not focal: scored against, not scored
    batch = batch_from_rows(hist, counts, hist_valid=valid, n_fut=f)
    batch.fut = torch.as_tensor(np.repeat(spots[gt_spot][:, None], f, axis=1), dtype=torch.float32)
    pred = torch.as_tensor(np.repeat(spots[pred_spot][:, None], f, axis=1), dtype=torch.float32)
    ev = Evaluator(f, 0.4, (1.2,), CollisionGeometry("circle", 0.1))
    ev.update(batch, Prediction(mean=pred))
    m = ev.compute()

    window = batch.window.numpy()
    focal = batch.focal.numpy()
    expected = {}
    for kind, mine, theirs in (
        ("pred_pred", pred_spot, pred_spot),
        ("pred_gt", pred_spot, gt_spot),
    ):
        true = caught = false = scored = 0
        for i in range(n):
            if not focal[i]:
                continue
            others = [j for j in range(n) if j != i and window[j] == window[i]]
            truly = any(gt_spot[j] == gt_spot[i] for j in others)
            predicted = any(theirs[j] == mine[i] for j in others)
            scored += 1
            true += truly
            caught += truly and predicted
            false += predicted and not truly
        expected[kind] = (scored, true, caught, false)
        assert m["collision_counts"][kind] == dict(zip(("agents", "true", "caught", "false"),
                                                       expected[kind], strict=True))  # fmt: skip
        assert m["collision_recall"][kind] == pytest.approx(caught / true)
        assert m["collision_false_rate"][kind] == pytest.approx(false / scored)
    assert 0 < expected["pred_pred"][2] < expected["pred_pred"][1]  # the test can tell


def test_the_average_pools_collision_recall_over_splits() -> None:
    def entry(split: str, true: int, caught: int, false: int, agents: int) -> dict:
        counts = {"agents": agents, "true": true, "caught": caught, "false": false}
        metrics = {
            "ade": 1.0,
            "collision_recall": {"pred_pred": caught / true if true else None},
            "collision_false_rate": {"pred_pred": false / agents},
            "collision_counts": {"pred_pred": counts},
        }
        return {"model": "m", "dataset": "d", "split": split, "n_trajectories": agents,
                "metrics": metrics}  # fmt: skip

    # The highway has no true collision: its recall is undefined, the pool's is not.
    avg = average_results([entry("highway", 0, 0, 5, 100), entry("local", 4, 1, 2, 50)])
    m = avg["metrics"]
    assert m["collision_recall"] == {"pred_pred": 1 / 4}
    assert m["collision_false_rate"] == {"pred_pred": pytest.approx(7 / 150)}
    assert m["collision_counts"]["pred_pred"] == {"agents": 150, "true": 4, "caught": 1,
                                                   "false": 7}  # fmt: skip
    none = average_results([entry("a", 0, 0, 1, 10), entry("b", 0, 0, 0, 10)])
    assert none["metrics"]["collision_recall"] == {"pred_pred": None}


def test_a_model_evaluated_on_another_kind_of_data_is_warned_about(
    tmp_path: Path, vlstm_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # vlstm_run was trained on the toy dataset: no warning there.
    args = ["evaluate", "--dataset", "toy", "--data-dir", str(tmp_path), "--split", "main"]
    assert main([*args, "--checkpoint", str(vlstm_run)]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main([*args, "--model", "cv"]) == 0  # nothing trained, nothing to transfer
    assert "warning" not in capsys.readouterr().err
    # The packaged weights were trained on the synthetic benchmark.
    assert main([*args, "--model", "v-lstm", "--pretrained"]) == 0
    err = capsys.readouterr().err
    assert "warning: the packaged v-lstm was trained on 'synthetic' data" in err
    assert "evaluated on 'toy'" in err and "docs/transfer.md" in err
