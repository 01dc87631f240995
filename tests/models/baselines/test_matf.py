"""MATF GAN: placement on the window's tensor, fusion, samples, training, export."""

from __future__ import annotations

from pathlib import Path

import torch

from cftraj.data.registry import DatasetInfo
from cftraj.data.windows import WindowSpec
from cftraj.models import build_model
from cftraj.models.baselines.matf import MATFGAN, window_placement
from cftraj.models.components import GridSpec
from cftraj.models.learned import ModelContext
from tests._logs import val_losses
from tests.models.baselines._helpers import (
    assert_ignores_the_future,
    assert_round_trip,
    short_run,
    toy_batch,
)
from tests.models.components._batches import batch_from_rows, random_batch, two_point_history

CTX = ModelContext(WindowSpec(0.4, 2, 3), grid=GridSpec.metric(4, 4, 2.0))


def three_agents(far: float = 100.0) -> torch.Tensor:
    """An ego at the origin heading +x, one agent 3 m ahead and 3 m to its right, one
    ``far`` metres ahead; a second window with a lone agent."""
    last = torch.tensor([[0.0, 0.0], [3.0, -3.0], [far, 0.0], [50.0, 50.0]])
    prev = last - torch.tensor([1.0, 0.0])
    return torch.as_tensor(two_point_history(last.numpy(), prev.numpy()))


def test_window_placement_by_hand() -> None:
    batch = batch_from_rows(three_agents(), [3, 1])
    place = window_placement(batch, GridSpec.metric(4, 4, 2.0))
    got = sorted(zip(*(x.tolist() for x in place), strict=True))
    # Centre cell (2, 2) = 2 * 4 + 2; (3, -3) m is lon floor(1.5 + 2) = 3, lat floor(-1.5 + 2)
    # = 0: cell 3.  The far agent is off the tensor; the lone window's ego is at its centre.
    assert got == [(0, 0, 10), (0, 1, 3), (1, 3, 10)]


def test_lane_grid_places_the_ego_at_cell_19() -> None:
    cells = torch.tensor([-1, 5, 33, -1, -1])
    batch = batch_from_rows(torch.zeros(5, 2, 2), [3, 2], extras={"grid_cell": cells})
    place = window_placement(batch, GridSpec.lane())
    got = sorted(zip(*(x.tolist() for x in place), strict=True))
    assert got == [(0, 0, 19), (0, 1, 5), (0, 2, 33), (1, 3, 19)]


def test_fusion_reads_the_agents_on_the_tensor_only() -> None:
    torch.manual_seed(0)
    model = build_model("matf-gan", {"tensor_lon": 4, "tensor_lat": 4}, CTX)
    assert isinstance(model, MATFGAN)
    model.eval()
    base = batch_from_rows(three_agents(), [3, 1])
    farther = batch_from_rows(three_agents(far=200.0), [3, 1])
    ego_base = model.predict(base).samples[0]
    # Moving an agent that stays off the tensor changes nothing for the ego...
    torch.testing.assert_close(model.predict(farther).samples[0], ego_base)
    # ...moving it onto the tensor does.
    near = batch_from_rows(three_agents(far=-3.0), [3, 1])
    assert not torch.allclose(model.predict(near).samples[0], ego_base)


def test_eval_samples_are_seeded_and_never_read_the_future() -> None:
    torch.manual_seed(0)
    model = build_model(
        "matf-gan", {"tensor_lon": 8, "tensor_lat": 8, "tensor_cell": 10.0, "eval_samples": 5}, CTX
    )
    batch = random_batch(0, [3, 2], n_hist=2)
    pred = model.predict(batch)
    assert pred.samples is not None and pred.samples.shape == (5, 5, 3, 2)
    torch.testing.assert_close(pred.mean, pred.samples[:, 0])
    assert_ignores_the_future(model, batch, pred)
    # The discriminator judges a window's futures jointly: another row's track moves a
    # focal row's score.
    fake = batch.fut.clone()
    before = model._scores(batch, fake)
    fake[1] += 1.0
    after = model._scores(batch, fake)
    assert not torch.allclose(before[0], after[0])


def test_trains_on_toy_and_round_trips(toy_dataset: DatasetInfo, tmp_path: Path) -> None:
    # Decoding plain offsets (not from constant velocity) leaves the toy walkers'
    # motion to be learnt, so three epochs show it.
    cfg = {"encoder_dim": 16, "decoder_dim": 32, "eval_samples": 5, "residual": False}
    run = short_run("matf-gan", tmp_path, cfg)
    losses = val_losses(run)
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert_round_trip(run, toy_batch(toy_dataset, tmp_path), tmp_path)
