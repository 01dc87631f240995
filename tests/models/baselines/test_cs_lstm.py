"""CS-LSTM: maneuver labels, teacher forcing only in training, rows trained, export."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.errors import CftrajError
from cftraj.models import build_model
from cftraj.models.baselines.cs_lstm import CSLSTM, maneuvers_from_trajectory
from cftraj.models.components import (
    GridSpec,
    OccupiedSocialConvPooling,
    SocialConvPooling,
    grid_pairs,
)
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.models.baselines._helpers import assert_round_trip, short_run, toy_batch
from tests.models.components._batches import batch_from_rows, random_batch

CTX = ModelContext(WindowSpec(0.4, 4, 3), grid=GridSpec.metric(5, 3, 2.0))


def _moving(futures: list[list[list[float]]]) -> torch.Tensor:
    return torch.tensor(futures)


def test_maneuvers_from_trajectory_by_hand() -> None:
    # Four agents moving +x at 1 m/s (0.4 m per 0.4 s step) over 3 observed steps.
    hist = [[[-0.8, 0.0], [-0.4, 0.0], [0.0, 0.0]]] * 4
    batch = batch_from_rows(hist, [4], n_fut=2)
    batch.fut = _moving(
        [
            [[0.4, 0.0], [0.8, 0.0]],  # keep, normal
            [[0.4, 1.0], [0.8, 2.0]],  # 2 m to the left
            [[0.4, -1.0], [0.8, -2.0]],  # 2 m to the right
            [[0.1, 0.0], [0.2, 0.0]],  # 0.25 m/s: braking
        ]
    )
    lat, lon = maneuvers_from_trajectory(batch, lane_change_m=1.8, brake_ratio=0.8)
    assert lat.tolist() == [0, 1, 2, 0] and lon.tolist() == [0, 0, 0, 1]
    batch.fut_valid[3] = False
    batch.fut_valid[1, 1] = False  # the lateral offset is judged at the last valid step
    lat, lon = maneuvers_from_trajectory(batch)
    assert lat.tolist() == [0, 0, 2, -1] and lon.tolist() == [0, 0, 0, -1]


def test_labels_from_extras_and_the_error_without_them() -> None:
    batch = random_batch(0, [3, 2])
    batch.extras = {
        "lat_maneuver": torch.tensor([2, -1, 1, -1, 0], dtype=torch.int8),
        "lon_maneuver": torch.tensor([1, -1, 0, -1, 0], dtype=torch.int8),
    }
    derived = maneuvers_from_trajectory(batch)
    auto = build_model("cs-lstm", {"use_maneuvers": True}, CTX)
    lat, lon = auto.maneuver_targets(batch)  # type: ignore[attr-defined]
    assert lat.tolist()[::2] == [2, 1, 0] and lon.tolist()[::2] == [1, 0, 0]
    assert lat[1] == derived[0][1] and lon[3] == derived[1][3]
    strict = build_model("cs-lstm", {"use_maneuvers": True, "maneuver_labels": "extras"}, CTX)
    assert strict.maneuver_targets(batch)[0].tolist() == [2, -1, 1, -1, 0]  # type: ignore[attr-defined]
    batch.extras = {}
    with pytest.raises(CftrajError, match="maneuver_labels=auto or trajectory"):
        strict.train()
        strict(batch)


def test_eval_never_reads_ground_truth_maneuvers_or_the_future() -> None:
    torch.manual_seed(0)
    model = build_model("cs-lstm", {"use_maneuvers": True}, CTX)
    assert isinstance(model, CSLSTM) and isinstance(model.pool, SocialConvPooling)
    batch = random_batch(1, [3, 2])
    batch.extras = {
        "lat_maneuver": torch.zeros(5, dtype=torch.int8),
        "lon_maneuver": torch.zeros(5, dtype=torch.int8),
    }
    model.eval()
    with torch.no_grad():
        out = model(batch)
        corrupted = replace(
            batch,
            fut=batch.fut + 50.0,
            extras={
                "lat_maneuver": torch.full((5,), 2, dtype=torch.int8),
                "lon_maneuver": torch.ones(5, dtype=torch.int8),
            },
        )
        again = model(corrupted)
        torch.testing.assert_close(again.gaussian, out.gaussian)
        # The maneuver fed to the decoder is the most likely one.
        assert torch.equal(out.aux["lat_maneuver"], out.aux["lat_logits"].argmax(-1))
        # In training the labels are fed instead, so the prediction changes.
        model.train()
        teacher_forced = model(corrupted)
    assert torch.equal(teacher_forced.aux["lat_maneuver"], torch.full((5,), 2))
    assert not torch.allclose(teacher_forced.gaussian, again.gaussian)


@pytest.mark.parametrize("rows", ["focal", "ego"])
def test_train_rows_decodes_and_scores_only_those_rows(rows: str) -> None:
    torch.manual_seed(0)
    model = build_model("cs-lstm", {"train_rows": rows}, CTX)
    batch = random_batch(2, [3, 3])
    batch.focal = torch.tensor([0, 1, 1, 0, 0, 1]).bool()
    chosen = batch.focal if rows == "focal" else torch.tensor([1, 0, 0, 1, 0, 0]).bool()
    model.train()
    out = model(batch)
    assert torch.equal(out.aux["decoded"], chosen)
    moved = replace(batch, fut=torch.where(chosen[:, None, None], batch.fut, batch.fut + 9.0))
    torch.testing.assert_close(model.loss(moved, out)["loss"], model.loss(batch, out)["loss"])
    # Prediction covers every row, the same way for all of them.
    model.eval()
    full = build_model("cs-lstm", {}, CTX)
    full.load_state_dict(model.state_dict())
    full.eval()
    torch.testing.assert_close(model(batch).gaussian, full(batch).gaussian)


@pytest.mark.parametrize("maneuvers", [False, True])
def test_train_rows_pool_only_those_rows_as_full_pooling_would(maneuvers: bool) -> None:
    # Under train_rows=ego, training pools and decodes the ego rows alone; their
    # Gaussians, maneuvers and loss are what pooling every row and then keeping the
    # ego rows gives (the same weights, trained on every row, masked to the egos).
    torch.manual_seed(0)
    cfg = {"use_maneuvers": maneuvers, "maneuver_labels": "trajectory"}
    ego = build_model("cs-lstm", {**cfg, "train_rows": "ego"}, CTX)
    full = build_model("cs-lstm", cfg, CTX)
    full.load_state_dict(ego.state_dict())
    batch = random_batch(4, [4, 3, 5])
    rows = batch.window_ptr[:-1]
    ego.train(), full.train()
    out, ref = ego(batch), full(batch)
    assert torch.equal(out.aux["rows"], rows)
    torch.testing.assert_close(out.gaussian[rows], ref.gaussian[rows])
    torch.testing.assert_close(out.aux["social"], ref.aux["social"][rows])
    only = torch.zeros(batch.num_rows, dtype=torch.bool)
    only[rows] = True
    masked = replace(batch, fut_valid=batch.fut_valid & only[:, None])
    expected = full.loss(masked, ref)
    got = ego.loss(batch, out)
    if maneuvers:
        assert torch.equal(out.aux["lat_maneuver"], ref.aux["lat_maneuver"][rows])
        # The full model's cross-entropy covers every labelled row: the egos' alone here.
        lat, lon = full.maneuver_targets(batch)  # type: ignore[attr-defined]
        ce = F.cross_entropy(ref.aux["lat_logits"][rows], lat[rows]) + F.cross_entropy(
            ref.aux["lon_logits"][rows], lon[rows]
        )
        torch.testing.assert_close(got["maneuver_ce"], ce)
        torch.testing.assert_close(got["loss"], expected["nll"] + ce)
    else:
        torch.testing.assert_close(got["loss"], expected["loss"])


def test_trains_on_toy_with_maneuvers_and_round_trips(
    toy_dataset: DatasetInfo, tmp_path: Path
) -> None:
    # The point losses log as train_/val_mse and _dist beside the val_ade metric.
    cfg = {"use_maneuvers": True, "hidden_dim": 32, "decoder_dim": 32, "ade_weight": 1.0}
    run = short_run("cs-lstm", tmp_path, {**cfg, "mse_weight": 0.1})
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)


def test_occupied_conv_pooling_equals_social_conv_pooling() -> None:
    torch.manual_seed(0)
    batch = random_batch(3, [5, 1, 4, 3])
    pairs = grid_pairs(batch, GridSpec.metric(13, 3, 1.5))
    occupied = pairs.focal.unique().numel()
    assert 0 < occupied < batch.num_rows  # some rows have an empty grid
    plain = SocialConvPooling(8, (13, 3), conv1=6, conv2=4)
    fast = OccupiedSocialConvPooling(8, (13, 3), conv1=6, conv2=4)
    fast.load_state_dict(plain.state_dict())
    hidden = torch.randn(batch.num_rows, 8, requires_grad=True)
    want, got = plain(hidden, batch, pairs), fast(hidden, batch, pairs)
    torch.testing.assert_close(got, want)
    grads_want = torch.autograd.grad(want.square().sum(), [hidden, *plain.parameters()])
    grads_got = torch.autograd.grad(got.square().sum(), [hidden, *fast.parameters()])
    for a, b in zip(grads_got, grads_want, strict=True):
        torch.testing.assert_close(a, b)
    assert isinstance(build_model("cs-lstm", {}, CTX).pool, OccupiedSocialConvPooling)


@pytest.mark.parametrize(
    ("name", "cfg"),
    [
        ("cs-lstm", {"use_maneuvers": True}),
        ("cf-lstm", {"hidden_dim": 16, "frame": "heading", "matching": "none"}),
    ],
)
def test_bf16_precision_keeps_float32_outputs_close_to_fp32(name: str, cfg: dict) -> None:
    torch.manual_seed(0)
    batch = random_batch(5, [3, 2])
    fp32 = build_model(name, cfg, CTX)
    bf16 = build_model(name, {**cfg, "precision": "bf16"}, CTX)
    bf16.load_state_dict(fp32.state_dict())
    a, b = fp32.predict(batch), bf16.predict(batch)  # type: ignore[attr-defined]
    assert b.gaussian is not None and b.gaussian.dtype == torch.float32
    torch.testing.assert_close(b.gaussian, a.gaussian, rtol=0.05, atol=0.05)
    bf16.train()
    out = bf16(batch)
    bf16.loss(batch, out)["loss"].backward()
    assert all(p.grad is None or p.grad.dtype == torch.float32 for p in bf16.parameters())
